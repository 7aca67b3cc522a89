"""A sweep's members run as one ensemble: one compiled ``vmap`` per chunk, the same files.

Each member gets the directory, snapshots, ``series.csv``, ``checkpoint.hdf5``, ``run.json`` and
report that :func:`jaxsph.drivers.run.run` would write; the members advance together to every output
time (:func:`jaxsph.engine.ensemble.advance_ensemble`). A member's checkpoint is a single run's on
the ensemble's neighbour spec, so ``jaxsph run --restart`` continues the sweep member by member
(equal to the batched continuation to rounding, not bitwise). The members are sharded over
all local devices, or the first ``devices`` of them (a Config key, ``devices=N``).
"""

from __future__ import annotations

import time as _time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

from jaxsph.config import MEMBER_FIELDS, ConfigError
from jaxsph.drivers import run
from jaxsph.engine import ensemble
from jaxsph.engine.errors import SimulationError
from jaxsph.scenes.registry import Scene

#: Config fields that may differ between batched members (they are step parameters, not
#: structure); the rest must agree.


def run_members(
    scene_name: str,
    scene: Scene,
    members: Sequence[tuple[str, Mapping[str, Any]]],
    outdir: Path,
    progress: run.ProgressFn | None = None,
    on_start: run.StartFn | None = None,
) -> list[run.RunResult]:
    """Build every member's start, run them as one ensemble into ``outdir/<member>``;
    ``on_start`` gets the ensemble's :class:`~jaxsph.drivers.run.StartEstimate` after its set-up.

    **Returns:** one :class:`~jaxsph.drivers.run.RunResult` per member, in order.
    """
    started = _time.perf_counter()
    run.refuse_too_large(members[0][1], len(members))  # before their starts are built
    run.report_stage(progress, run.STAGE_BUILD)
    setups = [scene.build(dict(p)) for _, p in members]
    cfg = _common_config(setups)
    ctxs = [
        run.new_context(s, outdir / m, None, started)
        for (m, _), s in zip(members, setups, strict=True)
    ]
    dtype = ctxs[0].dtype
    run.report_stage(progress, run.STAGE_SETUP)
    ens, carry = ensemble.setup_ensemble(
        cfg,
        np.stack([s.pos for s in setups]),
        np.stack([s.mass for s in setups]),
        T=None if setups[0].T is None else [s.T for s in setups],
        u=None if setups[0].u is None else np.stack([s.u for s in setups]),
        vel=None if setups[0].vel is None else np.stack([s.vel for s in setups]),
        dtype=dtype,
        devices=local_devices(cfg.devices),
    )
    values = {k: [getattr(s.config, k) for s in setups] for k in MEMBER_FIELDS}
    params = ensemble.ensemble_params(cfg, len(setups), dtype, **values)
    times = ctxs[0].times
    if on_start is not None:
        n_members = len(setups)
        on_start(
            run.start_estimate(ens, carry, params, times, cfg, members=n_members, outdir=outdir)
        )
    for b, ctx in enumerate(ctxs):
        run.write_output(ctx, 0, ens.sim, ensemble.member(carry, b))
    run.report_stage(progress, run.STAGE_COMPILE)
    try:
        for k in range(1, len(times)):
            target = float(np.asarray(times[k], dtype=dtype))
            ens, carry = ensemble.advance_ensemble(ens, carry, target, params=params)
            for b, ctx in enumerate(ctxs):
                run.write_output(ctx, k, ens.sim, ensemble.member(carry, b))
            if progress is not None:
                progress(target, int(np.max(np.asarray(carry.state.step))), float(times[-1]))
    except SimulationError as err:
        for ctx in ctxs:
            run.write_run_info(ctx.outdir, ctx.scene, ctx.params, status="failed", message=str(err))
        raise
    return [run.finish(ctx, ensemble.member(carry, b)) for b, ctx in enumerate(ctxs)]


def local_devices(count: int = 0) -> tuple:
    """The first ``count`` of this process's devices (0: all of them), for a sweep's
    ensemble; a one-line ConfigError when there are fewer."""
    have = jax.local_devices()
    if count > len(have):
        raise ConfigError(f"invalid devices = {count}: this process has {len(have)}")
    return tuple(have[: count or len(have)])


def _common_config(setups):
    """The members' shared structural configuration (the first member's), refusing members
    whose compiled steps would differ (other than in :data:`jaxsph.config.MEMBER_FIELDS`)."""
    ref = setups[0]
    for s in setups[1:]:
        same = s.config.replace(**{k: getattr(ref.config, k) for k in MEMBER_FIELDS})
        structure = (same, s.pos.shape, s.t_end, s.out_every, s.dtype, s.T is None)
        if structure != (
            ref.config,
            ref.pos.shape,
            ref.t_end,
            ref.out_every,
            ref.dtype,
            ref.T is None,
        ):
            raise ConfigError(
                "invalid batched=true: the members differ in more than "
                f"{', '.join(MEMBER_FIELDS)} (or seed); run them with batched=false"
            )
        if s.config.use_conduction != ref.config.use_conduction or (
            s.config.use_viscosity != ref.config.use_viscosity
        ):
            raise ConfigError(
                "invalid batched=true: kappa = 0 or alpha = 0 in some members only changes the "
                "compiled step; run them with batched=false"
            )
    return ref.config
