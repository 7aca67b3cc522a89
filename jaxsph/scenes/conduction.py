"""Thermal-conduction test scenes (docs/equations.md §8; paper Sec. III A, Fig. 1 and 2).

A homogeneous liquid at rho0 = 1.5 on a glass, hot on one half of the box: T_left = 0.8 for
x < L/2, T_right = 1.0 for x > L/2. Internal energies are set from the *nominal* density,
u_i = k T_init(x_i) - a rho0, so the SPH temperature carries the density noise a (rho_i - rho0)/k.

- ``conduction``: particles held at rest (``Config(fixed_particles=True)``); with
  ``thermostat=true`` the scaling thermostat holds the mean at T0 = 0.9 (the conserved mean).
- ``conduction-dynamic``: the same start with the particles released.

The defaults run on a laptop: 2D, N = 4096, N_ngb = 40 to t = 5 (the static test in seconds,
the dynamic one, whose Courant step is ~7e-4, in minutes); ``dim=3`` gives N = 8000, N_ngb = 60
(docs/accuracy.md: profiles to 6e-4). The paper's 3D N = 1e4, N_ngb = 250, dt_max = 1e-4 is
the ``paper`` preset (:mod:`jaxsph.presets`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxsph.presets import scene_presets
from jaxsph.scenes.registry import Scene, SceneSetup, particle_mass, register, scene_start, split

KEYS = {"T_left": "float", "T_right": "float"}

#: Laptop sizes per dimension (the paper's 3D N = 1e4, N_ngb = 250 is the ``paper`` preset).
_SIZES = {
    2: {"n": 4096, "n_ngb": 40.0},
    3: {"n": 8000, "n_ngb": 60.0},
}


def step_temperature(x, box: float, T_left: float, T_right: float) -> np.ndarray:
    """T_init(x): T_left for x < box/2, T_right otherwise."""
    return np.where(np.asarray(x) < 0.5 * box, T_left, T_right)


def _defaults(dim: int, *, fixed: bool) -> dict[str, Any]:
    return {
        **_SIZES[dim],
        "rho0": 1.5,
        "T0": 0.9,
        "T_left": 0.8,
        "T_right": 1.0,
        "kappa": 0.01,
        "thermostat": False,
        "fixed_particles": fixed,
        "dt_max": 1e-3,
        "t_end": 5.0,
        "out_every": 0.25,
        "seed": 0,
        "dtype": "float64",
    }


def build(name: str, params: dict[str, Any]) -> SceneSetup:
    """The conduction start for resolved ``params``."""
    from jaxsph.scenes.glass import glass  # jax-md import deferred: `jaxsph scenes` stays fast

    cfg, p = split(params)
    pos = glass(
        cfg.dim, p["n"], cfg.n_ngb, p["seed"], box=cfg.box, memory_limit_gb=cfg.memory_limit_gb
    )
    T_init = step_temperature(pos[:, 0], cfg.box, p["T_left"], p["T_right"])
    u = cfg.k_B * T_init - cfg.a * p["rho0"]
    return scene_start(
        name, params, cfg, pos, particle_mass(p["rho0"], cfg.box, cfg.dim, p["n"]), u=u
    )


CONDUCTION = register(
    Scene(
        name="conduction",
        summary=(
            "static thermal interface: rho0 = 1.5, T 0.8 | 1.0 at x = L/2, particles held at "
            "rest; thermostat=true holds T0 = 0.9 (--preset paper: 3D N = 1e4, n_ngb = 250)"
        ),
        defaults=lambda dim: _defaults(dim, fixed=True),
        build=lambda params: build("conduction", params),
        keys=KEYS,
        presets=scene_presets("conduction"),
    )
)

CONDUCTION_DYNAMIC = register(
    Scene(
        name="conduction-dynamic",
        summary="the conduction interface with the particles released (Fig. 2: T, u, rho profiles)",
        defaults=lambda dim: _defaults(dim, fixed=False),
        build=lambda params: build("conduction-dynamic", params),
        keys=KEYS,
        presets=scene_presets("conduction-dynamic"),
    )
)
