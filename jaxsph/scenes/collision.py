"""Colliding liquid slabs: strong compression towards the excluded-volume limit rho -> 1/b.

Two liquid slabs of density ``rho_liquid`` (width ``width`` each, centred at x = L/4 and 3L/4)
in a vapour of density ``rho_vapour`` move towards each other at ±``v_impact`` along x. In the
periodic box they meet at x = L/2 and at x = 0: a symmetric head-on collision whose shock
compresses the liquid. The van der Waals pressure ρkT/(1 - bρ) (paper Eq. 12) diverges as
ρ -> 1/b, so a well-resolved shock stays below 1/b; the run stops with a one-line error naming
step, time and particles if any density reaches it (a case of the stability matrix,
docs/accuracy.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxsph.scenes.lattice import layer, layer_cells
from jaxsph.scenes.registry import Scene, SceneSetup, register, scene_start, split

KEYS = {"rho_liquid": "float", "rho_vapour": "float", "width": "float", "v_impact": "float"}


def _layer(x0: float, length: float, rho: float, mass: float, dim: int, box: float, rng):
    """A lattice (jitter 2% of the spacing) of density rho filling x0 <= x < x0 + length."""
    step = (mass / rho) ** (1.0 / dim)
    pts = layer(x0, length, *layer_cells(length, rho, mass, dim, box), dim, box)
    return pts + rng.normal(0.0, 0.02 * step, pts.shape)


def two_slabs(n: int, dim: int, rho_liquid, rho_vapour, width, box=1.0, seed=0):
    """(pos, side) of about ``n`` equal-mass points: two liquid slabs in vapour; ``side`` is
    +1 for the slab at L/4, -1 for the one at 3L/4 and 0 for the vapour."""
    rng = np.random.default_rng(seed)
    rho_mean = (2 * width * rho_liquid + (box - 2 * width) * rho_vapour) / box
    mass = rho_mean * box**dim / n
    gap = 0.5 * box - width
    layers = [
        (0.25 * box - 0.5 * width, width, rho_liquid, 1),
        (0.25 * box + 0.5 * width, gap, rho_vapour, 0),
        (0.75 * box - 0.5 * width, width, rho_liquid, -1),
        (0.75 * box + 0.5 * width, gap, rho_vapour, 0),
    ]
    pos, side = [], []
    for x0, length, rho, s in layers:
        pts = _layer(x0, length, rho, mass, dim, box, rng)
        pos.append(pts)
        side.append(np.full(len(pts), s))
    return np.mod(np.concatenate(pos), box), np.concatenate(side), mass


def _defaults(dim: int) -> dict[str, Any]:
    return {
        "n": 2000 if dim == 2 else 8000,
        "n_ngb": 30.0 if dim == 2 else 60.0,
        "rho0": 0.5,  # not used: the mean density follows from the slabs
        "rho_liquid": 1.45,
        "rho_vapour": 0.1,
        "width": 0.2,
        "v_impact": 2.0,
        "T0": 0.8,
        "thermostat": False,
        "kappa": 0.01,
        "dt_max": 1e-3,
        "t_end": 0.3,
        "out_every": 0.01,
        "seed": 0,
        "dtype": "float64",
    }


def build(params: dict[str, Any]) -> SceneSetup:
    """The colliding-slab start for resolved ``params`` (T = T0 everywhere)."""
    from jaxsph.config import ConfigError

    cfg, p = split(params)
    if not 0 < p["width"] < 0.5 * cfg.box:
        raise ConfigError(f"invalid width = {p['width']!r}: allowed in (0, box/2)")
    if not 0 < p["rho_vapour"] < p["rho_liquid"] < 1.0 / cfg.b:
        raise ConfigError(
            f"invalid rho_vapour, rho_liquid = {p['rho_vapour']!r}, {p['rho_liquid']!r}: allowed "
            f"0 < rho_vapour < rho_liquid < 1/b = {1 / cfg.b:g}"
        )
    pos, side, mass = two_slabs(
        p["n"], cfg.dim, p["rho_liquid"], p["rho_vapour"], p["width"], cfg.box, p["seed"]
    )
    vel = np.zeros_like(pos)
    vel[:, 0] = side * p["v_impact"]
    return scene_start("collision", params, cfg, pos, mass, vel=vel)


COLLISION = register(
    Scene(
        name="collision",
        summary=(
            "two liquid slabs (rho 1.45) colliding head-on at ±v_impact (2.0) in vapour: strong "
            "compression towards rho = 1/b"
        ),
        defaults=_defaults,
        build=build,
        keys=KEYS,
    )
)
