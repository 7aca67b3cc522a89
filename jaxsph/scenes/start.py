"""One-call helpers over the scene registry: a scene's parameters, its start, its simulation."""

from __future__ import annotations

from typing import Any

from jaxsph.config import run_dtype
from jaxsph.engine.simulation import setup
from jaxsph.scenes import registry
from jaxsph.scenes.registry import SceneSetup


def scene_parameters(name: str, preset: str | None = None, **overrides: Any) -> dict[str, Any]:
    """Every resolved parameter of scene ``name``: its defaults for ``dim``, then the keys of
    ``preset`` (e.g. ``"paper"``, :mod:`jaxsph.presets`), then ``overrides`` (any Config
    field or scene key, e.g. ``dim=3, n=8000, T0=0.7``)."""
    return registry.resolve(registry.get_scene(name), overrides, preset=preset)


def build_scene(name: str, preset: str | None = None, **overrides: Any) -> SceneSetup:
    """The start of scene ``name``: config, positions, masses, u or T, output times
    (:class:`~jaxsph.scenes.SceneSetup`); a sweep scene is refused (build one member).
    ``preset`` and ``overrides``: see :func:`scene_parameters`."""
    scene = registry.get_scene(name)
    if scene.members is not None:
        raise registry.ConfigError(
            f"scene {name!r} is a sweep of runs: build one of its members, e.g. 'spinodal'"
        )
    return scene.build(scene_parameters(name, preset, **overrides))


def setup_scene(name: str, *, dtype=None, preset: str | None = None, **overrides: Any):
    """``(sim, carry)`` at t = 0 for scene ``name`` (see :func:`build_scene`); ``dtype``
    defaults to the scene's ("float64" unless the scene, the preset or ``overrides`` say
    otherwise)."""
    dtype = run_dtype(dtype or scene_parameters(name, preset, **overrides)["dtype"])
    s = build_scene(name, preset, **overrides)
    return setup(s.config, s.pos, s.mass, vel=s.vel, u=s.u, T=s.T, dtype=dtype)
