"""Characteristic lengths xi_l, xi_v (paper Eq. 16, docs/equations.md §9)."""

import numpy as np
import pytest

from jaxsph.analysis import characteristic_lengths, length_shift

LIQ, VAP = 1.5, 0.05  # densities well on either side of rho_t = 2/3


def lattice(n, d, box=1.0):
    """Cell-centred cubic lattice of n^d points in a box (scalar or per-dim)."""
    box = np.broadcast_to(np.asarray(box, dtype=np.float64), (d,))
    axes = [(np.arange(n) + 0.5) * box[i] / n for i in range(d)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)


@pytest.mark.parametrize("d", [1, 2, 3])
def test_slab_lattice(d):
    # Liquid fills x < L/2. In the continuum the distance to the other phase is min(x, L/2 - x),
    # whose mean over the slab is L/8. On a cell-centred lattice of spacing delta (M = n/2
    # columns per phase) the nearest other-phase particle in the same row is at min(i+1, M-i)
    # delta, whose mean is L/8 + delta/2 exactly (no particle off the row is closer). So the
    # lattice value is checked to rounding, and it is within delta/2 of the continuum L/8.
    n = 32 if d < 3 else 16
    box = (1.0, 2.0, 0.5)[:d]
    pos = lattice(n, d, box)
    rho = np.where(pos[:, 0] < 0.5, LIQ, VAP)
    xi_l, xi_v = characteristic_lengths(pos, rho, box)
    delta = 1.0 / n
    assert xi_l == pytest.approx(1 / 8 + delta / 2, abs=1e-12)
    assert xi_v == pytest.approx(1 / 8 + delta / 2, abs=1e-12)


def test_sphere_monte_carlo(rng):
    # A liquid ball of radius R inside a vapour shell sampled densely on its surface: the
    # distance of an interior point to the vapour is R - r, and E[R - r] = R - 3R/4 = R/4
    # (docs/equations.md §9; the paper's "1/4 of the diameter" is off by 2). Monte-Carlo standard
    # error sqrt(3/80) R / sqrt(N) = 4.1e-4 for N = 2e4; the finite surface sampling (spacing
    # Delta = 0.0048) adds a bias ~ E[Delta^2/(10 s)] ~ 1e-4. Tolerance 4 SE + 3e-4.
    R, n_in, n_s = 0.3, 20000, 50000
    c = np.array([0.5, 0.5, 0.5])
    u = rng.normal(size=(n_in, 3))
    inner = u / np.linalg.norm(u, axis=1, keepdims=True) * R * rng.random((n_in, 1)) ** (1 / 3)
    k = np.arange(n_s) + 0.5  # Fibonacci sphere: near-uniform surface points
    z, phi = 1 - 2 * k / n_s, np.pi * (1 + 5**0.5) * k
    rxy = np.sqrt(1 - z * z)
    shell = R * np.stack([rxy * np.cos(phi), rxy * np.sin(phi), z], axis=1)
    pos = np.concatenate([inner, shell]) + c
    rho = np.concatenate([np.full(n_in, LIQ), np.full(n_s, VAP)])
    xi_l, _ = characteristic_lengths(pos, rho, 1.0)
    se = np.sqrt(3 / 80) * R / np.sqrt(n_in)
    assert xi_l == pytest.approx(R / 4, abs=4 * se + 3e-4)


def test_matches_brute_force_minimum_image(rng):
    # O(N^2) reference with the explicit minimum image in a non-cubic box: same floating-point
    # distances, so agreement to 1e-12.
    box = np.array([1.0, 0.7, 1.3])
    pos = rng.random((300, 3)) * box
    rho = np.where(rng.random(300) < 0.3, LIQ, VAP)
    dr = pos[:, None, :] - pos[None, :, :]
    dr -= box * np.round(dr / box)
    dist = np.linalg.norm(dr, axis=-1)
    liq = rho > 2 / 3
    ref_l = dist[np.ix_(liq, ~liq)].min(axis=1).mean()
    ref_v = dist[np.ix_(~liq, liq)].min(axis=1).mean()
    np.testing.assert_allclose(characteristic_lengths(pos, rho, box), (ref_l, ref_v), rtol=1e-12)


def test_empty_phase_convention():
    # docs/equations.md §9 (a choice): xi = L when the other phase is empty ("xi_v = 1 at the
    # initial state"); a mean over an empty phase is NaN.
    pos = lattice(8, 3)
    xi_l, xi_v = characteristic_lengths(pos, np.full(len(pos), 0.5), 1.0)
    assert np.isnan(xi_l) and xi_v == 1.0
    xi_l, xi_v = characteristic_lengths(pos, np.full(len(pos), 1.5), 2.0)
    assert xi_l == 2.0 and np.isnan(xi_v)


def test_periodic_translation_invariance(rng):
    # Shifting every particle by any vector (positions left unwrapped, even negative) leaves the
    # periodic distances unchanged; only rounding of the wrap differs (1e-12).
    pos = rng.random((2000, 3))
    rho = np.where(np.sin(2 * np.pi * pos[:, 0]) * np.cos(2 * np.pi * pos[:, 1]) > 0, LIQ, VAP)
    ref = characteristic_lengths(pos, rho, 1.0)
    shifted = characteristic_lengths(pos + np.array([0.37, -1.61, 2.9]), rho, 1.0)
    np.testing.assert_allclose(shifted, ref, rtol=1e-12)


def test_2d_stored_with_zero_z(rng):
    # Snapshots store 2D runs as [N, 3] with z = 0 (conventions): identical distances.
    pos = rng.random((500, 2))
    rho = np.where(pos[:, 0] < 0.3, LIQ, VAP)
    pos3 = np.concatenate([pos, np.zeros((500, 1))], axis=1)
    np.testing.assert_allclose(
        characteristic_lengths(pos3, rho, 1.0), characteristic_lengths(pos, rho, 1.0), rtol=1e-14
    )


def test_length_shift():
    # E_T = exp[(T_c - T0)/0.1] (docs/equations.md §9): 1 at T_c, exp(3.85185...) at T0 = 0.8.
    assert length_shift(32 / 27) == pytest.approx(1.0, rel=1e-15)
    assert length_shift(0.8) == pytest.approx(np.exp((32 / 27 - 0.8) / 0.1), rel=1e-15)
