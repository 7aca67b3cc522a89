"""Named presets: a documented set of run keys laid over a scene's defaults.

A preset sits between a scene's defaults and the user's keys: ``defaults(dim)``, then the
preset, then ``--set`` / keyword overrides (which win). ``jaxsph run SCENE --preset NAME``,
``preset = "NAME"`` in a TOML file and ``jaxsph.scene_parameters(NAME, preset=...)`` (also
``build_scene``, ``setup_scene``) select one.

``paper``: the configuration of Pütz & Nielaba (docs/equations.md §10): 3D, N_ngb = 250,
κ = 0.01, α = 1, Δt_max = 1e-4, float32 and one-level neighbour lists (``compact_skin =
None``: no standing list, the least memory; the only way the spinodal runs' N = 1e5 fit a
24 GB machine). The spinodal scenes get N = 1e5 to t = 20 (nucleation: t = 50), the sweeps
the paper's ten T0 and one member at a time; the conduction scenes N = 1e4, the smallest of
the paper's conduction runs. These are GPU-scale runs: the command line prints their memory
and time estimates before the steps start (docs/conventions.md, "Command line").

This module imports nothing heavy: the command line checks a preset name before JAX loads.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Any

#: The paper's quench temperatures (Table II).
PAPER_T0S = (0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1)

#: Keys every run of the paper shares (docs/equations.md §10).
PAPER_COMMON: dict[str, Any] = {
    "dim": 3,
    "n_ngb": 250.0,
    "kappa": 0.01,
    "alpha": 1.0,
    "dt_max": 1e-4,
    "dtype": "float32",
    "compact_skin": None,
}

#: The paper's spinodal runs: N = 1e5 at rho0 = 0.5 to t = 20.
PAPER_SPINODAL: dict[str, Any] = {
    **PAPER_COMMON,
    "n": 100_000,
    "rho0": 0.5,
    "t_end": 20.0,
    "out_every": 0.2,
}

#: The paper's conduction test at its smallest N (1e4; it also ran 5e4, 1e5 and 1e6).
PAPER_CONDUCTION: dict[str, Any] = {**PAPER_COMMON, "n": 10_000}

#: preset name -> scene name -> keys.
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "paper": {
        "default": PAPER_SPINODAL,
        "spinodal": PAPER_SPINODAL,
        "quench-sweep": {**PAPER_SPINODAL, "T0s": PAPER_T0S, "batched": False},
        "seed-sweep": {**PAPER_SPINODAL, "seeds": (0, 1, 2, 3), "batched": False},
        "nucleation": {**PAPER_SPINODAL, "t_end": 50.0},
        "conduction": PAPER_CONDUCTION,
        "conduction-dynamic": PAPER_CONDUCTION,
    },
}

#: preset name -> one line on what it is.
SUMMARIES = {
    "paper": (
        "the paper's 3D configuration: N = 1e5 (conduction 1e4), n_ngb = 250, dt_max = 1e-4, "
        "float32, one-level lists (compact_skin = none); GPU scale"
    ),
}


def preset_names() -> list[str]:
    """Every preset name, in definition order."""
    return list(PRESETS)


def scene_presets(scene: str) -> dict[str, dict[str, Any]]:
    """The presets that ``scene`` has: preset name -> keys (empty when none)."""
    return {name: dict(by_scene[scene]) for name, by_scene in PRESETS.items() if scene in by_scene}


def unknown_preset_message(name: str, scene: str, known: Mapping[str, Any]) -> str:
    """The one-line error for a preset that ``scene`` does not have; ``known``: the scene's
    presets."""
    folded = {k.lower(): k for k in PRESETS}
    close = [folded[k] for k in difflib.get_close_matches(name.lower(), list(folded), 3, 0.6)]
    close = [c for c in close if c != name]
    hint = f"; did you mean {' or '.join(close)}?" if close else ""
    allowed = ", ".join(known) if known else "none"
    elsewhere = ""
    if name in PRESETS:
        elsewhere = f" ({name} is for {', '.join(PRESETS[name])})"
    return f"unknown preset {name!r} for scene {scene}: allowed {allowed}{elsewhere}{hint}"


def check(name: str, scene: str) -> str | None:
    """None when ``scene`` has preset ``name``; the one-line error otherwise (scenes registered
    outside :mod:`jaxsph.scenes` are checked by :func:`jaxsph.scenes.resolve` instead)."""
    known = scene_presets(scene)
    return None if name in known else unknown_preset_message(name, scene, known)


__all__ = [
    "PAPER_COMMON",
    "PAPER_CONDUCTION",
    "PAPER_SPINODAL",
    "PAPER_T0S",
    "PRESETS",
    "SUMMARIES",
    "check",
    "preset_names",
    "scene_presets",
    "unknown_preset_message",
]
