"""Reproduction package: its analysis against independent values, and a tiny real run that
leaves ordinary run directories (restartable, analysable)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from jaxsph import reproduction as rp
from jaxsph.io import list_snapshots, read_series

ROOT = Path(__file__).resolve().parents[1]


def test_energy_balance_temperature():
    # Published value (docs/equations.md §6): u_mean = -0.2 at rho0 = 0.5 ends at T = 1.108 (given
    # to 4 digits, so 1e-3). Above T_c the state is one phase: T = (u + a rho0)/k = 1.5 exactly.
    assert rp.energy_balance_temperature(-0.2) == pytest.approx(1.108, abs=1e-3)
    assert rp.energy_balance_temperature(0.5) == pytest.approx(1.5, rel=1e-9)


def test_phase_balance_against_particle_volumes_and_published_binodal():
    # 1000 equal-mass particles, 820 liquid at 1.46 and 180 vapour at 0.127: the box volume is
    # sum m / rho_i, so rho0 = N m / V; the split must give back the vapour density (1e-12).
    n_l, n_v, rho_l, rho_v = 820, 180, 1.46, 0.127
    rho0 = (n_l + n_v) / (n_l / rho_l + n_v / rho_v)
    a = {"T0": 0.8, "liquid_fraction_end": n_l / (n_l + n_v), "late_rho_med_liq": rho_l}
    a.update(late_rho_med_vap=rho_v, late_T_liq=0.8, late_T_vap=0.8)
    assert rp.phase_balance(a, rho0)["split_rho_vap"] == pytest.approx(rho_v, rel=1e-12)
    # The published binodal at T = 0.8 (1.457 / 0.0717, docs/equations.md §6) gives the lever-rule
    # liquid mass fraction 0.9009 at rho0 = 0.5; the 4-digit densities carry a 1e-3 uncertainty.
    lever = (0.5 - 0.0717) / (1.457 - 0.0717) * 1.457 / 0.5
    assert rp.phase_balance(a, 0.5)["lever_liquid_fraction"] == pytest.approx(lever, abs=1e-3)


def _record(t, series, T0=0.8, thermostat=True):
    exp = rp.Experiment("synthetic", "spinodal", thermostat, T0=T0, t_end=float(t[-1]))
    params = {"rho0": 0.5, "box": 1.0, "dim": 2, "n_ngb": 30.0}
    return rp.Record(exp, Path("/nonexistent"), params, "finished", "", 1.0, series)


def test_spinodal_analysis_recovers_known_power_laws():
    # Outputs every 0.05 to t = 12; rho_max = 0.5 + t/1.2 reaches rho_c = 2/3 at t_D = 0.2
    # exactly between outputs (linear, so interpolation is exact); xi_v has its minimum at
    # t = 0.5; after it xi_l ~ t^0.37 and xi_v ~ t^0.45 (not the paper's exponents), so a
    # least-squares fit in log-log over any of Table I's intervals must return them (1e-9).
    t = np.round(np.arange(0, 241) * 0.05, 12)
    demixed = t > 0.2
    n = 2000
    xi_v = np.where(t < 0.5, 0.05 + (0.5 - t) ** 2, 0.05 * (t / 0.5) ** 0.45)
    series = {
        "time": t,
        "step": np.arange(t.size) * 20,
        "dt": np.full(t.size, 1e-3),
        "rho_max": 0.5 + t / 1.2,
        "xi_l": np.where(demixed, 0.02 * np.maximum(t, 1e-9) ** 0.37, np.nan),
        "xi_v": np.where(demixed, xi_v, 1.0),
        "E_kin": np.exp(-((t - 1.0) ** 2)),
        "E_int": np.full(t.size, -0.2 * 0.5),
        "T_mean": np.full(t.size, 0.8),
        "T_liq": np.where(demixed, 0.82, np.nan),
        "T_vap": np.full(t.size, 0.78),
        "rho_med_liq": np.where(demixed, 1.45, np.nan),
        "rho_med_vap": np.where(demixed, 0.09, 0.5),
        "n_liq": np.where(demixed, 0.8 * n, 0),
        "n_vap": np.where(demixed, 0.2 * n, n),
    }
    a = rp.analyse_spinodal(_record(t, series))
    assert a["t_D"] == pytest.approx(0.2, abs=1e-12)
    assert a["t_xi"] == pytest.approx(0.5, abs=1e-12)
    assert a["t_E_peak"] == pytest.approx(1.0, abs=1e-12)
    fits = {(f["phase"], f["lo"]): f["ours"] for f in a["paper_interval_fits"]}
    assert fits[("l", 0.65)] == pytest.approx(0.37, abs=1e-9)
    assert fits[("v", 0.65)] == pytest.approx(0.45, abs=1e-9)
    assert fits[("l", 7.01)] == pytest.approx(0.37, abs=1e-9)
    assert a["fit_v"].exponent == pytest.approx(0.45, abs=1e-9)
    # u_mean0 = E_int / M with M = rho0 L^2 = 0.5: -0.2, the published 1.108 end point.
    assert a["u_mean0"] == pytest.approx(-0.2, rel=1e-12)
    assert a["liquid_fraction_end"] == pytest.approx(0.8, rel=1e-12)


def test_sweep_fit_recovers_exponents_and_excludes_T0_1_1():
    # t_D = 0.5 eps^-1.7 and t_xi = 1.1 eps^-1.9 on T0 = 0.6 ... 1.05 (not Fig. 10's values);
    # T0 = 1.1 carries a wild t_D that the fit must exclude, as the paper's Fig. 10 does.
    analyses = []
    for T0 in rp.PAPER_T0S:
        eps = float(rp.epsilon(T0))
        t_D = 1e3 if T0 > 1.09 else 0.5 * eps**-1.7
        analyses.append(
            {"T0": T0, "thermostat": True, "t_D": t_D, "t_xi": 1.1 * eps**-1.9, "t_x": np.nan}
        )
        analyses[-1]["E_kin_peak"] = 1.0 - T0
    sweep = rp.analyse_sweep(analyses)
    assert sweep["fit_t_D"].exponent == pytest.approx(-1.7, abs=1e-9)
    assert sweep["fit_t_xi"].exponent == pytest.approx(-1.9, abs=1e-9)
    assert sweep["n_t_D"] == 9 and sweep["fit_t_x"] is None
    assert sweep["E_kin_decreasing"]


def _script():
    spec = importlib.util.spec_from_file_location("reproduce", ROOT / "benchmarks" / "reproduce.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow  # 13 s; benchmarks/reproduce.py --scale tiny runs the same
def test_tiny_run_is_an_ordinary_run_directory(tmp_path):
    from jaxsph.drivers import report, run

    assert _script().main(["--scale", "tiny", "--out", str(tmp_path), "--only", "sd_T0.80_nt"]) == 0
    where = tmp_path / "sd_T0.80_nt"
    info = json.loads((where / "run.json").read_text())
    assert info["scene"] == "spinodal" and info["status"] == "finished"
    assert len(list_snapshots(where)) == 3 and (where / "checkpoint.hdf5").is_file()
    s = read_series(where / "series.csv")
    np.testing.assert_allclose(s["time"], [0.0, 0.01, 0.02], rtol=1e-6)
    # Without thermostat the run conserves E_kin + E_int: KDK leapfrog in float32 over ~10
    # steps, E_kin ~ 1e-7 |E|, so the drift is float32 rounding of E_int (a few 1e-7).
    assert abs(s["E_tot"][-1] / s["E_tot"][0] - 1.0) < 1e-5
    text = (tmp_path / "report.md").read_text()
    assert "sd_T0.80_nt" in text and "Not run:" in text and "FAILED" not in text
    # what `jaxsph analyze DIR` and `jaxsph run --restart DIR --set t_end=0.03` do
    assert report.analyze(where).is_file()
    run.restart_run(where, t_end=0.03)
    assert read_series(where / "series.csv")["time"][-1] == pytest.approx(0.03, rel=1e-6)
    assert rp.load_results(tmp_path)["sd_T0.80_nt"].status == "finished"
