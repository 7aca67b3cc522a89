"""Plans, scales and the list of experiments; each experiment is one registered scene run.

A :class:`Scale` names a conduction plan, a spinodal plan and the T0 sweep. An
:class:`Experiment` is one run of the ``conduction`` or ``spinodal`` scene
(:mod:`jaxsph.scenes`); :func:`scene_parameters` gives its resolved parameters, exactly what
``jaxsph run SCENE --set key=value ...`` would run.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from jaxsph.scenes import registry
from jaxsph.scenes.spinodal import PAPER_T0S


@dataclasses.dataclass(frozen=True)
class ConductionPlan:
    """The static conduction test (docs/equations.md §8) at each of ``n_values`` resolutions."""

    dim: int
    n_values: tuple[int, ...]
    n_ngb: float
    t_end: float = 1.0
    out_every: float = 0.1
    dt_max: float = 1e-3
    fixed_dt: bool = False
    rho0: float = 1.5
    T_left: float = 0.8
    T_right: float = 1.0
    T0: float = 0.9
    kappa: float = 0.01
    n_bins: int = 50
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class SpinodalPlan:
    """One resolution of the spinodal runs (rho0 = 0.5 quenched to T0; docs/equations.md §9, §10).

    Outputs every ``out_every``, coarsened to a multiple of it so that a run has at most
    ``max_outputs`` (every output is a snapshot); ``snapshot_times`` are the density slices
    shown in the report.
    """

    dim: int
    n: int
    n_ngb: float
    t_end: float
    dt_max: float
    fixed_dt: bool = False
    rho0: float = 0.5
    kappa: float = 0.01
    alpha: float = 1.0
    seed: int = 0
    out_every: float = 0.05
    max_outputs: int = 300
    snapshot_times: tuple[float, ...] = (0.5, 1.0, 2.0, 5.0)

    def output_interval(self, t_end: float) -> float:
        """``out_every`` times the smallest integer that keeps the outputs <= max_outputs (at
        most ``t_end``)."""
        k = max(1, math.ceil(t_end / (self.out_every * self.max_outputs)))
        return min(self.out_every * k, t_end)


@dataclasses.dataclass(frozen=True)
class Scale:
    """A named set of experiments: the conduction plan, the spinodal plan and the T0 sweep."""

    name: str
    description: str
    dtype: str
    conduction: ConductionPlan
    spinodal: SpinodalPlan
    sweep_T0s: tuple[float, ...]
    #: per-T0 end times overriding ``spinodal.t_end`` ((T0, t_end) pairs).
    t_end_by_T0: tuple[tuple[float, float], ...] = ()
    #: end time of the T0 = 0.8 run without thermostat (None: ``spinodal.t_end``).
    t_end_nt: float | None = None
    #: wall-clock budget in minutes (None: unlimited); see :func:`~.runs.run_all`.
    budget_min: float | None = None
    notes: tuple[str, ...] = ()

    def t_end(self, T0: float, thermostat: bool) -> float:
        if not thermostat and self.t_end_nt is not None:
            return self.t_end_nt
        for T, t in self.t_end_by_T0:
            if abs(T - T0) < 1e-9:
                return t
        return self.spinodal.t_end


_SMALL_NOTES = (
    "2D instead of 3D so that the whole scale fits in < 30 min of a 2-core CPU. N = 2000 in 2D "
    "has 45 particles per box length, the linear resolution of the paper's N = 1e5 in 3D (46), "
    "but N_ngb = 30 instead of 250, so the density noise that seeds the instability and the "
    "interface width in particles differ.",
    "The conduction resolutions N = 500, 1400, 2200, 10000 in 2D have the linear resolution "
    "(particles per length) of the paper's 1e4, 5e4, 1e5, 1e6 in 3D.",
    "The adaptive Eq. 13 timestep (capped at 2e-3) replaces the paper's fixed 1e-4.",
    "The runs end at t = 10 (T0 = 0.6: 5, 0.7: 8, 0.95: 12, 1.0: 14, 1.05: 20, 1.1: 30) instead "
    "of t = 20-50, so late-stage (IH) exponents and t_x beyond t ~ 10 cannot be measured; a 2D "
    "box of side 1 with 2000 particles also saturates the domain growth (finite size) earlier. "
    "Cost per time unit after demixing grows with the liquid density (Courant limit), hence "
    "the shorter T0 = 0.6 run.",
    "Outputs every 0.05 (0.1 beyond t = 15), so t_D is interpolated between outputs and t_ξ is "
    "known to ± 0.05.",
    "All ten of the paper's T0; the scale has a 28 min wall-clock budget (T0 = 1.1 runs last "
    "and is the first to be cut if the CPU is slow; a cut run continues with `jaxsph run "
    "--restart DIR`).",
)

SCALES: dict[str, Scale] = {
    "tiny": Scale(
        name="tiny",
        description="2D, N = 256, N_ngb = 20, a few hundredths of a time unit (tests only)",
        dtype="float32",
        conduction=ConductionPlan(dim=2, n_values=(256,), n_ngb=20.0, t_end=0.02, out_every=0.01),
        spinodal=SpinodalPlan(
            dim=2,
            n=256,
            n_ngb=20.0,
            t_end=0.02,
            dt_max=2e-3,
            out_every=0.01,
            snapshot_times=(0.01,),
        ),
        sweep_T0s=(0.8,),
        notes=("tiny is a smoke test of the pipeline: none of its numbers mean anything.",),
    ),
    "small": Scale(
        name="small",
        description=(
            "2D, N = 2000, N_ngb = 30, adaptive dt (dt_max = 2e-3), float32; conduction at "
            "N = 500, 1400, 2200, 10000 (N_ngb = 40)"
        ),
        dtype="float32",
        conduction=ConductionPlan(dim=2, n_values=(500, 1400, 2200, 10000), n_ngb=40.0),
        spinodal=SpinodalPlan(dim=2, n=2000, n_ngb=30.0, t_end=6.0, dt_max=2e-3),
        sweep_T0s=PAPER_T0S,
        t_end_by_T0=(
            (0.6, 5.0),
            (0.7, 8.0),
            (0.75, 10.0),
            (0.8, 10.0),
            (0.85, 10.0),
            (0.9, 10.0),
            (0.95, 12.0),
            (1.0, 14.0),
            (1.05, 20.0),
            (1.1, 30.0),
        ),
        t_end_nt=10.0,
        budget_min=28.0,
        notes=_SMALL_NOTES,
    ),
    "large": Scale(
        name="large",
        description=(
            "the paper's set-up: 3D, N = 1e5, N_ngb = 250, fixed dt = 1e-4, t_end = 20; "
            "conduction at N = 1e4, 5e4, 1e5, 1e6 (GPU)"
        ),
        dtype="float32",
        conduction=ConductionPlan(
            dim=3,
            n_values=(10_000, 50_000, 100_000, 1_000_000),
            n_ngb=250.0,
            dt_max=1e-4,
            fixed_dt=True,
        ),
        spinodal=SpinodalPlan(
            dim=3,
            n=100_000,
            n_ngb=250.0,
            t_end=20.0,
            dt_max=1e-4,
            fixed_dt=True,
            out_every=0.1,
            max_outputs=200,
            snapshot_times=(0.5, 1.0, 2.0, 5.0, 10.0),
        ),
        sweep_T0s=PAPER_T0S,
        t_end_by_T0=((1.05, 30.0), (1.1, 50.0)),
        notes=("The paper's resolution and timestep; t_end = 20 (T0 = 1.05: 30; 1.1: 50).",),
    ),
}


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One run: ``kind`` is "conduction" (``n``, ``thermostat``) or "spinodal" (``T0``, ...)."""

    name: str
    kind: str
    thermostat: bool
    n: int = 0
    T0: float = 0.0
    t_end: float = 0.0


def experiments(scale: Scale) -> list[Experiment]:
    """All experiments of ``scale`` in run order (most important first after the cheap ones)."""
    out = []
    for n in scale.conduction.n_values:
        for th in (False, True):
            name = f"conduction_N{n}_{'wt' if th else 'nt'}"
            out.append(Experiment(name, "conduction", th, n=n, t_end=scale.conduction.t_end))
    runs = [(0.8, True), (0.8, False)] + [(T, True) for T in scale.sweep_T0s if T != 0.8]
    for T0, th in runs:
        name = f"sd_T{T0:.2f}_{'wt' if th else 'nt'}"
        out.append(Experiment(name, "spinodal", th, T0=T0, t_end=scale.t_end(T0, th)))
    return out


def scene_parameters(scale: Scale, exp: Experiment) -> tuple[str, dict[str, Any]]:
    """(scene name, resolved parameters) of ``exp``: what ``jaxsph run`` is given."""
    if exp.kind == "conduction":
        c = scale.conduction
        keys = ("dim", "n_ngb", "out_every", "dt_max", "fixed_dt", "rho0", "T_left", "T_right")
        sets = {k: getattr(c, k) for k in (*keys, "T0", "kappa", "seed")}
        sets.update(n=exp.n, thermostat=exp.thermostat, t_end=exp.t_end)
        scene = "conduction"
    else:
        s = scale.spinodal
        keys = ("dim", "n", "n_ngb", "dt_max", "fixed_dt", "rho0", "kappa", "alpha", "seed")
        sets = {k: getattr(s, k) for k in keys}
        sets.update(T0=exp.T0, thermostat=exp.thermostat, t_end=exp.t_end)
        sets["out_every"] = s.output_interval(exp.t_end)
        scene = "spinodal"
    sets["dtype"] = scale.dtype
    return scene, registry.resolve(registry.get_scene(scene), sets)


__all__ = [
    "SCALES",
    "ConductionPlan",
    "Experiment",
    "Scale",
    "SpinodalPlan",
    "experiments",
    "scene_parameters",
]
