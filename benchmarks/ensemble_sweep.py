"""The quench sweep as one batched call against the members one after another.

    python benchmarks/ensemble_sweep.py [--n 1000] [--t-end 1.0] [--dtype float32] [--out DIR]

Runs ``jaxsph run quench-sweep`` (2D, the paper's ten T0) twice into DIR: ``sequential/``
(batched=false) and ``batched/`` (batched=true, one compiled vmap per chunk), in this one
command so that both see the same machine. Prints both wall times, their ratio, and the largest
difference of the final member states (the batched members must equal the single runs to
rounding; chaos amplifies rounding only after demixing starts). Writes ``ensemble_sweep.json``.
Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--n-ngb", type=float, default=20.0)
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float64")
    ap.add_argument("--T0s", default="0.6,0.7,0.75,0.8,0.85,0.9,0.95,1.0,1.05,1.1")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from jaxsph import read_snapshot, run_scene, scene_parameters
    from jaxsph.io import list_snapshots

    out = args.out or Path(tempfile.mkdtemp(prefix="ensemble_sweep_"))
    common = dict(
        dim=2,
        n=args.n,
        n_ngb=args.n_ngb,
        t_end=args.t_end,
        out_every=args.t_end / 4,
        T0s=args.T0s,
        dtype=args.dtype,
    )
    walls, dirs = {}, {}
    for mode in ("sequential", "batched"):
        where = out / mode
        shutil.rmtree(where, ignore_errors=True)
        params = scene_parameters("quench-sweep", **common, batched=mode == "batched")
        t0 = time.perf_counter()
        results = run_scene("quench-sweep", params, where)
        walls[mode] = time.perf_counter() - t0
        dirs[mode] = [r.outdir for r in results]
        print(f"{mode:>10}: {walls[mode]:8.1f} s for {len(results)} members")
    diffs = []
    for a, b in zip(dirs["sequential"], dirs["batched"], strict=True):
        sa, sb = read_snapshot(list_snapshots(a)[-1]), read_snapshot(list_snapshots(b)[-1])
        diffs.append(float(np.max(np.abs(sa.rho - sb.rho))))
    ratio = walls["sequential"] / walls["batched"]
    print(f"sequential / batched = {ratio:.2f}; max |rho_seq - rho_batched| per member:")
    print("  " + ", ".join(f"{d:.1e}" for d in diffs))
    result = {"args": {k: str(v) for k, v in vars(args).items()}, "wall_s": walls}
    result.update({"ratio": ratio, "max_rho_diff": diffs, "backend": jax.default_backend()})
    (out / "ensemble_sweep.json").write_text(json.dumps(result, indent=2))
    print(f"wrote {out / 'ensemble_sweep.json'}")


if __name__ == "__main__":
    main()
