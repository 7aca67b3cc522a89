"""Glass-like initial conditions in a periodic box (paper Sec. III), with an on-disk cache.

Uniform random positions are relaxed with an artificial repulsive force until the SPH density is
nearly uniform. The force is the SPH momentum equation at constant pressure and a fixed, uniform
support radius ``h0`` (fixed-kernel-mass condition at the mean density, physics sheet §3):

    a_i = -C sum_j m (1/rho_i^2 + 1/rho_j^2) grad_i W(r_ij, h0),

the exact gradient flow of ``E = -C sum_i m / rho_i``, which pushes towards uniform density. It is
integrated as velocity-damped dynamics in jit-compiled chunks (``lax.scan``) over a jax-md dense
neighbour list; the chunk is redone after a reallocation when the list overflows.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax_md import partition, space

from jaxsph import kernel

#: Bumped whenever the relaxation changes its output; part of the cache key.
ALGORITHM_VERSION = "glass-v1"
BETA = float(os.environ.get("GLASS_BETA", "0"))


class RelaxState(NamedTuple):
    """Positions and velocities of the relaxation dynamics."""

    pos: jax.Array
    vel: jax.Array


def support_radius(dim: int, n: int, n_ngb: float, box: float = 1.0) -> float:
    """Uniform support radius h0 from volume_factor(dim) h0^dim n / box^dim = n_ngb."""
    return box * (n_ngb / (kernel.volume_factor(dim) * n)) ** (1.0 / dim)


def _pair_vectors(pos, idx, box):
    """Minimum-image components dx_k = x_i - x_j [n, K] for each dimension, and a neighbour mask.

    Gathers each coordinate separately (faster on CPU than gathering [n, K, dim]).
    """
    n = pos.shape[0]
    mask = idx < n
    safe = jnp.where(mask, idx, 0)
    comps = []
    for k in range(pos.shape[1]):
        x = pos[:, k]
        d = x[:, None] - x[safe]
        comps.append(d - box * jnp.round(d / box))
    return comps, mask


def _pair_distance(comps):
    """Pair distance from the components returned by ``_pair_vectors``."""
    return jnp.sqrt(sum(d * d for d in comps))


def _density(r, mask, mass, h, dim):
    """Summation density at fixed h, including the self term; ``h`` broadcasts against [n, 1]."""
    wij = jnp.where(mask, kernel.w(r, h, dim), 0.0)
    return mass * (jnp.sum(wij, axis=1) + kernel.w_self(jnp.squeeze(h), dim))


def _acceleration(pos, idx, box, mass, h0, dim, beta=0.0):
    """Constant-pressure SPH repulsion a_i (with C = 1) and the fixed-h0 density rho_i."""
    comps, mask = _pair_vectors(pos, idx, box)
    r = _pair_distance(comps)
    rho = _density(r, mask, mass, h0, dim)
    inv2 = 1.0 / rho**2 + beta * (rho / jnp.mean(rho) - 1.0)
    safe = jnp.where(mask, idx, 0)
    coef = jnp.where(mask, mass * (inv2[:, None] + inv2[safe]) * kernel.f_grad(r, h0, dim), 0.0)
    acc = jnp.stack([-jnp.sum(coef * d, axis=1) for d in comps], axis=1)
    return acc, rho


def _make_chunk(neighbor_fn, shift_fn, box, mass, h0, dim, dt, damping, max_dx, n_steps):
    """Jitted ``chunk(state, nbrs) -> (state, nbrs, noise)`` of ``n_steps`` damped steps.

    Each step: v <- damping v + dt a, displacement dt v capped at ``max_dx`` per particle.
    ``noise`` is sigma/mean of the fixed-h0 density at the start of the last step.
    """

    def step(carry, _):
        state, nbrs = carry
        nbrs = neighbor_fn.update(state.pos, nbrs)
        acc, rho = _acceleration(state.pos, nbrs.idx, box, mass, h0, dim, BETA)
        vel = damping * state.vel + dt * acc
        dx = dt * vel
        norm = jnp.sqrt(jnp.sum(dx * dx, axis=1, keepdims=True))
        scale = jnp.minimum(1.0, max_dx / jnp.maximum(norm, 1e-300))
        state = RelaxState(shift_fn(state.pos, dx * scale), vel * scale)
        return (state, nbrs), jnp.std(rho) / jnp.mean(rho)

    @jax.jit
    def chunk(state, nbrs):
        (state, nbrs), noise = lax.scan(step, (state, nbrs), None, length=n_steps)
        return state, nbrs, noise[-1]

    return chunk


def random_positions(dim: int, n: int, seed: int, box: float = 1.0) -> np.ndarray:
    """Uniform random start in [0, box)^dim from ``numpy.random.default_rng(seed)``."""
    return np.random.default_rng(seed).uniform(0.0, box, size=(n, dim)) % box


def relax_glass(
    dim: int,
    n: int,
    n_ngb: float,
    seed: int,
    box: float = 1.0,
    steps: int = 3000,
    chunk: int = 50,
    dt: float = 0.3,
    damping: float = 0.9,
    skin: float = 0.25,
    tol: float = 0.02,
    patience: int = 4,
    verbose: bool = False,
) -> np.ndarray:
    """Relax uniform random positions into a glass (periodic box, any dim in 1, 2, 3).

    **Arguments:**
    - `dim, n, n_ngb`: dimension, particle number, kernel neighbour number (fixes h0).
    - `seed`: seed of the random start.
    - `box`: box side; positions lie in [0, box)^dim.
    - `steps`: maximum number of damped steps.
    - `chunk`: steps per jitted chunk (the noise is checked between chunks).
    - `dt`: step size; the time unit is chosen so that dt ~ 0.3 is stable for all dim, n_ngb.
    - `damping`: velocity kept per step (0 = overdamped gradient descent).
    - `skin`: neighbour-list skin in units of h0.
    - `tol, patience`: stop once ``patience`` chunks in a row improve the best fixed-h0 noise by
      less than the relative ``tol``.

    **Returns:** float64 positions [n, dim] in [0, box)^dim: the lowest-noise state seen.
    """
    with jax.enable_x64(True):
        return _relax(dim, n, n_ngb, seed, box, steps, chunk, dt, damping, skin, tol, patience,
                      verbose)


def _relax(dim, n, n_ngb, seed, box, steps, chunk, dt, damping, skin, tol, patience, verbose):
    """Body of ``relax_glass`` (runs with x64 enabled)."""
    h0 = support_radius(dim, n, n_ngb, box)
    if h0 >= 0.5 * box:
        raise ValueError(f"h0 = {h0:.3g} >= box/2: use more particles or a smaller n_ngb")
    mass = box**dim / n
    displacement_fn, shift_fn = space.periodic(box)
    neighbor_fn = partition.neighbor_list(
        displacement_fn, box, h0, dr_threshold=skin * h0, format=partition.Dense
    )
    # Time unit: the summed pair stiffness sum_j m |grad^2 W| / rho^2 ~ sigma_d V_d / h0^2 does
    # not depend on n_ngb, so t_unit = h0 makes dt dimensionless; max_dx guards the random start.
    t_unit = h0
    run_chunk = _make_chunk(
        neighbor_fn, shift_fn, box, mass, h0, dim, dt * t_unit, damping, 0.05 * h0, chunk
    )
    pos0 = jnp.asarray(random_positions(dim, n, seed, box))
    state = RelaxState(pos0, jnp.zeros_like(pos0))
    nbrs = neighbor_fn.allocate(state.pos)
    best_pos, best_noise, stale, done = np.asarray(pos0), np.inf, 0, 0
    while done < steps and stale < patience:
        new_state, new_nbrs, noise = run_chunk(state, nbrs)
        if new_nbrs.did_buffer_overflow:
            nbrs = neighbor_fn.allocate(state.pos)
            continue
        state, nbrs, noise, done = new_state, new_nbrs, float(noise), done + chunk
        stale = stale + 1 if noise > best_noise * (1.0 - tol) else 0
        if noise < best_noise:
            best_pos, best_noise = np.asarray(state.pos), noise
        if verbose:
            print(f"step {done:6d}  fixed-h noise {noise:.3e}")
    return np.mod(best_pos, box)


def _solve_h(r, mask, mass, dim, n_ngb, h_guess, iters=30):
    """Per-particle h with volume_factor h^dim rho(h) = n_ngb m (Newton from ``h_guess``)."""
    target = n_ngb * mass / kernel.volume_factor(dim)

    def body(_, h):
        hc = h[:, None]
        rho = _density(r, mask, mass, hc, dim)
        wh = jnp.where(mask, kernel.dw_dh(r, hc, dim), 0.0)
        drho = mass * (jnp.sum(wh, axis=1) - dim * kernel.SIGMA[dim] / h ** (dim + 1))
        f = h**dim * rho - target
        df = dim * h ** (dim - 1) * rho + h**dim * drho
        return jnp.clip(h - f / df, 0.7 * h, 1.3 * h)

    return lax.fori_loop(0, iters, body, h_guess)


def density_noise(
    pos: np.ndarray, box: float, n_ngb: float, dim: int, adaptive: bool = True
) -> float:
    """Relative density noise sigma_rho / mean(rho) of the SPH summation density.

    With ``adaptive`` (default, as in the simulation) each h_i solves the fixed-kernel-mass
    condition (sheet §3); otherwise h = h0 for all particles. No Dehnen-Aly correction (it shifts
    all densities by the same factor for a uniform h).
    """
    with jax.enable_x64(True):
        return _density_noise(np.asarray(pos, np.float64), box, n_ngb, dim, adaptive)


def _density_noise(pos, box, n_ngb, dim, adaptive):
    """Body of ``density_noise`` (runs with x64 enabled)."""
    n = pos.shape[0]
    h0 = support_radius(dim, n, n_ngb, box)
    mass = box**dim / n
    cutoff = 1.5 * h0 if adaptive else h0
    displacement_fn, _ = space.periodic(box)
    nbrs = partition.neighbor_list(displacement_fn, box, min(cutoff, 0.5 * box),
                                   format=partition.Dense).allocate(jnp.asarray(pos))
    comps, mask = _pair_vectors(jnp.asarray(pos), nbrs.idx, box)
    r = _pair_distance(comps)
    h = jnp.full(n, h0)
    if adaptive:
        h = _solve_h(r, mask, mass, dim, n_ngb, h)
        if float(jnp.max(h)) > cutoff:
            raise ValueError("adaptive h exceeds the neighbour cutoff 1.5 h0: input is too clumpy")
    rho = _density(r, mask, mass, h[:, None], dim)
    return float(jnp.std(rho) / jnp.mean(rho))


# --- on-disk cache ---------------------------------------------------------------------------


def default_cache_dir() -> Path:
    """``$JAXSPH_CACHE_DIR`` if set, else ``~/.cache/jaxsph``."""
    env = os.environ.get("JAXSPH_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "jaxsph"


def cache_key(dim: int, n: int, n_ngb: float, seed: int, box: float) -> dict:
    """Everything that determines a cached glass, including the algorithm version."""
    return {"dim": int(dim), "n": int(n), "n_ngb": float(n_ngb), "seed": int(seed),
            "box": float(box), "version": ALGORITHM_VERSION}


def _cache_path(cache_dir: Path, key: dict) -> Path:
    """File name: readable parameters plus a hash of the canonical key."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    return cache_dir / f"glass_{key['dim']}d_n{key['n']}_ngb{key['n_ngb']:g}_{digest}.npz"


def _checksum(pos: np.ndarray) -> str:
    """sha256 of the little-endian float64 bytes of ``pos``."""
    return hashlib.sha256(np.ascontiguousarray(pos, dtype="<f8").tobytes()).hexdigest()


def _write_atomic(path: Path, pos: np.ndarray, key: dict, noise: float) -> None:
    """Write ``pos`` and its metadata to ``path`` via a temp file and ``os.replace``."""
    meta = {"key": key, "shape": list(pos.shape), "sha256": _checksum(pos), "noise": noise}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, pos=pos, meta=np.array(json.dumps(meta, sort_keys=True)))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _read_checked(path: Path, key: dict) -> np.ndarray:
    """Load a cache entry; raise ValueError naming the problem if it is unusable."""
    try:
        with np.load(path, allow_pickle=False) as data:
            pos = np.array(data["pos"])
            meta = json.loads(str(data["meta"]))
    except Exception as err:  # zip, npy, json and key errors all mean "unreadable"
        raise ValueError(f"unreadable ({type(err).__name__}: {err})") from err
    shape = [key["n"], key["dim"]]
    problems = [
        ("key mismatch", meta.get("key") != key),
        ("shape mismatch", list(pos.shape) != shape or meta.get("shape") != shape),
        ("dtype is not float64", pos.dtype != np.float64),
        ("checksum mismatch", meta.get("sha256") != _checksum(pos)),
        ("positions outside the box", not (np.all(pos >= 0.0) and np.all(pos < key["box"]))),
    ]
    for what, bad in problems:
        if bad:
            raise ValueError(what)
    return pos


def glass(
    dim: int, n: int, n_ngb: float, seed: int, box: float = 1.0, cache_dir=None
) -> np.ndarray:
    """Relaxed glass from the cache, building and storing it (``relax_glass`` defaults) if needed.

    The cache lives in ``cache_dir``, else ``$JAXSPH_CACHE_DIR``, else ``~/.cache/jaxsph``. A
    corrupt, truncated or mismatched entry is reported with ``warnings.warn`` and rebuilt.
    """
    key = cache_key(dim, n, n_ngb, seed, box)
    path = _cache_path(Path(cache_dir) if cache_dir is not None else default_cache_dir(), key)
    if path.exists():
        try:
            return _read_checked(path, key)
        except ValueError as err:
            warnings.warn(f"glass cache entry {path} is invalid ({err}); rebuilding", stacklevel=2)
    pos = relax_glass(dim, n, n_ngb, seed, box)
    _write_atomic(path, pos, key, density_noise(pos, box, n_ngb, dim))
    return pos
