"""Liquid droplets in their vapour: the ``droplet`` scene (2D disc, 3D sphere of radius R) and
``coalescence`` (two equal droplets just touching), for the surface tension by Laplace's law
(:mod:`jaxsph.analysis.surface`), droplet oscillations and coalescence.

Built like the slab scene (:mod:`jaxsph.scenes.slab`) from lattices at the coexisting
densities exactly: a cell-centred vapour lattice of n_v^d cells fills the box, the common
particle mass is m = rho_vap (L / n_v)^d, and the liquid lattice inside each droplet has the
spacing (m / rho_liq)^(1/d), so both phases start at their nominal densities to rounding.
n_v is chosen so that the total is about ``n`` (the mean density follows from R; the ``rho0``
key is not used). Vapour points inside a droplet are removed, and each lattice is jittered by
``jitter`` of its spacing. ``rho_liq = 0`` / ``rho_vap = 0`` (the defaults) mean the Maxwell
(binodal) densities at T0 (:func:`jaxsph.analysis.thermo.binodal`). Every particle starts at
T0 (at ``quench_from`` when a quench schedule is set), the thermostat is on and kappa = 0.01.

Scene keys: ``radius`` (R in box units), ``rho_liq``, ``rho_vap``, ``jitter``,
``bulk_margin`` (the bulk cut of :func:`series_row`, in support radii), ``mode_amplitude``
(ε: the droplet is stretched into its n = 2 shape, x -> x (1 + ε), y -> y / (1 + ε) about its
centre for a 2D disc, z unchanged in 3D: area preserving) and, for ``coalescence``, ``gap``
(the distance between the two liquid lattices' edges, in liquid spacings).

Defaults: 2D N = 2000, n_ngb = 30, R = 0.2; 3D N = 6000, n_ngb = 60, R = 0.25; cohesion as
configured (``cohesion_range``, 1.0 = the paper's model).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxsph.config import ConfigError
from jaxsph.physics.kernel import volume_factor
from jaxsph.scenes.lattice import displace
from jaxsph.scenes.registry import Scene, SceneSetup, register, scene_start, split
from jaxsph.scenes.slab import binodal_where_zero

KEYS = {
    "radius": "float",
    "rho_liq": "float",
    "rho_vap": "float",
    "jitter": "float",
    "bulk_margin": "float",
    "mode_amplitude": "float",
}
COALESCENCE_KEYS = {**KEYS, "gap": "float"}

_SIZES = {
    2: {"n": 2000, "n_ngb": 30.0, "dt_max": 2e-3, "radius": 0.2},
    3: {"n": 6000, "n_ngb": 60.0, "dt_max": 2e-3, "radius": 0.25},
}

#: Columns :func:`series_row` adds to a droplet run's series.
SERIES_COLUMNS = (
    "drop_R",
    "drop_P_in",
    "drop_P_out",
    "drop_delta_P",
    "drop_rho_in",
    "drop_rho_out",
    "drop_n_in",
    "drop_n_out",
)


def _defaults(dim: int, coalescence: bool = False) -> dict[str, Any]:
    out = {
        **_SIZES[dim],
        "rho0": 0.5,
        "T0": 0.8,
        "thermostat": True,
        "kappa": 0.01,
        "alpha": 1.0,
        "t_end": 2.0,
        "out_every": 0.1,
        "seed": 0,
        "dtype": "float64",
        "rho_liq": 0.0,
        "rho_vap": 0.0,
        "jitter": 0.1,
        "bulk_margin": 2.0,
        "mode_amplitude": 0.0,
    }
    if coalescence:
        out.update(radius=0.5 * out["radius"], gap=1.0, n=out["n"])
    return out


def droplets(
    n: int,
    dim: int,
    centres,
    radius: float,
    rho_liquid: float,
    rho_vapour: float,
    *,
    box: float = 1.0,
    jitter: float = 0.1,
    stretch: float = 0.0,
    seed: int = 0,
):
    """Equal-mass points of liquid droplets (discs / spheres of ``radius`` about ``centres``
    [k, d]) at ``rho_liquid`` in a vapour at ``rho_vapour``, about ``n`` points in all.

    The vapour lattice has n_v^d cells of side L/n_v, m = rho_vapour (L/n_v)^d, and each droplet
    a lattice of spacing (m / rho_liquid)^(1/d) (one lattice point at the centre): both
    densities are exact on their lattices. ``stretch`` ε maps a droplet's points to
    x (1 + ε), y / (1 + ε) about its centre (its n = 2 shape, area preserving in 2D).

    **Returns:** (pos [N, d] in [0, box), mass per particle m, number of liquid points).
    """
    centres = np.atleast_2d(np.asarray(centres, dtype=np.float64))
    frac = len(centres) * volume_factor(dim) * radius**dim / box**dim
    if not 0.0 < frac < 1.0:
        raise ValueError(f"the droplets fill a fraction {frac:.3g} of the box: need (0, 1)")
    rho_mean = rho_vapour + (rho_liquid - rho_vapour) * frac
    m0 = rho_mean * box**dim / n
    n_v = max(2, round(box / (m0 / rho_vapour) ** (1.0 / dim)))
    mass = rho_vapour * (box / n_v) ** dim
    step_v, step_l = box / n_v, (mass / rho_liquid) ** (1.0 / dim)
    rng = np.random.default_rng(seed)
    g = (np.arange(n_v) + 0.5) * step_v
    vap = np.stack([x.ravel() for x in np.meshgrid(*[g] * dim, indexing="ij")], axis=1)
    keep = np.ones(len(vap), bool)
    k = int(np.ceil(radius / step_l)) + 1
    offs = np.arange(-k, k + 1) * step_l
    ball = np.stack([x.ravel() for x in np.meshgrid(*[offs] * dim, indexing="ij")], axis=1)
    ball = ball[np.sum(ball**2, axis=1) < radius**2]
    liquid = []
    for c in centres:
        dx = np.mod(vap - c + 0.5 * box, box) - 0.5 * box
        keep &= np.sum(dx**2, axis=1) >= radius**2
        pts = displace(ball, jitter, step_l, rng)
        if stretch:
            pts = pts.copy()
            pts[:, 0] *= 1.0 + stretch
            pts[:, 1] /= 1.0 + stretch
        liquid.append(c + pts)
    vap = displace(vap[keep], jitter, step_v, rng)
    liq = np.concatenate(liquid)
    pos = np.mod(np.concatenate([liq, vap]), box)
    return np.where(pos < box, pos, 0.0), float(mass), len(liq)


def _densities(cfg, p) -> tuple[float, float]:
    rho_l, rho_v = binodal_where_zero(cfg, p["rho_liq"], p["rho_vap"])
    if not 0.0 < rho_v < rho_l < 1.0 / cfg.b:
        raise ConfigError(
            f"invalid rho_liq, rho_vap = {rho_l!r}, {rho_v!r}: allowed 0 < rho_vap < rho_liq "
            f"< 1/b = {1.0 / cfg.b:g} (0 for the binodal)"
        )
    return float(rho_l), float(rho_v)


def build(name: str, params: dict[str, Any], coalescence: bool = False) -> SceneSetup:
    """The droplet (or two-droplet) start for resolved ``params``."""
    cfg, p = split(params)
    rho_l, rho_v = _densities(cfg, p)
    R, box = p["radius"], cfg.box
    for key in ("jitter", "bulk_margin") + (("gap",) if coalescence else ()):
        if not p[key] >= 0.0:
            raise ConfigError(f"invalid {key} = {p[key]!r}: allowed >= 0")
    if not 0.0 < p["mode_amplitude"] < 1.0 and p["mode_amplitude"] != 0.0:
        raise ConfigError(f"invalid mode_amplitude = {p['mode_amplitude']!r}: allowed [0, 1)")
    centre = np.full(cfg.dim, 0.5 * box)
    if coalescence:
        # the liquid lattices' outer points lie about one spacing inside R: edges `gap` apart
        m0 = rho_v * box**cfg.dim / p["n"]
        step_l = (m0 / rho_l) ** (1.0 / cfg.dim)
        half = R + 0.5 * (p["gap"] - 1.0) * step_l
        shift = np.zeros(cfg.dim)
        shift[0] = half
        centres = np.stack([centre - shift, centre + shift])
        if not 2.0 * (R + half) < box:
            raise ConfigError(f"invalid radius = {R!r}: two droplets need 4 R < box")
    else:
        centres = centre[None]
        if not 2.0 * R < box:
            raise ConfigError(f"invalid radius = {R!r}: allowed in (0, box / 2)")
    if not R > 0:
        raise ConfigError(f"invalid radius = {R!r}: allowed > 0")
    pos, m, n_liq = droplets(
        p["n"], cfg.dim, centres, R, rho_l, rho_v, box=box, jitter=p["jitter"],
        stretch=p["mode_amplitude"], seed=p["seed"],
    )  # fmt: skip
    rho0 = m * len(pos) / box**cfg.dim
    T_start = cfg.T0 if cfg.quench_from is None else cfg.quench_from
    return scene_start(
        name,
        params,
        cfg,
        pos,
        m,
        T=T_start,
        rho_liq=rho_l,
        rho_vap=rho_v,
        rho0=rho0,
        n=len(pos),
    )


def series_row(
    pos, rho, T, P, h, mass, box, params: dict[str, Any], rho_coh=None
) -> dict[str, float]:
    """The :data:`SERIES_COLUMNS` of one output: equimolar radius, bulk pressures and
    densities inside and outside the droplet (:func:`jaxsph.analysis.surface.laplace_pressure`,
    the cohesive pressure from ``rho_coh`` where the option is on)."""
    from jaxsph.analysis.surface import laplace_pressure

    a, b, k_B = (float(params.get(k, d)) for k, d in (("a", 2.0), ("b", 0.5), ("k_B", 1.0)))
    out = laplace_pressure(
        pos, rho, T, h, mass, box, rho_coh=rho_coh, a=a, b=b, k_B=k_B,
        rho_t=1.0 / (3.0 * b), margin=float(params.get("bulk_margin", 2.0)),
    )  # fmt: skip
    return {f"drop_{k}": out[k] for k in ("R", "P_in", "P_out", "delta_P", "rho_in", "rho_out",
                                          "n_in", "n_out")}  # fmt: skip


DROPLET = register(
    Scene(
        name="droplet",
        summary=(
            "liquid disc (2D) / sphere (3D) of radius R in its vapour at T0 = 0.8 (thermostat), "
            "binodal densities; 2D N = 2000, 3D N = 6000: Laplace pressure"
        ),
        defaults=_defaults,
        build=lambda params: build("droplet", params),
        keys=KEYS,
        series=(SERIES_COLUMNS, series_row),
    )
)

COALESCENCE = register(
    Scene(
        name="coalescence",
        summary=(
            "two equal liquid droplets just touching in their vapour at T0 = 0.8 (thermostat); "
            "2D N = 2000, 3D N = 6000: coalescence and the neck radius"
        ),
        defaults=lambda dim: _defaults(dim, coalescence=True),
        build=lambda params: build("coalescence", params, coalescence=True),
        keys=COALESCENCE_KEYS,
    )
)
