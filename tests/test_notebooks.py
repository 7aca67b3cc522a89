"""Execute every notebook in notebooks/ (CI size: JAXSPH_NOTEBOOK_SIZE=ci, the default).

The notebooks are tutorials and hold no checks of their own. What each one must show is in
``CHECKS`` below: that source is appended as a last code cell to the notebook read from disk
(the file is never written back), so it runs in the notebook's kernel on the notebook's own
variables, after every cell a reader would run.

Marked ``notebooks`` and excluded from the default run; CI runs ``python -m pytest -m notebooks``.
``test_notebooks_are_clean`` (no outputs, no asserts, no timers, a check for every notebook)
reads the files only and runs in the default suite.
"""

import json
import os
import re
import textwrap
import time
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
CELL_TIMEOUT = int(os.environ.get("JAXSPH_NOTEBOOK_CELL_TIMEOUT", "600"))

#: The checks of each notebook (its stem -> Python source run after its last cell). Every
#: tolerance says why it is what it is; the measured values quoted are those of the ``ci`` size
#: (CI's), and a few bounds are meant for it (at the ``full`` size some need not hold).
CHECKS = {
    "01_quickstart": """
        # the run is finite everywhere it is defined (xi is NaN only while a phase is empty)
        for key in ("rho_max", "E_kin", "T_mean", "momentum"):
            assert np.all(np.isfinite(series[key])), key
        both = (series["n_liq"] > 0) & (series["n_vap"] > 0)
        assert np.all(np.isfinite(series["xi_l"][both]) & np.isfinite(series["xi_v"][both]))
        # the paper's quench, in the paper's units: T_c = 8a/(27 b k_B) = 32/27 exactly
        assert T0 == 0.8 and abs(T_c - 32.0 / 27.0) < 1e-15, (T0, T_c)
        assert sp_lo < rho0 < sp_hi, (sp_lo, rho0, sp_hi)  # the start is inside the spinodal
        # the fluid demixed, with at least 0.2 time units of the run left after t_D (measured
        # t_D = 1.61 at the ci size, run to t = 2.2; docs/accuracy.md gives 0.3 for the full
        # size, run to t = 10)
        assert np.isfinite(t_D) and t_D < T_END - 0.2, (t_D, T_END)
        assert series["n_liq"][-1] > 0 and series["n_vap"][-1] > 0
        # the liquid has left the spinodal region towards the binodal liquid branch (1.457 at
        # T0 = 0.8): its median density is above the spinodal's high density 1.175 (measured
        # 1.26 at the end of the ci run)
        assert series["rho_med_liq"][-1] > sp_hi, (series["rho_med_liq"][-1], sp_hi)
        # the scaling thermostat (paper Eq. 14) sets the mean T to T0 after every step: only
        # float64 rounding is left (measured 7e-16 relative)
        assert np.max(np.abs(series["T_mean"] / T0 - 1.0)) < 1e-12, series["T_mean"]
        # momentum: every pair term is antisymmetric (docs/equations.md §4), so sum m v stays
        # zero to rounding: 1e-10 of sum |m v| is far above the rounding of a sum of a few
        # hundred terms (~ N x 1e-16 = 4e-14; measured 2e-16) and far below a real momentum
        # source (one unbalanced pair term)
        moving = series["momentum_scale"] > 0
        ratio = series["momentum"][moving] / series["momentum_scale"][moving]
        assert np.max(ratio) < 1e-10, np.max(ratio)
    """,
    "02_validation": """
        # the docs' check value of the exact solution (docs/equations.md §8: T(0.75, 1) =
        # 0.99392, five digits given)
        assert abs(exact(0.75, 1.0) - 0.99392) < 1e-5, exact(0.75, 1.0)
        off, on = results[False], results[True]
        for r in (off, on):
            assert np.all(np.isfinite(r["T"])) and r["steps"] > 0, r
            # the binned profile within 1% of the 0.2 step (the old check allowed 2%);
            # measured 0.40% and 0.44% at the ci size, 2.3 times below
            assert r["mae"] < 0.01 * DT_STEP, (r["mae"], DT_STEP)
        # the SPH density of the glass is biased high, by a small amount (docs/equations.md
        # §2, §8): measured <rho> - rho0 = 3.3e-3, i.e. 0.2% of rho0
        bias = off["offset"] * K_B / cfg.a
        assert 0.0 < bias < 0.01 * RHO0, bias
        # without the thermostat: conduction's pair terms cancel in sum m u (docs §5) and the
        # particles are fixed, so sum m u and the mean T are conserved to rounding (measured
        # 1e-15 relative); the mean T is the start's nominal mean plus exactly the offset
        assert abs(off["E_drift"]) < 1e-12 * abs(off["E0"]), off["E_drift"]
        assert abs(off["mean_T"] - off["offset"] - off["T_init_mean"]) < 1e-12, off
        # with it: the scaling thermostat (paper Eq. 14) sets the mean T to T0 = 0.9 at every
        # step, to rounding (measured 6e-16)
        assert on["T0"] == 0.9 and abs(on["mean_T"] - on["T0"]) < 1e-12, on
    """,
    "03_sensitivity": """
        # the run behind the derivatives completed: every step, no failure, no list overflow
        for c in (final, final_ad):
            assert bool(jaxsph.healthy(c)) and int(c.state.step) == N_SEG * SEG, c.status
        assert float(p0.T0) == 0.8  # the paper's quench
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(d_kappa))
        assert np.all(np.isfinite(d_alpha))
        # the forward pass inside jacrev is the same run as the jitted forward (the
        # checkpointed rollout is bitwise the plain one, docs/gradients.md; measured 0.0)
        diff = np.max(np.abs(np.asarray(final.state.rho) - np.asarray(final_ad.state.rho)))
        assert diff <= 1e-12 * np.max(np.asarray(final.state.rho)), diff
        # reverse mode against central differences at a relative step of 1e-5: truncation
        # O(eps^2) ~ 1e-10 and rounding ~ 1e-16 / 1e-5 / |d log obs / d log p| ~ 1e-10 at the
        # checked segment; measured 1.3e-9 to 2.2e-7. 1e-5 leaves 45 times the largest
        # measured for another machine's rounding (the old notebook asked 1e-4).
        assert len(fd_rel) == 4 and max(fd_rel.values()) < 1e-5, fd_rel
        # the gradient horizon: every relative sensitivity is larger after the last segment
        # than after the first, and those of var(rho) by more than 10 times (measured: 12000
        # and 140 times for kappa and alpha; E_kin 170 and 3.2 times)
        for rel in (rel_k, rel_a):
            assert np.all(rel[-1] > rel[0]), rel
            assert rel[-1, 0] > 10 * rel[0, 0], rel[:, 0]
    """,
    "04_fitting": """
        # the measurement is the model's own output at kappa = 0.01 (a twin experiment), so
        # only the optimiser limits the recovery: it stops when a step changes log kappa by less
        # than xtol = 1e-6, and L-BFGS converges superlinearly, so the error is below that
        # (measured 2e-12; the old notebook asked 1e-2)
        assert np.all(np.isfinite(T_measured))
        assert fit.converged and abs(fit.value / KAPPA_TRUE - 1.0) < 1e-6, fit
        # the loss fell from the start's to rounding (measured 4e-24 of the first value)
        assert fit.loss < 1e-10 * fit.loss_history[0], fit.loss_history
        # the loss on the grid has one minimum, next to the true kappa: it falls, then rises
        # (the grid's ratio is 15^(1/8) = 1.40, so the nearest point is within that factor)
        k = int(np.argmin(losses))
        assert np.all(np.diff(losses[: k + 1]) < 0) and np.all(np.diff(losses[k:]) > 0), losses
        assert 1 / 1.41 < kappas[k] / KAPPA_TRUE < 1.41, kappas[k]
    """,
    "05_ensembles": """
        # T_c from the package for this configuration, equal to the paper's 8a/(27 b k_B) =
        # 32/27 in its units (the old notebook typed the number in)
        assert abs(T_c - 32.0 / 27.0) < 1e-15 and abs(rho_t - 2.0 / 3.0) < 1e-15, (T_c, rho_t)
        assert 0.8 in T0S  # the paper's quench is in the sweep
        # every member demixed, with at least 0.15 time units of the run left (measured t_D:
        # 0.25-0.27, 0.48-0.55 and 1.38-1.42 at T0 = 0.6, 0.7, 0.8, run to t = 1.65)
        assert np.all(np.isfinite(t_D)) and np.all(t_D < T_END - 0.15), t_D
        # t_D grows with T0 (shallower quench, slower demixing; paper Fig. 10), and the seeds
        # of one T0 do not overlap those of the next: the spread over seeds (0.04-0.07) is
        # small against the change from one T0 to the next (0.2-0.9)
        assert np.all(np.diff(mean) > 0), mean
        assert np.all(np.max(table[:-1], axis=1) < np.min(table[1:], axis=1)), table
        assert slope < 0, slope  # t_D falls with the quench depth (paper: eps^-2.28)
        # t_xi (minimum of xi_v after t_D) is after t_D wherever it is defined
        assert np.all(t_xi[np.isfinite(t_xi)] > t_D[np.isfinite(t_xi)]), (t_D, t_xi)
        # every member's thermostat holds its own T0 (paper Eq. 14) at every output, to
        # rounding (measured 9e-16)
        assert np.max(np.abs(T_mean - np.array(member_T0)[None, :])) < 1e-12
    """,
    "06_accuracy": """
        assert len(rows) == len(SIZES) * len(DTS)
        for r in rows:
            assert r["steps"] > 0 and np.isfinite(r["error_mae"]) and r["error_mae"] > 0, r
        # the spatial order in the spacing N^(-1/2): positive (the old check), and near the
        # 1.5 that docs/accuracy.md measures in 2D at N = 1024-16384 (measured 1.48 from the
        # ci size's two N); 1 to 2 leaves room for a two-point fit at small N
        assert 1.0 < p_n < 2.0, p_n
        # at dt_max = 1e-3 the time-step error is a negligible part of the spatial error: the
        # old check asked below 10%; measured 4e-5 of it (3.7e-8 against 8.8e-4; the time-step
        # part is second to third order in dt, docs/accuracy.md), so 1e-3 leaves 25 times
        assert dt_part[0] < 1e-3 * at_n[0]["error_mae"], (dt_part, at_n[0]["error_mae"])
        # and it grows with the step: with no cap (the Eq. 13 criteria alone) it is larger by
        # orders of magnitude (the old check: larger at all; measured 4e4 times)
        assert dt_part[-1] > 100 * dt_part[0], dt_part
        # the rule of docs/accuracy.md, "What to pick": a capped case of the largest N is on
        # the Pareto front (its error is 2 times below the uncapped one's, at the same cost
        # within the timing noise of a few seconds, and 10 times cheaper than the finest cap)
        assert any(rows[i]["n"] == n_big and rows[i]["dt_max"] == 1e-3 for i in front), front
    """,
    "07_droplets": """
        # the droplet keeps its size and its phases (Laplace route): the equimolar radius stays
        # within 3% of the R = 0.2 it started with at every output (measured 1.6%), the bulk
        # liquid within 2% of the binodal liquid density (measured 0.6% below) and the vapour
        # within 10% of the binodal vapour density (measured 7% below; docs/droplets.md finds
        # the vapour medians 0.067-0.070 below the flat binodal 0.0717 at every R)
        assert np.all(np.isfinite(dP)) and np.all(np.abs(R / 0.2 - 1) < 0.03), R
        assert abs(rho_in[late].mean() / rho_l0 - 1) < 0.02, (rho_in, rho_l0)
        assert abs(rho_out[late].mean() / rho_v0 - 1) < 0.10, (rho_out, rho_v0)
        # the rebuilt pair forces are the engine's: they differ only by the engine's use of
        # the step's predicted T (measured 3e-3 at dt = 7e-4); a missing or wrong term (e.g.
        # the cohesion one) would be of order one
        assert acc_err < 1e-2, acc_err
        # the slab's interfaces carry a positive tension (Pi_xx > Pi_yy; measured 0.012)
        assert np.all(np.isfinite(Pi)) and sigma_mech > 0, (Pi, sigma_mech)
        # Eq. 14 on the ramp: the mean T is T0(t) at every step, to rounding (measured 7e-16)
        assert np.max(np.abs(curves[None] - ramp)) < 1e-12, curves[None] - ramp
        # the Berendsen lag after n steps of the ramp of rate r: r (tau_T - dt)(1 - (1 -
        # dt/tau_T)^n) (docs/droplets.md; an exact discrete result, measured to 1e-15), and
        # after the ramp the lag shrinks by 1 - dt/tau_T per step
        tau_T = 10 * dt
        n = np.arange(1, N_RAMP + 1)
        on_ramp = tt <= TAU_Q + 1e-12
        rate = (T_TARGET - T_S) / TAU_Q
        lag = rate * (tau_T - dt) * (1 - (1 - dt / tau_T) ** n)
        assert np.max(np.abs((curves[tau_T] - ramp)[on_ramp] + lag[on_ramp])) < 1e-12
        after = curves[tau_T][~on_ramp] - T_TARGET
        assert np.max(np.abs(after[1:] / after[:-1] - (1 - dt / tau_T))) < 1e-9, after
        # reverse mode through the quench schedule equals the exact derivative
        # dT/dtau_q = -(T0 - T_s) t / tau_q^2 to rounding (measured 7e-16; the old check 1e-9)
        assert abs(grad / analytic - 1.0) < 1e-12, (grad, analytic)
    """,
}


def _code_cells(path):
    return [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]


def test_notebooks_are_clean():
    """Committed without outputs, with no asserts or timers (the checks live in ``CHECKS``),
    and every notebook has its checks."""
    assert len(NOTEBOOKS) >= 5, NOTEBOOKS
    assert sorted(CHECKS) == [p.stem for p in NOTEBOOKS], (sorted(CHECKS), NOTEBOOKS)
    for path in NOTEBOOKS:
        for cell in _code_cells(path):
            source = "".join(cell["source"])
            assert cell.get("outputs", []) == [], f"{path.name}: committed outputs"
            assert cell.get("execution_count") is None, f"{path.name}: committed execution"
            assert not re.search(r"^\s*assert\b", source, re.M), f"{path.name}: an assert"
            assert "perf_counter" not in source, f"{path.name}: a timer"


@pytest.mark.notebooks
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path, monkeypatch):
    import nbclient  # test extra: a missing package fails, it does not skip
    import nbformat

    monkeypatch.setenv("JAXSPH_NOTEBOOK_SIZE", os.environ.get("JAXSPH_NOTEBOOK_SIZE", "ci"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.delenv("JAXSPH_ACCURACY_JSON", raising=False)  # 06 checks its own grid
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:  # outputs are not committed; make sure a stray one is not a pass
        assert cell.get("outputs", []) == [], f"{path.name}: committed outputs"
    # the checks run in the notebook's kernel, on its variables; only this in-memory copy has them
    check = nbformat.v4.new_code_cell(textwrap.dedent(CHECKS[path.stem]).strip())
    check.metadata["tags"] = ["test-checks"]
    nb.cells.append(check)
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT, kernel_name="python3", resources={"metadata": {"path": tmp_path}}
    )
    start = time.perf_counter()
    client.execute()  # raises CellExecutionError naming the cell on any error or failed check
    print(f"{path.name}: {time.perf_counter() - start:.1f} s")
    keep = os.environ.get("JAXSPH_NOTEBOOK_OUTDIR")  # optional: keep the executed notebook
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, Path(keep) / path.name)
