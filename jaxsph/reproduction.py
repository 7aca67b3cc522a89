"""Reproduction of Pütz & Nielaba, PRE 91, 032303 (2015) at a chosen scale (issue #4).

The experiments of the paper, each run in memory with the time series collected at the output
times (no snapshots are written), then compared with the paper's numbers in a Markdown report
with PNG figures:

- **conduction** (paper Sec. III A, sheet §8): a static liquid slab (rho0 = 1.5, T 0.8 | 1.0
  at x = 1/2, u_i = k T_init(x_i) - a rho0 from the *nominal* density), with and without the
  scaling thermostat (T0 = 0.9); the 50-bin T(x) profile at t_end against the analytic
  two-interface solution (mean absolute error and mean offset) at each resolution;
- **spinodal decomposition** at rho0 = 0.5 quenched to T0 (u_i = k T0 - a rho_i with the SPH
  density): T0 = 0.8 with and without thermostat (t_D, Table I growth exponents, late mean T,
  late phase densities against the binodal) and a quench sweep with thermostat (t_D, t_xi, t_x
  against the quench depth, Table II exponents, E_kin peaks, nucleation at T0 = 1.1).

Scales (:data:`SCALES`): ``tiny`` (tests; a few steps), ``small`` (2D, about 20 minutes on two
CPU cores), ``large`` (the paper's 3D set-up: N = 1e5, N_ngb = 250, fixed dt = 1e-4; a GPU).

Library use::

    from jaxsph import reproduction as rp
    results = rp.run_all("small", "out/")       # runs, saves out/data/*.npz, writes the report
    rp.write_report(rp.load_results("out/"), "out/")   # rebuild the report from saved data

Each finished experiment is saved to ``DIR/data/<name>.npz`` at once, so an interrupted run
resumes where it stopped (``resume=True``) and the report can be rebuilt without rerunning.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import re
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import fits as _fits
from .analysis import phases as _phases
from .analysis import thermo as _thermo
from .analysis.lengths import characteristic_lengths

T_C, RHO_C, _P_C = _thermo.critical_point()

# --- the paper's numbers (physics sheet §10) ----------------------------------------------------

#: Demixing time at T0 = 0.8, the same with and without thermostat (Sec. III B1).
PAPER_T_D_08 = 0.31
#: Mean temperature at t = 20 without thermostat (Sec. III B1) and the energy balance (sheet §6).
PAPER_T_NT = 1.1
ENERGY_BALANCE_T_NT = 1.108
#: Fig. 10 fits against eps = 1 - T0/T_c (T0 = 1.1 excluded); the t_x value is unresolved.
PAPER_FIG10 = {"t_D": (-2.28, 0.08), "t_xi": (-2.29, 0.08), "t_x": (0.174, 0.18)}

#: Table I (T0 = 0.8): (thermostat, phase, t_lo, t_hi, alpha, stderr).
PAPER_TABLE_I = (
    (False, "l", 1.00, 3.30, 0.333, 0.001),
    (False, "l", 3.31, 6.00, 0.509, 0.001),
    (False, "l", 6.01, 10.3, 0.667, 0.008),
    (False, "v", 1.00, 4.30, 0.419, 0.001),
    (False, "v", 4.31, 11.3, 0.502, 0.002),
    (True, "l", 0.65, 7.00, 0.329, 0.001),
    (True, "l", 7.01, 10.9, 0.671, 0.006),
    (True, "v", 0.65, 7.00, 0.424, 0.001),
    (True, "v", 7.01, 9.90, 0.621, 0.004),
)

#: Table II (thermostat, rho0 = 0.5): (T0, phase, t_lo, t_hi, alpha, stderr).
PAPER_TABLE_II = (
    (0.60, "l", 0.40, 9.00, 0.365, 0.001),
    (0.60, "v", 0.40, 9.20, 0.390, 0.002),
    (0.70, "l", 0.47, 10.00, 0.352, 0.001),
    (0.70, "v", 0.47, 10.20, 0.379, 0.001),
    (0.75, "l", 0.55, 8.70, 0.333, 0.001),
    (0.75, "l", 10.7, 13.7, 0.443, 0.002),
    (0.75, "v", 0.55, 8.70, 0.403, 0.001),
    (0.80, "l", 0.65, 7.00, 0.329, 0.001),
    (0.80, "l", 7.01, 10.9, 0.671, 0.006),
    (0.80, "v", 0.65, 7.00, 0.424, 0.001),
    (0.80, "v", 7.01, 9.90, 0.621, 0.004),
    (0.85, "l", 0.81, 5.70, 0.404, 0.001),
    (0.85, "l", 8.6, 11.90, 0.659, 0.004),
    (0.85, "v", 0.80, 5.30, 0.442, 0.001),
    (0.90, "l", 1.20, 3.6, 0.417, 0.002),
    (0.90, "l", 3.90, 5.40, 0.619, 0.002),
    (0.90, "v", 1.20, 9.60, 0.482, 0.002),
    (0.95, "l", 1.70, 3.10, 0.386, 0.003),
    (0.95, "l", 3.11, 7.2, 0.582, 0.002),
    (0.95, "v", 1.72, 10.00, 0.487, 0.002),
    (1.00, "l", 2.90, 6.40, 0.652, 0.002),
    (1.00, "v", 2.9, 8.70, 0.617, 0.001),
    (1.05, "l", 6.00, 14.0, 0.687, 0.002),
    (1.05, "v", 6.00, 16.5, 0.766, 0.001),
)

#: Crossover times LS -> IH read off Table II (start of the second xi_l interval).
PAPER_T_X = {0.75: 10.7, 0.80: 7.0, 0.85: 8.6, 0.90: 3.9, 0.95: 3.1}


def epsilon(T0):
    """Quench depth eps = 1 - T0/T_c (paper Fig. 10)."""
    return 1.0 - np.asarray(T0, dtype=np.float64) / T_C


def paper_t_D(T0: float) -> float:
    """t_D implied by the Fig. 10 power law alpha_D = -2.28 anchored at t_D(0.8) = 0.31."""
    return PAPER_T_D_08 * float((epsilon(T0) / epsilon(0.8)) ** PAPER_FIG10["t_D"][0])


def paper_t_xi(T0: float) -> float:
    """t_xi as read from the start of the Table II fit intervals (the fits start at t_xi)."""
    starts = [r[2] for r in PAPER_TABLE_II if abs(r[0] - T0) < 1e-9 and r[1] == "v"]
    return float(starts[0]) if starts else float("nan")


def paper_rows(T0: float, thermostat: bool):
    """The paper's growth-law rows for this run: Table I (T0 = 0.8) or Table II (thermostat)."""
    if abs(T0 - 0.8) < 1e-9:
        return [r[1:] for r in PAPER_TABLE_I if r[0] == thermostat]
    if thermostat:
        return [r[1:] for r in PAPER_TABLE_II if abs(r[0] - T0) < 1e-9]
    return []


def energy_balance_temperature(u_mean: float, rho0: float = 0.5) -> float:
    """Final T of a two-phase state with mean specific energy ``u_mean`` (sheet §6).

    u_mean = k T - a <rho>_m with <rho>_m the mass-averaged density of the lever-rule state at T
    (rho0 inside the binodal, else rho0 itself). Kinetic and interface energies are neglected.
    u_mean = -0.2 (T0 = 0.8, rho0 = 0.5) gives 1.108.
    """
    from scipy.optimize import brentq

    def mean_u(T):
        if T >= T_C:
            return T - 2.0 * rho0
        rho_v, rho_l, _ = _thermo.binodal(T)
        if not rho_v < rho0 < rho_l:
            return T - 2.0 * rho0
        x = (rho0 - rho_v) / (rho_l - rho_v) * rho_l / rho0
        return T - 2.0 * (x * rho_l + (1.0 - x) * rho_v)

    return float(brentq(lambda T: mean_u(T) - u_mean, 0.3, 3.0, xtol=1e-10))


# --- plans and scales ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ConductionPlan:
    """The static conduction test (sheet §8) at each of ``n_values`` resolutions."""

    dim: int
    n_values: tuple[int, ...]
    n_ngb: float
    t_end: float = 1.0
    t_out: tuple[float, ...] = (0.1, 0.5, 1.0)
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
    """One resolution of the spinodal runs (rho0 = 0.5 quenched to T0; sheet §9, §10)."""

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
    dt_out_early: float = 0.01
    t_early: float = 1.0
    n_late: int = 100
    snapshot_times: tuple[float, ...] = (0.5, 1.0, 2.0, 5.0)
    steps_per_chunk: int = 32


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
    #: wall-clock budget in minutes (None: unlimited); see :func:`run_all`.
    budget_min: float | None = None
    notes: tuple[str, ...] = ()

    def t_end(self, T0: float, thermostat: bool) -> float:
        if not thermostat and self.t_end_nt is not None:
            return self.t_end_nt
        for T, t in self.t_end_by_T0:
            if abs(T - T0) < 1e-9:
                return t
        return self.spinodal.t_end


PAPER_T0S = (0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1)

SCALES: dict[str, Scale] = {
    "tiny": Scale(
        name="tiny",
        description="2D, N = 256, N_ngb = 20, a few hundredths of a time unit (tests only)",
        dtype="float32",
        conduction=ConductionPlan(dim=2, n_values=(256,), n_ngb=20.0, t_end=0.02, t_out=(0.02,)),
        spinodal=SpinodalPlan(
            dim=2,
            n=256,
            n_ngb=20.0,
            t_end=0.02,
            dt_max=2e-3,
            dt_out_early=0.01,
            t_early=0.02,
            n_late=0,
            snapshot_times=(0.01,),
            steps_per_chunk=8,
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
        notes=(
            "2D instead of 3D so that the whole scale fits in < 30 min of a 2-core CPU. "
            "N = 2000 in 2D has 45 particles per box length, the linear resolution of the "
            "paper's N = 1e5 in 3D (46), but N_ngb = 30 instead of 250, so the density noise "
            "that seeds the instability and the interface width in particles differ.",
            "The conduction resolutions N = 500, 1400, 2200, 10000 in 2D have the linear "
            "resolution (particles per length) of the paper's 1e4, 5e4, 1e5, 1e6 in 3D.",
            "The adaptive Eq. 13 timestep (capped at 2e-3) replaces the paper's fixed 1e-4.",
            "The runs end at t = 10 (T0 = 0.6: 5, 0.7: 8, 0.95: 12, 1.0: 14, 1.05: 20, "
            "1.1: 30) instead of "
            "t = 20-50, so late-stage (IH) exponents and t_x beyond t ~ 10 cannot be measured; "
            "a 2D box of side 1 with 2000 particles also saturates the domain growth (finite "
            "size) earlier. Cost per time unit after demixing grows with the liquid density "
            "(Courant limit), hence the shorter T0 = 0.6 run.",
            "All ten of the paper's T0; the scale has a 28 min wall-clock budget (T0 = 1.1 "
            "runs last and is the first to be cut if the CPU is slow).",
        ),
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
            n_late=200,
            snapshot_times=(0.5, 1.0, 2.0, 5.0, 10.0),
            steps_per_chunk=200,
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


def output_times(plan: SpinodalPlan, t_end: float, dtype: str = "float64") -> np.ndarray:
    """Uniform outputs every ``dt_out_early`` to ``t_early``, then ``n_late`` log-spaced to t_end.

    The times are rounded to the run's float type so that the integrator lands on them exactly.
    """
    early = np.arange(1, int(round(min(plan.t_early, t_end) / plan.dt_out_early)) + 1)
    t = early * plan.dt_out_early
    if t_end > plan.t_early and plan.n_late > 0:
        t = np.concatenate([t, np.geomspace(plan.t_early, t_end, plan.n_late + 1)[1:]])
    t = np.unique(np.round(t, 9))
    t = t[t <= t_end + 1e-12]
    if t.size == 0 or t[-1] < t_end - 1e-12:
        t = np.append(t, t_end)
    return np.asarray(t.astype(dtype), dtype=np.float64)


# --- running ------------------------------------------------------------------------------------


def _jax_dtype(name: str):
    import jax.numpy as jnp

    return {"float32": jnp.float32, "float64": jnp.float64}[name]


def _host(state, names):
    import jax

    return {
        k: np.asarray(v)
        for k, v in zip(names, jax.device_get([getattr(state, k) for k in names]), strict=True)
    }


def _glass(dim, n, n_ngb, seed):
    from .scenes.glass import glass

    return glass(dim, n, n_ngb, seed)


def run_conduction(
    plan: ConductionPlan, n: int, thermostat: bool, dtype: str = "float32", log=print
):
    """The static conduction test at ``n`` particles; returns a result dict (arrays + scalars).

    Errors are measured on the ``n_bins`` histogram profile of T against
    :func:`~jaxsph.analysis.thermo.conduction_profile` at the bin centres.
    """
    from . import integrate
    from .config import Config
    from .errors import SimulationError

    wall0 = time.perf_counter()
    cfg = Config(
        dim=plan.dim,
        n_ngb=plan.n_ngb,
        kappa=plan.kappa,
        T0=plan.T0,
        thermostat=thermostat,
        fixed_particles=True,
        dt_max=plan.dt_max,
        fixed_dt=plan.fixed_dt,
    )
    pos = _glass(plan.dim, n, plan.n_ngb, plan.seed)
    T_init = np.where(pos[:, 0] < 0.5, plan.T_left, plan.T_right)
    u = cfg.k_B * T_init - cfg.a * plan.rho0
    sim, carry = integrate.setup(cfg, pos, plan.rho0 / n, u=u, dtype=_jax_dtype(dtype))
    chi = plan.kappa / (plan.rho0 * cfg.k_B)
    out: dict[str, Any] = {"x": np.asarray(pos[:, 0], np.float32), "error": ""}
    first = _host(carry.state, ("rho", "T"))
    out["rho_mean"] = float(np.mean(first["rho"]))
    out["rho_std"] = float(np.std(first["rho"]))
    out["T_mean0"] = float(np.mean(first["T"]))
    times, T_series, mae, offset = [], [], [], []
    for t in plan.t_out:
        t = float(np.asarray(t, dtype))
        try:
            sim, carry = integrate.advance(sim, carry, t, steps_per_chunk=64)
        except SimulationError as err:
            out["error"] = str(err)
            log(f"  conduction N={n}: {err}")
            break
        T = _host(carry.state, ("T",))["T"]
        centres, mean, _ = _phases.binned_profile(pos[:, 0], T, plan.n_bins)
        exact = _thermo.conduction_profile(centres, t, plan.T_left, plan.T_right, chi)
        times.append(t)
        T_series.append(np.asarray(T, np.float32))
        mae.append(float(np.nanmean(np.abs(mean - exact))))
        offset.append(float(np.nanmean(mean - exact)))
    out.update(
        t=np.asarray(times),
        T=np.asarray(T_series) if T_series else np.zeros((0, n), np.float32),
        mae=np.asarray(mae),
        offset=np.asarray(offset),
        steps=int(carry.state.step),
        wall=time.perf_counter() - wall0,
        chi=chi,
    )
    return out


def liquid_clusters(pos, rho, h, box=1.0, rho_t=RHO_C, min_size=3):
    """(number of liquid clusters with >= ``min_size`` particles, largest cluster fraction).

    Liquid particles closer than half their median support radius are linked (periodic box).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    liq = np.asarray(rho) > rho_t
    n_l = int(np.count_nonzero(liq))
    if n_l == 0:
        return 0, 0.0
    p = np.mod(np.asarray(pos, np.float64)[liq], box)
    p = np.where(p >= box, 0.0, p)
    r = 0.5 * float(np.median(np.asarray(h)[liq]))
    ij = cKDTree(p, boxsize=box).query_pairs(r, output_type="ndarray")
    graph = coo_matrix((np.ones(len(ij)), (ij[:, 0], ij[:, 1])), shape=(n_l, n_l))
    _, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    return int(np.count_nonzero(sizes >= min_size)), float(sizes.max() / n_l)


SERIES_KEYS = (
    "t",
    "step",
    "dt",
    "rho_max",
    "xi_l",
    "xi_v",
    "E_kin",
    "T_mean",
    "u_mean",
    "T_liq",
    "T_vap",
    "rho_med_liq",
    "rho_med_vap",
    "n_liq",
    "n_vap",
    "n_clusters",
    "largest_cluster",
    "elapsed",
)


def _record(series, state, wall0):
    s = _host(state, ("pos", "vel", "rho", "T", "u", "mass", "h", "time", "step", "dt"))
    m = s["mass"].astype(np.float64)
    xi_l, xi_v = characteristic_lengths(s["pos"], s["rho"], 1.0, RHO_C)
    ps = _phases.phase_stats(s["rho"], s["T"], RHO_C)
    n_cl, big = liquid_clusters(s["pos"], s["rho"], s["h"])
    row = {
        "t": float(s["time"]),
        "step": int(s["step"]),
        "dt": float(s["dt"]),
        "rho_max": float(np.max(s["rho"])),
        "xi_l": xi_l,
        "xi_v": xi_v,
        "E_kin": _phases.kinetic_energy(m, s["vel"]),
        "T_mean": float(np.sum(m * s["T"]) / np.sum(m)),
        "u_mean": float(np.sum(m * s["u"]) / np.sum(m)),
        "T_liq": ps["T_mean_liq"],
        "T_vap": ps["T_mean_vap"],
        "rho_med_liq": ps["rho_med_liq"],
        "rho_med_vap": ps["rho_med_vap"],
        "n_liq": ps["n_liq"],
        "n_vap": ps["n_vap"],
        "n_clusters": n_cl,
        "largest_cluster": big,
        "elapsed": time.perf_counter() - wall0,
    }
    for k in SERIES_KEYS:
        series[k].append(row[k])
    return s


def run_spinodal(
    plan: SpinodalPlan,
    T0: float,
    thermostat: bool,
    t_end: float,
    dtype: str = "float32",
    log=print,
    wall_limit: float | None = None,
):
    """One quench run: rho0 = plan.rho0 glass at T0, integrated to ``t_end``.

    Returns a result dict: the :data:`SERIES_KEYS` arrays at t = 0 and every output time, a
    few snapshots (``snap_t``, ``snap_pos``, ``snap_rho``, ``snap_T``, ``snap_vel``), ``error``
    (the SimulationError message, or "" ) and ``stopped`` ("" or why the run ended early).
    """
    from . import integrate
    from .config import Config
    from .errors import SimulationError

    wall0 = time.perf_counter()
    cfg = Config(
        dim=plan.dim,
        n_ngb=plan.n_ngb,
        kappa=plan.kappa,
        alpha=plan.alpha,
        T0=T0,
        thermostat=thermostat,
        dt_max=plan.dt_max,
        fixed_dt=plan.fixed_dt,
    )
    pos = _glass(plan.dim, plan.n, plan.n_ngb, plan.seed)
    mass = plan.rho0 / plan.n
    sim, carry = integrate.setup(cfg, pos, mass, T=T0, dtype=_jax_dtype(dtype))
    series: dict[str, list] = {k: [] for k in SERIES_KEYS}
    snaps: dict[str, list] = {k: [] for k in ("t", "pos", "rho", "T", "vel")}
    times = output_times(plan, t_end, dtype)
    snap_at = {float(times[np.argmin(np.abs(times - ts))]) for ts in plan.snapshot_times}
    snap_at.add(float(times[-1]))
    _record(series, carry.state, wall0)
    error = stopped = ""
    last_log = time.perf_counter()
    for t in times:
        try:
            sim, carry = integrate.advance(
                sim, carry, float(t), steps_per_chunk=plan.steps_per_chunk
            )
        except SimulationError as err:
            error = str(err)
            log(f"  {err}")
            break
        s = _record(series, carry.state, wall0)
        if float(t) in snap_at:
            for k, v in (
                ("t", float(t)),
                ("pos", s["pos"]),
                ("rho", s["rho"]),
                ("T", s["T"]),
                ("vel", s["vel"]),
            ):
                snaps[k].append(v)
        if time.perf_counter() - last_log > 30.0:
            last_log = time.perf_counter()
            log(
                f"  t = {float(t):.3f} step {series['step'][-1]} dt {series['dt'][-1]:.2e} "
                f"rho_max {series['rho_max'][-1]:.3f} xi_v {series['xi_v'][-1]:.4f} "
                f"wall {series['elapsed'][-1]:.0f} s"
            )
        if wall_limit is not None and time.perf_counter() - wall0 > wall_limit:
            stopped = f"wall-clock limit {wall_limit:.0f} s reached at t = {float(t):.3g}"
            log(f"  {stopped}")
            break
    out = {k: np.asarray(v, dtype=np.float64) for k, v in series.items()}
    out.update({f"snap_{k}": np.asarray(v) for k, v in snaps.items()})
    out.update(error=error, stopped=stopped, wall=time.perf_counter() - wall0, k_max=sim.spec.k_max)
    return out


def run_experiment(scale: Scale, exp: Experiment, log=print, wall_limit=None) -> dict[str, Any]:
    """Run one experiment of ``scale``; the result dict carries ``meta`` (the experiment)."""
    if exp.kind == "conduction":
        res = run_conduction(scale.conduction, exp.n, exp.thermostat, scale.dtype, log)
    else:
        res = run_spinodal(
            scale.spinodal, exp.T0, exp.thermostat, exp.t_end, scale.dtype, log, wall_limit
        )
    res["meta"] = dataclasses.asdict(exp)
    return res


# --- storage ------------------------------------------------------------------------------------


def save_result(path, res: dict[str, Any]) -> None:
    """``res`` as an .npz: arrays as arrays, everything else in a JSON ``_scalars`` entry."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: v for k, v in res.items() if isinstance(v, np.ndarray)}
    scalars = {k: v for k, v in res.items() if not isinstance(v, np.ndarray)}
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, _scalars=np.array(json.dumps(scalars, default=float)), **arrays)
    tmp.replace(path)


def load_result(path) -> dict[str, Any]:
    with np.load(path, allow_pickle=False) as data:
        res = {k: np.array(data[k]) for k in data.files if k != "_scalars"}
        res.update(json.loads(str(data["_scalars"])))
    return res


def run_wall(out_dir) -> float | None:
    """Total wall time recorded by :func:`run_all` in ``out_dir/run.json`` (None if absent)."""
    path = Path(out_dir, "run.json")
    return float(json.loads(path.read_text())["wall_s"]) if path.exists() else None


def load_results(out_dir) -> dict[str, dict[str, Any]]:
    """Every saved experiment under ``out_dir/data``, by name."""
    return {
        p.stem: load_result(p)
        for p in sorted(Path(out_dir, "data").glob("*.npz"))
        if ".tmp" not in p.name
    }


# --- analysis -----------------------------------------------------------------------------------


def _safe_fit(t, xi, lo, hi):
    try:
        return _fits.fit_power_law(t, xi, lo, hi)
    except (ValueError, FloatingPointError):
        return None


def late_window(t, frac=0.25):
    """Mask of the last ``frac`` of the run in time (t >= (1 - frac) t_last)."""
    t = np.asarray(t, dtype=np.float64)
    return t >= (1.0 - frac) * t[-1]


def analyse_spinodal(res: dict[str, Any]) -> dict[str, Any]:
    """Derived quantities of one spinodal run (sheet §9): markers, fits, late-time statistics."""
    meta = res["meta"]
    t = np.asarray(res["t"], dtype=np.float64)
    xi_l, xi_v = np.asarray(res["xi_l"]), np.asarray(res["xi_v"])
    a: dict[str, Any] = {"T0": meta["T0"], "thermostat": meta["thermostat"], "t_last": float(t[-1])}
    a["t_end_planned"] = meta["t_end"]
    a["error"], a["stopped"] = res.get("error", ""), res.get("stopped", "")
    a["t_D"] = _phases.demixing_time(t, res["rho_max"], RHO_C, interpolate=True)
    demixed = np.isfinite(a["t_D"]) and np.any(np.asarray(res["n_liq"]) > 0)
    a["t_xi"] = (
        _phases.xi_minimum_time(t, np.where(t > a["t_D"], xi_v, np.nan)) if demixed else np.nan
    )
    e = np.asarray(res["E_kin"])
    k = int(np.argmax(e))
    a["E_kin_peak"], a["t_E_peak"] = float(e[k]), float(t[k])
    a["E_kin_end"] = float(e[-1])
    a["rho_max_final"] = float(np.asarray(res["rho_max"])[-1])
    a["E_kin_growing_at_end"] = bool(k >= len(e) - max(3, len(e) // 20))
    late = late_window(t)
    for key in ("T_mean", "T_liq", "T_vap", "rho_med_liq", "rho_med_vap"):
        v = np.asarray(res[key])[late]
        use = np.any(np.isfinite(v)) and (demixed or key == "T_mean")
        a[f"late_{key}"] = float(np.nanmedian(v)) if use else np.nan
    a["late_t_from"] = float(t[late][0])
    for key in ("rho_med_liq", "rho_med_vap", "T_mean"):
        v = np.asarray(res[key])[late]
        ok = np.isfinite(v)
        a[f"late_{key}_drift"] = float(v[ok][-1] - v[ok][0]) if demixed and ok.sum() > 1 else 0.0
    a["u_mean0"] = float(res["u_mean"][0])
    a["energy_balance_T"] = energy_balance_temperature(a["u_mean0"])
    n_liq, n_tot = np.asarray(res["n_liq"]), np.asarray(res["n_liq"]) + np.asarray(res["n_vap"])
    a["liquid_fraction_end"] = float(n_liq[-1] / max(1.0, n_tot[-1]))
    frac_late = n_liq[late] / np.maximum(1.0, n_tot[late])
    a["late_liquid_fraction_drift"] = float(frac_late[-1] - frac_late[0])
    a.update(phase_balance(a, res.get("rho0", 0.5)) if demixed else {})
    a["n_clusters_end"] = int(res["n_clusters"][-1])
    first_liq = np.flatnonzero(n_liq >= 0.02 * n_tot)
    a["n_clusters_early"] = int(res["n_clusters"][first_liq[0]]) if first_liq.size else 0
    a["t_liquid_2pct"] = float(t[first_liq[0]]) if first_liq.size else np.nan
    a["bulk"] = _final_bulk(res) if demixed else None
    # fits over the paper's intervals (clipped to our run)
    rows = []
    for phase, lo, hi, alpha, err in paper_rows(meta["T0"], meta["thermostat"]):
        xi = xi_l if phase == "l" else xi_v
        fit = _safe_fit(t, xi, lo, hi) if demixed else None
        rows.append(
            {
                "phase": phase,
                "lo": lo,
                "hi": hi,
                "paper": alpha,
                "paper_err": err,
                "ours": fit.exponent if fit else np.nan,
                "ours_err": fit.exponent_stderr if fit else np.nan,
                "clipped": bool(hi > t[-1] + 1e-9),
                "fit_t_max": fit.t_max if fit else np.nan,
                "fit": fit,
            }
        )
    a["paper_interval_fits"] = rows
    # free fits after t_xi
    a["fit_l"] = a["fit_v"] = None
    a["two_l"] = None
    a["t_x"] = np.nan
    if demixed and np.isfinite(a["t_xi"]):
        a["fit_l"] = _safe_fit(t, xi_l, a["t_xi"], np.inf)
        a["fit_v"] = _safe_fit(t, xi_v, a["t_xi"], np.inf)
        try:
            f1, f2, tx = _fits.fit_two_regimes(t, xi_l, a["t_xi"], np.inf, min_points=8)
            a["two_l"] = (f1, f2, tx)
            if f2.exponent > f1.exponent + 0.1:
                a["t_x"] = tx
        except ValueError:
            pass
    return a


def phase_balance(a: dict[str, Any], rho0: float = 0.5) -> dict[str, float]:
    """Late phase split against the lever rule, and the pressures of both phases.

    - ``lever_liquid_fraction``: the lever-rule value at T0 (sheet §6), to compare with the
      run's ``liquid_fraction_end``;
    - ``split_rho_vap``: the vapour density that volume conservation forces at the measured
      split and liquid density (:func:`~jaxsph.analysis.thermo.vapour_density_from_fraction`);
    - ``late_P_liq``, ``late_P_vap``: EOS pressures of the late median densities at the late
      phase temperatures, against ``P_sat`` at T0.
    Equal phase pressures above P_sat with a split short of the lever rule mean mechanical but
    not chemical (Maxwell) equilibrium: the vapour density is then set by the split.
    """
    T0 = a["T0"]
    out: dict[str, float] = {}
    if T0 >= T_C:
        return out
    rho_v, rho_l, P_sat = _thermo.binodal(T0)
    out["lever_liquid_fraction"] = _thermo.lever_rule(rho0, T0)[1]
    out["P_sat"] = float(P_sat)
    out["split_rho_vap"] = float(
        _thermo.vapour_density_from_fraction(rho0, a["liquid_fraction_end"], a["late_rho_med_liq"])
    )
    for ph in ("liq", "vap"):
        out[f"late_P_{ph}"] = float(_thermo.pressure(a[f"late_rho_med_{ph}"], a[f"late_T_{ph}"]))
    return out


def bulk_phases(pos, rho, T, n_ngb, mass, dim=2, box=1.0, rho_t=RHO_C):
    """Phase statistics of the particles farther than their support radius from the other phase.

    h_i = (n_ngb m / (V_d rho_i))^(1/d) (fixed kernel mass, sheet §3). Returns a dict with the
    counts, median densities, mean temperatures and EOS pressures of the bulk liquid and vapour.
    """
    from .analysis.lengths import nearest_other_phase_distance
    from .kernel import volume_factor

    rho, T = np.asarray(rho, np.float64), np.asarray(T, np.float64)
    liq = rho > rho_t
    d = nearest_other_phase_distance(pos, liq, box)
    h = (n_ngb * mass / (volume_factor(dim) * rho)) ** (1.0 / dim)
    out = {}
    for name, own in (("liq", liq), ("vap", ~liq)):
        bulk = own & (d > h)
        out[f"n_{name}"] = int(np.count_nonzero(bulk))
        r_med = float(np.median(rho[bulk])) if np.any(bulk) else np.nan
        T_mean = float(np.mean(T[bulk])) if np.any(bulk) else np.nan
        out[f"rho_{name}"], out[f"T_{name}"] = r_med, T_mean
        out[f"P_{name}"] = float(_thermo.pressure(r_med, T_mean)) if np.any(bulk) else np.nan
    return out


def _final_bulk(res):
    if np.size(res.get("snap_t", [])) == 0 or "n_ngb" not in res:
        return None
    n = np.asarray(res["snap_rho"]).shape[-1]
    mass = res.get("rho0", 0.5) / n
    return bulk_phases(
        res["snap_pos"][-1],
        res["snap_rho"][-1],
        res["snap_T"][-1],
        float(res["n_ngb"]),
        mass,
        int(res.get("dim", np.asarray(res["snap_pos"]).shape[-1])),
    )


def _drift_note(a, key, tol=0.02):
    d = a[f"late_{key}_drift"]
    v = a[f"late_{key}"]
    if not np.isfinite(v) or abs(d) < tol * abs(v):
        return ""
    return (
        f"still {'falling' if d < 0 else 'rising'} ({d:+.3g} over t = "
        f"{fmt(a['late_t_from'])}–{fmt(a['t_last'])}); "
    )


def _bulk_note(b):
    if not b:
        return ""
    return (
        f"at t_end, particles > h from the liquid: ρ_vap {fmt(b['rho_vap'], 3)} "
        f"({b['n_vap']} particles, T {fmt(b['T_vap'])}, P {fmt(b['P_vap'])}); bulk liquid "
        f"P {fmt(b['P_liq'])}; P_sat(0.8) = 0.0492"
    )


def analyse_conduction(results: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (N, thermostat): MAE and mean offset at the last output time."""
    rows = []
    for _name, r in sorted(
        results.items(), key=lambda kv: (kv[1]["meta"]["n"], kv[1]["meta"]["thermostat"])
    ):
        if r["meta"]["kind"] != "conduction":
            continue
        ok = np.size(r["mae"]) > 0
        rows.append(
            {
                "n": r["meta"]["n"],
                "thermostat": r["meta"]["thermostat"],
                "t": float(r["t"][-1]) if ok else np.nan,
                "mae": float(r["mae"][-1]) if ok else np.nan,
                "offset": float(r["offset"][-1]) if ok else np.nan,
                "T_mean0": r["T_mean0"],
                "rho_bias": r["rho_mean"] / r.get("rho0", 1.5) - 1.0,
                "error": r.get("error", ""),
                "wall": r.get("wall", np.nan),
            }
        )
    return rows


def analyse_sweep(analyses: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Power-law fits of t_D, t_xi, t_x against eps (T0 >= 1.1 excluded, as in Fig. 10)."""
    wt = sorted((a for a in analyses if a["thermostat"]), key=lambda a: a["T0"])
    out: dict[str, Any] = {"T0": [a["T0"] for a in wt]}
    for key in ("t_D", "t_xi", "t_x"):
        pts = [
            (epsilon(a["T0"]), a[key]) for a in wt if a["T0"] < 1.1 - 1e-9 and np.isfinite(a[key])
        ]
        out[f"fit_{key}"] = None
        out[f"n_{key}"] = len(pts)
        if len(pts) >= 3:
            e, v = np.array(pts).T
            out[f"fit_{key}"] = _safe_fit(e, v, 0.0, np.inf)
    peaks = [(a["T0"], a["E_kin_peak"]) for a in wt]
    out["E_kin_peaks"] = peaks
    vals = [p for _, p in peaks]
    out["E_kin_decreasing"] = bool(len(vals) >= 2 and all(np.diff(vals) < 0))
    return out


# --- report -------------------------------------------------------------------------------------


def fmt(x, digits=3) -> str:
    """A number for a table: '–' for None/NaN, fixed or scientific by size."""
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    if isinstance(x, bool):
        return "yes" if x else "no"
    x = float(x)
    if not math.isfinite(x):
        return "–"
    return f"{x:.{digits}g}"


def diff(ours, paper, digits=3) -> str:
    """'ours - paper (relative %)' or '–'."""
    try:
        o, p = float(ours), float(paper)
    except (TypeError, ValueError):
        return "–"
    if not (math.isfinite(o) and math.isfinite(p)):
        return "–"
    d = o - p
    rel = f" ({100 * d / abs(p):+.0f}%)" if p != 0 else ""
    return f"{d:+.{digits}g}{rel}"


def _pm(v, e):
    return "–" if v is None or not np.isfinite(v) else f"{v:.3f} ± {e:.3f}"


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in r) + " |")
    return "\n".join(lines)


def main_rows(
    conduction: list[dict], analyses: dict[str, dict], sweep: dict | None
) -> list[list[str]]:
    """Rows (quantity, paper, ours, difference, note) of the report's main table."""
    rows: list[list[str]] = []
    if conduction:
        n_max = max(r["n"] for r in conduction)
        for r in conduction:
            if r["n"] != n_max:
                continue
            tag = "with thermostat" if r["thermostat"] else "no thermostat"
            paper_off = (
                "≈ 0 (thermostat removes it)" if r["thermostat"] else "> 0 (slight overestimate)"
            )
            rows.append(
                [
                    f"conduction N={r['n']}, {tag}: mean offset of T(x, t={fmt(r['t'])})",
                    paper_off,
                    fmt(r["offset"], 2),
                    "–",
                    _cond_note(r),
                ]
            )
            rows.append(
                [
                    f"conduction N={r['n']}, {tag}: mean abs error, 50 bins",
                    "small (Fig. 1, not quantified)",
                    fmt(r["mae"], 2),
                    "–",
                    "see the conduction section for every N",
                ]
            )
        nt = sorted((r for r in conduction if not r["thermostat"]), key=lambda r: r["n"])
        wt = {r["n"]: r for r in conduction if r["thermostat"]}
        for r in nt:
            if r["n"] == n_max and np.isfinite(r["offset"]):
                pred = 2.0 * r["rho_bias"] * r.get("rho0", 1.5)  # a (<rho> - rho0) / k
                rows.append(
                    [
                        f"conduction N={r['n']}, no thermostat: offset vs a(⟨ρ⟩ − ρ0)/k",
                        f"{fmt(pred, 3)} (the paper's explanation, from our ⟨ρ⟩)",
                        fmt(r["offset"], 3),
                        diff(r["offset"], pred),
                        "the offset is the SPH density bias, not a conduction error",
                    ]
                )
        wts = [wt[n] for n in sorted(wt)]
        if len(wts) >= 2:
            dec = bool(np.all(np.diff([r["mae"] for r in wts]) < 0))
            rows.append(
                [
                    "conduction error with thermostat falls with N",
                    "yes (Fig. 1, expected)",
                    fmt(dec),
                    "–",
                    ", ".join(f"{r['n']}: {fmt(r['mae'])}" for r in wts),
                ]
            )
        if nt and wt:
            better = all(wt[r["n"]]["mae"] < r["mae"] for r in nt if r["n"] in wt)
            rows.append(["thermostat lowers the error at every N", "yes", fmt(better), "–", ""])
    for key, label in (("sd_T0.80_wt", "with thermostat"), ("sd_T0.80_nt", "no thermostat")):
        a = analyses.get(key)
        if a is None:
            continue
        rows.append(
            [
                f"T0=0.8 {label}: t_D",
                fmt(PAPER_T_D_08),
                fmt(a["t_D"]),
                diff(a["t_D"], PAPER_T_D_08),
                _run_note(a),
            ]
        )
        rows.append(
            [
                f"T0=0.8 {label}: t_ξ",
                "≈ " + fmt(0.65 if a["thermostat"] else 1.0) + " (start of Table I fits)",
                fmt(a["t_xi"]),
                diff(a["t_xi"], 0.65 if a["thermostat"] else 1.0),
                "",
            ]
        )
        rows.extend(_interval_rows(f"T0=0.8 {label}", a))
        tl = a["late_T_mean"]
        if a["thermostat"]:
            rho_v, rho_l, _ = _thermo.binodal(0.8)
            rows.append(
                [
                    "T0=0.8 with thermostat: late median ρ_liq",
                    f"{rho_l:.3f} (binodal at 0.8)",
                    fmt(a["late_rho_med_liq"], 4),
                    diff(a["late_rho_med_liq"], rho_l),
                    f"t ≥ {fmt(a['late_t_from'])}; late T_liq {fmt(a['late_T_liq'])}",
                ]
            )
            rows.append(
                [
                    "T0=0.8 with thermostat: late median ρ_vap",
                    f"{rho_v:.4f} (binodal at 0.8)",
                    fmt(a["late_rho_med_vap"], 4),
                    diff(a["late_rho_med_vap"], rho_v),
                    f"late T_vap {fmt(a['late_T_vap'])}; "
                    + _drift_note(a, "rho_med_vap")
                    + _bulk_note(a["bulk"]),
                ]
            )
            if "split_rho_vap" in a:
                rows.append(
                    [
                        "T0=0.8 with thermostat: vapour mass fraction at t_end",
                        f"{fmt(1 - a['lever_liquid_fraction'], 3)} (lever rule at 0.8)",
                        fmt(1 - a["liquid_fraction_end"], 3),
                        diff(1 - a["liquid_fraction_end"], 1 - a["lever_liquid_fraction"]),
                        "volume conservation at this split and the late ρ_liq forces ρ_vap = "
                        f"{fmt(a['split_rho_vap'], 4)}; the liquid fraction changed by "
                        f"{a['late_liquid_fraction_drift']:+.4f} over the late window",
                    ]
                )
                rows.append(
                    [
                        "T0=0.8 with thermostat: late P_liq / P_vap (EOS at the medians)",
                        f"{fmt(a['P_sat'], 4)} (P_sat at 0.8) for both",
                        f"{fmt(a['late_P_liq'], 4)} / {fmt(a['late_P_vap'], 4)}",
                        diff(a["late_P_liq"], a["P_sat"])
                        + " / "
                        + diff(a["late_P_vap"], a["P_sat"]),
                        "equal pressures above P_sat: mechanical, not chemical, equilibrium",
                    ]
                )
        else:
            rows.append(
                [
                    "T0=0.8 no thermostat: late mean T",
                    f"≈ {PAPER_T_NT} at t=20 (energy balance {ENERGY_BALANCE_T_NT})",
                    fmt(tl, 4),
                    diff(tl, ENERGY_BALANCE_T_NT),
                    _drift_note(a, "T_mean", 0.005) + f"median over t ≥ {fmt(a['late_t_from'])}; "
                    "our energy balance "
                    f"{fmt(a['energy_balance_T'], 4)} (ū0 = {fmt(a['u_mean0'], 4)})",
                ]
            )
            if np.isfinite(tl) and tl < T_C:
                rho_v, rho_l, _ = _thermo.binodal(tl)
                rows.append(
                    [
                        "T0=0.8 no thermostat: late median ρ_liq / ρ_vap",
                        f"{rho_l:.3f} / {rho_v:.3f} (binodal at our late T̄)",
                        f"{fmt(a['late_rho_med_liq'], 4)} / {fmt(a['late_rho_med_vap'], 4)}",
                        diff(a["late_rho_med_liq"], rho_l)
                        + " / "
                        + diff(a["late_rho_med_vap"], rho_v),
                        "",
                    ]
                )
    sweep_runs = sorted((a for a in analyses.values() if a["thermostat"]), key=lambda a: a["T0"])
    for a in sweep_runs:
        T0 = a["T0"]
        if abs(T0 - 0.8) > 1e-9:
            p_tD = paper_t_D(T0) if T0 < 1.1 - 1e-9 else np.nan
            rows.append(
                [
                    f"T0={T0:g}: t_D",
                    fmt(p_tD) + " (Fig. 10 fit)" if np.isfinite(p_tD) else "– (not in Fig. 10)",
                    fmt(a["t_D"]),
                    diff(a["t_D"], p_tD),
                    _run_note(a),
                ]
            )
            if np.isfinite(paper_t_xi(T0)) or np.isfinite(a["t_xi"]):
                rows.append(
                    [
                        f"T0={T0:g}: t_ξ",
                        fmt(paper_t_xi(T0))
                        + (" (Table II start)" if np.isfinite(paper_t_xi(T0)) else ""),
                        fmt(a["t_xi"]),
                        diff(a["t_xi"], paper_t_xi(T0)),
                        "",
                    ]
                )
            rows.extend(_interval_rows(f"T0={T0:g}", a))
        rows.append(
            [
                f"T0={T0:g}: E_kin peak (time)",
                "O(1e-2), between t_D and t_ξ",
                f"{fmt(a['E_kin_peak'])} (t = {fmt(a['t_E_peak'])})",
                "–",
                _peak_note(a),
            ]
        )
    if sweep is not None:
        for key, label in (
            ("t_D", "α_D (t_D ∝ ε^α)"),
            ("t_xi", "α_ξ (t_ξ ∝ ε^α)"),
            ("t_x", "α_x (t_x ∝ ε^α)"),
        ):
            f = sweep.get(f"fit_{key}")
            p, pe = PAPER_FIG10[key]
            rows.append(
                [
                    label,
                    _pm(p, pe) + (" (unresolved, sheet §12.7)" if key == "t_x" else ""),
                    _pm(f.exponent, f.exponent_stderr)
                    if f
                    else f"– ({sweep[f'n_{key}']} point(s), need 3)",
                    diff(f.exponent if f else np.nan, p),
                    "T0 < 1.1, thermostat runs",
                ]
            )
        if len(sweep["E_kin_peaks"]) >= 2:
            rows.append(
                [
                    "E_kin peak falls with T0",
                    "yes (Fig. 5)",
                    fmt(sweep["E_kin_decreasing"]),
                    "–",
                    ", ".join(f"{T:g}: {fmt(p)}" for T, p in sweep["E_kin_peaks"]),
                ]
            )
    a11 = analyses.get("sd_T1.10_wt")
    if a11 is not None:
        rows.append(
            [
                "T0=1.1: nucleation-like (few isolated droplets, late t_D)",
                "yes; E_kin still growing at t = 50",
                _nucleation_text(a11, analyses),
                "–",
                f"E_kin still growing at t_end: {fmt(a11['E_kin_growing_at_end'])}",
            ]
        )
    return rows


def _interval_rows(prefix: str, a: dict[str, Any]) -> list[list[str]]:
    """Main-table rows of the growth exponents fitted over the paper's intervals."""
    rows = []
    for f in a["paper_interval_fits"]:
        name = "ξ_l" if f["phase"] == "l" else "ξ_v"
        rows.append(
            [
                f"{prefix}: α({name}), t ∈ [{fmt(f['lo'])}, {fmt(f['hi'])}]",
                _pm(f["paper"], f["paper_err"]),
                _pm(f["ours"], f["ours_err"]),
                diff(f["ours"], f["paper"]),
                _interval_note(f, a),
            ]
        )
    return rows


def _cond_note(r):
    note = f"initial ⟨T⟩ = {fmt(r['T_mean0'], 4)} (SPH ρ bias {100 * r['rho_bias']:+.2f}%)"
    return note + (f"; FAILED: {r['error']}" if r["error"] else "")


def _run_note(a):
    if a["error"]:
        return f"run failed at t = {fmt(a['t_last'])}: {a['error']}"
    if a["stopped"]:
        return a["stopped"]
    if not np.isfinite(a["t_D"]):
        return f"no demixing by t = {fmt(a['t_last'])}"
    return ""


def _interval_note(f, a):
    if not np.isfinite(f["ours"]):
        return f"interval not reached (run ends at t = {fmt(a['t_last'])})"
    notes = []
    if f["clipped"]:
        notes.append(f"clipped to t ≤ {fmt(f['fit_t_max'])} (run end)")
    if np.isfinite(a["t_xi"]) and f["lo"] < a["t_xi"]:
        notes.append(f"starts before our t_ξ = {fmt(a['t_xi'])}")
    free = a["fit_l"] if f["phase"] == "l" else a["fit_v"]
    if free is not None and f["lo"] <= min(PAPER_T_X.values()):
        notes.append(f"ours from our t_ξ to t_end: {free.exponent:.3f}")
        if f["phase"] == "l" and a["two_l"] is not None:
            f1, f2, tx = a["two_l"]
            notes.append(
                f"broken power law: {f1.exponent:.3f} to t = {fmt(tx)}, then {f2.exponent:.3f}"
            )
    return "; ".join(notes)


def _peak_note(a):
    if not np.isfinite(a["t_D"]):
        return "no demixing"
    ok = a["t_D"] <= a["t_E_peak"] <= (a["t_xi"] if np.isfinite(a["t_xi"]) else np.inf)
    return f"t_D ≤ t_peak ≤ t_ξ: {fmt(bool(ok))}" + (
        "; still growing at t_end" if a["E_kin_growing_at_end"] else ""
    )


def _nucleation_text(a11, analyses):
    if not np.isfinite(a11["t_D"]):
        return f"no liquid by t = {fmt(a11['t_last'])}"
    ref = analyses.get("sd_T0.80_wt")
    ref_txt = f" (T0=0.8: {ref['n_clusters_early']})" if ref else ""
    return (
        f"{a11['n_clusters_early']} clusters when 2% is liquid{ref_txt}; "
        f"{a11['n_clusters_end']} at t_end; t_D = {fmt(a11['t_D'])}"
    )


def _save_fig(fig, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=fig.dpi)
    return path


def _figure(nrows=1, ncols=1, figsize=(6.0, 4.0)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=100)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=True)


def _figures(results, analyses, conduction, sweep, fig_dir) -> dict[str, Path]:
    """All PNGs; returns {label: path}. A failing figure is skipped (and reported)."""
    from .analysis import figures as F

    out: dict[str, Path] = {}

    def attempt(label, fn):
        try:
            out[label] = fn()
        except Exception as err:  # a figure must not sink the report
            out[label] = Path(f"FAILED: {type(err).__name__}: {err}")

    for name, r in sorted(results.items()):
        if r["meta"]["kind"] != "conduction" or np.size(r["t"]) == 0:
            continue
        attempt(
            f"T(x) profiles, {name}",
            lambda r=r, name=name: F.plot_conduction_profiles(
                list(r["t"]), [r["x"]] * len(r["t"]), list(r["T"]), fig_dir / f"{name}.png"
            ),
        )
    if conduction:

        def cond_err():
            fig, (ax1, ax2) = _figure(1, 2, (10.0, 4.0))
            for th, mk in ((False, "o-"), (True, "s--")):
                rr = sorted((r for r in conduction if r["thermostat"] == th), key=lambda r: r["n"])
                lab = "thermostat" if th else "no thermostat"
                ax1.plot([r["n"] for r in rr], [r["mae"] for r in rr], mk, label=lab)
                ax2.plot([r["n"] for r in rr], [r["offset"] for r in rr], mk, label=lab)
            ax1.set_xscale("log")
            ax1.set_yscale("log")
            ax2.set_xscale("log")
            ax2.axhline(0, color="0.5", lw=0.8)
            ax1.set_xlabel("N")
            ax2.set_xlabel("N")
            ax1.set_ylabel("mean |T - T_exact| (50 bins)")
            ax2.set_ylabel("mean (T - T_exact)")
            ax1.legend(fontsize="small")
            fig.tight_layout()
            return _save_fig(fig, fig_dir / "conduction_error.png")

        attempt("conduction error vs N", cond_err)
    for name, a in sorted(analyses.items()):
        r = results[name]
        if not np.isfinite(a["t_D"]):
            continue
        fits_l = [f["fit"] for f in a["paper_interval_fits"] if f["phase"] == "l" and f["fit"]]
        fits_v = [f["fit"] for f in a["paper_interval_fits"] if f["phase"] == "v" and f["fit"]]
        if not fits_l and a["fit_l"]:
            fits_l = [a["fit_l"]]
        if not fits_v and a["fit_v"]:
            fits_v = [a["fit_v"]]
        marks = {k: a[k] for k in ("t_D", "t_xi", "t_x") if np.isfinite(a[k])}
        attempt(
            f"ξ(t), {name}",
            lambda r=r, name=name, fl=fits_l, fv=fits_v, m=marks: F.plot_lengths(
                r["t"][1:],
                r["xi_l"][1:],
                r["xi_v"][1:],
                fig_dir / f"{name}_lengths.png",
                fits_l=fl,
                fits_v=fv,
                markers=m,
            ),
        )
        attempt(
            f"phase paths, {name}",
            lambda r=r, name=name: F.plot_phase_paths(
                r["T_liq"],
                r["rho_med_liq"],
                r["T_vap"],
                r["rho_med_vap"],
                fig_dir / f"{name}_phases.png",
            ),
        )
        for k, ts in enumerate(np.asarray(r.get("snap_t", []))):
            attempt(
                f"density at t = {ts:g}, {name}",
                lambda r=r, name=name, k=k, ts=ts: F.plot_density_slice(
                    r["snap_pos"][k],
                    r["snap_rho"][k],
                    fig_dir / f"{name}_rho_t{ts:.2f}.png",
                    rho_range=(0.0, 1.7),
                    title=f"{name}, t = {ts:.2f}",
                ),
            )
    sd = {n: r for n, r in results.items() if r["meta"]["kind"] == "spinodal"}
    if sd:
        attempt(
            "E_kin(t), all runs",
            lambda: F.plot_kinetic_energy(
                [r["t"][1:] for r in sd.values()],
                [r["E_kin"][1:] for r in sd.values()],
                fig_dir / "kinetic_energy.png",
                labels=list(sd),
            ),
        )

        def temps():
            fig, ax = _figure()
            for n, r in sd.items():
                ax.plot(r["t"][1:], r["T_mean"][1:], "-", lw=1, label=f"{n} mean")
                if n == "sd_T0.80_nt":
                    ax.plot(r["t"][1:], r["T_liq"][1:], ":", lw=1, label=f"{n} liquid")
                    ax.plot(r["t"][1:], r["T_vap"][1:], "--", lw=1, label=f"{n} vapour")
            ax.axhline(ENERGY_BALANCE_T_NT, color="0.5", lw=0.8, ls=":")
            ax.set_xscale("log")
            ax.set_xlabel("t")
            ax.set_ylabel("T")
            ax.legend(fontsize="x-small")
            return _save_fig(fig, fig_dir / "temperatures.png")

        attempt("mean temperatures", temps)
        wt = {
            a["T0"]: results[n]
            for n, a in analyses.items()
            if a["thermostat"] and np.isfinite(a["t_D"])
        }
        if wt:
            attempt(
                "ξ_l family (shifted by E_T)",
                lambda: F.plot_length_family(
                    {T: (r["t"][1:], r["xi_l"][1:]) for T, r in wt.items()},
                    fig_dir / "xi_l_family.png",
                ),
            )
            attempt(
                "ξ_v family (shifted by E_T)",
                lambda: F.plot_length_family(
                    {T: (r["t"][1:], r["xi_v"][1:]) for T, r in wt.items()},
                    fig_dir / "xi_v_family.png",
                    ylabel=r"$\xi_v$",
                ),
            )
    if sweep is not None and sweep["T0"]:

        def markers():
            fig, ax = _figure()
            wt = sorted((a for a in analyses.values() if a["thermostat"]), key=lambda a: a["T0"])
            for key, mk in (("t_D", "o"), ("t_xi", "s"), ("t_x", "^")):
                e = [epsilon(a["T0"]) for a in wt]
                line = ax.plot(e, [a[key] for a in wt], mk, label=key)[0]
                f = sweep.get(f"fit_{key}")
                if f:
                    used = [x for x, a in zip(e, wt, strict=True) if np.isfinite(a[key])]
                    ee = np.geomspace(min(used), max(used), 20)
                    ax.plot(
                        ee,
                        f(ee),
                        "-",
                        color=line.get_color(),
                        lw=0.8,
                        label=f"{key} ∝ ε^{f.exponent:.2f}",
                    )
            ee = np.geomspace(epsilon(1.05), epsilon(0.6), 20)
            ax.plot(
                ee,
                PAPER_T_D_08 * (ee / epsilon(0.8)) ** PAPER_FIG10["t_D"][0],
                "k:",
                lw=0.8,
                label="paper t_D fit",
            )
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(r"$\epsilon = 1 - T_0/T_c$")
            ax.set_ylabel("t")
            ax.legend(fontsize="x-small")
            return _save_fig(fig, fig_dir / "markers_vs_eps.png")

        attempt("t_D, t_ξ, t_x vs ε", markers)
    return out


def _spinodal_section(name, a, r) -> list[str]:
    lines = [f"### {name}", ""]
    lines.append(
        f"T0 = {a['T0']:g}, thermostat {'on' if a['thermostat'] else 'off'}; "
        f"ran to t = {fmt(a['t_last'])} (planned {fmt(a['t_end_planned'])}), "
        f"{int(r['step'][-1])} steps, wall {fmt(r['wall'])} s, "
        f"final dt {fmt(r['dt'][-1])}, neighbour list width {r.get('k_max', '–')}."
    )
    if a["error"]:
        lines.append(
            f"\n**SimulationError:** {a['error']} (the series up to the failure is analysed)."
        )
    if a["stopped"]:
        lines.append(f"\n**Stopped early:** {a['stopped']}.")
    lines.append("")
    lines.append(
        md_table(
            [
                "t_D",
                "t_ξ",
                "t_x (ξ_l two-regime fit)",
                "E_kin peak (t)",
                "late T̄",
                "late T_liq / T_vap",
                "late ρ_liq / ρ_vap (median)",
                "clusters at 2% liquid / end",
            ],
            [
                [
                    fmt(a["t_D"]),
                    fmt(a["t_xi"]),
                    fmt(a["t_x"]),
                    f"{fmt(a['E_kin_peak'])} ({fmt(a['t_E_peak'])})",
                    fmt(a["late_T_mean"], 4),
                    f"{fmt(a['late_T_liq'])} / {fmt(a['late_T_vap'])}",
                    f"{fmt(a['late_rho_med_liq'], 4)} / {fmt(a['late_rho_med_vap'], 4)}",
                    f"{a['n_clusters_early']} / {a['n_clusters_end']}",
                ]
            ],
        )
    )
    free = []
    if a["fit_l"]:
        free.append(
            [
                "ξ_l, single power law",
                f"{fmt(a['fit_l'].t_min)}–{fmt(a['fit_l'].t_max)}",
                _pm(a["fit_l"].exponent, a["fit_l"].exponent_stderr),
            ]
        )
    if a["fit_v"]:
        free.append(
            [
                "ξ_v, single power law",
                f"{fmt(a['fit_v'].t_min)}–{fmt(a['fit_v'].t_max)}",
                _pm(a["fit_v"].exponent, a["fit_v"].exponent_stderr),
            ]
        )
    if a["two_l"]:
        f1, f2, tx = a["two_l"]
        free.append(
            [
                "ξ_l, regime 1 (broken power law)",
                f"{fmt(f1.t_min)}–{fmt(tx)}",
                _pm(f1.exponent, f1.exponent_stderr),
            ]
        )
        free.append(
            [
                "ξ_l, regime 2 (broken power law)",
                f"{fmt(tx)}–{fmt(f2.t_max)}",
                _pm(f2.exponent, f2.exponent_stderr),
            ]
        )
    if free:
        lines += [
            "",
            "Free fits after t_ξ (our own intervals):",
            "",
            md_table(["fit", "t interval", "α"], free),
        ]
    lines.append("")
    return lines


def write_report(
    results: dict[str, dict[str, Any]],
    out_dir,
    scale: Scale | None = None,
    wall: float | None = None,
) -> Path:
    """Analyse ``results`` (name -> result dict) and write ``out_dir/report.md`` plus figures."""
    out_dir = Path(out_dir)
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    if scale is not None:  # results saved before n_ngb was recorded
        for r in results.values():
            if r["meta"]["kind"] == "spinodal":
                r.setdefault("n_ngb", scale.spinodal.n_ngb)
                r.setdefault("dim", scale.spinodal.dim)
    conduction = analyse_conduction(results)
    analyses = {
        n: analyse_spinodal(r)
        for n, r in sorted(results.items())
        if r["meta"]["kind"] == "spinodal"
    }
    sweep = analyse_sweep(list(analyses.values())) if analyses else None
    figs = _figures(results, analyses, conduction, sweep, fig_dir)
    rows = main_rows(conduction, analyses, sweep)
    L = [
        "# Reproduction of Pütz & Nielaba, PRE 91, 032303 (2015) — "
        f"scale `{scale.name if scale else '?'}`",
        "",
    ]
    if scale is not None:
        L += [f"**Set-up:** {scale.description}.", ""]
    if wall is not None:
        L += [
            f"**Wall time:** {wall:.0f} s ({wall / 60:.1f} min) on {platform.node()} "
            f"({platform.machine()}, {os.cpu_count()} CPUs).",
            "",
        ]
    failed = {n: r["error"] for n, r in results.items() if r.get("error")}
    if scale is not None:
        missing = [e.name for e in experiments(scale) if e.name not in results]
        if missing:
            L += [f"**Not run:** {', '.join(missing)}.", ""]
    if failed:
        L += (
            ["**Runs stopped by a SimulationError:**", ""]
            + [f"- `{n}`: {m}" for n, m in failed.items()]
            + [""]
        )
    L += [
        "Differences are ours − paper (relative). Paper values marked *Fig. 10 fit* or *Table II "
        "start* are inferred (sheet §10, §12.7), not quoted numbers.",
        "",
        "## Main table",
        "",
        md_table(
            ["quantity", "paper", "ours", "difference", "agrees", "note"],
            [r[:4] + [agreement(r)] + r[4:] for r in rows],
        ),
        "",
        "*agrees*: within 15% (times, densities, temperatures) or 0.05 (exponents); "
        "'–' where the paper gives no number.",
        "",
    ]
    if scale is not None and scale.notes:
        L += (
            ["## What limits the agreement at this scale", ""]
            + [f"- {n}" for n in scale.notes]
            + [""]
        )
    L += _discussion(conduction, analyses, scale, rows)
    if conduction:
        L += ["## Conduction test (Sec. III A, sheet §8)", ""]
        L.append(
            md_table(
                [
                    "N",
                    "thermostat",
                    "t",
                    "mean abs error",
                    "mean offset",
                    "initial ⟨T⟩",
                    "SPH ρ bias",
                    "wall [s]",
                    "error",
                ],
                [
                    [
                        r["n"],
                        fmt(r["thermostat"]),
                        fmt(r["t"]),
                        fmt(r["mae"], 3),
                        fmt(r["offset"], 3),
                        fmt(r["T_mean0"], 4),
                        f"{100 * r['rho_bias']:+.3f}%",
                        fmt(r["wall"]),
                        r["error"] or "",
                    ]
                    for r in conduction
                ],
            )
        )
        L.append("")
    if analyses:
        L += ["## Spinodal runs (Sec. III B)", ""]
        for name, a in analyses.items():
            L += _spinodal_section(name, a, results[name])
    L += ["## Figures", ""]
    for label, path in figs.items():
        if str(path).startswith("FAILED"):
            L.append(f"- {label}: {path}")
        else:
            L.append(f"- {label}: ![{label}]({path.relative_to(out_dir).as_posix()})")
    L.append("")
    report = out_dir / "report.md"
    report.write_text("\n".join(L), encoding="utf-8")
    return report


_REL = re.compile(r"\(([+-]?\d+)%\)")

_SPLIT_REASON = (
    "the phase split freezes soon after t_ξ: the liquid mass fraction stays short of the "
    "lever rule (see the row), so volume conservation holds the vapour dense, and both "
    "phases sit at one common pressure above P_sat (mechanical but not Maxwell "
    "equilibrium); in our 2D runs neither a longer run, nor N = 4000 or 8000, nor N_ngb = 48 "
    "moves the split (`benchmarks/phase_density_convergence.py`), so the 3D `large` scale "
    "is the test of whether the paper's kernel and resolution reach the binodal"
)

#: Why a quantity can differ at a reduced scale (keyed by a fragment of the row's name).
MISMATCH_REASONS = (
    (
        "α_",
        "the Fig. 10 exponents are fits of t_D, t_ξ, t_x against the quench depth, so they "
        "inherit the unconverged 2D t_D (see the t_D remark; each marker is one run); the "
        "`large` scale runs all ten T0 in the paper's set-up",
    ),
    (
        "α(",
        "growth exponents: our runs are 2D with N = 2000 in a box of side 1, start from a "
        "different t_D and end well before t = 20-50, so the paper's fit windows fall on "
        "other stages of our runs (formation, finite-size saturation) and 2D coarsening need "
        "not follow 3D laws; the 3D `large` scale (N = 1e5, t = 20-50) is needed",
    ),
    (
        "t_D",
        "t_D is set by how long the initial density noise takes to grow to ρ_c: the noise "
        "amplitude and the growth rate of the unstable modes (whose short-wave cut-off comes "
        "from the kernel smoothing of the attraction) depend on N, N_ngb and the dimension "
        "(2D, N_ngb = 30 vs 3D, 250), so t_D is not resolution-converged; `large` has the "
        "paper's glass and kernel",
    ),
    (
        "t_ξ",
        "t_ξ follows t_D (same seeding argument); the paper's values are only inferred from "
        "the start of its fit intervals",
    ),
    ("ρ_", _SPLIT_REASON),
    ("mass fraction", _SPLIT_REASON),
    ("P_liq", _SPLIT_REASON),
    (
        "late mean T",
        "the no-thermostat run stops before t = 20, while the paper's last heating stage "
        "lasts to t ~ 10-20; a run to t = 20 (`large`, or small with a longer t_end) is needed",
    ),
    (
        "conduction",
        "the conduction error is resolution limited (binned SPH noise); see the table below",
    ),
    ("E_kin", "E_kin scales with the dimension and box (2D here)"),
)


def agreement(row: Sequence[str]) -> str:
    """'yes' / 'no' / '–' for a main-table row (see the report's legend)."""
    quantity, paper, ours, d = row[:4]
    if paper.startswith("yes") and ours in ("yes", "no"):
        return ours
    if d == "–":
        return "–"
    if "α" in quantity:
        try:
            return "yes" if abs(float(d.split()[0])) <= 0.05 else "no"
        except ValueError:
            return "–"
    rel = [abs(int(m)) for m in _REL.findall(d)]
    return ("yes" if max(rel) <= 15 else "no") if rel else "–"


def _discussion(conduction, analyses, scale, rows=()) -> list[str]:
    """Automatic remarks on what matched and what did not."""
    out = []
    off = [r for r in rows if agreement(r) == "no"]
    if off and (scale is None or scale.name != "large"):
        out.append(f"- {len(off)} main-table rows do not agree; why, at this scale:")
        hits: dict[str, list[str]] = {}  # one bullet per reason, in the table's key order
        for key, reason in MISMATCH_REASONS:
            hits.setdefault(reason, []).extend(r[0] for r in off if key in r[0])
            off = [r for r in off if key not in r[0]]
        for reason, hit in hits.items():
            if hit:
                out.append(f"  - {'; '.join(hit)}: {reason}.")
        for r in off:
            out.append(f"  - {r[0]}: see the note in the table.")
    a = analyses.get("sd_T0.80_wt")
    if a is not None and np.isfinite(a["t_D"]):
        rel = a["t_D"] / PAPER_T_D_08 - 1.0
        out.append(
            f"- t_D(0.8) = {fmt(a['t_D'])} is {100 * rel:+.0f}% from the paper's 0.31. t_D is "
            "the time the fastest spinodal mode needs to grow from the initial density noise "
            "to ρ_c, so it depends on the glass noise amplitude, i.e. on N, N_ngb and the "
            "dimension: agreement or not, it is not a resolution-converged number."
        )
    if a is not None and np.isfinite(a["late_rho_med_liq"]):
        out.append(
            f"- Late phase densities (T0 = 0.8, thermostat): liquid {a['late_rho_med_liq']:.3f}, "
            f"vapour {a['late_rho_med_vap']:.4f} against the binodal 1.457 / 0.0717; the phase "
            f"temperatures are {fmt(a['late_T_liq'])} / {fmt(a['late_T_vap'])}, not T0 — the "
            "thermostat fixes only the mean."
        )
    if a is not None and "split_rho_vap" in a:
        out.append(
            f"- Phase split (T0 = 0.8, thermostat): {100 * a['liquid_fraction_end']:.1f}% of "
            f"the particles are liquid at t_end against {100 * a['lever_liquid_fraction']:.1f}% "
            "by the lever rule. At that split and the late ρ_liq, volume conservation gives "
            f"ρ_vap = {a['split_rho_vap']:.4f} (measured median {a['late_rho_med_vap']:.4f}): "
            "the vapour density follows from how much mass stayed in the vapour, not from "
            "ongoing condensation (the liquid fraction changed by "
            f"{a['late_liquid_fraction_drift']:+.4f} over t ≥ {fmt(a['late_t_from'])}). "
            f"Pressures at the medians: liquid {a['late_P_liq']:.4f}, vapour "
            f"{a['late_P_vap']:.4f}, P_sat {a['P_sat']:.4f}."
        )
    c = analyses.get("sd_T1.10_wt")
    if c is not None and not np.isfinite(c["t_D"]) and scale is not None and scale.name != "large":
        out.append(
            f"- T0 = 1.1 did not demix by t = {fmt(c['t_last'])}: max ρ stalled at "
            f"{fmt(c['rho_max_final'], 4)} (ρ0 = 0.5). The quench is just inside the spinodal "
            "(c_T² = −0.044 at ρ0 = 0.5) and in this set-up no fluctuation grows or nucleates "
            "a droplet; the paper sees nucleation in 3D with N = 1e5 (a stable droplet by "
            "t ≈ 40), i.e. the `large` scale to t = 50."
        )
    b = analyses.get("sd_T0.80_nt")
    if b is not None and b["t_last"] < 19.0:
        out.append(
            f"- The no-thermostat run ends at t = {fmt(b['t_last'])}, before the paper's t = 20 "
            "read-out; the renewed heating stage lasts to t ~ 10, so the late T̄ is a lower "
            "bound (the energy-balance value is the end point)."
        )
    if scale is not None and scale.name != "large":
        out.append(
            "- The `large` scale (3D, N = 1e5, N_ngb = 250, fixed dt = 1e-4, t = 20-50) is the "
            "one that can be compared number for number with Tables I and II and Fig. 10."
        )
    return (["## Remarks", ""] + out + [""]) if out else []


# --- driver -------------------------------------------------------------------------------------


def run_all(
    scale_name: str,
    out_dir,
    *,
    only: Sequence[str] | None = None,
    resume: bool = True,
    budget_s: float | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, dict[str, Any]]:
    """Run every experiment of the scale (or those named in ``only``) and write the report.

    Finished experiments are saved to ``out_dir/data/<name>.npz`` at once; with ``resume`` an
    existing file is loaded instead of rerun. With ``budget_s``, an experiment is not started
    once the budget is spent, and a spinodal run stops at the budget (recorded in the report).
    """
    scale = SCALES[scale_name]
    if budget_s is None and scale.budget_min is not None:
        budget_s = 60.0 * scale.budget_min
    out_dir = Path(out_dir)
    data = out_dir / "data"
    data.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    prior = 0.0
    results: dict[str, dict[str, Any]] = {}
    for exp in experiments(scale):
        if only and exp.name not in only:
            continue
        path = data / f"{exp.name}.npz"
        if resume and path.exists():
            results[exp.name] = load_result(path)
            prior += float(results[exp.name].get("wall", 0.0))
            log(f"{exp.name}: loaded from {path}")
            continue
        spent = time.perf_counter() - t0
        if budget_s is not None and spent > budget_s:
            log(f"{exp.name}: skipped, budget of {budget_s:.0f} s spent")
            continue
        log(f"{exp.name}: running (t_end = {exp.t_end:g}) at {spent:.0f} s")
        limit = None if budget_s is None else max(60.0, budget_s - spent)
        try:
            res = run_experiment(scale, exp, log, wall_limit=limit)
        except Exception as err:  # setup failures: record and go on
            log(f"{exp.name}: FAILED {type(err).__name__}: {err}")
            res = _failed_result(exp, f"{type(err).__name__}: {err}")
        if exp.kind == "spinodal":
            res["n_particles"] = scale.spinodal.n
            res["n_ngb"], res["dim"] = scale.spinodal.n_ngb, scale.spinodal.dim
        if exp.kind == "conduction":
            res["rho0"] = scale.conduction.rho0
        save_result(path, res)
        results[exp.name] = res
        log(
            f"{exp.name}: done in {res.get('wall', 0.0):.0f} s"
            + (f" ({res['error']})" if res.get("error") else "")
        )
    wall = time.perf_counter() - t0 + prior
    (out_dir / "run.json").write_text(
        json.dumps({"scale": scale.name, "wall_s": wall, "experiments": sorted(results)})
    )
    report = write_report(results, out_dir, scale, wall)
    log(f"report: {report} (total {wall:.0f} s)")
    return results


def _failed_result(exp: Experiment, message: str) -> dict[str, Any]:
    res: dict[str, Any] = {"meta": dataclasses.asdict(exp), "error": message, "wall": 0.0}
    if exp.kind == "conduction":
        res.update(
            t=np.zeros(0),
            T=np.zeros((0, 1)),
            mae=np.zeros(0),
            offset=np.zeros(0),
            x=np.zeros(0),
            rho_mean=np.nan,
            rho_std=np.nan,
            T_mean0=np.nan,
        )
    else:
        res.update({k: np.zeros(1) for k in SERIES_KEYS})
        res.update(snap_t=np.zeros(0), stopped="")
    return res


__all__ = [
    "SCALES",
    "ConductionPlan",
    "Experiment",
    "Scale",
    "SpinodalPlan",
    "analyse_conduction",
    "analyse_spinodal",
    "analyse_sweep",
    "energy_balance_temperature",
    "experiments",
    "load_results",
    "main_rows",
    "output_times",
    "run_all",
    "run_conduction",
    "run_experiment",
    "run_spinodal",
    "write_report",
]
