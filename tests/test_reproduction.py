"""Reproduction driver (issue #4): report building on synthetic series, and a tiny real run."""

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from jaxsph import reproduction as rp

ROOT = Path(__file__).resolve().parents[1]


# --- synthetic series with known markers and exponents ------------------------------------------

ALPHA_L, ALPHA_L2, ALPHA_V = 1.0 / 3.0, 2.0 / 3.0, 0.42


def synthetic_spinodal(T0, thermostat, t_end=12.0, n=1000):
    """A fake run result: t_D from the paper's Fig. 10 law, t_xi = 2 t_D, known power laws."""
    exp = rp.Experiment(
        f"sd_T{T0:.2f}_{'wt' if thermostat else 'nt'}", "spinodal", thermostat, T0=T0, t_end=t_end
    )
    plan = rp.SCALES["small"].spinodal
    t = np.concatenate([[0.0], rp.output_times(plan, t_end)])
    t_D = rp.paper_t_D(T0)
    t_xi, t_x = 2.0 * t_D, 7.0 / 0.31 * t_D
    rho_max = 0.5 + (2.0 / 3.0 - 0.5) * (t / t_D) ** 2
    liquid = t > t_D
    xi_l = np.where(
        t < t_x,
        0.02 * (t / t_xi) ** ALPHA_L,
        0.02 * (t_x / t_xi) ** ALPHA_L * (t / t_x) ** ALPHA_L2,
    )
    xi_l = np.where(liquid, xi_l, np.nan)
    xi_v_after = 0.01 * (t / t_xi) ** ALPHA_V
    xi_v_before = 0.01 + (t_xi - t) ** 2
    xi_v = np.where(~liquid, 1.0, np.where(t < t_xi, xi_v_before, xi_v_after))
    rho_v, rho_l, _ = rp._thermo.binodal(T0) if T0 < rp.T_C else (0.5, 0.5, 0.0)
    T_late = T0 if thermostat else 1.1
    e_peak = 0.02 * (0.8 / T0) ** 2
    series = {
        "t": t,
        "step": np.arange(t.size) * 10.0,
        "dt": np.full(t.size, 1e-3),
        "rho_max": rho_max,
        "xi_l": xi_l,
        "xi_v": xi_v,
        "E_kin": e_peak * np.exp(-((np.log(t + 1e-9) - np.log(1.5 * t_D)) ** 2)),
        "T_mean": np.where(t > 1.0, T_late, T0),
        "u_mean": np.full(t.size, T0 - 1.0),
        "T_liq": np.where(liquid, T0 + 0.02, np.nan),
        "T_vap": np.full(t.size, T0 - 0.02),
        "rho_med_liq": np.where(liquid, rho_l, np.nan),
        "rho_med_vap": np.where(liquid, rho_v, 0.5),
        "n_liq": np.where(liquid, 0.3 * n, 0.0),
        "n_vap": np.where(liquid, 0.7 * n, float(n)),
        "n_clusters": np.where(liquid, 5.0, 0.0),
        "largest_cluster": np.where(liquid, 0.5, 0.0),
        "elapsed": np.linspace(0.0, 10.0, t.size),
    }
    rng = np.random.default_rng(0)
    pos = rng.uniform(0.0, 1.0, (n, 2))
    rho = np.where(pos[:, 0] < 0.3, rho_l, rho_v)
    snaps = {
        "snap_t": np.array([t[-1]]),
        "snap_pos": pos[None],
        "snap_rho": rho[None],
        "snap_T": np.full((1, n), T0),
        "snap_vel": np.zeros((1, n, 2)),
    }
    return {
        **series,
        **snaps,
        "meta": dataclasses.asdict(exp),
        "error": "",
        "stopped": "",
        "wall": 10.0,
        "k_max": 64,
        "n_particles": n,
    }


def synthetic_conduction(n, thermostat):
    exp = rp.Experiment(
        f"conduction_N{n}_{'wt' if thermostat else 'nt'}", "conduction", thermostat, n=n, t_end=1.0
    )
    rng = np.random.default_rng(n)
    x = rng.uniform(0.0, 1.0, n)
    exact = rp._thermo.conduction_profile(x, 1.0)
    noise = 0.05 / np.sqrt(n) * rng.standard_normal(n)
    T = exact + noise + (0.0 if thermostat else 0.01)
    return {
        "meta": dataclasses.asdict(exp),
        "x": x,
        "t": np.array([1.0]),
        "T": T[None],
        "mae": np.array([0.01 + 1.0 / n + (0.0 if thermostat else 0.01)]),
        "offset": np.array([0.0 if thermostat else 0.01]),
        "rho_mean": 1.51,
        "rho_std": 0.01,
        "T_mean0": 0.91,
        "error": "",
        "wall": 1.0,
        "rho0": 1.5,
    }


def test_output_times_land_on_float32_and_end_at_t_end():
    plan = rp.SCALES["small"].spinodal
    t = rp.output_times(plan, 6.0, "float32")
    assert np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(6.0)
    assert np.all(t.astype(np.float32).astype(np.float64) == t)
    assert np.sum(t <= 1.0 + 1e-9) == 100  # uniform 0.01 spacing to t = 1


def test_energy_balance_matches_sheet():
    assert rp.energy_balance_temperature(-0.2) == pytest.approx(1.108, abs=1e-3)


def test_phase_balance_at_coexistence():
    # A run that ended on the binodal at the lever-rule split: the split must force the binodal
    # vapour density and both phase pressures must equal P_sat (exact algebra: 1e-9).
    rho_v, rho_l, p_sat = rp._thermo.binodal(0.8)
    x = rp._thermo.lever_rule(0.5, 0.8)[1]
    a = {"T0": 0.8, "liquid_fraction_end": x, "late_rho_med_liq": rho_l}
    a.update(late_rho_med_vap=rho_v, late_T_liq=0.8, late_T_vap=0.8)
    b = rp.phase_balance(a)
    assert b["lever_liquid_fraction"] == pytest.approx(x, rel=1e-12)
    assert b["split_rho_vap"] == pytest.approx(rho_v, rel=1e-9)
    assert b["late_P_liq"] == pytest.approx(p_sat, rel=1e-9)
    assert b["late_P_vap"] == pytest.approx(p_sat, rel=1e-9)
    # 82% liquid at the binodal liquid density (what our 2D runs freeze at) forces rho_v = 0.127.
    a["liquid_fraction_end"] = 0.82
    assert rp.phase_balance(a)["split_rho_vap"] == pytest.approx(0.18 / (2 - 0.82 / rho_l))


def test_report_from_synthetic_series(tmp_path):
    results = {}
    for n in (500, 2000):
        for th in (False, True):
            r = synthetic_conduction(n, th)
            results[r["meta"]["name"]] = r
    for T0, th in ((0.8, True), (0.8, False), (0.6, True), (1.0, True), (1.1, True)):
        r = synthetic_spinodal(T0, th)
        results[r["meta"]["name"]] = r
    # round trip through the on-disk format
    for name, r in results.items():
        rp.save_result(tmp_path / "data" / f"{name}.npz", r)
    loaded = rp.load_results(tmp_path)
    assert set(loaded) == set(results)

    a = rp.analyse_spinodal(loaded["sd_T0.80_wt"])
    assert a["t_D"] == pytest.approx(0.31, rel=0.02)
    assert a["t_xi"] == pytest.approx(0.62, abs=0.02)
    fits = {(f["phase"], f["lo"]): f for f in a["paper_interval_fits"]}
    assert fits[("l", 0.65)]["ours"] == pytest.approx(ALPHA_L, abs=0.03)
    assert fits[("v", 0.65)]["ours"] == pytest.approx(ALPHA_V, abs=0.01)
    assert a["two_l"] is not None and a["t_x"] == pytest.approx(7.0, rel=0.1)
    assert a["late_rho_med_liq"] == pytest.approx(1.4573, abs=1e-3)

    sweep = rp.analyse_sweep(
        [rp.analyse_spinodal(r) for r in loaded.values() if "sd_" in r["meta"]["name"]]
    )
    assert sweep["fit_t_D"].exponent == pytest.approx(-2.28, abs=0.02)  # T0 = 1.1 excluded
    assert sweep["E_kin_decreasing"]

    scale = rp.SCALES["small"]
    report = rp.write_report(loaded, tmp_path, scale, wall=123.0)
    text = report.read_text()
    assert "## Main table" in text
    assert "| T0=0.8 with thermostat: t_D | 0.31 | 0.31" in text
    assert "α_D (t_D ∝ ε^α)" in text and "-2.28" in text
    assert "conduction error with thermostat falls with N | yes (Fig. 1, expected) | yes" in text
    assert "Not run:" in text  # the small scale's N = 1400, 2200, 10000 are missing
    assert "FAILED" not in text
    pngs = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert "conduction_error.png" in pngs and "sd_T0.80_wt_lengths.png" in pngs
    assert "markers_vs_eps.png" in pngs and "kinetic_energy.png" in pngs


def test_failed_run_is_reported(tmp_path):
    r = synthetic_spinodal(0.8, True)
    keep = r["t"] <= 0.5
    for k in rp.SERIES_KEYS:
        r[k] = r[k][keep]
    r["error"] = "run stopped at step 7, t = 0.5: density reached 1/b"
    report = rp.write_report({"sd_T0.80_wt": r}, tmp_path, rp.SCALES["small"])
    text = report.read_text()
    assert "density reached 1/b" in text
    assert "interval not reached" in text


def _script():
    spec = importlib.util.spec_from_file_location("reproduce", ROOT / "benchmarks" / "reproduce.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_tiny_scale_one_experiment(tmp_path):
    assert _script().main(["--scale", "tiny", "--out", str(tmp_path), "--only", "sd_T0.80_wt"]) == 0
    res = rp.load_results(tmp_path)["sd_T0.80_wt"]
    assert res["error"] == ""
    assert res["t"][-1] == pytest.approx(0.02, rel=1e-5)
    assert res["step"][-1] >= 5
    assert np.all(np.isfinite(res["xi_v"])) and np.all(res["rho_max"] < 2.0)
    text = (tmp_path / "report.md").read_text()
    assert "sd_T0.80_wt" in text and "Not run:" in text
