"""Momentum and energy equations with grad-h terms (paper Eqs. 6 and 8; docs/equations.md §4).

    dv_i/dt = -sum_j m_j [A_i grad_i W_ij(h_i) + A_j grad_i W_ij(h_j)],  A = f P / rho^2
    du_i/dt =  A_i sum_j m_j v_ij . grad_i W_ij(h_i)

with grad_i W_ij(h) = F(r, h) r_ij (see :func:`jaxsph.physics.kernel.f_grad`).
"""

from __future__ import annotations

import jax.numpy as jnp


def pressure_factor(f, P, rho):
    """A_i = f_i P_i / rho_i^2."""
    return f * P / (rho * rho)


def pair_coefficient(A_i, A_j, F_i, F_j):
    """c_ij with dv_i/dt = -sum_j m_j c_ij r_ij (Eq. 6): c_ij = A_i F(h_i) + A_j F(h_j)."""
    return A_i[:, None] * F_i + A_j * F_j


def velocity_flux(mj, F_i, vdotr):
    """sum_j m_j v_ij . grad_i W_ij(h_i); du_i/dt = A_i times this (Eq. 8), d rho_i/dt = f_i
    times this."""
    return jnp.sum(mj * F_i * vdotr, axis=1)
