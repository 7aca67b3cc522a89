"""Glass-like initial conditions in a periodic box (paper Sec. III), with an on-disk cache.

Uniform random positions are relaxed "with an artificial repulsive force until nearly
equilibrated". All particles share one support radius ``h0`` from the fixed-kernel-mass condition
at the mean density, ``volume_factor(dim) h0^dim n / box^dim = n_ngb`` (docs/equations.md §3).
In units where the nominal density is 1 (``m = box^dim / n``) the acceleration is the SPH
momentum equation

    a_i = -sum_j m (A_i + A_j) grad_i W(r_ij, h0),    A_i = p0 / rho_i^2 + (rho_i - mean(rho)),

i.e. m a_i = -dE/dr_i with ``E = m sum_i [-p0 / rho_i + (rho_i - mean(rho))^2 / 2]``:

- the constant-pressure term (the suggested "artificial repulsive force") spreads the random
  start into a well separated distribution; alone it stalls near sigma_rho/rho ~ 3e-3;
- the density-variance term drives sigma_rho down directly; alone it lets pairs in underdense
  regions attract (A_i + A_j < 0) and merge into "heavy particles" whose fixed-h density looks
  uniform while the adaptive-h noise stays ~2e-2.

``p0`` is annealed from 1 to a small floor ``p_min`` (halving every ``p_half`` steps). The
dynamics are velocity damped and run in jit-compiled ``lax.scan`` chunks over the engine's
cell-search neighbour list (sized and memory-guarded as a run's); a chunk whose list
overflowed is redone after reallocating with more room.

The fully relaxed glass is much quieter than the paper's (2D, N = 2000, n_ngb = 30: 1.7e-4
against sigma_rho/rho ~ 1.1e-3, docs/equations.md §10), and spinodal growth starts from that noise.
``noise_target`` stops the relaxation instead at the first step whose adaptive-h SPH noise
(:func:`density_noise`, what the simulation sees) is at or below the target: the chunk in which
the in-jit fixed-h0 noise first comes within 10% of it is replayed one step at a time (the
fixed-h0 noise is 1-8% below the adaptive one there), each step then measured by the engine's
own h solve (:class:`DensityNoise`). A
damped step can lower the noise by up to ~15% early in the anneal, so the last step is cut
short: the positions are moved the fraction of it (found by bisection) that reaches the target.
It is a relaxation stopped early, not added white noise: the density field keeps the glass's
spectrum.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import warnings
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax_md import space

from jaxsph.config import Config
from jaxsph.engine.sizing import fit_neighbours, grown_spec, solve_density
from jaxsph.io.atomic import atomic_path
from jaxsph.io.cache_dir import default_cache_dir
from jaxsph.neighbours.lists import NeighbourBuilder, NeighbourSpec
from jaxsph.neighbours.pairs import map_blocks, pair_separations, row_values
from jaxsph.physics import kernel
from jaxsph.physics.density import density_sums

#: Changes whenever the relaxation changes its output; part of the cache key.
ALGORITHM_VERSION = "glass-v3"


#: With a noise target, the step-by-step replay starts once the in-jit fixed-h0 noise is within
#: this factor of the target (the adaptive-h noise that is tested is 1-8% above the fixed-h0
#: one near 1e-3), and gives up (returning the lowest-noise state) after this many chunks.
NEAR_TARGET = 1.1
MAX_STEPWISE = 3
#: Bisections of the last step (each one host-side noise measurement).
PARTIAL_ITERS = 6


class RelaxState(NamedTuple):
    """Positions and velocities of the relaxation dynamics (a pytree)."""

    pos: jax.Array
    vel: jax.Array


def support_radius(dim: int, n: int, n_ngb: float, box: float = 1.0) -> float:
    """Uniform support radius h0 from volume_factor(dim) h0^dim n / box^dim = n_ngb."""
    return float(kernel.nominal_h(n / box**dim, 1.0, n_ngb, dim))


def _wrap(pos: np.ndarray, box: float) -> np.ndarray:
    """Positions mapped into [0, box) (``np.mod`` alone can round up to ``box``)."""
    pos = np.mod(pos, box)
    return np.where(pos < box, pos, 0.0)


def random_positions(dim: int, n: int, seed: int, box: float = 1.0) -> np.ndarray:
    """Uniform random start in [0, box)^dim from ``numpy.random.default_rng(seed)``."""
    return _wrap(np.random.default_rng(seed).uniform(0.0, box, size=(n, dim)), box)


def _density_pass(pos, pairs, box, mass, h0, dim):
    """Summation density at the fixed h0 (paper Eq. 5 with the self term, no bias correction):
    the engine's :func:`~jaxsph.physics.density.density_sums` over ``pairs``."""
    n = pos.shape[0]
    h = jnp.full(n, h0, pos.dtype)
    m = jnp.full(n, mass, pos.dtype)
    return density_sums(h, pos, m, 0.0, pairs, box, _density_config(dim))[0]


_fixed_h_density = jax.jit(_density_pass, static_argnums=(2, 3, 4, 5))


def _acceleration(pos, nbrs, box, mass, h0, dim, p0):
    """Relaxation acceleration a_i (module docstring) and the fixed-h0 density rho_i."""
    rho = _density_pass(pos, nbrs.pairs, box, mass, h0, dim)
    a = p0 / rho**2 + (rho - jnp.mean(rho))

    def block(b):
        comps, r2 = pair_separations(pos, b.idx, box, b.rows)
        r = jnp.where(b.mask, jnp.sqrt(r2), 0.0)
        a_ij = row_values(a, b.rows)[:, None] + a[b.idx]
        coef = jnp.where(b.mask, mass * a_ij * kernel.f_grad(r, h0, dim), 0.0)
        return jnp.stack([-jnp.sum(coef * d, axis=1) for d in comps], axis=1)

    return map_blocks(block, nbrs.pairs), rho


def _neighbour_config(dim: int, memory_limit_gb: float | None) -> Config:
    """The list settings of the relaxation: one padded block (the density is uniform)."""
    return Config(dim=dim, neighbour_blocks=1, memory_limit_gb=memory_limit_gb)


def _density_config(dim: int, box: float = 1.0, n_ngb: float = 250.0, memory_limit_gb=None):
    """The engine settings of the glass's densities: equal masses and no Dehnen-Aly
    correction (it only rescales the density at fixed h), h solved to 1e-12 (a noise near 1e-3
    is then exact to ~1e-9 relative); Newton from a nearly uniform h converges in a few steps."""
    return Config(
        dim=dim,
        box=float(box),
        n_ngb=float(n_ngb),
        bias_correction=False,
        h_tol=1e-12,
        h_init_iters=8,
        h_extra_iters=40,
        memory_limit_gb=memory_limit_gb,
    )


def glass_neighbours(dyn, pos, memory_limit_gb=None) -> tuple[NeighbourSpec, object]:
    """The engine's one-level cell-search list of radius h0 + skin at ``pos``, sized (and
    checked by the memory guard) like a run's: (spec, neighbours)."""
    cfg = _neighbour_config(dyn.dim, memory_limit_gb)
    spec = NeighbourSpec(box=dyn.box, skin=dyn.skin * dyn.h0, margin=0.0, k_max=8)
    return fit_neighbours(cfg, pos, jnp.full(pos.shape[0], dyn.h0, pos.dtype), spec)


@dataclasses.dataclass(frozen=True)
class Dynamics:
    """Static settings of the jitted relaxation (lengths in units of h0, time unit h0).

    Hashable: it keys the cache of compiled functions.
    """

    dim: int
    n: int
    box: float
    h0: float
    dt: float = 0.4
    damping: float = 0.95
    skin: float = 0.25
    max_dx: float = 0.0125
    chunk: int = 50


@functools.lru_cache(maxsize=8)
def _compiled(dyn: Dynamics, spec: NeighbourSpec):
    """``chunk_fn`` for ``dyn`` and list ``spec``; memoised so repeated relaxations skip
    compiling.

    ``chunk_fn(state, nbrs, p0[chunk]) -> (state, nbrs, noise)`` runs ``dyn.chunk`` damped steps:
    v <- damping v + dt a; x <- x + dt v, each displacement capped at ``max_dx``. ``noise`` is
    sigma/mean of the fixed-h0 density of the final state.
    """
    h0, box, dim = dyn.h0, dyn.box, dyn.dim
    mass, dt, max_dx = box**dim / dyn.n, dyn.dt * h0, dyn.max_dx * h0
    _, shift_fn = space.periodic(box)
    builder = NeighbourBuilder(spec, dyn.n, dim)

    def step(carry, p0):
        state, nbrs = carry
        nbrs = builder.update(nbrs, state.pos, jnp.full(dyn.n, h0, state.pos.dtype))
        acc, rho = _acceleration(state.pos, nbrs, box, mass, h0, dim, p0)
        vel = dyn.damping * state.vel + dt * acc
        norm = dt * jnp.sqrt(jnp.sum(vel * vel, axis=1, keepdims=True))
        vel = vel * jnp.minimum(1.0, max_dx / jnp.maximum(norm, 1e-300))
        return (RelaxState(shift_fn(state.pos, dt * vel), vel), nbrs), None

    @jax.jit
    def chunk_fn(state, nbrs, p0):
        (state, nbrs), _ = lax.scan(step, (state, nbrs), p0)
        nbrs = builder.update(nbrs, state.pos, jnp.full(dyn.n, h0, state.pos.dtype))
        rho = _density_pass(state.pos, nbrs.pairs, box, mass, h0, dim)
        return state, nbrs, jnp.std(rho) / jnp.mean(rho)

    return chunk_fn


def _pressure_schedule(start: int, n_steps: int, p_min: float, p_half: float) -> np.ndarray:
    """p0 for steps start .. start + n_steps - 1: max(p_min, 2^(-step / p_half))."""
    return np.maximum(p_min, 0.5 ** (np.arange(start, start + n_steps) / p_half))


def relax_glass(
    dim: int,
    n: int,
    n_ngb: float,
    seed: int,
    box: float = 1.0,
    steps: int = 1500,
    chunk: int = 50,
    dt: float = 0.4,
    damping: float = 0.95,
    p_min: float | None = None,
    p_half: float = 35.0,
    skin: float = 0.25,
    max_dx: float = 0.0125,
    tol: float = 0.01,
    patience: int = 2,
    log=None,
    noise_target: float | None = None,
    memory_limit_gb: float | None = None,
) -> np.ndarray:
    """Relax uniform random positions into a glass in a periodic box (dim = 1, 2 or 3).

    **Arguments:**
    - `dim, n, n_ngb`: dimension, particle number, kernel neighbour number (fixes h0).
    - `seed`: seed of the random start (``random_positions``).
    - `box`: box side; positions lie in [0, box)^dim.
    - `steps`: maximum number of damped steps.
    - `chunk`: steps per jitted chunk; noise and overflow are checked between chunks.
    - `dt`: step in units of h0 (time unit h0, nominal density 1); 0.4 is stable in 1-3D.
    - `damping`: fraction of the velocity kept per step (0: plain gradient descent).
    - `p_min, p_half`: floor and halving time (steps) of the annealed pressure p0; the default
      floor is 3e-3 in 2D/3D and 0.1 in 1D (where a lower floor can trap coincident pairs, and
      the relaxed state is the regular lattice).
    - `skin`: neighbour-list skin in units of h0.
    - `max_dx`: cap on a particle's displacement per step, in units of h0; it tames the random
      start and so limits the (costly) neighbour-list rebuilds there.
    - `tol, patience`: once p0 = p_min, stop when ``patience`` chunks in a row lower the best
      fixed-h0 noise by less than the fraction ``tol``.
    - `log`: optional callable ``log(step, p0, noise)`` called after every chunk.
    - `noise_target`: if given (> 0), stop at the first step whose adaptive-h noise
      sigma_rho/rho (:func:`density_noise`) is <= this (module docstring); a target below what
      the full relaxation reaches gives the fully relaxed glass.
    - `memory_limit_gb`: the memory guard's limit for the relaxation's neighbour lists
      (None: the available memory; ``Config.memory_limit_gb``).

    **Returns:** float64 positions [n, dim] in [0, box)^dim: the lowest-noise state seen, or
    with ``noise_target`` the first state at or below the target.
    """
    h0 = support_radius(dim, n, n_ngb, box)
    if not h0 < 0.5 * box:
        raise ValueError(f"h0 = {h0:.3g} is not below box/2: use more particles or fewer n_ngb")
    if noise_target is not None and not 0.0 < noise_target < 1.0:
        raise ValueError(f"noise_target = {noise_target!r} is not in (0, 1)")
    p_min = (0.1 if dim == 1 else 3e-3) if p_min is None else p_min
    dyn = Dynamics(dim, n, float(box), h0, dt, damping, skin, max_dx, chunk)
    with jax.enable_x64(True):
        pos = jnp.asarray(random_positions(dim, n, seed, box))
        spec, nbrs = glass_neighbours(dyn, pos, memory_limit_gb)
        measure = None
        if noise_target is not None:  # lists of about the relaxation's radius: start from its grid
            measure = DensityNoise(
                dim, n, box, n_ngb, memory_limit_gb=memory_limit_gb, grid=spec.grid
            )
        args = (steps, p_min, p_half, tol, patience, log, noise_target, measure)
        return relax_with(dyn, spec, nbrs, pos, *args, memory_limit_gb=memory_limit_gb)


def relax_with(
    dyn: Dynamics,
    spec,
    nbrs,
    pos,
    steps,
    p_min,
    p_half,
    tol,
    patience,
    log,
    noise_target=None,
    measure=None,
    memory_limit_gb=None,
):
    """Run chunks from ``pos`` with the given list ``spec`` and neighbours ``nbrs`` (from
    :func:`glass_neighbours`, or any list of that radius) until the stopping rule of
    :func:`relax_glass` (x64 enabled); an overflowing list is grown and the chunk redone.

    With ``noise_target``, the chunk whose fixed-h0 noise first falls to ``NEAR_TARGET`` times
    the target is replayed step by step; the first step after which ``measure(pos)`` (the
    host-side adaptive-h noise) is at or below the target is cut short by
    :func:`_partial_step`.
    """
    chunk_fn = _compiled(dyn, spec)
    state = RelaxState(pos, jnp.zeros_like(pos))
    best_pos, best, stale, done = np.asarray(pos), np.inf, 0, 0
    near = -np.inf if noise_target is None else NEAR_TARGET * noise_target
    stepwise = 0  # steps replayed one at a time since the target came near
    while done < steps and stale < patience and stepwise <= MAX_STEPWISE * dyn.chunk:
        length = 1 if stepwise else dyn.chunk
        p0 = _pressure_schedule(done, length, p_min, p_half)
        new_state, new_nbrs, noise = chunk_fn(state, nbrs, jnp.asarray(p0))
        if bool(new_nbrs.overflow):  # redo the chunk with larger lists (memory guarded)
            cfg = _neighbour_config(dyn.dim, memory_limit_gb)
            spec, nbrs = fit_neighbours(
                cfg, state.pos, nbrs.h_ref, grown_spec(cfg, spec, new_nbrs, state)
            )
            chunk_fn = _compiled(dyn, spec)
            continue
        noise = float(noise)
        if noise <= near and not stepwise:
            stepwise = 1  # replay this chunk from its start, one step at a time
            continue
        before, state, nbrs, done = state.pos, new_state, new_nbrs, done + length
        if stepwise:
            stepwise += 1
            if noise <= near and measure(state.pos) <= noise_target:
                return _partial_step(before, state.pos, dyn.box, noise_target, measure)
        elif p0[0] <= p_min:
            stale = stale + 1 if noise > best * (1.0 - tol) else 0
        if noise < best:
            best_pos, best = np.asarray(state.pos), noise
        if log is not None:
            log(done, float(p0[-1]), noise)
    return _wrap(best_pos, dyn.box)


def _partial_step(before, after, box, target, measure, iters=PARTIAL_ITERS) -> np.ndarray:
    """The fraction lam of the last step, before + lam (after - before), whose noise is the target.

    Bisection on lam in [0, 1] (``measure(after) <= target < measure(before)``; the step is
    taken along the minimum-image displacement), so the stop lands within 2^-iters of one
    step's noise change of the target; returns the wrapped positions at the lower-noise end.
    """
    before = np.asarray(before, dtype=np.float64)
    delta = np.asarray(after, dtype=np.float64) - before
    delta -= box * np.round(delta / box)
    lo, hi = 0.0, 1.0  # noise(lo) > target >= noise(hi)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if measure(_wrap(before + mid * delta, box)) <= target:
            hi = mid
        else:
            lo = mid
    return _wrap(before + hi * delta, box)


class DensityNoise:
    """Relative density noise sigma_rho / mean(rho) of the SPH summation density of n equal
    masses in the periodic box [0, box)^dim: ``DensityNoise(dim, n, box, n_ngb)(pos)``.

    With ``adaptive`` (default, as in the simulation) every h_i solves the fixed-kernel-mass
    condition V_d h_i^dim rho_i = n_ngb m (docs/equations.md §3) by the engine's own solve and
    lists (:func:`jaxsph.engine.sizing.solve_density`, memory guarded); otherwise all h = h0.
    No Dehnen-Aly correction (it only rescales the density at fixed h).

    The object keeps the list shape it last used, so that measuring many nearby states (the
    glass builder's stop at a noise target) compiles the list and the solve once; ``grid``: a
    cell grid for its first list (the relaxation's), instead of measuring one.
    """

    def __init__(self, dim, n, box, n_ngb, adaptive=True, memory_limit_gb=None, grid=None):
        self.dim, self.n, self.box, self.n_ngb = int(dim), int(n), float(box), float(n_ngb)
        self.adaptive = adaptive
        self.cfg = _density_config(dim, box, n_ngb, memory_limit_gb)
        self.spec = None
        self.grid = grid  # the first list's cell grid (None: measured at the first call)

    def __call__(self, pos) -> float:
        pos = _wrap(np.asarray(pos, dtype=np.float64), self.box)
        mass = self.box**self.dim / self.n
        with jax.enable_x64(True):
            x = jnp.asarray(pos)
            if self.adaptive:
                m = jnp.full(self.n, mass)
                self.spec, _, dens = solve_density(self.cfg, x, m, self.n_ngb, self.spec, self.grid)
                rho = dens.rho
            else:
                h0 = support_radius(self.dim, self.n, self.n_ngb, self.box)
                dyn = Dynamics(self.dim, self.n, self.box, h0)
                _, nbrs = glass_neighbours(dyn, x, self.cfg.memory_limit_gb)
                rho = _fixed_h_density(x, nbrs.pairs, self.box, mass, h0, self.dim)
            return float(jnp.std(rho) / jnp.mean(rho))


def density_noise(
    pos: np.ndarray, box: float, n_ngb: float, dim: int, adaptive: bool = True
) -> float:
    """Relative density noise sigma_rho / mean(rho) at ``pos`` (:class:`DensityNoise`, once)."""
    pos = np.asarray(pos)
    return DensityNoise(dim, pos.shape[0], box, n_ngb, adaptive)(pos)


# --- on-disk cache -----------------------------------------------------------------------------


def cache_key(
    dim: int, n: int, n_ngb: float, seed: int, box: float, noise_target: float | None = None
) -> dict:
    """Everything that determines a cached glass, including the algorithm version.

    A ``noise_target`` (the stopped relaxation) is part of the key; the fully relaxed glass
    (``None``) keeps the key it always had, so existing cache entries stay valid.
    """
    key = {
        "dim": int(dim),
        "n": int(n),
        "n_ngb": float(n_ngb),
        "seed": int(seed),
        "box": float(box),
        "version": ALGORITHM_VERSION,
    }
    if noise_target is not None:
        key["noise_target"] = float(noise_target)
    return key


def cache_path(cache_dir: Path, key: dict) -> Path:
    """Entry file: readable parameters plus a hash of the canonical key."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    return Path(cache_dir) / f"glass_{key['dim']}d_n{key['n']}_ngb{key['n_ngb']:g}_{digest}.npz"


def _checksum(pos: np.ndarray) -> str:
    """sha256 of the little-endian float64 bytes of ``pos``."""
    return hashlib.sha256(np.ascontiguousarray(pos, dtype="<f8").tobytes()).hexdigest()


def write_entry(path: Path, pos: np.ndarray, key: dict, noise: float) -> None:
    """Write ``pos`` with its metadata (key, shape, sha256, noise) atomically."""
    meta = {"key": key, "shape": list(pos.shape), "sha256": _checksum(pos), "noise": noise}
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, pos=pos, meta=np.array(json.dumps(meta, sort_keys=True)))


def read_entry(path: Path, key: dict) -> np.ndarray:
    """Load and check a cache entry; raise ValueError naming the problem if it is unusable."""
    try:
        with np.load(path, allow_pickle=False) as data:
            pos, meta = np.array(data["pos"]), json.loads(str(data["meta"]))
    except Exception as err:  # zip, npy, json and key errors all mean "unreadable"
        raise ValueError(f"unreadable: {type(err).__name__}: {err}") from err
    shape = [key["n"], key["dim"]]
    checks = [
        ("key mismatch", meta.get("key") == key),
        ("shape mismatch", list(pos.shape) == shape and meta.get("shape") == shape),
        ("dtype is not float64", pos.dtype == np.float64),
        ("checksum mismatch", meta.get("sha256") == _checksum(pos)),
        ("positions outside the box", bool(np.all((pos >= 0.0) & (pos < key["box"])))),
    ]
    for problem, ok in checks:
        if not ok:
            raise ValueError(problem)
    return pos


def glass(
    dim: int,
    n: int,
    n_ngb: float,
    seed: int,
    box: float = 1.0,
    cache_dir=None,
    noise_target: float | None = None,
    memory_limit_gb: float | None = None,
) -> np.ndarray:
    """A relaxed glass (``relax_glass`` defaults) from the on-disk cache, built if missing.

    ``noise_target`` (> 0) stops the relaxation at that adaptive-h sigma_rho/rho (module
    docstring); ``None`` or 0 relaxes fully. The cache is ``cache_dir``, else
    ``$JAXSPH_CACHE_DIR``, else ``~/.cache/jaxsph``. A corrupt, truncated or mismatched entry
    is reported with ``warnings.warn``, rebuilt and overwritten. ``memory_limit_gb``: the
    memory guard's limit for building it (``relax_glass``).
    """
    noise_target = noise_target or None  # 0 means fully relaxed
    key = cache_key(dim, n, n_ngb, seed, box, noise_target)
    path = cache_path(Path(cache_dir) if cache_dir is not None else default_cache_dir(), key)
    if path.exists():
        try:
            return read_entry(path, key)
        except ValueError as err:
            warnings.warn(f"glass cache entry {path} is invalid ({err}); rebuilding", stacklevel=2)
    pos = relax_glass(
        dim, n, n_ngb, seed, box, noise_target=noise_target, memory_limit_gb=memory_limit_gb
    )
    write_entry(path, pos, key, density_noise(pos, box, n_ngb, dim))
    return pos
