"""Regular lattices (optionally jittered): quick, deterministic initial conditions."""

from __future__ import annotations

import numpy as np


def lattice(n_side: int, dim: int, box: float = 1.0, jitter: float = 0.0, seed: int = 0):
    """``n_side**dim`` points of a cubic lattice in [0, box)^dim, cell-centred.

    ``jitter`` is the standard deviation of a Gaussian displacement in units of the spacing.
    """
    g = (np.arange(n_side) + 0.5) * (box / n_side)
    grids = np.meshgrid(*([g] * dim), indexing="ij")
    pos = np.stack([x.ravel() for x in grids], axis=1)
    if jitter:
        rng = np.random.default_rng(seed)
        pos = pos + rng.normal(0.0, jitter * box / n_side, pos.shape)
    return np.mod(pos, box)
