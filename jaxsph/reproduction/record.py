"""One experiment's run directory read back: its parameters, status, series and snapshots."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from jaxsph.io import list_snapshots, read_snapshot
from jaxsph.reproduction.scales import Experiment


@dataclasses.dataclass
class Record:
    """One experiment's run directory, read back.

    ``status``: "finished", "failed" (``message`` is the SimulationError), "stopped" (cut by
    the budget or interrupted: restartable) or "missing"; ``series``: the series.csv columns.
    """

    exp: Experiment
    outdir: Path
    params: dict[str, Any]
    status: str
    message: str
    wall: float
    series: dict[str, np.ndarray]

    @property
    def error(self) -> str:
        return self.message if self.status in ("failed", "missing") else ""

    @property
    def stopped(self) -> str:
        return self.message if self.status == "stopped" else ""

    def snapshots(self) -> list[Path]:
        return list_snapshots(self.outdir)

    def snapshot_near(self, t: float):
        """The snapshot whose time is nearest ``t`` (the last for t = inf; None if none)."""
        paths = self.snapshots()
        if not paths:
            return None
        if not np.isfinite(t):
            return read_snapshot(paths[-1])
        times = self.series.get("time")
        if times is None or len(times) != len(paths):
            times = np.array([read_snapshot(p).time for p in paths])
        return read_snapshot(paths[int(np.argmin(np.abs(np.asarray(times) - t)))])


__all__ = ["Record"]
