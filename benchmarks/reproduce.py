"""Run the paper's experiments at a chosen scale and write a Markdown report.

    python benchmarks/reproduce.py --scale small --out DIR [--only NAME ...] [--fresh]
    python benchmarks/reproduce.py --scale small --out DIR --report-only

Scales: ``tiny`` (a smoke test of a few steps), ``small`` (2D; about 20 min on two CPU cores),
``large`` (the paper's 3D set-up, N = 1e5, N_ngb = 250, fixed dt = 1e-4; meant for a GPU).
Each experiment is a ``jaxsph run`` into DIR/<experiment>/ (snapshots, series.csv, checkpoint,
run.json; ``jaxsph analyze`` and ``jaxsph run --restart`` work on it); DIR/report.md and
DIR/figures/*.png compare them with the paper. Finished runs are read back and cut runs
continued unless ``--fresh``. See :mod:`jaxsph.reproduction`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", choices=["tiny", "small", "large"], default="small")
    ap.add_argument("--out", type=Path, required=True, help="output directory")
    ap.add_argument("--only", nargs="*", default=None, help="experiment names (see --list)")
    ap.add_argument("--list", action="store_true", help="list the experiments and exit")
    ap.add_argument("--fresh", action="store_true", help="rerun experiments already saved")
    ap.add_argument("--report-only", action="store_true", help="rebuild the report from DIR")
    ap.add_argument(
        "--budget-min",
        type=float,
        default=None,
        help="wall-clock budget: no new experiment starts after it, a running one stops",
    )
    ap.add_argument("--x64", action="store_true", help="enable float64 (the scales use float32)")
    args = ap.parse_args(argv)

    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    from jaxsph import reproduction as rp

    scale = rp.SCALES[args.scale]
    if args.list:
        for exp in rp.experiments(scale):
            print(f"{exp.name:24s} {exp.kind:10s} t_end = {exp.t_end:g}")
        return 0
    if args.report_only:
        records = rp.load_results(args.out)
        wall = rp.run_info(args.out).get("wall_s")
        if wall is None:  # no record of the whole: the sum of the runs' own wall times
            wall = sum(r.wall for r in records.values() if r.wall == r.wall)
        print(rp.write_report(records, args.out, scale, wall))
        return 0

    def log(msg: str) -> None:
        print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)

    log(f"scale {scale.name}: {scale.description}; jax {jax.__version__} on {jax.devices()[0]}")
    budget = None if args.budget_min is None else 60.0 * args.budget_min
    rp.run_all(
        args.scale, args.out, only=args.only, resume=not args.fresh, budget_s=budget, log=log
    )
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
