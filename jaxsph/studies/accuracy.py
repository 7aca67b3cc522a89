"""Error against run time: measured cases, Pareto fronts and convergence orders.

Two kinds of case, each timed as a user would run it (glass from the cache, set-up, compile
and the run; ``wall_s`` is all of it after the glass, ``run_s`` the steps alone):

- :func:`conduction_case`: the static conduction test (docs/equations.md §8), the binned T
  profile (50 bins, as the paper) against the periodic erf solution; the global offset of the
  SPH density bias (paper Sec. III A) is removed first. Its error has a spatial part (N,
  N_ngb) and a temporal part (Δt): :func:`convergence_order` of the Δt part is measured
  against the finest Δt at the same N (the profile difference), of the N part against the
  analytic solution at the finest Δt.
- :func:`spinodal_case`: a seed ensemble of the T0 = 0.8 quench (``seed-sweep``, batched):
  t_D, ξ_l at a fixed time and the late phase densities, each as the ensemble mean and its
  standard error (the dynamics are chaotic: single trajectories are not compared).

Nothing here is asserted; ``benchmarks/error_vs_runtime.py`` runs a grid and writes the
tables, and ``notebooks/06_accuracy.ipynb`` plots the fronts.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from jaxsph.analysis import binned_profile, conduction_profile, demixing_markers
from jaxsph.engine.simulation import advance
from jaxsph.io import read_series
from jaxsph.scenes import start as api


def pareto_front(cost, error) -> np.ndarray:
    """Indices of the points not beaten in both ``cost`` and ``error``, by increasing cost."""
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    order = np.argsort(cost, kind="stable")
    front, best = [], math.inf
    for i in order:
        if np.isfinite(error[i]) and error[i] < best:
            front.append(int(i))
            best = float(error[i])
    return np.asarray(front, int)


def convergence_order(resolution, error) -> float:
    """Least-squares slope p of log(error) against log(resolution) (error ~ resolution^p);
    NaN with fewer than two finite positive points."""
    x, y = np.asarray(resolution, float), np.asarray(error, float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if np.count_nonzero(ok) < 2:
        return math.nan
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def _advance_timed(sim, carry, t_end: float, steps_per_chunk: int):
    """(sim, carry, first_s, rest_s): the first chunk (compile + its steps) and the rest."""
    t0 = time.perf_counter()
    first_t = min(t_end, steps_per_chunk * float(sim.cfg.dt_max))
    sim, carry = advance(sim, carry, first_t, steps_per_chunk=steps_per_chunk)
    first_steps = int(carry.state.step)
    t1 = time.perf_counter()
    sim, carry = advance(sim, carry, t_end, steps_per_chunk=steps_per_chunk)
    t2 = time.perf_counter()
    return sim, carry, first_steps, t1 - t0, t2 - t1


def conduction_case(
    *,
    dim: int,
    n: int,
    n_ngb: float,
    dt_max: float,
    dtype: str = "float64",
    t_end: float = 1.0,
    kappa: float = 0.01,
    seed: int = 0,
    n_bins: int = 50,
    steps_per_chunk: int = 100,
) -> dict:
    """One static conduction run (docs/equations.md §8) to ``t_end``: error of the binned T profile.

    **Returns:** a dict with the inputs, ``steps``, ``wall_s`` (set-up + compile + run),
    ``run_s`` (steps after the first chunk, scaled to all steps), ``error_mae`` and
    ``error_max`` (bins, after removing the mean offset), and ``profile`` (the bin means).
    """
    over = dict(dim=dim, n=n, n_ngb=n_ngb, dt_max=dt_max, kappa=kappa, seed=seed, t_end=t_end)
    api.build_scene("conduction", **over)  # the glass: generated or read from the cache
    t0 = time.perf_counter()
    sim, carry = api.setup_scene("conduction", dtype=dtype, **over)
    t_setup = time.perf_counter() - t0
    sim, carry, first, first_s, rest_s = _advance_timed(sim, carry, t_end, steps_per_chunk)
    steps = int(carry.state.step)
    s = carry.state
    x, T, _ = binned_profile(np.asarray(s.pos[:, 0]), np.asarray(s.T), n_bins=n_bins)
    chi = kappa / (1.5 * float(sim.cfg.k_B))  # rho0 = 1.5, c_v = k_B (docs/equations.md §8)
    offset = float(np.mean(np.asarray(s.T))) - 0.9  # the SPH density bias (paper Sec. III A)
    err = np.abs(T - offset - conduction_profile(x, float(s.time), chi=chi))
    per_step = rest_s / max(1, steps - first)
    return {
        "case": "conduction",
        **over,
        "dtype": dtype,
        "steps": steps,
        "wall_s": t_setup + first_s + rest_s,
        "run_s": per_step * steps,
        "compile_s": max(0.0, first_s - per_step * first),
        "error_mae": float(np.mean(err)),
        "error_max": float(np.max(err)),
        "profile": [float(v) for v in T - offset],
    }


def _late_mean(t, y, frac: float = 0.2) -> float:
    """Mean of ``y`` over the last ``frac`` of the run's time."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    sel = (t >= t[-1] * (1.0 - frac)) & np.isfinite(y)
    return float(np.mean(y[sel])) if np.any(sel) else math.nan


def _stats(values) -> tuple[float, float]:
    """(mean, standard error of the mean) of the finite values."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan
    sem = float(np.std(v, ddof=1) / math.sqrt(v.size)) if v.size > 1 else math.nan
    return float(v.mean()), sem


def spinodal_case(
    *,
    n: int,
    n_ngb: float,
    dt_max: float,
    dtype: str = "float64",
    seeds=(0, 1, 2),
    t_end: float = 2.0,
    t_xi: float = 1.5,
    out_every: float = 0.05,
    T0: float = 0.8,
    dim: int = 2,
    outdir=None,
) -> dict:
    """A batched seed ensemble of the T0 quench (``seed-sweep``) to ``t_end``.

    **Returns:** a dict with the inputs, ``wall_s`` (the whole ensemble after the glasses,
    output and analysis included) and, as ``(mean, sem)`` over the members, ``t_D``,
    ``xi_l`` (ξ_l interpolated at ``t_xi``), ``rho_liq`` and ``rho_vap`` (medians averaged
    over the last 20 % of the run).
    """
    from jaxsph.drivers.launch import run_scene  # noqa: PLC0415 (run imports the report stack)

    over = dict(dim=dim, n=n, n_ngb=n_ngb, dt_max=dt_max, T0=T0, t_end=t_end)
    for seed in seeds:  # glasses from the cache (generated once, outside the timing)
        api.build_scene("spinodal", seed=seed, **over)
    params = api.scene_parameters(
        "seed-sweep", seeds=tuple(seeds), out_every=out_every, dtype=dtype, batched=True, **over
    )
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(outdir or tmp) / f"spinodal_n{n}_dt{dt_max:g}_{dtype}"
        t0 = time.perf_counter()
        run_scene("seed-sweep", params, where)
        wall = time.perf_counter() - t0
        members = {k: [] for k in ("t_D", "xi_l", "rho_liq", "rho_vap", "steps")}
        for seed in seeds:
            s = read_series(where / f"seed_{seed}" / "series.csv")
            t = np.asarray(s["time"], float)
            members["t_D"].append(
                demixing_markers(t, s["rho_max"], s["xi_v"], s["n_liq"], s["n_vap"])[0]
            )
            members["xi_l"].append(float(np.interp(t_xi, t, np.asarray(s["xi_l"], float))))
            members["rho_liq"].append(_late_mean(t, s["rho_med_liq"]))
            members["rho_vap"].append(_late_mean(t, s["rho_med_vap"]))
            members["steps"].append(int(s["step"][-1]))
    row = {"case": "spinodal", **over, "dtype": dtype, "seeds": list(seeds), "wall_s": wall}
    row["steps"] = int(np.max(members.pop("steps")))
    for key, values in members.items():
        row[key] = _stats(values)
        row[f"{key}_members"] = [float(v) for v in values]
    return row


__all__ = ["conduction_case", "convergence_order", "pareto_front", "spinodal_case"]
