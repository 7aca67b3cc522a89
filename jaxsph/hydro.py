"""Momentum and energy equations with grad-h terms (paper Eqs. 6 and 8; sheet §4).

    dv_i/dt = -sum_j m_j [A_i grad_i W_ij(h_i) + A_j grad_i W_ij(h_j)],  A = f P / rho^2
    du_i/dt =  A_i sum_j m_j v_ij . grad_i W_ij(h_i)

with grad_i W_ij(h) = F(r, h) r_ij (see :func:`jaxsph.kernel.f_grad`).
"""

from __future__ import annotations

import jax.numpy as jnp


def pressure_factor(f, P, rho):
    """A_i = f_i P_i / rho_i^2."""
    return f * P / (rho * rho)


def pressure_terms(A_i, A_j, mj, F_i, F_j, dxs, vdotr):
    """(acceleration components, du/dt, sum_j m_j v_ij . grad_i W_ij(h_i)) of the pressure terms.

    The last sum times f_i is the grad-h continuity rate d rho_i / dt.
    """
    coef = mj * (A_i[:, None] * F_i + A_j * F_j)
    acc = [-jnp.sum(coef * d, axis=1) for d in dxs]
    flux = jnp.sum(mj * F_i * vdotr, axis=1)
    return acc, A_i * flux, flux
