"""Running the experiments through :func:`jaxsph.drivers.launch.run_scene`, and reading them back.

Every experiment is an ordinary run directory ``OUT/<name>/`` (snapshots, ``series.csv``,
``checkpoint.hdf5``, ``run.json``, its own ``report.md``): ``jaxsph analyze OUT/<name>`` and
``jaxsph run --restart OUT/<name>`` work on it. A run cut by the wall-clock budget keeps its
last output and checkpoint; :func:`run_all` with ``resume`` continues it from there.
``OUT/reproduction.json`` records the scale, the total wall time and any set-up failure.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from jaxsph.drivers import launch
from jaxsph.drivers import run as _run
from jaxsph.engine.errors import SimulationError
from jaxsph.io import read_series, series_path
from jaxsph.reproduction.record import Record
from jaxsph.reproduction.report import write_report
from jaxsph.reproduction.scales import SCALES, Experiment, Scale, experiments, scene_parameters

INFO_NAME = "reproduction.json"


class OutOfTime(Exception):
    """Raised from the progress callback when the wall-clock budget is spent."""


def _experiment_of(name: str, params: dict[str, Any]) -> Experiment:
    kind = "conduction" if str(params.get("scene", "")).startswith("conduction") else "spinodal"
    th, t_end = bool(params.get("thermostat")), float(params.get("t_end", 0.0))
    if kind == "conduction":
        return Experiment(name, kind, th, n=int(params.get("n", 0)), t_end=t_end)
    return Experiment(name, kind, th, T0=float(params.get("T0", 0.0)), t_end=t_end)


def load_record(outdir, exp: Experiment | None = None, note: str = "") -> Record:
    """The run in ``outdir`` as a :class:`Record` (``note``: a set-up failure to report)."""
    outdir = Path(outdir)
    try:
        info = json.loads((outdir / _run.RUN_INFO_NAME).read_text())
    except (OSError, ValueError):
        info = {}
    params = {**info.get("parameters", {}), "scene": info.get("scene", "")}
    exp = exp or _experiment_of(outdir.name, params)
    series = read_series(series_path(outdir)) if series_path(outdir).is_file() else {}
    status = {"finished": "finished", "failed": "failed", "running": "stopped"}.get(
        info.get("status"), "missing"
    )
    message = note or info.get("message", "")
    wall = float(info.get("wall_s", np.nan))
    if status == "stopped":
        t = float(series["time"][-1]) if series else 0.0
        message = message or (
            f"stopped at t = {t:.3g} of {exp.t_end:g} (wall-clock budget or interrupted); "
            f"continue with `jaxsph run --restart {outdir}`"
        )
        try:
            wall = float(
                _run.read_checkpoint_meta(outdir / _run.CHECKPOINT_NAME)["extra"]["wall_s"]
            )
        except (OSError, ValueError, KeyError):
            pass
    elif status == "missing" and not message:
        message = "not run"
    return Record(exp, outdir, params, status, message, wall, series)


def _progress(log, deadline: float | None, name: str):
    last = [time.perf_counter()]

    def report(t: float, step: int, t_end: float) -> None:
        now = time.perf_counter()
        if now - last[0] > 30.0:
            last[0] = now
            log(f"  {name}: t = {t:.3f} of {t_end:g}, step {step}")
        if deadline is not None and now > deadline and t < t_end:
            raise OutOfTime(f"wall-clock budget spent at t = {t:.3g}")

    return report


def run_experiment(
    scale: Scale, exp: Experiment, out_dir, *, log=print, deadline=None, resume=True
) -> Record:
    """Run ``exp`` into ``out_dir/<name>`` with ``jaxsph.drivers.run`` (restarting a stopped run
    when ``resume``); stops at the ``time.perf_counter()`` ``deadline``. Returns its record."""
    where = Path(out_dir, exp.name)
    scene, params = scene_parameters(scale, exp)
    progress = _progress(log, deadline, exp.name)
    old = load_record(where, exp)
    can_restart = (where / _run.CHECKPOINT_NAME).is_file() and old.status == "stopped"
    if where.exists() and not (resume and can_restart):
        shutil.rmtree(where)
    try:
        if resume and can_restart:
            _run.restart_run(where, progress=progress)
        else:
            launch.run_scene(scene, params, where, progress=progress)
    except (SimulationError, OutOfTime) as err:
        log(f"  {exp.name}: {err}")
    return load_record(where, exp)


def run_all(
    scale_name: str,
    out_dir,
    *,
    only: Sequence[str] | None = None,
    resume: bool = True,
    budget_s: float | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Record]:
    """Run every experiment of the scale (or those named in ``only``) and write the report.

    With ``resume`` a finished or failed run is read back, a stopped one continued. With
    ``budget_s`` no experiment starts once the budget is spent and a running one stops there.
    """
    scale = SCALES[scale_name]
    if budget_s is None and scale.budget_min is not None:
        budget_s = 60.0 * scale.budget_min
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    deadline = None if budget_s is None else t0 + budget_s
    prior, notes, records = 0.0, {}, {}
    for exp in experiments(scale):
        if only and exp.name not in only:
            continue
        rec = load_record(out_dir / exp.name, exp)
        if resume and rec.status in ("finished", "failed"):
            records[exp.name] = rec
            prior += rec.wall if np.isfinite(rec.wall) else 0.0
            log(f"{exp.name}: read back from {rec.outdir} ({rec.status})")
            continue
        if deadline is not None and time.perf_counter() > deadline:
            log(f"{exp.name}: skipped, budget of {budget_s:.0f} s spent")
            continue
        log(f"{exp.name}: running (t_end = {exp.t_end:g}) at {time.perf_counter() - t0:.0f} s")
        try:
            rec = run_experiment(scale, exp, out_dir, log=log, deadline=deadline, resume=resume)
        except Exception as err:  # a set-up failure: record it and go on
            notes[exp.name] = f"{type(err).__name__}: {err}"
            log(f"{exp.name}: FAILED {notes[exp.name]}")
            rec = load_record(out_dir / exp.name, exp, notes[exp.name])
        records[exp.name] = rec
        log(f"{exp.name}: {rec.status} in {rec.wall:.0f} s {rec.message}")
    wall = time.perf_counter() - t0 + prior
    info = {"scale": scale.name, "wall_s": wall, "experiments": sorted(records), "notes": notes}
    (out_dir / INFO_NAME).write_text(json.dumps(info, indent=1) + "\n")
    report = write_report(records, out_dir, scale, wall)
    log(f"report: {report} (total {wall:.0f} s)")
    return records


def load_results(out_dir) -> dict[str, Record]:
    """Every experiment run under ``out_dir`` (directories holding a run.json), by name."""
    out_dir = Path(out_dir)
    notes = run_info(out_dir).get("notes", {})
    found = sorted(p.parent for p in out_dir.glob(f"*/{_run.RUN_INFO_NAME}"))
    return {p.name: load_record(p, note=notes.get(p.name, "")) for p in found}


def run_info(out_dir) -> dict[str, Any]:
    """``out_dir/reproduction.json`` ({} if absent): scale, wall_s, experiments, notes."""
    try:
        return json.loads(Path(out_dir, INFO_NAME).read_text())
    except (OSError, ValueError):
        return {}


__all__ = [
    "OutOfTime",
    "load_record",
    "load_results",
    "run_all",
    "run_experiment",
    "run_info",
]
