"""The run driver: a scene's start -> snapshots, series, checkpoints and a report in OUTDIR.

Output ``k`` is taken at time ``k * out_every`` (and at ``t_end``); the driver advances to each
output time in turn, so a restart from the checkpoint of output ``k`` replays exactly the same
chunks as an uninterrupted run and ends in the bitwise same state on the same machine.

Files (docs/conventions.md): ``snapshot_NNNN.hdf5`` (every parameter in /Parameters),
``series.csv`` (one row per output), ``checkpoint.hdf5`` (overwritten atomically at every output:
the full :class:`~jaxsph.engine.step.Carry`, step, PRNG key, neighbour spec and capacities,
config), ``run.json`` (scene, parameters, status, wall time) and, at the end, ``report.md`` and
PNG figures. A sweep writes ``sweep.json`` and one such directory per member.

Typical use::

    params = scenes.resolve(scenes.get_scene("spinodal"), {"dim": 2, "n": 2000})
    result = run.run(scenes.get_scene("spinodal").build(params), "out/sd")
"""

from __future__ import annotations

import dataclasses
import json
import math
import time as _time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np

from jaxsph import __version__
from jaxsph.config import Config, ConfigError, run_dtype
from jaxsph.drivers import report
from jaxsph.engine import host_loop, memory
from jaxsph.engine.errors import SimulationError
from jaxsph.engine.restore import capacity, read_checkpoint_meta, restore
from jaxsph.engine.simulation import Simulation, advance, setup
from jaxsph.engine.step import Carry
from jaxsph.io import (
    SeriesWriter,
    list_snapshots,
    save_checkpoint,
    snapshot_path,
    write_snapshot,
)
from jaxsph.io.atomic import atomic_write_bytes
from jaxsph.io.series import REQUIRED_COLUMNS
from jaxsph.scenes import registry
from jaxsph.scenes.registry import SceneSetup

KERNEL = "wendland_c4"
CHECKPOINT_NAME = "checkpoint.hdf5"
RUN_INFO_NAME = "run.json"
SWEEP_INFO_NAME = "sweep.json"
SERIES_COLUMNS = (*REQUIRED_COLUMNS, "n_liq", "n_vap", "rho_max")

#: Called after every output with (time, step, t_end).
ProgressFn = Callable[[float, int, float], None]

#: Steps timed after a run's set-up for its time estimate (:func:`start_estimate`).
PROBE_STEPS = 10


class OutputError(ValueError):
    """An output directory that cannot be used (already holds a run, or no run to restart)."""


class RunResult(NamedTuple):
    """Summary of one finished run."""

    outdir: Path
    n: int
    steps: int
    time: float
    wall_s: float
    outputs: int


class StartEstimate(NamedTuple):
    """What a run will cost, measured after its set-up, before its first step.

    - ``memory``: the :class:`jaxsph.engine.memory.Estimate` (neighbour search, lists, passes,
      state) of the set-up's neighbour spec for ``members`` runs held at once; ``available``:
      the bytes the memory guard allows (``memory_limit_gb``, else
      :func:`jaxsph.engine.memory.available_bytes`).
    - ``seconds``: ``steps`` x ``step_s``, the extrapolated wall time of the steps to
      ``t_end``. ``step_s``: wall seconds per step of ``probe_steps`` steps timed from the
      start (after one step that compiles them); ``dt``: their mean time step; ``steps``:
      (t_end - t) / dt. Outputs, neighbour-list growth and a time step that shrinks later
      (a spinodal's after demixing) are not in it: read it as a lower bound.
    - ``outdir``: the run's directory (a batched sweep's).
    """

    memory: memory.Estimate
    available: int
    seconds: float
    step_s: float
    dt: float
    steps: float
    probe_steps: int
    t_end: float
    members: int
    outdir: Path | None


#: Called once after a run's set-up with its :class:`StartEstimate`.
StartFn = Callable[[StartEstimate], None]

#: The stages of a run before its first output, as :func:`report_stage` names them.
STAGE_BUILD = "building the start (a new glass is relaxed once, then read from its cache)"
STAGE_SETUP = "setting up: the h solve and the neighbour lists"
STAGE_COMPILE = "compiling the step and running to the first output"


def report_stage(progress, text: str) -> None:
    """Tell ``progress`` that a stage of the run begins, when it listens for them (has a
    ``stage(text)`` method, as the command line's progress line does); a plain
    :data:`ProgressFn` is left alone."""
    stage = getattr(progress, "stage", None)
    if stage is not None:
        stage(text)


@dataclasses.dataclass
class _Context:
    """Everything the output loop needs besides the simulation."""

    outdir: Path
    scene: str
    params: dict[str, Any]
    times: np.ndarray
    dtype: Any
    wall_before: float
    started: float
    series: SeriesWriter
    progress: ProgressFn | None

    def wall(self) -> float:
        return self.wall_before + (_time.perf_counter() - self.started)


# ---------------------------------------------------------------------------------------------
# Public entry points


def output_times(t_end: float, out_every: float) -> np.ndarray:
    """0, out_every, 2 out_every, … <= t_end, plus t_end when it is not (nearly) a multiple."""
    k = int(math.floor(t_end / out_every * (1.0 + 1e-12)))
    times = [i * out_every for i in range(k + 1)]
    if t_end > times[-1] * (1.0 + 1e-9) + 1e-300:
        times.append(t_end)
    return np.asarray(times, dtype=np.float64)


def run(
    scene: SceneSetup,
    outdir,
    *,
    progress: ProgressFn | None = None,
    started: float | None = None,
    on_start: StartFn | None = None,
) -> RunResult:
    """Run ``scene`` from t = 0 into a new output directory ``outdir``; ``started`` is the
    ``time.perf_counter()`` the wall time counts from (default: now); ``on_start`` is called
    with the run's :class:`StartEstimate` after the set-up."""
    ctx = new_context(scene, outdir, progress, started)
    report_stage(progress, STAGE_SETUP)
    sim, carry = setup(
        scene.config, scene.pos, scene.mass, vel=scene.vel, u=scene.u, T=scene.T, dtype=ctx.dtype
    )
    if on_start is not None:
        engine = host_loop.SingleEngine(sim)
        params = scene.config.params(ctx.dtype)
        on_start(start_estimate(engine, carry, params, ctx.times, scene.config, outdir=outdir))
    write_output(ctx, 0, sim, carry)
    report_stage(progress, STAGE_COMPILE)
    return _drive(ctx, sim, carry, 0)


def start_estimate(
    engine,
    carry: Carry,
    params,
    times,
    cfg: Config,
    *,
    members: int = 1,
    outdir=None,
    probe_steps: int = PROBE_STEPS,
) -> StartEstimate:
    """The :class:`StartEstimate` of a run about to start from ``carry`` with output
    ``times`` (its first chunk, the one the run compiles, is timed on copies of the start and
    discarded: the run itself starts from the same ``carry``).

    ``engine``: a :class:`jaxsph.engine.host_loop.SingleEngine` or a
    :class:`jaxsph.engine.ensemble.Ensemble` (then ``members`` is its size and ``params`` has leaves
    [members]).
    """
    state = carry.state
    dtype = np.asarray(state.time).dtype
    n = int(np.shape(state.pos)[-2])
    est = memory.estimate(engine.spec, n, cfg.dim, np.dtype(dtype).itemsize, members)
    limit = cfg.memory_limit_gb
    available = int(limit * 1e9) if limit is not None else memory.available_bytes()
    t0 = float(np.min(np.asarray(state.time)))
    step0 = int(np.max(np.asarray(state.step)))
    dt0 = float(np.min(np.asarray(state.dt)))
    t_first = float(np.asarray(times[1], dtype=dtype))
    dt_max = float(np.max(np.asarray(params.dt_max)))
    chunk = engine.chunk_fn(host_loop.chunk_length(carry, t_first, dt_max))

    def probe(k: float):
        target = np.asarray(t0 + k * dt0, dtype)
        before = _time.perf_counter()
        out = jax.block_until_ready(chunk(carry, params, target))
        wall = _time.perf_counter() - before
        steps = int(np.max(np.asarray(out.state.step))) - step0
        return wall, steps, float(np.min(np.asarray(out.state.time))) - t0

    probe(0.5)  # one step: compiles the chunk
    w_short, s_short, _ = probe(2.0)
    w_long, s_long, reached = probe(2.0 + probe_steps)
    if s_long > s_short and w_long > w_short:  # the call's fixed cost drops out
        step_s = (w_long - w_short) / (s_long - s_short)
    else:
        step_s = w_long / max(s_long, 1)
    dt = reached / s_long if s_long > 0 and reached > 0 else dt0
    t_end = float(times[-1])
    steps = max(t_end - t0, 0.0) / dt
    return StartEstimate(
        memory=est,
        available=int(available),
        seconds=steps * step_s,
        step_s=step_s,
        dt=dt,
        steps=steps,
        probe_steps=s_long,
        t_end=t_end,
        members=members,
        outdir=None if outdir is None else Path(outdir),
    )


def series_columns(scene: str) -> tuple[str, ...]:
    """The ``series.csv`` columns of a run of ``scene``: the common ones and the scene's own."""
    extra = registry.get_scene(scene).series
    return SERIES_COLUMNS + (tuple(extra[0]) if extra is not None else ())


def new_context(scene: SceneSetup, outdir, progress=None, started=None) -> _Context:
    """The output context of a new run of ``scene`` in ``outdir`` (refused if it holds a run);
    writes ``run.json`` with status "running"."""
    outdir = Path(outdir)
    refuse_existing(outdir)
    params = jsonable(scene.parameters)
    write_run_info(outdir, scene.name, params, status="running")
    return _Context(
        outdir=outdir,
        scene=scene.name,
        params=params,
        times=output_times(scene.t_end, scene.out_every),
        dtype=run_dtype(scene.dtype),
        wall_before=0.0,
        started=_time.perf_counter() if started is None else started,
        series=SeriesWriter(outdir, series_columns(scene.name)),
        progress=progress,
    )


def restart_run(outdir, *, t_end: float | None = None, progress: ProgressFn | None = None):
    """Continue the single run in ``outdir`` from ``outdir/checkpoint.hdf5``."""
    outdir = Path(outdir)
    path = outdir / CHECKPOINT_NAME
    meta = read_checkpoint_meta(path)
    scene, params = meta["config"]["scene"], dict(meta["config"]["parameters"])
    if t_end is not None:
        params["t_end"] = registry.coerce("t_end", t_end, "float")
    cfg, p = registry.split(params)
    dtype = run_dtype(p["dtype"])
    started = _time.perf_counter()
    sim, carry, ck = restore(path, meta, cfg, dtype)
    index = int(ck.extra["output_index"])
    t_now = float(carry.state.time)
    _require_restartable(params["t_end"], t_now)
    for stale in list_snapshots(outdir)[index + 1 :]:
        stale.unlink()
    series = SeriesWriter(outdir, series_columns(scene))
    series.truncate_after(int(carry.state.step))
    write_run_info(outdir, scene, params, status="running")
    ctx = _Context(
        outdir=outdir,
        scene=scene,
        params=params,
        times=output_times(params["t_end"], p["out_every"]),
        dtype=dtype,
        wall_before=float(ck.extra.get("wall_s", 0.0)),
        started=started,
        series=series,
        progress=progress,
    )
    report_stage(progress, STAGE_COMPILE)
    return _drive(ctx, sim, carry, index)


# ---------------------------------------------------------------------------------------------
# Output loop


def _drive(ctx: _Context, sim: Simulation, carry: Carry, index: int) -> RunResult:
    """Advance to each remaining output time, writing outputs; then the report."""
    t_end = float(ctx.times[-1])
    try:
        for k in range(index + 1, len(ctx.times)):
            target = float(np.asarray(ctx.times[k], dtype=ctx.dtype))
            sim, carry = advance(sim, carry, target, donate=True)  # one copy of the lists
            write_output(ctx, k, sim, carry)
            if ctx.progress is not None:
                ctx.progress(float(carry.state.time), int(carry.state.step), t_end)
    except SimulationError as err:
        write_run_info(ctx.outdir, ctx.scene, ctx.params, status="failed", message=str(err))
        raise
    return finish(ctx, carry)


def finish(ctx: _Context, carry: Carry) -> RunResult:
    """Mark the run finished in ``run.json`` and write its report."""
    result = RunResult(
        outdir=ctx.outdir,
        n=int(carry.state.pos.shape[0]),
        steps=int(carry.state.step),
        time=float(carry.state.time),
        wall_s=ctx.wall(),
        outputs=len(ctx.times),
    )
    write_run_info(ctx.outdir, ctx.scene, ctx.params, status="finished", result=result)
    report.analyze(ctx.outdir, wall_s=result.wall_s)
    return result


def snapshot_parameters(scene: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """Everything that goes into a snapshot's /Parameters group."""
    return {**params, "scene": scene, "version": __version__, "kernel": KERNEL}


def write_output(ctx: _Context, index: int, sim: Simulation, carry: Carry) -> None:
    """Snapshot ``index``, its series row, then the checkpoint (in that order)."""
    s = jax.device_get(carry.state)
    cfg = sim.cfg
    write_snapshot(
        snapshot_path(ctx.outdir, index),
        pos=s.pos,
        vel=s.vel,
        ids=s.ids,
        mass=s.mass,
        u=s.u,
        rho=s.rho,
        h=s.h,
        T=s.T,
        P=s.P,
        time=float(s.time),
        box=cfg.box,
        dim=cfg.dim,
        parameters=snapshot_parameters(ctx.scene, ctx.params),
        rho_coh=s.rho_coh,
    )
    diag = report.diagnostics(s.pos, s.vel, s.mass, s.u, s.rho, s.T, cfg.box, cfg.b)
    row = {"time": float(s.time), "step": int(s.step), "dt": float(s.dt)}
    row.update({k: diag[k] for k in SERIES_COLUMNS if k in diag})
    row["n_flagged"] = int(carry.status.count)
    extra = registry.get_scene(ctx.scene).series
    if extra is not None:
        row.update(
            extra[1](s.pos, s.rho, s.T, s.P, s.h, s.mass, cfg.box, ctx.params, rho_coh=s.rho_coh)
        )
    ctx.series.append(row)
    save_checkpoint(
        ctx.outdir / CHECKPOINT_NAME,
        state=carry,
        step=int(s.step),
        key=jax.random.PRNGKey(int(ctx.params["seed"])),
        capacity=capacity(sim, carry),
        config={"scene": ctx.scene, "parameters": ctx.params},
        extra={"output_index": index, "time": float(s.time), "wall_s": ctx.wall()},
    )


def _require_restartable(t_end: float, t_now: float) -> None:
    if t_end < t_now * (1.0 - 1e-12):
        raise ConfigError(
            f"invalid t_end = {t_end!r}: allowed >= the checkpoint time t = {t_now:.6g}"
        )


# ---------------------------------------------------------------------------------------------
# Small helpers


def refuse_too_large(params: Mapping[str, Any], members: int = 1) -> None:
    """Refuse, in one line, ``members`` runs of resolved scene ``params`` whose state alone
    cannot fit (:func:`jaxsph.engine.memory.guard_start`): called before a start is built."""
    cfg, keys = registry.split(params)
    memory.guard_start(cfg, int(keys["n"]), members, run_dtype(params["dtype"]).itemsize)


def refuse_existing(outdir: Path) -> None:
    """Refuse to start a new run in a directory that already holds one."""
    names = (CHECKPOINT_NAME, RUN_INFO_NAME, SWEEP_INFO_NAME, "series.csv")
    if list_snapshots(outdir) or any((outdir / name).exists() for name in names):
        raise OutputError(
            f"invalid out = '{outdir}': allowed a new or empty directory "
            "(it holds a run; continue it with --restart or choose another --out)"
        )


def jsonable(params: Mapping[str, Any]) -> dict[str, Any]:
    """Parameters with tuples as lists (what JSON gives back), so runs and restarts agree."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in params.items()}


def write_json(path: Path, value) -> None:
    atomic_write_bytes(path, (json.dumps(value, indent=1, sort_keys=True) + "\n").encode())


def read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise OutputError(f"{path}: unreadable ({err}); not a jaxsph output directory") from None


def write_run_info(outdir: Path, scene: str, params, *, status: str, result=None, message=None):
    info = {"scene": scene, "parameters": params, "version": __version__, "status": status}
    if result is not None:
        info.update(n=result.n, steps=result.steps, time=result.time, wall_s=result.wall_s)
    if message is not None:
        info["message"] = message
    write_json(outdir / RUN_INFO_NAME, info)


__all__ = [
    "CHECKPOINT_NAME",
    "PROBE_STEPS",
    "OutputError",
    "RunResult",
    "StartEstimate",
    "capacity",
    "output_times",
    "read_checkpoint_meta",
    "restart_run",
    "restore",
    "jsonable",
    "read_json",
    "refuse_existing",
    "refuse_too_large",
    "run",
    "write_json",
    "snapshot_parameters",
    "start_estimate",
]
