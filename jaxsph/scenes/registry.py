"""Scene registry: a scene is data, a named recipe for (Config, initial particles, run metadata).

Every run parameter is one flat key: a :class:`~jaxsph.config.Config` field (``dim``, ``n_ngb``,
``kappa``, ``T0``, ``thermostat`` …) or a scene key (``n``, ``rho0``, ``t_end``, ``out_every``,
``seed``, ``dtype`` and a scene's own, such as ``T_left``). :func:`resolve` turns a scene's
defaults plus user overrides (strings from ``--set key=value`` or typed values from TOML) into
checked parameters; the scene's ``build`` turns those into a :class:`SceneSetup`.

Defaults may depend on the dimension: a scene's ``defaults(dim)`` is evaluated for the
requested ``dim`` before the overrides are applied. A named preset (:mod:`jaxsph.presets`,
e.g. ``paper``) is laid over the defaults and under the overrides; its ``dim`` selects the
defaults unless the overrides give one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from jaxsph.config import DTYPES, Config, ConfigError
from jaxsph.keys import suggest, unknown_key_message
from jaxsph.presets import unknown_preset_message

#: Scene keys every scene has, with their kinds (see :func:`coerce`).
COMMON_KEYS = {
    "n": "int",
    "rho0": "float",
    "t_end": "float",
    "out_every": "float",
    "seed": "int",
    "dtype": "str",
}


_TRUE = ("true", "yes", "on", "1")
_FALSE = ("false", "no", "off", "0")


@dataclasses.dataclass(frozen=True)
class SceneSetup:
    """What a scene hands to the run driver (see :func:`jaxsph.drivers.run.run`).

    - ``config``: the run's :class:`Config`; ``pos`` [N, dim] in [0, box); ``mass`` [N].
    - exactly one of ``u`` [N] (specific internal energy) or ``T`` (scalar: u = k T - a rho_i
      with the SPH density, set by :func:`jaxsph.engine.simulation.setup`).
    - ``t_end``, ``out_every``: output times are k out_every up to t_end (and t_end itself).
    - ``dtype``: "float32" or "float64"; ``seed``: the PRNG seed.
    - ``parameters``: every resolved parameter (Config fields and scene keys), for /Parameters.
    - ``vel``: initial velocities [N, dim] (None: at rest).
    """

    name: str
    config: Config
    pos: np.ndarray
    mass: np.ndarray
    u: np.ndarray | None
    T: float | None
    t_end: float
    out_every: float
    dtype: str
    seed: int
    parameters: dict[str, Any]
    vel: np.ndarray | None = None


def scene_start(
    name: str,
    params: Mapping[str, Any],
    cfg: Config,
    pos,
    mass,
    *,
    u=None,
    T=None,
    vel=None,
    **derived,
) -> SceneSetup:
    """A scene's :class:`SceneSetup` from its resolved ``params`` and their ``cfg``: the output
    times, dtype and seed are the parameters'; ``mass`` is one number for every particle or
    [N]; with ``u`` None the run starts at ``T`` (default T0); ``parameters`` are ``params``
    with the ``derived`` values added (e.g. the binodal densities a scene picked)."""
    mass = np.full(len(pos), mass) if np.ndim(mass) == 0 else mass
    return SceneSetup(
        name=name,
        config=cfg,
        pos=pos,
        mass=mass,
        u=u,
        T=(cfg.T0 if T is None else T) if u is None else None,
        t_end=params["t_end"],
        out_every=params["out_every"],
        dtype=params["dtype"],
        seed=params["seed"],
        parameters={**params, **derived},
        vel=vel,
    )


@dataclasses.dataclass(frozen=True)
class Scene:
    """A named scene.

    - ``defaults(dim)``: scene-key defaults and Config overrides for that dimension.
    - ``keys``: the scene's own keys beyond :data:`COMMON_KEYS`, name -> kind.
    - ``build(params)``: a :class:`SceneSetup` from resolved parameters.
    - ``members(params)``: for a sweep, the (subdirectory, parameters) of each member run;
      None for a single run.
    - ``series``: ``(columns, row)``, the scene's own ``series.csv`` columns and the function
      ``row(pos, rho, T, P, h, mass, box, params)`` giving them for one output; None: none.
    - ``presets``: preset name -> keys laid over the defaults (:mod:`jaxsph.presets`).
    - ``default_dim``: the dimension when ``dim`` is not given (2 for every scene: a default
      runs in minutes on a laptop; 3D is ``--set dim=3`` or a preset).
    """

    name: str
    summary: str
    defaults: Callable[[int], dict[str, Any]]
    build: Callable[[dict[str, Any]], SceneSetup]
    keys: Mapping[str, str] = dataclasses.field(default_factory=dict)
    default_dim: int = 2
    members: Callable[[dict[str, Any]], list[tuple[str, dict[str, Any]]]] | None = None
    series: tuple[tuple[str, ...], Callable[..., dict[str, float]]] | None = None
    presets: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)

    def allowed_keys(self) -> dict[str, str]:
        """Every key this scene accepts, name -> kind."""
        return {**config_kinds(), **COMMON_KEYS, **self.keys}


_SCENES: dict[str, Scene] = {}


def register(scene: Scene) -> Scene:
    """Add ``scene`` to the registry (its name must be new)."""
    if scene.name in _SCENES:
        raise ValueError(f"scene {scene.name!r} is already registered")
    _SCENES[scene.name] = scene
    return scene


def get_scene(name: str) -> Scene:
    """The registered scene ``name``; ConfigError naming the allowed ones otherwise."""
    if name not in _SCENES:
        close = suggest(name, _SCENES)
        hint = f"did you mean {' or '.join(close)}? " if close else ""
        raise ConfigError(f"unknown scene {name!r}: {hint}allowed {', '.join(_SCENES)}")
    return _SCENES[name]


def scene_names() -> list[str]:
    """Registered scene names, ``default`` first, then in registration order."""
    return sorted(_SCENES, key=lambda name: name != "default")


# ---------------------------------------------------------------------------------------------
# Parameter kinds and coercion


def config_kinds() -> dict[str, str]:
    """Config field name -> kind ("int", "float", "bool", "optional_bool", "optional_float")."""
    kinds = {}
    optional = {"bool|None": "optional_bool", "float|None": "optional_float"}
    for f in dataclasses.fields(Config):
        annotation = str(f.type).replace(" ", "")
        kinds[f.name] = {"int": "int", "float": "float", "bool": "bool", **optional}.get(
            annotation, "float"
        )
    return kinds


_DESCRIBE = {
    "int": "an integer",
    "float": "a finite number",
    "bool": "true or false",
    "optional_bool": "true, false or none",
    "optional_float": "a finite number or none",
    "str": "a string",
    "floats": "a comma-separated list of numbers",
    "ints": "a comma-separated list of integers",
}


def _bad(key: str, value, kind: str) -> ConfigError:
    return ConfigError(f"invalid {key} = {value!r}: allowed {_DESCRIBE[kind]}")


def _to_int(key, value):
    if isinstance(value, bool):
        raise _bad(key, value, "int")
    if isinstance(value, int):
        return value
    try:
        x = float(value) if isinstance(value, str) else value
        if isinstance(x, float) and math.isfinite(x) and x.is_integer():
            return int(x)
    except (TypeError, ValueError):
        pass
    raise _bad(key, value, "int")


def _to_float(key, value):
    if isinstance(value, bool):
        raise _bad(key, value, "float")
    try:
        x = float(value) if isinstance(value, str | int | float) else None
    except ValueError:
        x = None
    if x is None or not math.isfinite(x):
        raise _bad(key, value, "float")
    return x


def _to_bool(key, value, kind="bool"):
    if isinstance(value, bool):
        return value
    if isinstance(value, str):
        text = value.strip().lower()
        if text in _TRUE:
            return True
        if text in _FALSE:
            return False
        if kind == "optional_bool" and text in ("none", "auto", ""):
            return None
    raise _bad(key, value, kind)


def _to_floats(key, value, kind="floats", convert=None):
    convert = convert or _to_float
    if isinstance(value, str):
        items = [v for v in value.replace(" ", "").split(",") if v]
    elif isinstance(value, list | tuple):
        items = list(value)
    else:
        items = [value]
    if not items:
        raise _bad(key, value, kind)
    try:
        return tuple(convert(key, v) for v in items)
    except ConfigError:
        raise _bad(key, value, kind) from None


def coerce(key: str, value, kind: str):
    """``value`` (a string from --set, or a TOML value) as the Python type of ``kind``.

    Raises :class:`ConfigError` naming the key, the value and what is allowed.
    """
    if kind == "int":
        return _to_int(key, value)
    if kind == "float":
        return _to_float(key, value)
    if kind == "optional_float":
        if value is None or (isinstance(value, str) and value.strip().lower() in ("none", "")):
            return None
        try:
            return _to_float(key, value)
        except ConfigError:
            raise _bad(key, value, kind) from None
    if kind in ("bool", "optional_bool"):
        return _to_bool(key, value, kind)
    if kind == "floats":
        return _to_floats(key, value)
    if kind == "ints":
        return _to_floats(key, value, "ints", _to_int)
    if not isinstance(value, str):
        raise _bad(key, value, "str")
    return value


# ---------------------------------------------------------------------------------------------
# Resolution and checks


def resolve(
    scene: Scene, overrides: Mapping[str, Any] | None = None, preset: str | None = None
) -> dict[str, Any]:
    """Scene defaults, then the keys of ``preset`` (a name in ``scene.presets``), then
    ``overrides``, coerced and range-checked.

    **Returns:** a flat dict holding every Config field and every scene key.
    """
    overrides = dict(overrides or {})
    kinds = scene.allowed_keys()
    for key, value in overrides.items():
        if key not in kinds:
            raise ConfigError(unknown_key_message(key, value, f"scene {scene.name}", kinds))
    chosen = {}
    if preset is not None:
        if preset not in scene.presets:
            raise ConfigError(unknown_preset_message(preset, scene.name, scene.presets))
        chosen = {k: coerce(k, v, kinds[k]) for k, v in scene.presets[preset].items()}
    typed = {k: coerce(k, v, kinds[k]) for k, v in overrides.items()}
    dim = typed.get("dim", chosen.get("dim", scene.default_dim))
    if dim not in (2, 3):
        raise ConfigError(f"invalid dim = {dim!r}: allowed 2 or 3")
    base = {f.name: f.default for f in dataclasses.fields(Config)}
    params = {**base, **scene.defaults(dim), **chosen, **typed}
    params["dim"] = dim
    check(params)
    return params


def split(params: Mapping[str, Any]) -> tuple[Config, dict[str, Any]]:
    """(Config, scene-key dict) of a resolved parameter dict."""
    names = {f.name for f in dataclasses.fields(Config)}
    cfg = Config(**{k: v for k, v in params.items() if k in names})
    return cfg, {k: v for k, v in params.items() if k not in names}


def _require(ok: bool, key: str, value, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"invalid {key} = {value!r}: allowed {allowed}")


def check(params: Mapping[str, Any]) -> None:
    """Range checks of the scene keys and the Config (one-line ConfigError)."""
    cfg, scene = split(params)
    n = scene["n"]
    _require(n > 0, "n", n, "an integer > 0")
    _require(scene["dtype"] in DTYPES, "dtype", scene["dtype"], " or ".join(DTYPES))
    _require(scene["seed"] >= 0, "seed", scene["seed"], "an integer >= 0")
    _require(0 < scene["rho0"] < 1.0 / cfg.b, "rho0", scene["rho0"], f"in (0, 1/b = {1 / cfg.b:g})")
    _require(scene["t_end"] > 0, "t_end", scene["t_end"], "> 0")
    _require(
        0 < scene["out_every"] <= scene["t_end"],
        "out_every",
        scene["out_every"],
        f"in (0, t_end = {scene['t_end']:g}]",
    )
    cfg.validate(n)


def particle_mass(rho0: float, box: float, dim: int, n: int) -> np.ndarray:
    """Equal masses m = rho0 L^d / N, as an [N] float64 array."""
    return np.full(n, rho0 * box**dim / n)
