"""Small particle systems shared by the engine tests."""

import numpy as np

import jaxsph
from jaxsph.config import Config
from jaxsph.scenes.lattice import lattice


def jittered(n_side, dim, jitter=0.15, seed=1):
    return lattice(n_side, dim, jitter=jitter, seed=seed)


def setup_system(
    cfg: Config, n_side: int, *, rho0=0.5, T=None, u=None, vel_amp=0.0, seed=1, jitter=0.15
):
    pos = jittered(n_side, cfg.dim, jitter, seed)
    n = len(pos)
    vel = None
    if vel_amp:
        vel = np.random.default_rng(seed + 7).normal(0.0, vel_amp, pos.shape)
        vel -= vel.mean(axis=0)
    return jaxsph.setup(cfg, pos, rho0 / n, vel=vel, T=T, u=u)


def set_args(base: dict, **changes) -> list:
    """``--set key=value`` command-line arguments for ``base`` updated with ``changes``."""
    out = []
    for key, value in {**base, **changes}.items():
        out += ["--set", f"{key}={value}"]
    return out
