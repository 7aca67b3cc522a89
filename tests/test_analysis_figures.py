"""Each figure writes a readable PNG of exactly figsize * dpi pixels (small and fast)."""

import matplotlib.image as mpimg
import numpy as np
import pytest

from jaxsph.analysis import (
    FitResult,
    conduction_profile,
    plot_conduction_profiles,
    plot_density_slice,
    plot_kinetic_energy,
    plot_length_family,
    plot_lengths,
    plot_phase_paths,
    plot_profiles,
    plot_temperature_slice,
)

DPI = 30


def _cases(rng):
    """(name, function, args, figsize) with small synthetic data for every figure."""
    n = 400
    pos = rng.random((n, 3))
    rho = 0.5 + rng.random(n)
    T = 0.8 + 0.1 * rng.random(n)
    vel = 0.1 * rng.standard_normal((n, 3))
    times = [1.0, 5.0]
    xs = [pos[:, 0]] * 2
    Ts = [conduction_profile(pos[:, 0], t) for t in times]
    t = np.geomspace(0.1, 20.0, 50)
    xi_l, xi_v = 0.02 * t ** (1 / 3), 0.03 * t**0.42
    fit = FitResult(1 / 3, 0.001, 0.02, 1.0, 3.3, 20)
    series = np.linspace(0.9, 0.8, 20)
    return [
        ("conduction", plot_conduction_profiles, (times, xs, Ts), (6.0, 4.0)),
        ("profiles", plot_profiles, (times, xs, Ts, Ts, [rho] * 2), (10.0, 3.5)),
        ("density3d", plot_density_slice, (pos, rho), (5.0, 4.2)),
        ("density2d", plot_density_slice, (pos[:, :2], rho), (5.0, 4.2)),
        ("paths", plot_phase_paths, (series, 1.4 + 0 * series, series, 0.1 + 0 * series), (6, 4)),
        ("lengths", plot_lengths, (t, xi_l, xi_v), (6.0, 4.0)),
        ("family", plot_length_family, ({0.8: (t, xi_l), 0.9: (t, xi_v)},), (6.0, 4.0)),
        ("ekin", plot_kinetic_energy, ([t, t], [xi_l, xi_v]), (6.0, 4.0)),
        ("tslice", plot_temperature_slice, (pos, T, vel), (5.0, 4.2)),
    ], fit


def test_figures_write_pngs(tmp_path, rng):
    # Pixel size must be exactly figsize * dpi (no tight bbox), and the file must read back.
    cases, fit = _cases(rng)
    for name, fn, args, figsize in cases:
        kw = {"fits_l": [fit], "markers": {"t_D": 0.31}} if fn is plot_lengths else {}
        out = fn(*args, tmp_path / f"{name}.png", figsize=figsize, dpi=DPI, **kw)
        img = mpimg.imread(out)
        expected = (round(figsize[1] * DPI), round(figsize[0] * DPI))
        assert out.stat().st_size > 0
        assert img.shape[:2] == expected, name
        assert np.ptp(img[..., :3]) > 0, name  # something was drawn


def test_slice_needs_2d_or_3d(tmp_path):
    with pytest.raises(ValueError):
        plot_density_slice(np.zeros((5, 1)), np.ones(5), tmp_path / "x.png")
