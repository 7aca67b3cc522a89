"""Glass initial conditions: relaxation quality, determinism and the on-disk cache."""

import json
import os
import shutil

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

from jaxsph.neighbours.lists import NeighbourBuilder
from jaxsph.physics import kernel
from jaxsph.scenes import glass as g
from jaxsph.scenes.lattice import lattice

#: Small systems (dim -> n, n_ngb, box) and the largest relaxed noise accepted for each. The
#: paper's glass has sigma_rho / rho ~ 1.1e-3 (docs/equations.md §10); these small glasses
#: reach about 2e-4 (2D) and 6e-4 (3D), so the thresholds sit at the paper's level, >= 3x above
#: what is reached. 1D relaxes to the regular lattice (noise ~ 1e-14).
SMALL = {1: (200, 8, 1.0), 2: (256, 20, 1.0), 3: (512, 40, 2.0)}
MAX_NOISE = {1: 1e-3, 2: 1e-3, 3: 2e-3}
#: Tiny system for the cache tests (each case relaxes once).
TINY = dict(dim=2, n=64, n_ngb=12, seed=3)


@pytest.fixture(scope="module")
def relaxed():
    """Relaxed small glasses with seed 0, built once per module: dim -> positions."""
    return {dim: g.relax_glass(dim, n, k, seed=0, box=b) for dim, (n, k, b) in SMALL.items()}


def _min_pair_distance(pos, box=1.0):
    """Smallest periodic pair distance (brute force, small n only)."""
    dx = pos[:, None, :] - pos[None, :, :]
    dx -= box * np.round(dx / box)
    r = np.sqrt(np.sum(dx * dx, axis=-1))
    np.fill_diagonal(r, np.inf)
    return r.min()


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_positions_inside_box(relaxed, dim):
    n, _, box = SMALL[dim]
    pos = relaxed[dim]
    assert pos.shape == (n, dim) and pos.dtype == np.float64
    assert np.all(pos >= 0.0) and np.all(pos < box)
    assert pos.max() > 0.9 * box  # the whole box is used (3D runs in a box of side 2)


def _random_start_noise(dim, n, k, box):
    """sigma/mean of the fixed-h0 density of n independent uniform points (analytic).

    rho_i = m [W(0) + sum_{j != i} W(r_ij)]; each of the n - 1 others adds a W with mean 1/V and
    mean square I2/V, I2 = int W^2 dV (by quadrature), so the mean is m (W(0) + (n - 1)/V) and
    the variance m^2 (n - 1) (I2/V - 1/V^2)."""
    h0, vol = g.support_radius(dim, n, k, box), box**dim
    sphere = {1: 2.0, 2: 2.0 * np.pi, 3: 4.0 * np.pi}[dim]
    i2 = sphere * quad(lambda r: float(kernel.w(r, h0, dim)) ** 2 * r ** (dim - 1), 0.0, h0)[0]
    w0 = float(kernel.w_self(h0, dim))
    return np.sqrt((n - 1) * (i2 / vol - 1.0 / vol**2)) / (w0 + (n - 1) / vol)


@pytest.mark.slow  # ~22 s: the engine's lists and h solve compiled for random starts
def test_noise_of_random_points_is_the_analytic_value():
    """The fixed-h0 noise of uniform random starts, averaged over 10 seeds, against the analytic
    value. One seed scatters by 8% (2D, n = 256, n_ngb = 20; the sample std of 256 particles),
    so the mean of 10 by 2.5%; densities of neighbours share terms, which lowers the sample
    variance by O(n_ngb / n) ~ 8% (4% in sigma): 10% covers both."""
    dim, (n, k, box) = 2, SMALL[2]
    meter = g.DensityNoise(dim, n, box, k, adaptive=False)
    noise = [meter(g.random_positions(dim, n, seed, box)) for seed in range(10)]
    assert abs(np.mean(noise) / _random_start_noise(dim, n, k, box) - 1.0) < 0.10


# 1D and 3D are slow (~13-16 s each: the measurement compiles for each system); 2D stays
@pytest.mark.parametrize(
    "dim", [pytest.param(1, marks=pytest.mark.slow), 2, pytest.param(3, marks=pytest.mark.slow)]
)
def test_noise_reduced(relaxed, dim):
    """Relaxed: at least 5x below a random start's noise (its fixed-h0 value, analytic; the
    adaptive one is higher still), and below the paper's level, with adaptive and fixed h."""
    n, k, box = SMALL[dim]
    start = _random_start_noise(dim, n, k, box)
    for adaptive in (True, False):
        noise = g.density_noise(relaxed[dim], box, k, dim, adaptive=adaptive)
        assert noise < start / 5.0 and noise < MAX_NOISE[dim]


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_no_clumped_pairs(relaxed, dim):
    """A low noise from collapsed pairs (acting as heavier particles) would not count."""
    n, _, box = SMALL[dim]
    assert _min_pair_distance(relaxed[dim], box) > 0.5 * box * n ** (-1.0 / dim)


@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])  # 3D: ~11 s
def test_noise_of_lattice_is_zero(dim):
    """Every lattice site has the same neighbours: the adaptive-h noise is roundoff only
    (float64 sums of ~20 terms: 1e-15; 1e-10 leaves room for the h solve's 1e-12)."""
    assert g.density_noise(lattice(8, dim), 1.0, 20, dim) < 1e-10


def test_deterministic(relaxed):
    n, k, _ = SMALL[2]
    np.testing.assert_array_equal(g.relax_glass(2, n, k, seed=0), relaxed[2])
    assert not np.array_equal(g.relax_glass(2, n, k, seed=1), relaxed[2])


def test_overflow_is_redone():
    """A list allocated too small overflows; the chunk is redone with a larger list."""
    dim, n, k, _ = 2, *SMALL[2]
    h0 = g.support_radius(dim, n, k)
    start = jnp.asarray(g.random_positions(dim, n, 0))
    dyn = g.Dynamics(dim, n, 1.0, h0)
    spec, nbrs = g.glass_neighbours(dyn, start)
    tight = spec.grown(k_max=spec.k_max // 2)
    tight_nbrs = NeighbourBuilder(tight, n, dim).allocate(start, nbrs.h_ref)
    assert bool(tight_nbrs.overflow)
    run = dict(steps=100, p_min=3e-3, p_half=35.0, tol=0.01, patience=2, log=None)
    np.testing.assert_allclose(
        g.relax_with(dyn, tight, tight_nbrs, start, **run),
        g.relax_with(dyn, spec, nbrs, start, **run),
        atol=1e-9,
    )


def test_h0_too_large_is_refused():
    with pytest.raises(ValueError, match="box/2"):
        g.relax_glass(3, 20, 64, seed=0)


# --- cache -------------------------------------------------------------------------------------


def _entry(cache_dir):
    """The single cache file in ``cache_dir``."""
    (path,) = cache_dir.glob("glass_*.npz")
    return path


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """A cache dir with one TINY entry, built once: (entry path, positions)."""
    cache_dir = tmp_path_factory.mktemp("pristine")
    pos = g.glass(**TINY, cache_dir=cache_dir)
    return _entry(cache_dir), pos


@pytest.fixture
def cached(tmp_path, pristine):
    """A fresh cache dir holding a copy of the pristine entry: (dir, positions)."""
    path, pos = pristine
    shutil.copy2(path, tmp_path / path.name)
    return tmp_path, pos


def test_cache_hit_reuses_file(cached):
    cache_dir, pos = cached
    path = _entry(cache_dir)
    before = os.stat(path)
    again = g.glass(**TINY, cache_dir=cache_dir)
    after = os.stat(path)
    np.testing.assert_array_equal(again, pos)
    # A rebuild would os.replace a new file (new inode, new mtime).
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    np.testing.assert_array_equal(pos, g.relax_glass(**TINY))


def test_cache_metadata(cached):
    cache_dir, pos = cached
    with np.load(_entry(cache_dir)) as data:
        meta = json.loads(str(data["meta"]))
    assert meta["key"] == g.cache_key(TINY["dim"], TINY["n"], TINY["n_ngb"], TINY["seed"], 1.0)
    assert meta["shape"] == [TINY["n"], TINY["dim"]]
    assert meta["key"]["version"] == g.ALGORITHM_VERSION
    assert 0.0 < meta["noise"] < 1e-2


def test_cache_dir_from_env(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXSPH_CACHE_DIR", str(tmp_path))
    assert g.default_cache_dir() == tmp_path
    monkeypatch.delenv("JAXSPH_CACHE_DIR")
    assert g.default_cache_dir().parts[-2:] == (".cache", "jaxsph")


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _garbage(path):
    path.write_bytes(b"not a zip file at all")


def _rewrite(path, pos_fn=lambda p: p, meta_fn=lambda m: m):
    with np.load(path) as data:
        pos, meta = np.array(data["pos"]), json.loads(str(data["meta"]))
    with open(path, "wb") as f:
        np.savez(f, pos=pos_fn(pos), meta=np.array(json.dumps(meta_fn(meta))))


def _nudged(pos):
    out = pos.copy()
    out[0, 0] += 1e-9
    return out


def _bad_checksum(path):
    _rewrite(path, pos_fn=_nudged)


def _bad_key(path):
    _rewrite(path, meta_fn=lambda m: {**m, "key": {**m["key"], "seed": m["key"]["seed"] + 1}})


def _bad_shape(path):
    _rewrite(path, pos_fn=lambda p: p[:-1])


@pytest.mark.parametrize(
    "corrupt, reason",
    [
        (_truncate, "unreadable"),
        (_garbage, "unreadable"),
        (_bad_checksum, "checksum mismatch"),
        (_bad_key, "key mismatch"),
        (_bad_shape, "shape mismatch"),
    ],
)
def test_corrupt_entry_is_rebuilt(cached, corrupt, reason):
    cache_dir, pos = cached
    path = _entry(cache_dir)
    corrupt(path)
    with pytest.warns(UserWarning, match=reason):
        rebuilt = g.glass(**TINY, cache_dir=cache_dir)
    np.testing.assert_array_equal(rebuilt, pos)
    np.testing.assert_array_equal(g.read_entry(path, g.cache_key(**_key_args())), pos)
    assert list(cache_dir.iterdir()) == [path]  # no temporary files left behind


def _key_args():
    return dict(dim=TINY["dim"], n=TINY["n"], n_ngb=TINY["n_ngb"], seed=TINY["seed"], box=1.0)


# --- the relaxation stopped at a target noise (the paper's glass, docs/equations.md §10) ------


@pytest.mark.parametrize("target", [1.1e-3, pytest.param(4e-3, marks=pytest.mark.slow)])
def test_relaxation_stops_at_the_target_noise(target):
    """The stopped glass's adaptive-h sigma_rho/rho is the target: never above it (the stop is
    the first state at or below it) and at most 1% below (the last step is bisected 6 times,
    2^-6 of a step's change, <= 15% measured, i.e. < 0.25%, plus its non-linearity)."""
    n, k, box = SMALL[2]
    pos = g.relax_glass(2, n, k, seed=0, box=box, noise_target=target)
    noise = g.density_noise(pos, box, k, 2)
    assert 0.99 * target <= noise <= target
    assert np.all(pos >= 0.0) and np.all(pos < box)
    assert _min_pair_distance(pos, box) > 0.5 * box * n ** (-1.0 / 2)


def test_target_below_the_relaxed_floor_gives_the_relaxed_glass(relaxed):
    n, k, _ = SMALL[2]
    np.testing.assert_array_equal(g.relax_glass(2, n, k, seed=0, noise_target=1e-9), relaxed[2])


@pytest.mark.slow  # 9 s of glass relaxation
def test_noise_target_is_part_of_the_cache_key(tmp_path):
    plain = g.cache_key(**_key_args())
    assert "noise_target" not in plain  # fully relaxed entries keep their old key and file
    stopped = g.cache_key(**_key_args(), noise_target=1.1e-3)
    assert stopped["noise_target"] == 1.1e-3
    assert g.cache_path(tmp_path, stopped) != g.cache_path(tmp_path, plain)
    pos = g.glass(**TINY, cache_dir=tmp_path, noise_target=5e-3)
    (path,) = tmp_path.glob("glass_*.npz")
    assert g.read_entry(path, g.cache_key(**_key_args(), noise_target=5e-3)).shape == pos.shape
    assert g.density_noise(pos, 1.0, TINY["n_ngb"], 2) <= 5e-3
