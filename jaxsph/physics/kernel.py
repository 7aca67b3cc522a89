"""Wendland C4 kernel in 1D, 2D and 3D (docs/equations.md §1, paper Eq. 1).

``h`` is the compact support radius (Gadget / Dehnen & Aly convention): W = 0 for r >= h.

    W(r, h) = sigma_d h^-d w(q),   q = r / h

Gradients are written with ``w'(q)/q`` so that no 1/r appears (safe at r = 0 and under
autodiff): grad_i W(r_ij, h) = sigma_d h^-(d+2) [w'(q)/q] r_ij.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

#: Normalisation sigma_d of the Wendland C4 kernel for d = 1, 2, 3.
SIGMA = {1: 3.0 / 2.0, 2: 9.0 / math.pi, 3: 495.0 / (32.0 * math.pi)}


def _w(q, dim: int):
    """Shape function w(q), zero for q >= 1."""
    s = jnp.clip(1.0 - q, 0.0, None)
    if dim == 1:
        return s**5 * (1.0 + 5.0 * q + 8.0 * q * q)
    return s**6 * (1.0 + 6.0 * q + (35.0 / 3.0) * q * q)


def _dw_over_q(q, dim: int):
    """w'(q)/q, finite at q = 0, zero for q >= 1."""
    s = jnp.clip(1.0 - q, 0.0, None)
    if dim == 1:
        return -14.0 * s**4 * (1.0 + 4.0 * q)
    return -(56.0 / 3.0) * s**5 * (1.0 + 5.0 * q)


def w(r, h, dim: int):
    """Kernel value W(r, h) (docs/equations.md §1)."""
    q = r / h
    return SIGMA[dim] * _w(q, dim) / h**dim


def w_self(h, dim: int):
    """Self value W(0, h) = sigma_d / h^d."""
    return SIGMA[dim] / h**dim


def f_grad(r, h, dim: int):
    """Scalar F with grad_i W(r_ij, h) = F * r_ij, i.e. F = W'(r)/r (F <= 0)."""
    q = r / h
    return SIGMA[dim] * _dw_over_q(q, dim) / h ** (dim + 2)


def f_grad_inv(r, inv_h, dim: int):
    """:func:`f_grad` from 1/h (no division per pair); zero for r >= h."""
    q = r * inv_h
    ih2 = inv_h * inv_h
    norm = SIGMA[dim] * ih2 * ih2 * (inv_h if dim == 3 else (1.0 if dim == 2 else 1.0 / inv_h))
    return norm * _dw_over_q(q, dim)


def dw_dr(r, h, dim: int):
    """Radial derivative dW/dr (<= 0)."""
    return r * f_grad(r, h, dim)


def dw_dh(r, h, dim: int):
    """Smoothing-length derivative dW/dh = -sigma_d h^-(d+1) [d w(q) + q w'(q)]
    (docs/equations.md §1)."""
    q = r / h
    return -SIGMA[dim] * (dim * _w(q, dim) + q * q * _dw_over_q(q, dim)) / h ** (dim + 1)


def w_and_dw_dh(r, h, dim: int):
    """(W, dW/dh) sharing one evaluation of the powers of (1 - q): the density pass."""
    q = r / h
    s = jnp.clip(1.0 - q, 0.0, None)
    if dim == 1:
        s4 = (s * s) * (s * s)
        shape = s4 * s * (1.0 + 5.0 * q + 8.0 * q * q)
        dq = -14.0 * s4 * (1.0 + 4.0 * q)
    else:
        s5 = (s * s) * (s * s) * s
        shape = s5 * s * (1.0 + 6.0 * q + (35.0 / 3.0) * q * q)
        dq = -(56.0 / 3.0) * s5 * (1.0 + 5.0 * q)
    norm = SIGMA[dim] / h**dim
    return norm * shape, -norm / h * (dim * shape + q * q * dq)


def volume_factor(dim: int) -> float:
    """Volume of the unit d-ball: 2, pi, 4 pi / 3 (used by the fixed-kernel-mass condition)."""
    return {1: 2.0, 2: math.pi, 3: 4.0 * math.pi / 3.0}[dim]


def nominal_h(rho, mass, n_ngb, dim):
    """The support radius h holding ``n_ngb`` neighbours at density ``rho``: the
    fixed-kernel-mass condition V_d h^d rho = n_ngb m (docs/equations.md §3). Plain
    arithmetic, so floats, numpy and JAX arrays all work; ``nominal_h(n / L^d, 1, n_ngb, d)``
    is the h of ``n`` particles filling a box of side L."""
    return (n_ngb * mass / (volume_factor(dim) * rho)) ** (1.0 / dim)
