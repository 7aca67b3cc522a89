"""Thermal conduction (paper Eq. 9; docs/equations.md §5, Cleary & Monaghan 1999).

    du_i/dt = sum_j m_j (kappa_i + kappa_j) (T_i - T_j) / (rho_i rho_j)
                    * (r_ij . grad_i W_bar_ij) / r_ij^2

With grad_i W_bar = F_bar r_ij the geometric factor is simply F_bar <= 0, so heat flows from
hot to cold and the pair terms are antisymmetric: sum_i m_i du_i/dt = 0 exactly.
"""

from __future__ import annotations

import jax.numpy as jnp


def pair_conductivity(kappa, idx, rows=None):
    """kappa_i + kappa_j for scalar or per-particle kappa (scalar or [N_rows, K]);
    ``rows``: the particles of the rows of ``idx`` (None for all in order)."""
    kappa = jnp.asarray(kappa)
    if kappa.ndim == 0:
        return 2.0 * kappa
    return (kappa if rows is None else kappa[rows])[:, None] + kappa[idx]


def conduction_rate(kappa_ij, T_i, T_j, inv_rho_i, inv_rho_j, mj, fbar):
    """(du_i/dt)^cond of paper Eq. 9 (densities passed as 1/rho)."""
    pair = mj * kappa_ij * (T_i[:, None] - T_j) * inv_rho_j * fbar
    return inv_rho_i * jnp.sum(pair, axis=1)
