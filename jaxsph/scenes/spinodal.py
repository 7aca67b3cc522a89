"""Spinodal-decomposition scenes (docs/equations.md §9, §10; paper Sec. III B).

A homogeneous fluid at rho0 = 0.5 on a glass, quenched to T0: u_i = k T0 - a rho_i with the SPH
density (``setup(..., T=T0)``), so every particle starts exactly at T0
(docs/equations.md §12, item 6).

- ``spinodal``: one quench (T0 = 0.8, thermostat on; ``thermostat=false`` for the nt run).
- ``default``: the embedded 2D default of ``jaxsph run`` (a few minutes on two CPU cores).
- ``quench-sweep``: ``spinodal`` for each of ``T0s``, each in its own subdirectory
  ``T0_0.80/``: one after another, or all in one compiled ``vmap`` with ``batched=true``.
- ``seed-sweep``: ``spinodal`` for each glass seed of ``seeds`` (``seed_3/``), batched by
  default: an ensemble whose report gives the mean and spread of t_D and of the growth
  exponent.
- ``nucleation``: T0 = 1.1, just below T_c = 32/27 (droplets nucleate).

The defaults run on a laptop: 2D, N = 2000, N_ngb = 30 with the adaptive timestep (dt_max =
2e-3; after demixing the Eq. 13 Courant criterion binds at dt ~ 7e-4), to t_end = 5 (the
sweeps: four members to t = 1.5; ``default``: t = 3). ``dim=3`` gives N = 8000, N_ngb = 60 at
the same dt_max (about 8 times the pair work per step). The paper's configuration (3D, N =
1e5, N_ngb = 250, dt_max = 1e-4, to t = 20; GPU scale) is the ``paper`` preset
(:mod:`jaxsph.presets`).

The glass's relaxation is stopped at the paper's density noise, sigma_rho/rho = ``glass_noise``
= 1.1e-3 by default (docs/equations.md §10; :func:`jaxsph.scenes.glass.glass`), since spinodal
growth and so t_D start from that noise; ``glass_noise=0`` relaxes the glass fully (1.7e-4 in 2D at
N = 2000, n_ngb = 30: the start of every run before this key existed).
"""

from __future__ import annotations

from typing import Any

from jaxsph.config import ConfigError
from jaxsph.presets import PAPER_T0S as PAPER_T0S  # the paper's quench temperatures
from jaxsph.presets import scene_presets
from jaxsph.scenes.registry import Scene, SceneSetup, particle_mass, register, scene_start, split

#: The paper's glass noise sigma_rho/rho (docs/equations.md §10: 5.7e-4 absolute at rho0 = 0.5).
PAPER_GLASS_NOISE = 1.1e-3

#: The scene key every spinodal scene has: the glass's target sigma_rho/rho (0: fully relaxed).
KEYS = {"glass_noise": "float"}

#: Laptop sizes per dimension (the paper's 3D N = 1e5, N_ngb = 250 is the ``paper`` preset).
_SIZES = {
    2: {"n": 2000, "n_ngb": 30.0, "dt_max": 2e-3},
    3: {"n": 8000, "n_ngb": 60.0, "dt_max": 2e-3},
}

#: The embedded default: thermostat, to t = 3 (2D: about 3 minutes on two CPU cores).
DEFAULT_RUN = {"t_end": 3.0, "out_every": 0.05}

#: The quench sweep's default T0s: four of the paper's that demix by t = 1.5 at 2D N = 2000
#: (t_D = 0.16 ... 1.3, docs/accuracy.md); the ``paper`` preset has all ten.
SWEEP_T0S = (0.6, 0.7, 0.8, 0.9)

#: End time and output interval of the sweeps' laptop default (four members).
SWEEP_RUN = {"t_end": 1.5, "out_every": 0.05}


def _defaults(dim: int, **changes) -> dict[str, Any]:
    base = {
        **_SIZES[dim],
        "rho0": 0.5,
        "T0": 0.8,
        "thermostat": True,
        "kappa": 0.01,
        "alpha": 1.0,
        "t_end": 5.0,
        "out_every": 0.1,
        "seed": 0,
        "dtype": "float64",
        "glass_noise": PAPER_GLASS_NOISE,
    }
    return {**base, **changes}


def build(name: str, params: dict[str, Any]) -> SceneSetup:
    """The quenched homogeneous start for resolved ``params``."""
    from jaxsph.scenes.glass import glass  # jax-md import deferred: `jaxsph scenes` stays fast

    cfg, p = split(params)
    noise = p["glass_noise"]
    if not 0.0 <= noise < 0.1:
        raise ConfigError(
            f"invalid glass_noise = {noise!r}: allowed in [0, 0.1) (0: fully relaxed)"
        )
    pos = glass(
        cfg.dim,
        p["n"],
        cfg.n_ngb,
        p["seed"],
        box=cfg.box,
        noise_target=noise or None,
        memory_limit_gb=cfg.memory_limit_gb,
    )
    return scene_start(name, params, cfg, pos, particle_mass(p["rho0"], cfg.box, cfg.dim, p["n"]))


def member_dir(T0: float) -> str:
    """Subdirectory of one sweep member: ``T0_0.80`` (more digits only when needed)."""
    text = f"{T0:.2f}"
    return f"T0_{text if float(text) == T0 else repr(float(T0))}"


def _members(params, key, values, dirname, what):
    members = [(dirname(v), {**params, key: v}) for v in values]
    names = [m for m, _ in members]
    if len(set(names)) != len(names):
        raise ConfigError(f"invalid {key}s = {tuple(values)!r}: allowed distinct {what}")
    return members


def sweep_members(params: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """(subdirectory, parameters) of each quench-sweep member, in the order of ``T0s``."""
    return _members(params, "T0", params["T0s"], member_dir, "temperatures")


def seed_members(params: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """(subdirectory, parameters) of each seed-sweep member, in the order of ``seeds``."""
    return _members(params, "seed", params["seeds"], lambda s: f"seed_{s}", "seeds")


def _spinodal_scene(name: str, summary: str, defaults, keys=KEYS, members=None) -> Scene:
    """Register a scene of the spinodal set-up (2D by default, with its presets)."""
    return register(
        Scene(
            name=name,
            summary=summary,
            defaults=defaults,
            build=lambda params: build(name, params),
            keys=keys,
            members=members,
            presets=scene_presets(name),
        )
    )


SPINODAL = _spinodal_scene(
    "spinodal",
    (
        "quench of rho0 = 0.5 to T0 = 0.8 with thermostat (thermostat=false for nt); "
        "--preset paper: the paper's 3D N = 1e5 to t = 20 (GPU scale)"
    ),
    _defaults,
)

DEFAULT = _spinodal_scene(
    "default",
    (
        "what `jaxsph run` runs: 2D spinodal at T0 = 0.8 with thermostat, N = 2000, "
        "n_ngb = 30, to t = 3 (about 3 min on 2 CPU cores)"
    ),
    lambda dim: _defaults(dim, **DEFAULT_RUN),
)

QUENCH_SWEEP = _spinodal_scene(
    "quench-sweep",
    (
        "spinodal for each T0 in T0s (default 0.6, 0.7, 0.8, 0.9; --preset paper: the "
        "paper's ten), each in OUT/T0_0.80/ ...: one after another, or in one compiled "
        "call with batched=true"
    ),
    lambda dim: _defaults(dim, T0s=SWEEP_T0S, batched=False, **SWEEP_RUN),
    keys={**KEYS, "T0s": "floats", "batched": "bool"},
    members=sweep_members,
)

SEED_SWEEP = _spinodal_scene(
    "seed-sweep",
    (
        "spinodal for each glass seed in seeds (default 0 ... 3), batched in one compiled "
        "call; the report gives the mean and spread of t_D and of the growth exponent"
    ),
    lambda dim: _defaults(dim, seeds=(0, 1, 2, 3), batched=True, **SWEEP_RUN),
    keys={**KEYS, "seeds": "ints", "batched": "bool"},
    members=seed_members,
)

NUCLEATION = _spinodal_scene(
    "nucleation",
    (
        "spinodal set-up at T0 = 1.1, just below T_c, where droplets nucleate: slowly, the "
        "default's t = 5 is a short look; --preset paper runs 3D N = 1e5 to t = 50"
    ),
    lambda dim: _defaults(dim, T0=1.1),
)
