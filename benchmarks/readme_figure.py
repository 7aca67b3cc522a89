"""The README's figure: the density field of one 2D run at four output times, side by side.

    jaxsph run --out runs/default
    python benchmarks/readme_figure.py runs/default docs/figures/spinodal_2d.png

Reads the run's snapshots with :func:`jaxsph.read_snapshot` (public names only) and writes one
small PNG (under 200 KB).
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxsph  # noqa: E402


def nearest(paths, times, wanted):
    """The snapshot paths whose times are closest to each of ``wanted``."""
    times = np.asarray(times)
    return [paths[int(np.argmin(np.abs(times - t)))] for t in wanted]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a 2D run directory")
    ap.add_argument("png", help="the figure to write")
    ap.add_argument("--times", type=float, nargs="+", default=[0.45, 0.6, 1.2, 3.0])
    args = ap.parse_args(argv)
    paths = jaxsph.list_snapshots(args.run)
    times = [jaxsph.read_snapshot(p).time for p in paths]
    shots = [jaxsph.read_snapshot(p) for p in nearest(paths, times, args.times)]
    fig, axes = plt.subplots(1, len(shots), figsize=(2.2 * len(shots) + 0.8, 2.3), dpi=90)
    for ax, snap in zip(axes, shots, strict=True):
        art = ax.scatter(
            snap.pos[:, 0], snap.pos[:, 1], c=snap.rho, s=2.0, cmap="viridis", vmin=0, vmax=1.6
        )
        ax.set(xlim=(0, snap.box), ylim=(0, snap.box), aspect="equal", xticks=[], yticks=[])
        ax.set_title(f"t = {snap.time:.2g}", fontsize=9)
    bar = fig.colorbar(art, ax=axes, shrink=0.85, pad=0.02)
    bar.set_label("ρ", fontsize=9)
    fig.savefig(args.png, bbox_inches="tight", pad_inches=0.05)
    print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
