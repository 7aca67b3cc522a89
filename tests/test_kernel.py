"""Wendland C4 kernel: normalisation, gradient and h-derivative (docs/equations.md §1)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

from jaxsph.physics import kernel

SURFACE = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("h", [0.3, 1.0, 2.5])
def test_normalisation(dim, h):
    # Radial quadrature of a smooth polynomial: quad reaches ~1e-14, so 1e-10 is a real check.
    val, _ = quad(
        lambda r: float(kernel.w(r, h, dim)) * SURFACE[dim] * r ** (dim - 1),
        0,
        h,
        epsabs=1e-14,
        epsrel=1e-14,
    )
    assert abs(val - 1.0) < 1e-10


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_radial_derivative_against_finite_difference(dim):
    h, eps = 0.7, 1e-6
    r = np.linspace(0.01, 0.69, 40)
    fd = (kernel.w(r + eps, h, dim) - kernel.w(r - eps, h, dim)) / (2 * eps)
    # central differences of an O(1) smooth function: error ~ eps^2 * W''' ~ 1e-11
    np.testing.assert_allclose(kernel.dw_dr(r, h, dim), fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_gradient_vector_matches_autodiff(dim):
    h = 0.5
    x = jnp.array([0.11, -0.2, 0.17][:dim])
    grad_ad = jax.grad(lambda y: kernel.w(jnp.linalg.norm(y), h, dim))(x)
    grad = kernel.f_grad(jnp.linalg.norm(x), h, dim) * x
    np.testing.assert_allclose(grad, grad_ad, rtol=1e-12)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_h_derivative_against_finite_difference(dim):
    h, eps = 0.6, 1e-6
    r = np.linspace(0.0, 0.65, 30)
    fd = (kernel.w(r, h + eps, dim) - kernel.w(r, h - eps, dim)) / (2 * eps)
    np.testing.assert_allclose(kernel.dw_dh(r, h, dim), fd, rtol=0, atol=1e-7)


def test_self_value_3d():
    # docs/equations.md §1: W(0, h) = 495 / (32 pi h^3) = 4.924 / h^3
    assert abs(float(kernel.w_self(1.0, 3)) - 4.92385) < 1e-5


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_inverse_h_form_equals_direct_form(dim):
    r = np.linspace(0.0, 0.8, 33)
    h = 0.7
    np.testing.assert_allclose(
        kernel.f_grad_inv(r, 1 / h, dim), kernel.f_grad(r, h, dim), rtol=1e-13, atol=1e-13
    )
    w, dwdh = kernel.w_and_dw_dh(r, h, dim)
    np.testing.assert_allclose(w, kernel.w(r, h, dim), rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(dwdh, kernel.dw_dh(r, h, dim), rtol=1e-13, atol=1e-13)
