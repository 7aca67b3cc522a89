"""Surface tension two ways: the pressure tensor of the SPH pair forces and Laplace's law.

**Pressure tensor (mechanical route).** The engine's momentum equation (paper Eq. 6 with the
grad-h terms, + the viscosity of Eq. 10, + the cohesion option's terms,
:mod:`jaxsph.physics.cohesion`) is a sum of central pair forces, m_i dv_i/dt = sum_j F_ij with

    F_ij = -m_i m_j c_ij r_ij,     c_ij = A_i F(r, h_i) + A_j F(r, h_j) + Pi_ij F_bar_ij
                                          [- a (F(r, H_i) + F(r, H_j)) on the long list],

A_i = f_i P_i / rho_i^2 (- a zeta_i with the option, P_i then the thermal part), r_ij = x_i - x_j
and grad_i W_ij(h) = F(r, h) r_ij (:func:`jaxsph.physics.kernel.f_grad`). c_ij = c_ji, so F_ji =
-F_ij. The box-averaged (Irving–Kirkwood) pressure tensor is

    Pi_ab V = sum_i m_i v_ia v_ib + 1/2 sum_i sum_j r_ij,a F_ij,b,

and :func:`particle_stress` returns each particle's share S_i = m_i v_i v_i - 1/2 m_i sum_j
m_j c_ij r_ij r_ij (sum_i S_i = Pi V). In a fluid at rest the trace is exact: with the grad-h
factor f_i of Eq. 7, f_i sum_j m_j r dW/dr(h_i) = -d rho_i, so tr(Pi) / d =
sum_i (m_i / rho_i) P_i / V, the volume-weighted EOS pressure (Eq. 11); with the cohesion
option the same identity with zeta gives P_th,i - a rho_i rho_bar_i in place of P_i.

For a flat slab normal to ``axis`` (two interfaces in the periodic box) the Kirkwood–Buff form
is sigma = (L / 2) [Pi_NN - mean(Pi_TT)] (:func:`mechanical_tension`); :func:`stress_profile`
gives P_N(x) and P_T(x), whose difference integrates to the same 2 sigma.

**Laplace route.** A droplet of radius R in its vapour: P_in - P_out = sigma / R (2D) or
2 sigma / R (3D). :func:`laplace_pressure` measures the bulk pressures inside and outside,
away from the interface, with the engine's pressure (Eq. 11, the cohesive part from rho_bar
where the option is on, as :func:`jaxsph.analysis.phases.bulk_phases` does), and the
equimolar radius; :func:`laplace_fit` fits sigma over several R.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.neighbours.pairs import map_blocks, pair_separations, row_values
from jaxsph.physics import cohesion, eos, hydro, viscosity
from jaxsph.physics.forces import pair_geometry
from jaxsph.physics.kernel import volume_factor

__all__ = [
    "LaplaceFit",
    "droplet_centre",
    "equimolar_radius",
    "laplace_fit",
    "laplace_pressure",
    "mechanical_tension",
    "mode_amplitude",
    "neck_radius",
    "oscillation_fit",
    "particle_stress",
    "pressure_tensor",
    "rayleigh_lamb_omega",
    "stress_profile",
]


def _outer(dxs, coef):
    """[N_b, d, d]: sum_j coef_ij r_ij,a r_ij,b."""
    d = len(dxs)
    return jnp.stack(
        [
            jnp.stack([jnp.sum(coef * dxs[a] * dxs[b], axis=1) for b in range(d)], -1)
            for a in range(d)
        ],
        -2,
    )


def _short_block(s, A, params, blk, box, use_viscosity):
    """(acc, sum_j m_j c_ij r r) of one row block of the short list (Eq. 6 + Eq. 10)."""
    geo = pair_geometry(s.pos, s.mass, s.h, blk.idx, blk.mask, box, blk.rows)
    own = functools.partial(row_values, rows=blk.rows)
    coef = hydro.pair_coefficient(own(A), A[blk.idx], geo.F_i, geo.F_j)
    if use_viscosity:
        vdotr = sum(
            (own(s.vel[:, k])[:, None] - s.vel[:, k][blk.idx]) * geo.dxs[k]
            for k in range(s.pos.shape[1])
        )
        w = viscosity.approach_speed(vdotr, geo.inv_r)
        vsig = viscosity.signal_velocity(own(s.c)[:, None], s.c[blk.idx], w)
        pi = viscosity.viscous_pi(params.alpha, vsig, w, own(s.rho)[:, None], s.rho[blk.idx])
        coef = coef + viscosity.pair_coefficient(pi, geo.fbar)
    mc = geo.mj * coef
    acc = jnp.stack([-jnp.sum(mc * d, axis=1) for d in geo.dxs], axis=1)
    return acc, _outer(geo.dxs, mc)


def _long_block(s, H, a, blk, box):
    """(acc, sum_j m_j c_ij r r) of the cohesion option's explicit H-terms on the long list."""
    dim = s.pos.shape[1]
    dxs, r2 = pair_separations(s.pos, blk.idx, box, blk.rows)
    ok = blk.mask & (r2 > 0)
    r = jnp.where(ok, jnp.sqrt(jnp.where(ok, r2, 1.0)), 0.0)
    inv_H = 1.0 / H
    F_i, F_j = cohesion.cohesive_factors(
        r, blk.mask, row_values(inv_H, blk.rows)[:, None], inv_H[blk.idx], dim
    )
    mc = -a * jnp.where(blk.mask, s.mass[blk.idx], 0.0) * (F_i + F_j)  # c_ij of the H-force
    acc = jnp.stack([-jnp.sum(mc * d, axis=1) for d in dxs], axis=1)
    return acc, _outer(dxs, mc)


@functools.partial(jax.jit, static_argnames="cfg")
def particle_stress(cfg, state, params, nbrs):
    """Per-particle stress S_i [N, d, d] (sum_i S_i = Pi V, module docstring) and the
    acceleration [N, d] of the same pair forces (equal to the engine's ``state.acc`` at the
    step's positions and T: a check that the virial is the integrated momentum equation).

    **Arguments:** the run's :class:`~jaxsph.config.Config`, a :class:`~jaxsph.core.state.State`,
    its :class:`~jaxsph.config.Params`, and neighbour lists at the state
    (``sim.fresh_neighbours(state)``; the long list is used for the cohesion option's terms).
    Viscosity (Eq. 10) is included where the configuration has it (zero for a fluid at rest).
    """
    s = state
    if cfg.use_cohesion:
        coh = cohesion.cohesive_density(
            s.pos, s.mass, s.h, s.rho, s.f, nbrs.pairs, cfg.box, params.n_ngb, cfg
        )
        P = eos.thermal_pressure(s.rho, s.T, params.b, params.k_B)
        A = hydro.pressure_factor(s.f, P, s.rho) - params.a * coh.zeta
    else:
        P = eos.pressure(s.rho, s.T, params.a, params.b, params.k_B)
        A = hydro.pressure_factor(s.f, P, s.rho)
    use_visc = cfg.use_viscosity
    acc, W = map_blocks(lambda b: _short_block(s, A, params, b, cfg.box, use_visc), nbrs.hydro)
    if cfg.use_cohesion:
        acc_l, W_l = map_blocks(lambda b: _long_block(s, coh.H, params.a, b, cfg.box), nbrs.pairs)
        acc, W = acc + acc_l, W + W_l
    kinetic = s.mass[:, None, None] * s.vel[:, :, None] * s.vel[:, None, :]
    return kinetic - 0.5 * s.mass[:, None, None] * W, acc


def pressure_tensor(cfg, state, params, nbrs):
    """The box-averaged pressure tensor Pi [d, d] = sum_i S_i / L^d (module docstring)."""
    S, _ = particle_stress(cfg, state, params, nbrs)
    return jnp.sum(S, axis=0) / cfg.box**cfg.dim


def mechanical_tension(Pi, box=1.0, axis=0, n_interfaces=2):
    """sigma = (L / n_interfaces) [Pi_NN - mean of the tangential Pi_TT] (Kirkwood–Buff) of a
    flat-interface system normal to ``axis``: the box integral of P_N - P_T per interface."""
    Pi = np.asarray(Pi, dtype=np.float64)
    d = Pi.shape[0]
    tangential = [Pi[k, k] for k in range(d) if k != axis]
    return float(box * (Pi[axis, axis] - np.mean(tangential)) / n_interfaces)


def stress_profile(pos, stress, box=1.0, axis=0, n_bins=32):
    """(bin centres, P_N(x), P_T(x)) along ``axis``: each particle's stress S_i assigned to
    its bin, over the bin's volume. The pair virial is split half to each partner, so the
    profile is resolved to about a kernel support; its integral is exact:
    sum over bins of (P_N - P_T) dx = L (Pi_NN - Pi_TT)."""
    pos, S = np.asarray(pos, dtype=np.float64), np.asarray(stress, dtype=np.float64)
    d = pos.shape[1]
    x = np.mod(pos[:, axis], box)
    idx = np.minimum((x / box * n_bins).astype(np.int64), n_bins - 1)
    vol = box**d / n_bins
    P_N = np.bincount(idx, weights=S[:, axis, axis], minlength=n_bins) / vol
    tang = sum(S[:, k, k] for k in range(d) if k != axis) / (d - 1)
    P_T = np.bincount(idx, weights=tang, minlength=n_bins) / vol
    return (np.arange(n_bins) + 0.5) * box / n_bins, P_N, P_T


# ---------------------------------------------------------------------------------------------
# Laplace route


def droplet_centre(pos, rho, box=1.0, rho_t=2.0 / 3.0):
    """Centre [d] of the liquid (rho_i > rho_t) in the periodic box: per axis the circular
    mean angle of the liquid particles' coordinates (Bai & Breen 2008)."""
    pos, rho = np.asarray(pos, dtype=np.float64), np.asarray(rho, dtype=np.float64)
    liq = pos[rho > rho_t]
    theta = 2.0 * np.pi * liq / box
    ang = np.arctan2(-np.mean(np.sin(theta), axis=0), -np.mean(np.cos(theta), axis=0)) + np.pi
    return ang * box / (2.0 * np.pi)


def _radial(pos, centre, box):
    dx = np.mod(pos - centre + 0.5 * box, box) - 0.5 * box
    return np.sqrt(np.sum(dx * dx, axis=1))


def equimolar_radius(mass_total, rho_l, rho_v, volume, dim):
    """R of the sharp disc/sphere of density rho_l in vapour rho_v holding the whole mass:
    M = rho_v V + (rho_l - rho_v) omega_d R^d (omega_d = pi, 4 pi / 3)."""
    return float(
        ((mass_total - rho_v * volume) / ((rho_l - rho_v) * volume_factor(dim))) ** (1 / dim)
    )


def laplace_pressure(
    pos, rho, T, h, mass, box=1.0, *, rho_coh=None, a=2.0, b=0.5, k_B=1.0,
    rho_t=2.0 / 3.0, margin=2.0, core=0.5,
):  # fmt: skip
    """Bulk pressures inside and outside a droplet, and its equimolar radius.

    The pressure of each particle is the engine's, Eq. 11, with the cohesive part from the
    long-range density where the option is on: P = rho k T / (1 - b rho) - a rho_bar^2
    (``rho_coh``; None: rho_bar = rho). The liquid bulk is r < R - ``margin`` h_l (h_l the
    median support inside), capped so that at least its central ``core`` fraction of R stays;
    the vapour bulk is r > R + ``margin`` h_v (h_v the median support outside), capped so that
    the outer ``core`` fraction of the way from R to the farthest particle stays. R is the
    equimolar radius from the bulk densities (two passes: a first R from the liquid particles'
    volumes sum m/rho over rho > rho_t).

    **Returns:** dict of floats: ``R``, ``P_in``, ``P_out`` (medians), ``delta_P``,
    ``rho_in``, ``rho_out`` (median densities), ``n_in``, ``n_out`` (bulk counts),
    ``cut_in``, ``cut_out``, the centre ``x_c`` (array) and the bulk particles ``inside``
    and ``outside`` (boolean arrays [N]).
    """
    pos = np.asarray(pos, dtype=np.float64)
    rho, T, h, mass = (np.asarray(v, dtype=np.float64) for v in (rho, T, h, mass))
    dim = pos.shape[1]
    coh = rho if rho_coh is None else np.asarray(rho_coh, dtype=np.float64)
    P = rho * k_B * T / (1.0 - b * rho) - a * coh * coh
    centre = droplet_centre(pos, rho, box, rho_t)
    r = _radial(pos, centre, box)
    liq = rho > rho_t
    R = (np.sum(mass[liq] / rho[liq]) / volume_factor(dim)) ** (1.0 / dim)
    out = {}
    for _ in range(2):
        h_in = float(np.median(h[r < R])) if np.any(r < R) else 0.0
        h_out = float(np.median(h[r > R])) if np.any(r > R) else 0.0
        cut_in = min(margin * h_in, (1.0 - core) * R)
        cut_out = min(margin * h_out, (1.0 - core) * (float(np.max(r)) - R))
        inside, outside = r < R - cut_in, r > R + cut_out
        rho_in, rho_out = float(np.median(rho[inside])), float(np.median(rho[outside]))
        out = {
            "P_in": float(np.median(P[inside])),
            "P_out": float(np.median(P[outside])),
            "rho_in": rho_in,
            "rho_out": rho_out,
            "n_in": int(np.count_nonzero(inside)),
            "n_out": int(np.count_nonzero(outside)),
            "cut_in": cut_in,
            "cut_out": cut_out,
        }
        R = equimolar_radius(float(np.sum(mass)), rho_in, rho_out, box**dim, dim)
    out["delta_P"] = out["P_in"] - out["P_out"]
    out["R"] = R
    out["x_c"] = centre
    out["inside"], out["outside"] = inside, outside
    return out


class LaplaceFit(NamedTuple):
    """sigma of ΔP = (d - 1) sigma / R [+ offset], with standard errors (NaN when the fit has
    no degrees of freedom left)."""

    sigma: float
    sigma_err: float
    offset: float
    offset_err: float


def laplace_fit(R, delta_P, dim, *, offset=False, weights=None):
    """Least-squares fit of Laplace's law ΔP = (d - 1) sigma / R (2D: sigma / R; 3D: 2 sigma /
    R) over radii ``R``; with ``offset`` a constant c is fitted too (ΔP = (d - 1) sigma / R +
    c: a bias of the bulk pressures common to all R). ``weights``: 1 / variance per point."""
    R, dP = np.asarray(R, dtype=np.float64), np.asarray(delta_P, dtype=np.float64)
    x = (dim - 1) / R
    X = np.stack([x, np.ones_like(x)], 1) if offset else x[:, None]
    w = np.ones_like(x) if weights is None else np.asarray(weights, dtype=np.float64)
    sw = np.sqrt(w)
    coef, *_ = np.linalg.lstsq(X * sw[:, None], dP * sw, rcond=None)
    dof = len(x) - X.shape[1]
    err = np.full(X.shape[1], math.nan)
    if dof > 0:
        resid = (dP - X @ coef) * sw
        cov = np.linalg.inv((X * w[:, None]).T @ X) * (resid @ resid / dof)
        err = np.sqrt(np.diag(cov))
    c, c_err = (float(coef[1]), float(err[1])) if offset else (0.0, math.nan)
    return LaplaceFit(float(coef[0]), float(err[0]), c, c_err)


class TensionExponent(NamedTuple):
    """sigma = amplitude (1 - T / T_c)^exponent, least squares in logs (± from the scatter)."""

    exponent: float
    exponent_err: float
    amplitude: float
    amplitude_err: float


def tension_exponent(T, sigma, T_c, *, weights=None):
    """Fit sigma(T) = A (1 - T/T_c)^mu over temperatures ``T`` below ``T_c`` (mean field: mu
    = 3/2 near T_c; a kernel-wide interface, sigma ∝ Δrho², gives mu = 1, see
    :func:`kink_tension`). ``weights``: 1 / variance of log sigma per point."""
    t = 1.0 - np.asarray(T, dtype=np.float64) / T_c
    y = np.log(np.asarray(sigma, dtype=np.float64))
    if np.any(t <= 0.0):
        raise ValueError(f"every T must lie below T_c = {T_c}")
    X = np.stack([np.log(t), np.ones_like(t)], 1)
    w = np.ones_like(t) if weights is None else np.asarray(weights, dtype=np.float64)
    sw = np.sqrt(w)
    coef, *_ = np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)
    err = np.full(2, math.nan)
    if len(t) > 2:
        resid = (y - X @ coef) * sw
        cov = np.linalg.inv((X * w[:, None]).T @ X) * (resid @ resid / (len(t) - 2))
        err = np.sqrt(np.diag(cov))
    A = math.exp(coef[1])
    return TensionExponent(float(coef[0]), float(err[0]), A, A * float(err[1]))


def kernel_first_moment(dim: int) -> float:
    """<|x_1|>_W / H = ∫ |x_1| W(r, 1) d^d x of the Wendland C4 kernel (support 1): the mean
    distance from a plane of the kernel's weight (1D 0.208, 2D 0.185, 3D 0.182)."""
    from scipy.integrate import quad

    from jaxsph.physics.kernel import SIGMA, _w

    radial = quad(lambda r: r**dim * float(_w(r, dim)), 0.0, 1.0)[0]
    angular = {1: 2.0, 2: 4.0, 3: 2.0 * math.pi}[dim]  # ∫ |cos θ| over the unit sphere
    return SIGMA[dim] * angular * radial


def kink_tension(a, delta_rho, H, dim):
    """The surface tension of a sharp step of height ``delta_rho`` in a fluid whose cohesive
    energy is -a sum_i m_i rho_bar_i, rho_bar smoothed over the support ``H`` (the cohesion
    option, H = cohesion_range h): sigma = (a / 2) Δrho² <|x_1|>_W H. An interface spread over
    about H has less; the estimate is proportional to H, so a measured sigma that scales with
    h at fixed cohesion_range is a kernel-scale property of the model."""
    return 0.5 * a * delta_rho**2 * kernel_first_moment(dim) * H


# ---------------------------------------------------------------------------------------------
# Droplet oscillation and coalescence


def mode_amplitude(pos, rho, mass, box=1.0, rho_t=2.0 / 3.0, centre=None):
    """The n = 2 shape amplitude of a droplet: (I_xx - I_yy) / (I_xx + I_yy) of the liquid
    particles' second moments I_ab = sum m x_a x_b about the centre (rho_i > rho_t). A 2D disc
    stretched to x (1 + ε), y / (1 + ε) has ((1 + ε)^2 - (1 + ε)^-2) / ((1 + ε)^2 + (1 + ε)^-2)
    = tanh(2 ln(1 + ε)); a disc 0."""
    pos = np.asarray(pos, dtype=np.float64)
    rho, mass = np.asarray(rho, dtype=np.float64), np.asarray(mass, dtype=np.float64)
    c = droplet_centre(pos, rho, box, rho_t) if centre is None else np.asarray(centre)
    liq = rho > rho_t
    dx = np.mod(pos[liq] - c + 0.5 * box, box) - 0.5 * box
    Ixx, Iyy = np.sum(mass[liq] * dx[:, 0] ** 2), np.sum(mass[liq] * dx[:, 1] ** 2)
    return float((Ixx - Iyy) / (Ixx + Iyy))


def rayleigh_lamb_omega(sigma, R, rho_l, rho_v, n=2, dim=2):
    """Inviscid angular frequency of mode n of a droplet of radius R (Rayleigh; Lamb):
    2D ω² = n (n² - 1) σ / ((ρ_l + ρ_v) R³); 3D ω² = (n - 1) n (n + 1)(n + 2) σ /
    (((n + 1) ρ_l + n ρ_v) R³)."""
    if dim == 2:
        w2 = n * (n * n - 1) * sigma / ((rho_l + rho_v) * R**3)
    else:
        w2 = (n - 1) * n * (n + 1) * (n + 2) * sigma / (((n + 1) * rho_l + n * rho_v) * R**3)
    return math.sqrt(w2)


def oscillation_fit(t, a):
    """(ω, γ, amplitude, phase, offset) of a(t) = A e^{-γ t} cos(ω t + φ) + c by least
    squares (scipy), started from the dominant FFT frequency of the detrended series."""
    from scipy.optimize import curve_fit

    t, a = np.asarray(t, dtype=np.float64), np.asarray(a, dtype=np.float64)
    c0 = float(np.mean(a))
    spec = np.abs(np.fft.rfft(a - c0))
    freqs = np.fft.rfftfreq(len(t), d=float(np.mean(np.diff(t))))
    w0 = 2 * np.pi * freqs[1 + int(np.argmax(spec[1:]))]

    def model(t, A, g, w, phi, c):
        return A * np.exp(-g * t) * np.cos(w * t + phi) + c

    A0 = float(np.max(np.abs(a - c0)))
    p, _ = curve_fit(model, t, a, p0=[A0, 0.1, w0, 0.0, c0], maxfev=20000)
    A, g, w, phi, c = (float(v) for v in p)
    if A < 0:
        A, phi = -A, phi + math.pi
    return abs(w), g, A, phi, c


def neck_radius(pos, rho, mass, box=1.0, axis=0, rho_t=2.0 / 3.0, x_neck=None, half_width=None):
    """Neck radius of two coalescing droplets lined up along ``axis``: the liquid volume
    sum m/rho (rho_i > rho_t) in the slice |x - x_neck| < δ (δ = ``half_width``, default two
    mean liquid spacings) as a bar of width 2 r_n (2D: V = 2δ · 2 r_n) or a disc of radius r_n
    (3D: V = 2δ π r_n²). ``x_neck``: default the liquid's centre along ``axis``."""
    pos = np.asarray(pos, dtype=np.float64)
    rho, mass = np.asarray(rho, dtype=np.float64), np.asarray(mass, dtype=np.float64)
    dim = pos.shape[1]
    liq = rho > rho_t
    if x_neck is None:
        x_neck = float(droplet_centre(pos, rho, box, rho_t)[axis])
    if half_width is None:
        half_width = 2.0 * float(np.median((mass[liq] / rho[liq]) ** (1.0 / dim)))
    dx = np.mod(pos[:, axis] - x_neck + 0.5 * box, box) - 0.5 * box
    vol = float(
        np.sum(mass[liq & (np.abs(dx) < half_width)] / rho[liq & (np.abs(dx) < half_width)])
    )
    if dim == 2:
        return vol / (4.0 * half_width)
    return math.sqrt(vol / (2.0 * half_width * math.pi))
