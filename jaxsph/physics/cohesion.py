"""Long-range cohesion (Nugent & Posch, PRE 62, 4968, 2000), in Lagrangian form.

``Config.cohesion_range`` = λ > 1 splits the van der Waals EOS (paper Eqs. 11, 12) into a
repulsive (thermal) part taken from the usual density rho_i (support h_i, Eqs. 5, 7) and a
cohesive part taken from a density smoothed over the longer support H_i = λ h_i:

    rho_bar_i = sum_j m_j W(r_ij, H_i)  [- eps(λ^d N_ngb) m_i W(0, H_i) with the 3D bias
                                           correction, its fit at the pass's neighbour number]
    u_i = k T_i - a rho_bar_i,    T_i = (u_i + a rho_bar_i) / k
    P_th,i = rho_i k T_i / (1 - b rho_i)          (drives the usual grad-h terms of Eqs. 6, 8)
    E = sum_i m_i (v_i^2 / 2 + u_i) = sum_i m_i (v_i^2 / 2 + u_th,i) - a sum_i m_i rho_bar_i

with u_th = k T evolving along its isentrope, du_th/dt = (P_th / rho^2) d rho/dt. λ = 1 is
the paper's model (then this module is never traced).

**Force.** H_i = λ h_i depends on the positions through the fixed-kernel-mass condition
V h_i^d rho_i = N_ngb m_bar (docs/equations.md §3): d ln h_i = -(f_i / (d rho_i)) sum_j m_j grad_i
W_ij(h_i) . (dx_i - dx_j), f_i of Eq. 7. So

    d rho_bar_i / dx_k = sum_j m_j grad_i W_ij(H_i) (δ_ik - δ_jk)
                         + zeta_i sum_j m_j grad_i W_ij(h_i) (δ_ik - δ_jk),
    zeta_i = λ (d rho_bar_i / d H_i) (-h_i f_i / (d rho_i))   (cf. Price & Monaghan 2007's
                                                                adaptive-softening term)

and m_k dv_k/dt = -dE_coh/dx_k = a sum_i m_i d rho_bar_i / dx_k gives, with grad_k W_kj = F r_kj
(:func:`jaxsph.physics.kernel.f_grad`),

    dv_k/dt |coh = a sum_j m_j [F(r, H_k) + F(r, H_j)] r_kj
                   - sum_j m_j [(-a zeta_k) F(r, h_k) + (-a zeta_j) F(r, h_j)] r_kj.

The second line has the form of the grad-h pressure term of Eq. 6: the engine adds -a zeta_i to
A_i = f_i P_th,i / rho_i^2 in the ordinary pair pass (:func:`jaxsph.physics.forces.hydro_pass`, on
the short list of support h), and the first line is the explicit H-term, summed in the same pass
over the long list as rho_bar (:func:`cohesive_density` with ``vel``).

**Energy.** d rho_bar_i/dt = sum_j m_j v_ij . grad_i W_ij(H_i) + zeta_i sum_j m_j v_ij .
grad_i W_ij(h_i), so

    du_i/dt = du_th,i/dt - a d rho_bar_i/dt
            = (A_i - a zeta_i) sum_j m_j v_ij . grad_i W_ij(h_i)
              - a sum_j m_j F(r, H_i) v_ij . r_ij                   (+ viscosity, conduction)

The same A_i - a zeta_i replaces A_i in the energy equation (Eq. 8), and the explicit term is
pairwise antisymmetric against the H-force above: sum m (v^2/2 + u) is conserved by the
continuous equations, and the force is exactly -grad E along the isentropes
(tests/test_force_gradient.py, tests/test_cohesion.py). With λ = 1 the split reproduces the
paper's equations: zeta = f - 1 and the two lines sum to the -a rho^2 part of Eq. 6.

**Reported pressure and signal speed.** ``State.P`` is the full vdW pressure with the cohesive
part from rho_bar, rho k T / (1 - b rho) - a rho_bar^2 (equal to Eq. 11 in a uniform fluid).
``State.c`` (viscosity, Eq. 10; Courant criterion, Eq. 13) is the thermal part's adiabatic
sound speed c_th = sqrt(2 k T) / (1 - b rho) (:func:`jaxsph.physics.eos.thermal_sound_speed`): an
upper bound of the vdW c (c_th^2 = c_s^2 + 2 a rho), so the Δt is never longer than with λ = 1, and
the stiffness a mode of wavelength ~h feels (the cohesive force is smoothed over H).

**Start.** ``setup`` knows only rho; :func:`jaxsph.engine.step.initial_rates` converts a state
without rho_bar at fixed T: u <- u + a (rho - rho_bar), so a run set up with ``T`` starts at
that T (a given ``u`` is read in the paper's convention u = k T - a rho).

**Lists.** A run with the option keeps two compact lists (:mod:`jaxsph.neighbours.lists`): the long
one reaching λ max(h_i, h_j) (``NeighbourSpec.reach``) for this module's single pass (rho_bar,
its H-derivative and the explicit H-terms together), and the short one of the paper's model for
the h solve and the hydro pass. Only the long pass pays the λ^d times as many pairs.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsph.neighbours.pairs import PairList, map_blocks, pair_separations, row_values
from jaxsph.physics import eos, kernel
from jaxsph.physics.density import _corrected, summation


class Cohesion(NamedTuple):
    """The long-range density rho_bar [N], the support H = λ h [N] it is summed with, zeta [N],
    the coefficient of its h-dependence, and (None unless asked for) the explicit H-terms of
    the acceleration [N, d] and du/dt [N] (module docstring)."""

    rho: jnp.ndarray
    H: jnp.ndarray
    zeta: jnp.ndarray
    acc: jnp.ndarray | None = None
    dudt: jnp.ndarray | None = None


def _block_sums(pos, vel, mass, H, b, box):
    """One block's raw sum_j m_j W(r_ij, H_i), its H_i-derivative and, with ``vel``,
    sum_j m_j [F(r, H_i) + F(r, H_j)] r_ij and sum_j m_j F(r, H_i) v_ij . r_ij."""
    dim = pos.shape[1]
    dxs, r2 = pair_separations(pos, b.idx, box, b.rows)
    raw, draw = summation(r2, b.mask, mass, b.idx, H, dim, b.rows)
    if vel is None:
        return raw, draw
    ok = b.mask & (r2 > 0)
    r = jnp.where(ok, jnp.sqrt(jnp.where(ok, r2, 1.0)), 0.0)
    inv_H = 1.0 / H
    F_i, F_j = cohesive_factors(r, b.mask, row_values(inv_H, b.rows)[:, None], inv_H[b.idx], dim)
    mj = jnp.where(b.mask, mass[b.idx], 0.0)
    mF = mj * (F_i + F_j)
    push = jnp.stack([jnp.sum(mF * d, axis=1) for d in dxs], axis=1)
    vdotr = sum(
        (row_values(vel[:, k], b.rows)[:, None] - vel[:, k][b.idx]) * dxs[k] for k in range(dim)
    )
    return raw, draw, push, jnp.sum(mj * F_i * vdotr, axis=1)


@jax.jit
def _cohesive_sums(pos, vel, mass, H, pairs: PairList, box):
    """:func:`_block_sums` over every block, in particle order (self included)."""
    return map_blocks(lambda b: _block_sums(pos, vel, mass, H, b, box), pairs)


def cohesive_density(
    pos, mass, h, rho, f, pairs: PairList, box, n_ngb, cfg, *, vel=None, a=None
) -> Cohesion:
    """rho_bar, H and zeta for smoothing lengths ``h`` with density ``rho`` and grad-h factor
    ``f`` (the h solve's; ``pairs`` must reach λ h: ``Neighbours.pairs``, see
    ``NeighbourSpec.reach``). With velocities ``vel`` and the vdW ``a`` the same pass also
    sums the explicit H-terms, ``acc`` = a sum_j m_j [F(r, H_i) + F(r, H_j)] r_ij and
    ``dudt`` = -a sum_j m_j F(r, H_i) v_ij . r_ij (module docstring; add them to the hydro
    pass's rates with :func:`add_long_range`).

    zeta_i = λ (d rho_bar_i/d H_i) (-h_i f_i / (d rho_i)), the h(x) dependence of H_i."""
    dim = pos.shape[1]
    lam = float(cfg.cohesion_range)
    H = lam * h
    sums = _cohesive_sums(pos, vel, mass, H, pairs, box)
    rho_bar, drho_dH, _ = _corrected(
        sums[0], sums[1], mass, H, dim, n_ngb * lam**dim, cfg.use_bias_correction
    )
    zeta = -lam * drho_dH * h * f / (dim * rho)
    if vel is None:
        return Cohesion(rho=rho_bar, H=H, zeta=zeta)
    return Cohesion(rho=rho_bar, H=H, zeta=zeta, acc=a * sums[2], dudt=-a * sums[3])


def add_long_range(rates, coh: Cohesion):
    """``rates`` (:class:`jaxsph.physics.forces.Rates` of the hydro pass with ``cohesion_zeta``)
    with the explicit H-terms of ``coh`` added: the full rates of the option."""
    return rates._replace(acc=rates.acc + coh.acc, dudt=rates.dudt + coh.dudt)


def cohesive_factors(r, mask, inv_H_i, inv_H_j, dim):
    """F(r, H_i), F(r, H_j) of the pairs (grad_i W_ij(H) = F r_ij; 0 for padding)."""
    F_i = jnp.where(mask, kernel.f_grad_inv(r, inv_H_i, dim), 0.0)
    F_j = jnp.where(mask, kernel.f_grad_inv(r, inv_H_j, dim), 0.0)
    return F_i, F_j


def force_eos(rho, T, params):
    """(P, c) the pair pass uses with the option: the thermal P_th and c_th (module docstring)."""
    P = eos.thermal_pressure(rho, T, params.b, params.k_B)
    return P, eos.thermal_sound_speed(rho, T, params.b, params.k_B)


def cohesive_eos(state, params):
    """T = (u + a rho_bar) / k, the reported P = P_th - a rho_bar^2 and c = c_th."""
    rho_bar = state.rho_coh
    T = eos.temperature(state.u, rho_bar, params.a, params.k_B)
    P_th, c = force_eos(state.rho, T, params)
    return state._replace(T=T, P=P_th - params.a * rho_bar * rho_bar, c=c)


def potential_energy(state, params):
    """E_coh = -a sum m rho_bar (the cohesive part of sum m u)."""
    return -params.a * jnp.sum(state.mass * state.rho_coh)
