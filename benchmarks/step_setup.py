"""The set-up shared by the step benchmarks (``step_throughput.py``, ``profile_step.py``): the
spinodal lattice start, the chunk compiled through JAX's ahead-of-time API, one timed chunk and
the pair statistics of a list. Imported by the scripts, which run from this folder
(``python benchmarks/NAME.py``)."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

#: default N_ngb per dimension (3D: the issue's case; 2D: the paper's 2D runs use 30-48)
DEFAULT_NGB = {2: 30.0, 3: 64.0}


def build(n_side: int, dim: int, dtype, n_ngb: float, blocks: int = 3, **cfg_changes):
    """(cfg, sim, carry, params, setup seconds) of the spinodal lattice start."""
    import jaxsph
    from jaxsph.config import Config
    from jaxsph.scenes.lattice import lattice

    pos = lattice(n_side, dim, jitter=0.1, seed=0)
    n = len(pos)
    cfg = Config(
        dim=dim, n_ngb=n_ngb, T0=0.8, thermostat=True, neighbour_blocks=blocks, **cfg_changes
    )
    t0 = time.perf_counter()
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / n, T=0.8, dtype=dtype)
    jax.block_until_ready(carry.state.pos)
    return cfg, sim, carry, cfg.params(dtype), time.perf_counter() - t0


def compile_chunk(sim, carry, params, steps: int):
    """(compiled chunk of ``steps`` steps, lower s, compile s) through jax's AOT API."""
    far = jnp.asarray(1e9, carry.state.time.dtype)
    t0 = time.perf_counter()
    lowered = sim.chunk_fn(steps).lower(carry, params, far)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    return compiled, t1 - t0, time.perf_counter() - t1


def run_chunk(compiled, carry, params):
    """(carry after the chunk, wall seconds)."""
    far = jnp.asarray(1e9, carry.state.time.dtype)
    t0 = time.perf_counter()
    out = compiled(carry, params, far)
    jax.block_until_ready(out)
    return out, time.perf_counter() - t0


def pair_statistics(sim, carry) -> dict:
    """Listed slots, listed pairs and real pairs of the current list, per particle.

    Real pairs: i != j with r_ij < max(h_i, h_j) (what the force pass needs); density pairs:
    r_ij < h_i (the gather of Eq. 5). Slots per real pair is the issue's storage measure."""
    s, nbrs, box = carry.state, carry.nbrs, sim.cfg.box
    idx, mask = (np.asarray(a) for a in nbrs.pairs.padded())
    pos, h = np.asarray(s.pos, np.float64), np.asarray(s.h, np.float64)
    n = len(pos)
    d = pos[:, None, :] - pos[idx]
    d -= box * np.round(d / box)
    r = np.sqrt(np.sum(d * d, axis=2))
    real = mask & (r < np.maximum(h[:, None], h[idx]))
    dens = mask & (r < h[:, None])
    slots = sim.spec.slots(n)
    return {
        "n": n,
        "layout": " + ".join(f"{r}x{k}" for r, k in sim.spec.layout(n)),
        "slots_pp": slots / n,
        "listed_pp": float(mask.sum()) / n,
        "real_pp": float(real.sum()) / n,
        "density_pp": float(dens.sum()) / n,
        "slots_per_real": slots / max(1.0, float(real.sum())),
        "listed_per_real": float(mask.sum()) / max(1.0, float(real.sum())),
    }
