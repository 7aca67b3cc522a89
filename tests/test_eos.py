"""van der Waals EOS (docs/equations.md §6)."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.physics import eos

A, B, K = 2.0, 0.5, 1.0


def test_critical_point_is_the_inflection_of_the_critical_isotherm():
    Tc, rc, Pc = eos.critical_point(A, B, K)
    assert abs(Tc - 32 / 27) < 1e-15 and abs(rc - 2 / 3) < 1e-15 and abs(Pc - 8 / 27) < 1e-15
    P = lambda r: eos.pressure(r, Tc, A, B, K)
    dP = jax.grad(P)
    assert abs(float(P(rc)) - Pc) < 1e-14
    assert abs(float(dP(rc))) < 1e-13
    assert abs(float(jax.grad(dP)(rc))) < 1e-12


def test_adiabatic_sound_speed_against_finite_difference_along_adiabat():
    # Adiabat for c_v = k: T (1 - b rho) / rho = const (docs/equations.md §6).
    for rho0, T0 in [(0.5, 0.8), (1.5, 1.0), (0.05, 0.8), (0.5, 1.1)]:
        C = T0 * (1 - B * rho0) / rho0
        Ps = lambda r, C=C: eos.pressure(r, C * r / (1 - B * r), A, B, K)
        eps = 1e-5
        fd = (Ps(rho0 + eps) - Ps(rho0 - eps)) / (2 * eps)
        # central FD with eps = 1e-5: truncation eps^2 P'''/6 <~ 1e-8 relative to c_s^2
        cs2 = float(eos.sound_speed_sq(rho0, T0, A, B, K))
        assert abs(cs2 - fd) < 1e-8 * abs(cs2)


def test_sound_speed_table():
    # docs/equations.md §6 table: (rho, T) -> c_s^2
    for rho, T, cs2 in [(0.5, 0.6, 0.133), (0.5, 0.8, 0.844), (1.5, 0.8, 19.6), (0.05, 0.8, 1.483)]:
        assert abs(float(eos.sound_speed_sq(rho, T, A, B, K)) - cs2) < 1e-3 * max(1, cs2)


def test_spinodal_is_where_isothermal_compressibility_vanishes():
    rho = jnp.linspace(0.05, 1.9, 50)
    T_sp = eos.spinodal_temperature(rho, A, B, K)
    np.testing.assert_allclose(T_sp, rho * (2 - rho) ** 2, rtol=1e-14)
    cT2 = eos.isothermal_sound_speed_sq(rho, T_sp, A, B, K)
    np.testing.assert_allclose(cT2, 0.0, atol=1e-13)


def test_temperature_and_energy_at_hand_computed_points_and_gradient_safe_sound_speed():
    # u = k T - a rho (paper Eq. 12), worked by hand with the paper's a = 2, k = 1 and, so a
    # dropped or misplaced k shows, with k = 2:
    #   (rho, T) = (0.3, 0.7): u = 0.7 - 0.6 = 0.1;  (1.2, 0.9): u = 0.9 - 2.4 = -1.5
    #   k = 2: (0.3, 0.7): u = 1.4 - 0.6 = 0.8;  (1.2, 0.9): u = 1.8 - 2.4 = -0.6
    # the inputs and results are a few ulp from decimals: a few 1e-16 absolute, so 1e-15
    rho, T = jnp.array([0.3, 1.2]), jnp.array([0.7, 0.9])
    np.testing.assert_allclose(eos.internal_energy(T, rho, A, K), [0.1, -1.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(eos.internal_energy(T, rho, A, 2.0), [0.8, -0.6], atol=1e-15)
    # and T = (u + a rho) / k at the same points
    np.testing.assert_allclose(
        eos.temperature(jnp.array([0.1, -1.5]), rho, A, K), [0.7, 0.9], rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(
        eos.temperature(jnp.array([0.8, -0.6]), rho, A, 2.0), [0.7, 0.9], rtol=0, atol=1e-15
    )
    g = jax.grad(lambda t: eos.sound_speed(0.5, t, A, B, K))(0.2)  # c_s^2 < 0 here: clamp
    assert float(g) == 0.0
    assert eos.u_min(A, B) == -4.0
