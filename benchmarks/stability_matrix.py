"""Stability matrix: stiff and extreme cases run as a user would, each ending in a row.

    python benchmarks/stability_matrix.py [--out DIR] [--n 400] [--only NAME ...] [--jobs 2]

Every case is ``jaxsph run SCENE --set ...`` in its own process (2D, small N), so a stop shows
the exact one-line message and exit code a user gets. A row says what happened (completed /
stopped / crashed), the figure that shows it (energy drift, conservation of Σ m u, the profile
error, the largest density, the first bad step) and the message. Writes ``stability.md`` and
``stability.json`` into DIR. Nothing is asserted: this is a report (the fast checks of the same
behaviour live in the test suite). ``--jobs`` cases run at once (default 2, one per core of a
2-core machine; the rows' wall times then include that sharing).

Cases: deep and near-critical quenches, stiff conduction, α, forced Δt, float32
against float64, colliding liquid slabs towards ρ = 1/b (2D and 3D), a 3D deep quench, and 2D
particle counts 10^4, 10^5 and 10^6 (a few steps each; ``--big-n`` to change: 10^5 peaks at
8.9 GB; 10^6 would need about 70 GB and the memory guard, :mod:`jaxsph.engine.memory`, refuses it in
one line on a 24 GB machine).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

B = 0.5  # van der Waals b: rho < 1/b


def cases(n: int, big_n=(10_000, 100_000, 1_000_000)) -> list[dict]:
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
    for dt in (0.05, 0.01):  # the first is 2.5x the start's Courant step; the second later
        out.append(
            {
                "name": f"forced dt = {dt:g} (fixed_dt)",
                "scene": "spinodal",
                **base,
                "fixed_dt": True,
                "dt_max": dt,
            }
        )
    for v in (1.0, 3.0, 10.0, 30.0, 100.0):  # the liquid's sound speed is about 1.6
        out.append(
            {
                "name": f"colliding slabs v={v:g}",
                "scene": "collision",
                **base,
                "n": 2 * n,
                "v_impact": v,
                "t_end": min(0.3, 1.5 / v),
                "out_every": min(0.01, 0.05 / v),
            }
        )
    out.append(
        {
            "name": "3D colliding slabs v=3",
            "scene": "collision",
            "dim": 3,
            "n": 3000,
            "n_ngb": 40,
            "v_impact": 3.0,
            "t_end": 0.1,
            "out_every": 0.01,
        }
    )
    out.append(
        {
            "name": "3D deep quench T0=0.5",
            "scene": "spinodal",
            "dim": 3,
            "n": 2000,
            "n_ngb": 40,
            "T0": 0.5,
            "dt_max": 1e-3,
            "t_end": 0.5,
            "out_every": 0.05,
        }
    )
    for size in big_n:  # lattice starts (no glass to relax), a few steps each
        out.append(
            {
                "name": f"N = {size} (2D slabs)",
                "scene": "collision",
                "dim": 2,
                "n": size,
                "n_ngb": 20,
                "dtype": "float32",
                "t_end": 5e-3,
                "out_every": 5e-3,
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
    rss = where.parent / f"{where.name}.rss"
    if shutil.which("time") or Path("/usr/bin/time").exists():  # GNU time: peak RSS in KiB
        cmd = ["/usr/bin/time", "-f", "%M", "-o", str(rss), *cmd]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    row = {"name": case["name"], "exit": done.returncode, "wall_s": time.perf_counter() - t0}
    if rss.exists() and rss.read_text().strip().splitlines():
        row["peak_rss_mb"] = int(rss.read_text().split()[-1]) / 1024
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
    out["rho_max_b"] = float(np.max(s["rho_max"]) * B)  # over the whole run
    out["T_min"] = float(np.min(last.T))
    if case["scene"] == "conduction":
        out["sum_mu_rel_change"] = float(abs(s["E_int"][-1] / s["E_int"][0] - 1.0))
        x, T, _ = binned_profile(last.pos[:, 0], last.T, n_bins=25)
        chi = case["kappa"] / 1.5
        offset = float(np.mean(last.T) - 0.9)  # the SPH density bias (paper Sec. III A)
        out["profile_mae"] = float(
            np.mean(np.abs(T - offset - conduction_profile(x, t[-1], chi=chi)))
        )
    elif not case.get("thermostat", case["scene"] == "spinodal"):
        out["energy_drift_rel"] = float(abs(E[-1] / E[0] - 1.0))
    if case["scene"] == "spinodal":
        out["rho_liq"], out["rho_vap"] = float(s["rho_med_liq"][-1]), float(s["rho_med_vap"][-1])
    return out


def _md(rows) -> str:
    keys = ("t_reached", "steps", "dt_min", "rho_max_b", "T_min", "wall_s", "peak_rss_mb")
    extra = ("sum_mu_rel_change", "profile_mae", "energy_drift_rel", "rho_liq", "rho_vap")
    lines = [
        "| case | outcome | t reached | steps | min dt | max rho b | min T | wall s | peak RSS MB "
        "| figure | message |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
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
    ap.add_argument("--big-n", type=int, nargs="*", default=[10_000, 100_000, 1_000_000])
    ap.add_argument("--jobs", type=int, default=2, help="cases run at once")
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="stability_"))
    out.mkdir(parents=True, exist_ok=True)
    todo = [
        (i, case)
        for i, case in enumerate(cases(args.n, tuple(args.big_n)))
        if not args.only or any(s in case["name"] for s in args.only)
    ]
    # the largest cases first, so that the small ones fill the other core meanwhile
    todo.sort(key=lambda ic: -ic[1].get("n", 0) * (8 if ic[1].get("dim") == 3 else 1))
    started = time.perf_counter()

    def one(item):
        i, case = item
        row = run_case(case, out / f"case_{i:02d}")
        print(f"{row['name']:>32}: {row['outcome']} ({row['wall_s']:.0f} s) {row['message']}")
        return i, row

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = [row for _, row in sorted(pool.map(one, todo), key=lambda ir: ir[0])]
    print(f"matrix wall time {time.perf_counter() - started:.0f} s ({args.jobs} at once)")
    (out / "stability.json").write_text(json.dumps(rows, indent=2))
    (out / "stability.md").write_text(_md(rows))
    print(_md(rows))
    print(f"wrote {out / 'stability.md'}")


if __name__ == "__main__":
    main()
