"""Artificial viscosity in the Gadget-2 signal-velocity form (paper Eq. 10; docs/equations.md §4).

    w_ij = v_ij . r_ij / |r_ij|  if approaching, else 0
    v_sig = c_i + c_j - 3 w_ij
    Pi_ij = -(alpha / 2) v_sig w_ij / rho_bar_ij          (>= 0)
    a_i   = -sum_j m_j Pi_ij grad_i W_bar_ij
    du_i  = 1/2 sum_j m_j Pi_ij v_ij . grad_i W_bar_ij    (>= 0)

No Balsara switch and no limiter (docs/equations.md §12, item 1).
"""

from __future__ import annotations

import jax.numpy as jnp


def approach_speed(vdotr, inv_r):
    """w_ij <= 0: radial relative speed of approaching pairs, 0 for receding ones."""
    return jnp.minimum(vdotr * inv_r, 0.0)


def signal_velocity(c_i, c_j, w):
    """v_ij^sig = c_i + c_j - 3 w_ij (Gadget-2, Springel 2005)."""
    return c_i + c_j - 3.0 * w


def viscous_pi(alpha, vsig, w, rho_i, rho_j):
    """Pi_ij = -(alpha/2) v_sig w / rho_bar (paper Eq. 10)."""
    return -0.5 * alpha * vsig * w / (0.5 * (rho_i + rho_j))


def pair_coefficient(pi, fbar):
    """c_ij of the viscous force, dv_i/dt = -sum_j m_j c_ij r_ij, c_ij = Pi_ij F_bar_ij."""
    return pi * fbar


def heating(mj, coef, vdotr):
    """(du_i/dt)^visc = 1/2 sum_j m_j Pi_ij v_ij . grad_i W_bar_ij (>= 0)."""
    return 0.5 * jnp.sum(mj * coef * vdotr, axis=1)
