"""One pass over the neighbour pairs that assembles the enabled terms.

Pair geometry (separations, kernel gradients) is computed once and shared by the pressure
(:mod:`jaxsph.physics.hydro`), viscous (:mod:`jaxsph.physics.viscosity`) and conduction
(:mod:`jaxsph.physics.conduction`) terms; only the terms the configuration enables are traced.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsph.neighbours.pairs import PairList, map_blocks, pair_separations, row_values
from jaxsph.physics import conduction, hydro, kernel, viscosity


class Rates(NamedTuple):
    """Time derivatives: acc [N, d], dudt [N] (hydro + viscous), dudt_cond [N], vsig [N],
    drho_dt [N] = f_i sum_j m_j v_ij . grad_i W_ij(h_i)."""

    acc: jnp.ndarray
    dudt: jnp.ndarray
    dudt_cond: jnp.ndarray
    vsig: jnp.ndarray
    drho_dt: jnp.ndarray


class PairGeometry(NamedTuple):
    """Shared pair quantities: separations, 1/r (0 for padding), m_j, F(r, h_i), F(r, h_j),
    r (0 for padding)."""

    dxs: list
    inv_r: jnp.ndarray
    mj: jnp.ndarray
    F_i: jnp.ndarray
    F_j: jnp.ndarray
    r: jnp.ndarray

    @property
    def fbar(self):
        """F of the symmetrised kernel gradient grad_i W_bar = F_bar r_ij."""
        return 0.5 * (self.F_i + self.F_j)


def pair_geometry(pos, mass, h, idx, mask, box, rows=None) -> PairGeometry:
    """Separations and kernel-gradient factors F(r, h_i), F(r, h_j) for the listed pairs
    (``rows``: the particles of the rows of ``idx``, None for all in order)."""
    dim = pos.shape[1]
    dxs, r2 = pair_separations(pos, idx, box, rows)
    ok = mask & (r2 > 0)
    inv_r = jnp.where(ok, jax.lax.rsqrt(jnp.where(ok, r2, 1.0)), 0.0)
    r = r2 * inv_r
    inv_h = 1.0 / h
    mj = jnp.where(mask, mass[idx], 0.0)
    F_i = jnp.where(mask, kernel.f_grad_inv(r, row_values(inv_h, rows)[:, None], dim), 0.0)
    F_j = jnp.where(mask, kernel.f_grad_inv(r, inv_h[idx], dim), 0.0)
    return PairGeometry(dxs, inv_r, mj, F_i, F_j, r)


@jax.jit
def conduction_pass(geo: PairGeometry, T, rho, idx, kappa, rows=None):
    """(du/dt)^cond of paper Eq. 9 on the given pair geometry, for the rows of ``idx``."""
    kij = conduction.pair_conductivity(kappa, idx, rows)
    inv_rho = 1.0 / rho
    T_i, inv_rho_i = row_values(T, rows), row_values(inv_rho, rows)
    return conduction.conduction_rate(kij, T_i, T[idx], inv_rho_i, inv_rho[idx], geo.mj, geo.fbar)


@functools.partial(jax.jit, static_argnames=("use_viscosity", "use_conduction"))
def hydro_pass(
    pos,
    vel,
    mass,
    h,
    rho,
    f,
    T,
    P,
    c,
    idx,
    mask,
    box,
    params,
    *,
    use_viscosity: bool,
    use_conduction: bool,
    rows=None,
    cohesion_zeta=None,
) -> Rates:
    """Accelerations and energy rates of Eqs. 6, 8 (+ Eq. 10, + Eq. 9 when enabled) for the
    rows of ``idx`` (``rows``: their particles, None for all particles in order).

    ``cohesion_zeta``: None, or zeta [N] of the cohesion option (:mod:`jaxsph.physics.cohesion`; P
    is then the thermal pressure): A_i becomes f_i P_i / rho_i^2 - a zeta_i. The option's
    explicit long-range terms are summed over the long list by
    :func:`jaxsph.physics.cohesion.cohesive_density` and added with
    :func:`jaxsph.physics.cohesion.add_long_range`.

    The pressure and viscous pair coefficients are added before the reductions, so each
    acceleration component is one sum over the pairs.
    """
    geo = pair_geometry(pos, mass, h, idx, mask, box, rows)
    own = functools.partial(row_values, rows=rows)
    vdotr = sum(
        (own(vel[:, k])[:, None] - vel[:, k][idx]) * geo.dxs[k] for k in range(pos.shape[1])
    )
    A = hydro.pressure_factor(f, P, rho)
    if cohesion_zeta is not None:
        A = A - params.a * cohesion_zeta
    coef = hydro.pair_coefficient(own(A), A[idx], geo.F_i, geo.F_j)
    flux = hydro.velocity_flux(geo.mj, geo.F_i, vdotr)
    dudt = own(A) * flux

    w = viscosity.approach_speed(vdotr, geo.inv_r)
    c_i = own(c)
    vsig_ij = viscosity.signal_velocity(c_i[:, None], c[idx], w)
    interacting = (geo.F_i < 0) | (geo.F_j < 0)  # r < max(h_i, h_j)
    vsig = jnp.maximum(jnp.max(jnp.where(interacting, vsig_ij, 0.0), axis=1), 2.0 * c_i)

    if use_viscosity:
        pi = viscosity.viscous_pi(params.alpha, vsig_ij, w, own(rho)[:, None], rho[idx])
        coef_v = viscosity.pair_coefficient(pi, geo.fbar)
        dudt = dudt + viscosity.heating(geo.mj, coef_v, vdotr)
        coef = coef + coef_v

    mc = geo.mj * coef
    acc = jnp.stack([-jnp.sum(mc * d, axis=1) for d in geo.dxs], axis=1)
    if use_conduction:
        dudt_cond = conduction_pass(geo, T, rho, idx, params.kappa, rows)
    else:
        dudt_cond = jnp.zeros_like(dudt)
    return Rates(acc, dudt, dudt_cond, vsig, own(f) * flux)


def all_rates(pairs: PairList, pos, vel, mass, h, rho, f, T, P, c, box, params, **terms) -> Rates:
    """:func:`hydro_pass` over every row block of ``pairs``, in particle order (``terms``:
    ``use_viscosity``, ``use_conduction``, optionally ``cohesion_zeta``)."""

    def block(b):
        return hydro_pass(
            pos, vel, mass, h, rho, f, T, P, c, b.idx, b.mask, box, params, **terms, rows=b.rows
        )

    return map_blocks(block, pairs)


def all_conduction(pairs: PairList, pos, mass, h, T, rho, box, kappa):
    """:func:`conduction_pass` (with its pair geometry) over every row block of ``pairs``."""

    def block(b):
        geo = pair_geometry(pos, mass, h, b.idx, b.mask, box, b.rows)
        return conduction_pass(geo, T, rho, b.idx, kappa, b.rows)

    return map_blocks(block, pairs)
