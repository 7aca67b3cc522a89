"""Run a registered scene, or continue a run directory: one run, or a sweep's members one
after another or, with ``batched``, as one ensemble.

The single run's driver is :mod:`jaxsph.drivers.run`, the batched sweep's
:mod:`jaxsph.drivers.batched_run`; this module picks between them, so neither imports the other's
caller.
"""

from __future__ import annotations

import time as _time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from jaxsph.drivers import batched_run, report, run
from jaxsph.scenes import registry


def run_scene(
    scene: str,
    params: Mapping[str, Any],
    outdir,
    *,
    progress: run.ProgressFn | None = None,
    on_start: run.StartFn | None = None,
) -> list[run.RunResult]:
    """Run the registered ``scene`` with resolved ``params`` (see ``scenes.resolve``) into
    ``outdir``; a sweep runs its members into subdirectories, one after another or, with
    ``batched``, as one ensemble (:mod:`jaxsph.drivers.batched_run`). ``on_start``: called with the
    :class:`StartEstimate` of each run (of each member run one after another; once for a
    batched sweep) after its set-up, before its first step.

    **Returns:** one :class:`run.RunResult` per run (one, or one per sweep member).
    """
    spec = registry.get_scene(scene)
    outdir = Path(outdir)
    if spec.members is None:
        run.refuse_existing(outdir)
        return [_build_and_run(spec, dict(params), outdir, progress, on_start)]
    members = spec.members(dict(params))
    run.refuse_existing(outdir)
    run.write_json(
        outdir / run.SWEEP_INFO_NAME,
        {"scene": scene, "parameters": run.jsonable(params), "members": [m for m, _ in members]},
    )
    if params.get("batched"):
        results = batched_run.run_members(scene, spec, members, outdir, progress, on_start)
    else:
        results = [_build_and_run(spec, p, outdir / m, progress, on_start) for m, p in members]
    report.analyze_sweep(outdir)
    return results


def _build_and_run(spec, params, outdir, progress, on_start=None) -> run.RunResult:
    """Build the scene's start (the glass may be relaxed here) and run it; the wall time
    includes the build."""
    started = _time.perf_counter()
    run.refuse_too_large(params)  # before its start (glass, lattice) is built
    run.report_stage(progress, run.STAGE_BUILD)
    return run.run(
        spec.build(params), outdir, progress=progress, started=started, on_start=on_start
    )


def restart(outdir, *, t_end: float | None = None, progress: run.ProgressFn | None = None):
    """Continue the run (or sweep) in ``outdir`` from its checkpoint, optionally to a new
    ``t_end``; the result equals an uninterrupted run's.

    **Returns:** a list of :class:`run.RunResult` (one per run; one per sweep member).
    """
    outdir = Path(outdir)
    sweep = outdir / run.SWEEP_INFO_NAME
    if sweep.is_file():
        return _restart_sweep(outdir, run.read_json(sweep), t_end, progress)
    return [run.restart_run(outdir, t_end=t_end, progress=progress)]


def _restart_sweep(outdir: Path, info, t_end, progress) -> list[run.RunResult]:
    """Restart each started member, run the members not yet started."""
    spec = registry.get_scene(info["scene"])
    params = dict(info["parameters"])
    if t_end is not None:
        params["t_end"] = registry.coerce("t_end", t_end, "float")
    results = []
    for member, p in spec.members(params):
        where = outdir / member
        if (where / run.CHECKPOINT_NAME).is_file():
            results.append(run.restart_run(where, t_end=t_end, progress=progress))
        else:
            results.append(_build_and_run(spec, p, where, progress))
    report.analyze_sweep(outdir)
    return results


__all__ = ["restart", "run_scene"]
