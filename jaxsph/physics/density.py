"""Density summation, smoothing-length solve and grad-h factor (paper Eqs. 5, 7;
docs/equations.md §2–3).

rho_i = sum_j m_j W(r_ij, h_i)                           (Eq. 5, j = i included)
rho_i <- rho_i - eps(N_ngb) m_i W(0, h_i)                (Dehnen & Aly 2012, 3D only)
V_d h_i^d rho_i = N_ngb m_bar                            (fixed kernel mass)
f_i = [1 + h_i / (d rho_i) d rho_i / d h_i]^-1           (Eq. 7)

d rho_i / d h_i is that of the corrected rho (self term included, ``bias_dh_consistent``, the
default): the pressure force is then exactly -grad of sum m u along the isentropes
(tests/test_force_gradient.py). Gadget-4 leaves the self term's derivative out of f.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsph.core.batching import member_cond
from jaxsph.neighbours.pairs import PairList, map_blocks, pair_separations, row_values
from jaxsph.physics import kernel

#: Dehnen & Aly (2012) C4 bias fit eps(N) = EPS_100 (N/100)^-ALPHA (docs/equations.md §2, 3D only).
BIAS_EPS_100 = 0.01342
BIAS_ALPHA = 1.579


class DensityResult(NamedTuple):
    """Outcome of the h solve: h, corrected rho, grad-h factor f, relative residual."""

    h: jnp.ndarray
    rho: jnp.ndarray
    f: jnp.ndarray
    residual: jnp.ndarray


def bias_epsilon(n_ngb):
    """eps(N_ngb) of the Dehnen & Aly C4 correction (3.158e-3 at N_ngb = 250)."""
    return BIAS_EPS_100 * (n_ngb / 100.0) ** (-BIAS_ALPHA)


def summation(r2, mask, mass, idx, h, dim, rows=None):
    """Raw rho_i and d rho_i / d h_i at fixed h (self term included) for the rows of ``idx``
    (``rows``: their particles, None for all in order)."""
    r = jnp.where(mask, jnp.sqrt(jnp.where(mask, r2, 1.0)), 0.0)  # finite d/dr on padding
    hi, mi = row_values(h, rows), row_values(mass, rows)
    mj = jnp.where(mask, mass[idx], 0.0)
    w, dwdh = kernel.w_and_dw_dh(r, hi[:, None], dim)
    rho = mi * kernel.w_self(hi, dim) + jnp.sum(mj * w, axis=1)
    drho = mi * kernel.dw_dh(0.0, hi, dim) + jnp.sum(mj * dwdh, axis=1)
    return rho, drho


def _corrected(rho, drho, mass, h, dim, n_ngb, correct):
    """Corrected rho and its exact h-derivative (the self term adds d eps m W(0) / h)."""
    if not correct:
        return rho, drho, drho
    self_term = bias_epsilon(n_ngb) * mass * kernel.w_self(h, dim)
    return rho - self_term, drho + dim * self_term / h, drho


def grad_h_factor(rho, drho, h, dim):
    """f_i of paper Eq. 7 with the Gadget-4 guard (f = 1 when the term is <= -0.9)."""
    term = h * drho / (dim * rho)
    return jnp.where(term > -0.9, 1.0 / (1.0 + term), 1.0)


def h_tolerance(cfg, dtype) -> float:
    """Convergence tolerance of the h solve: ``cfg.h_tol``, floored at 64 ulp of ``dtype``
    (float32 sums of ~100 kernel terms carry ~1e-6 relative roundoff)."""
    return max(float(cfg.h_tol), 64.0 * float(jnp.finfo(dtype).eps))


@functools.partial(
    jax.jit, static_argnames=("cfg", "iters", "extra_iters", "linearised", "batched")
)
def solve_h(
    pos,
    mass,
    h0,
    pairs: PairList,
    box,
    n_ngb,
    cfg,
    h_cap,
    iters,
    extra_iters,
    linearised=False,
    batched=False,
):
    """Solve the fixed-kernel-mass condition for every h by bounded Newton steps in log h.

    Full mode (``linearised=False``): ``iters`` Newton steps from ``h0``, then, if any particle
    is unconverged (relative residual > :func:`h_tolerance`), ``extra_iters`` more; a final
    summation gives rho and f at the returned h.

    Linearised mode (the time step, with ``h0`` from the continuity predictor): one summation
    at ``h0`` and one Newton step whose linearisation is taken as exact, rho = N m / (V h^d);
    this differs from the summation at the new h by O(g^2), g = ln(V h0^d rho / N m), so it is
    used only when every g^2 < h_tol, else the full mode runs. The reported residual is g^2.

    The pairs are summed block by block (``pairs``, a :class:`~jaxsph.neighbours.pairs.PairList`);
    the convergence decisions are global. Each Newton step is clipped to a factor 1.25 and h
    is capped at ``h_cap`` (the neighbour list's reach). ``batched``: under an ensemble
    ``vmap``, the extra and full solves run only for members that need them
    (:mod:`jaxsph.core.batching`). Returns a :class:`DensityResult`.
    """
    cond = member_cond if batched else jax.lax.cond
    dim = pos.shape[1]
    tol = h_tolerance(cfg, pos.dtype)
    sg = jax.lax.stop_gradient

    def evaluate_at(h, x, m, n):
        return density_sums(h, x, m, n, pairs, box, cfg)

    def target(m, n):
        return n * jnp.mean(m) / kernel.volume_factor(dim)

    def residual(h, rho):
        return h**dim * rho / target(mass, n_ngb) - 1.0

    def newton_from(h, rho, drho, m=mass, n=n_ngb):
        g = jnp.log(h**dim * rho / target(m, n))
        slope = dim + h * drho / rho
        slope = jnp.maximum(slope, 0.1 * dim)  # floor; the step is clipped below
        step = jnp.clip(-g / slope, -0.22314355, 0.22314355)  # |step| <= log 1.25
        return jnp.minimum(h * jnp.exp(step), h_cap), g

    def full(h):
        # The iterations carry no derivative (no residuals under reverse mode): the root's
        # derivative is given by the implicit function theorem (:func:`_at_root`).
        x, m, n = sg(pos), sg(mass), sg(n_ngb)

        def newton(_, hh):
            rho, drho, _ = evaluate_at(hh, x, m, n)
            return newton_from(hh, rho, drho, m, n)[0]

        h = jax.lax.fori_loop(0, iters, newton, sg(h))
        rho, exact, drho = evaluate_at(h, x, m, n)
        bad = jnp.any(jnp.abs(residual(h, rho)) > tol)

        def more(hh):
            hh = jax.lax.fori_loop(0, extra_iters, newton, hh)
            return (hh, *evaluate_at(hh, x, m, n))

        h, rho, exact, drho = cond(bad, more, lambda hh: (hh, rho, exact, drho), h)
        h, rho, exact, drho = _at_root((h, rho, exact, drho), pos, mass, n_ngb, pairs, box, cfg)
        f = grad_h_factor(rho, drho, h, dim)
        return DensityResult(h=h, rho=rho, f=f, residual=jnp.abs(residual(h, rho)))

    if not linearised:
        return full(h0)

    rho0, exact0, fdrho0 = evaluate_at(h0, pos, mass, n_ngb)
    h1, g = newton_from(h0, rho0, exact0)
    ok = jnp.all(g * g < tol) & jnp.all(h1 < h_cap)

    def fast(_):
        f = grad_h_factor(rho0, fdrho0, h0, dim)
        return DensityResult(h=h1, rho=target(mass, n_ngb) / h1**dim, f=f, residual=g * g)

    return cond(ok, fast, lambda _: full(h1), None)


def density_sums(h, pos, mass, n_ngb, pairs: PairList, box, cfg):
    """(rho, exact d rho/dh for Newton, d rho/dh for f: exact unless Gadget-4's is asked),
    summed block by block over ``pairs`` at smoothing lengths ``h``."""
    dim = pos.shape[1]

    def block(b):  # separations per piece of rows: no per-pair array of the whole block
        r2 = pair_separations(pos, b.idx, box, b.rows)[1]
        return summation(r2, b.mask, mass, b.idx, h, dim, b.rows)

    rho, drho = map_blocks(block, pairs)
    rho, exact, raw = _corrected(rho, drho, mass, h, dim, n_ngb, cfg.use_bias_correction)
    return rho, exact, (exact if cfg.bias_dh_consistent else raw)


@functools.partial(jax.custom_jvp, nondiff_argnums=(6,))
def _at_root(root, pos, mass, n_ngb, pairs, box, cfg):
    """``root`` = (h, rho, d rho/dh exact, d rho/dh for f) of the converged solve, unchanged.

    Its derivative is that of the exact root of g(h, x) = ln(V h^d rho(h, x) / N m) = 0
    (implicit function theorem, h_i depends only on its own condition):
    d ln h = -(dg/dx dx) / (dg/d ln h), and rho, d rho/dh follow by the chain rule. Nothing is
    computed for it unless the run is differentiated."""
    return root


@_at_root.defjvp
def _at_root_jvp(cfg, primals, tangents):
    (h, rho, exact, _), pos, mass, n_ngb, pairs, box = primals
    _, dpos, dmass, dn, _, _ = tangents
    dim = pos.shape[1]

    def at(hh, x, m, n):
        return density_sums(hh, x, m, n, pairs, box, cfg)

    out, tangent_of = jax.linearize(at, h, pos, mass, n_ngb)  # one summation, two tangents
    d_at_fixed_h = tangent_of(jnp.zeros_like(h), dpos, dmass, dn)
    # g = ln(V h^d rho / (n_ngb mean m)) at fixed h
    dg = d_at_fixed_h[0] / out[0] - dn / n_ngb - jnp.mean(dmass) / jnp.mean(mass)
    dh = -h * dg / (dim + h * exact / rho)
    dout = tangent_of(dh, dpos, dmass, dn)
    return (h, *out), (dh, *dout)
