"""Characteristic lengths xi_l, xi_v of the phase pattern (paper Eq. 16, docs/equations.md §9).

    xi_l = (1/N_l) sum_{i in liquid} min_{j in vapour} |r_i - r_j|     (periodic minimum image)
    xi_v = (1/N_v) sum_{i in vapour} min_{j in liquid} |r_i - r_j|

Nearest other-phase neighbours come from a periodic scipy cKDTree, so the cost is O(N log N).
Empty sets (docs/equations.md §9, a choice): xi = L when the *other* phase is empty (the paper's
"xi_v = 1 at the initial state"), and NaN when the phase itself is empty (a mean over no particles).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["characteristic_lengths", "length_shift", "nearest_other_phase_distance"]


def _as_points(pos):
    """Positions as a float64 [N, d] array (a 1D [N] array becomes [N, 1])."""
    pos = np.asarray(pos, dtype=np.float64)
    return pos[:, None] if pos.ndim == 1 else pos


def _wrap(pos, box):
    """Wrap into [0, box); np.mod can round up to box itself, which cKDTree rejects."""
    w = np.mod(pos, box)
    return np.where(w >= box, w - box, w)


def nearest_other_phase_distance(pos, liquid, box):
    """Per-particle periodic distance to the nearest particle of the other phase.

    **Arguments:** pos [N, d] (or [N]); liquid boolean [N]; box side L, scalar or per-dim.
    **Returns:** [N] distances; inf where the other phase is empty.
    """
    pos = _as_points(pos)
    box = np.broadcast_to(np.asarray(box, dtype=np.float64), (pos.shape[1],))
    pos = _wrap(pos, box)
    liquid = np.asarray(liquid, dtype=bool)
    dist = np.full(pos.shape[0], np.inf)
    for own in (liquid, ~liquid):
        other = ~own
        if np.any(own) and np.any(other):
            dist[own] = cKDTree(pos[other], boxsize=box).query(pos[own], k=1)[0]
    return dist


def characteristic_lengths(pos, rho, box, rho_t=2.0 / 3.0):
    """(xi_l, xi_v) of paper Eq. 16 (docs/equations.md §9), liquid where rho > rho_t.

    **Arguments:** pos [N, d] with d = 1, 2, 3 (a 2D run stored as [N, 3] with z = 0 also works);
    rho [N]; box side L (scalar or per-dim); rho_t the phase threshold.
    **Returns:** floats (xi_l, xi_v); xi = L (the largest side) when the other phase is empty,
    NaN when the phase itself is empty.
    """
    liquid = np.asarray(rho, dtype=np.float64) > rho_t
    dist = nearest_other_phase_distance(pos, liquid, box)
    L = float(np.max(box))
    out = []
    for own in (liquid, ~liquid):
        if not np.any(own):
            out.append(np.nan)
        elif np.all(own):
            out.append(L)
        else:
            out.append(float(np.mean(dist[own])))
    return out[0], out[1]


def length_shift(T0, T_c=32.0 / 27.0, width=0.1):
    """Plot shift E_T = exp[(T_c - T0)/0.1] applied to xi in Figs. 9 and 11
    (docs/equations.md §9)."""
    return np.exp((T_c - np.asarray(T0, dtype=np.float64)) / width)
