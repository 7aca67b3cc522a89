"""Stability matrix: stiff and extreme cases run as a user would, each ending in a row.

    python benchmarks/stability_matrix.py [--out DIR] [--n 400] [--only NAME ...]

Every case is ``jaxsph run SCENE --set ...`` in its own process (2D, small N), so a stop shows
the exact one-line message and exit code a user gets. A row says what happened (completed /
stopped / crashed), the figure that shows it (energy drift, conservation of Σ m u, the profile
error, the largest density, the first bad step) and the message. Writes ``stability.md`` and
``stability.json`` into DIR. Nothing is asserted: this is a report (the fast checks of the same
behaviour live in the test suite).

First version (issue #10): deep and near-critical quenches, stiff conduction, α, a forced Δt,
float32 against float64. Not yet here: colliding slabs towards ρ = 1/b, N up to the machine's
limit, and 3D.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

B = 0.5  # van der Waals b: rho < 1/b


def cases(n: int) -> list[dict]:
    base = {"dim": 2, "n": n, "n_ngb": 20}
    out = []
    for T0 in (0.6, 0.5, 0.4):
        out.append({"name": f"deep quench T0={T0}", "scene": "spinodal", **base, "T0": T0})
    for T0 in (1.1, 1.15, 1.18):
        out.append({"name": f"near-critical T0={T0}", "scene": "spinodal", **base, "T0": T0})
    for kappa in (0.1, 1.0, 10.0):  # chi t = 6.7e-3 at the end, as in the paper's test
        out.append(
            {
                "name": f"stiff conduction kappa={kappa:g}",
                "scene": "conduction",
                **base,
                "kappa": kappa,
                "t_end": 0.01 / kappa,
                "out_every": 0.0025 / kappa,
            }
        )
    for alpha in (0.0, 0.1, 1.0, 3.0):
        out.append({"name": f"alpha={alpha:g}", "scene": "spinodal", **base, "alpha": alpha})
    out.append(
        {
            "name": "forced dt = 0.05 (fixed_dt)",
            "scene": "spinodal",
            **base,
            "fixed_dt": True,
            "dt_max": 0.05,
        }
    )
    for dtype in ("float32", "float64"):
        out.append(
            {
                "name": f"no thermostat, {dtype}",
                "scene": "spinodal",
                **base,
                "thermostat": False,
                "dtype": dtype,
                "t_end": 2.0,
            }
        )
    for c in out:
        if c["scene"] == "spinodal":
            c.setdefault("t_end", 1.0)
            c.setdefault("out_every", 0.1)
    return out


def run_case(case: dict, where: Path) -> dict:
    sets = []
    for k, v in case.items():
        if k not in ("name", "scene"):
            sets += ["--set", f"{k}={str(v).lower() if isinstance(v, bool) else v}"]
    cmd = [sys.executable, "-m", "jaxsph", "run", case["scene"], *sets, "--out", str(where)]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    row = {"name": case["name"], "exit": done.returncode, "wall_s": time.perf_counter() - t0}
    err = [line for line in done.stderr.splitlines() if line.startswith("jaxsph:")]
    row["message"] = err[-1] if done.returncode else ""
    row["outcome"] = {0: "completed", 1: "stopped", 2: "refused"}.get(done.returncode, "crashed")
    if row["outcome"] == "crashed":
        row["message"] = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
    row.update(_figures(case, where))
    return row


def _figures(case: dict, where: Path) -> dict:
    from jaxsph import list_snapshots, read_series, read_snapshot
    from jaxsph.analysis import binned_profile, conduction_profile

    out = {}
    try:
        s = read_series(where / "series.csv")
    except Exception:  # noqa: BLE001 - no series: nothing ran
        return out
    t, E = np.asarray(s["time"]), np.asarray(s["E_tot"])
    out["t_reached"], out["steps"] = float(t[-1]), int(s["step"][-1])
    out["dt_min"] = float(np.min(s["dt"]))
    snaps = list_snapshots(where)
    last = read_snapshot(snaps[-1])
    out["rho_max_b"] = float(np.max(last.rho) * B)
    out["T_min"] = float(np.min(last.T))
    if case["scene"] == "conduction":
        out["sum_mu_rel_change"] = float(abs(s["E_int"][-1] / s["E_int"][0] - 1.0))
        x, T, _ = binned_profile(last.pos[:, 0], last.T, n_bins=25)
        chi = case["kappa"] / 1.5
        offset = float(np.mean(last.T) - 0.9)  # the SPH density bias (paper Sec. III A)
        out["profile_mae"] = float(
            np.mean(np.abs(T - offset - conduction_profile(x, t[-1], chi=chi)))
        )
    elif not case.get("thermostat", True):
        out["energy_drift_rel"] = float(abs(E[-1] / E[0] - 1.0))
    return out


def _md(rows) -> str:
    keys = ("t_reached", "steps", "dt_min", "rho_max_b", "T_min")
    extra = ("sum_mu_rel_change", "profile_mae", "energy_drift_rel")
    lines = [
        "| case | outcome | t reached | steps | min dt | max rho b | min T | figure | message |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        fig = "; ".join(f"{k} {r[k]:.2g}" for k in extra if k in r)
        vals = [f"{r[k]:.4g}" if isinstance(r.get(k), float) else str(r.get(k, "")) for k in keys]
        lines.append(
            f"| {r['name']} | {r['outcome']} | {' | '.join(vals)} | {fig} | {r['message']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--only", nargs="*", default=None, help="substrings of case names")
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="stability_"))
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for i, case in enumerate(cases(args.n)):
        if args.only and not any(s in case["name"] for s in args.only):
            continue
        row = run_case(case, out / f"case_{i:02d}")
        rows.append(row)
        print(f"{row['name']:>32}: {row['outcome']} ({row['wall_s']:.0f} s) {row['message']}")
    (out / "stability.json").write_text(json.dumps(rows, indent=2))
    (out / "stability.md").write_text(_md(rows))
    print(_md(rows))
    print(f"wrote {out / 'stability.md'}")


if __name__ == "__main__":
    main()
