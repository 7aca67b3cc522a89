"""Liquid–vapour coexistence scene: a flat liquid slab in its vapour (docs/equations.md §13, §6).

The slab (normal to x, centred at L/2) and its vapour are two jittered lattices at the nominal
densities ``rho_liq`` and ``rho_vap`` exactly (:func:`jaxsph.scenes.lattice.coexisting_slab`);
the slab width follows from the lever rule for the mean density ``rho0``. Every particle
starts at T0 (u_i = k T0 - a rho_i with the SPH density, as the spinodal scenes), the
thermostat is on and kappa = 0.01 (docs/equations.md §10). ``rho_liq = 0`` / ``rho_vap = 0`` (the
defaults) mean the Maxwell (binodal) densities at T0, computed by
:func:`jaxsph.analysis.thermo.binodal` (1.457342 / 0.071696 at T0 = 0.8, the table of
docs/equations.md §6).

- ``slab``: 2D default N = 3000, n_ngb = 30 (the docs/equations.md §13 measurement); 3D N = 6000,
  n_ngb = 60. Scene keys: ``rho_liq``, ``rho_vap``, ``jitter`` (lattice jitter in units of
  the spacing) and ``bulk_margin`` (the bulk cut of :func:`series_row`, in support radii).

What the slab measures, away from the interfaces, is :func:`series_row`
(:func:`jaxsph.analysis.phases.bulk_phases`): bulk densities, temperatures, pressures and
chemical potentials of both phases and the liquid fraction; ``SERIES_COLUMNS`` names its
columns for the run's ``series.csv``.
"""

from __future__ import annotations

from typing import Any

from jaxsph.config import ConfigError
from jaxsph.scenes.registry import Scene, SceneSetup, register, scene_start, split

KEYS = {"rho_liq": "float", "rho_vap": "float", "jitter": "float", "bulk_margin": "float"}

_SIZES = {
    2: {"n": 3000, "n_ngb": 30.0, "dt_max": 2e-3},
    3: {"n": 6000, "n_ngb": 60.0, "dt_max": 2e-3},
}

#: Columns :func:`series_row` adds to a slab run's series (docs/equations.md §13).
SERIES_COLUMNS = (
    "bulk_rho_liq",
    "bulk_rho_vap",
    "bulk_T_liq",
    "bulk_T_vap",
    "bulk_P_liq",
    "bulk_P_vap",
    "bulk_mu_liq",
    "bulk_mu_vap",
    "bulk_rho_coh_liq",
    "bulk_rho_coh_vap",
    "bulk_n_liq",
    "bulk_n_vap",
    "x_liq",
    "x_liq_slab",
    "phi_liq",
    "x_rise",
    "x_fall",
)


def _defaults(dim: int) -> dict[str, Any]:
    return {
        **_SIZES[dim],
        "rho0": 0.5,
        "T0": 0.8,
        "thermostat": True,
        "kappa": 0.01,
        "alpha": 1.0,
        "t_end": 4.0,
        "out_every": 0.1,
        "seed": 0,
        "dtype": "float64",
        "rho_liq": 0.0,
        "rho_vap": 0.0,
        "jitter": 0.1,
        "bulk_margin": 2.0,
    }


def binodal_where_zero(cfg, rho_l: float, rho_v: float) -> tuple[float, float]:
    """(rho_liq, rho_vap) with a 0 replaced by the binodal density at ``cfg.T0`` (Maxwell's
    construction, docs/equations.md §6); ConfigError (one line) for a 0 unless 0 < T0 < T_c.
    Shared by the slab and droplet scenes."""
    from jaxsph.analysis.thermo import binodal, critical_point

    if rho_l == 0.0 or rho_v == 0.0:
        T_c = critical_point(cfg.a, cfg.b, cfg.k_B)[0]
        if not 0.0 < cfg.T0 < T_c:
            raise ConfigError(
                f"invalid T0 = {cfg.T0!r}: allowed in (0, T_c = {T_c:.6g}) when rho_liq or "
                "rho_vap is 0 (the binodal density)"
            )
        b_v, b_l, _ = binodal(cfg.T0, cfg.a, cfg.b, cfg.k_B)
        rho_l = b_l if rho_l == 0.0 else rho_l
        rho_v = b_v if rho_v == 0.0 else rho_v
    return rho_l, rho_v


def start_densities(params: dict[str, Any]) -> tuple[float, float]:
    """(rho_liq, rho_vap) of resolved ``params``: a 0 key is the binodal density at T0 (§6).

    ConfigError (one line) unless 0 < rho_vap < rho0 < rho_liq < 1/b, and for a 0 key unless
    0 < T0 < T_c.
    """
    cfg, p = split(params)
    rho_l, rho_v = binodal_where_zero(cfg, p["rho_liq"], p["rho_vap"])
    rho0, rho_max = p["rho0"], 1.0 / cfg.b
    for key, value, ok, allowed in (
        ("rho_vap", rho_v, 0.0 < rho_v < rho0, f"in (0, rho0 = {rho0:g}), or 0 for the binodal"),
        (
            "rho_liq",
            rho_l,
            rho0 < rho_l < rho_max,
            f"in (rho0 = {rho0:g}, 1/b = {rho_max:g}), or 0 for the binodal",
        ),
    ):
        if not ok:
            raise ConfigError(f"invalid {key} = {value!r}: allowed {allowed}")
    return float(rho_l), float(rho_v)


def build(name: str, params: dict[str, Any]) -> SceneSetup:
    """The slab start for resolved ``params``; ``parameters`` records the densities used."""
    from jaxsph.scenes.lattice import coexisting_slab

    cfg, p = split(params)
    rho_l, rho_v = start_densities(params)
    for key in ("jitter", "bulk_margin"):
        if not p[key] >= 0.0:
            raise ConfigError(f"invalid {key} = {p[key]!r}: allowed >= 0")
    pos, m, _, _ = coexisting_slab(
        p["n"], cfg.dim, rho_l, rho_v, p["rho0"], box=cfg.box, jitter=p["jitter"], seed=p["seed"]
    )
    return scene_start(name, params, cfg, pos, m, rho_liq=rho_l, rho_vap=rho_v)


def series_row(
    pos, rho, T, P, h, mass, box, params: dict[str, Any], rho_coh=None
) -> dict[str, float]:
    """The :data:`SERIES_COLUMNS` of one output (bulk phases away from the interfaces).

    ``rho_coh``: the cohesion option's long-range density rho_bar (None: the paper's model);
    then mu uses it and ``bulk_rho_coh_*`` are its bulk medians (NaN without it).

    :func:`jaxsph.analysis.phases.bulk_phases` with the threshold rho_c = 1/(3b)
    (docs/equations.md §9) and the cut ``bulk_margin`` support radii; ``x_liq`` is the mass fraction
    with rho_i > rho_c, ``x_liq_slab`` the mass fraction between the interfaces and ``phi_liq``
    the slab's volume fraction.
    """
    from jaxsph.analysis.phases import bulk_phases

    a, b, k_B = (float(params.get(k, d)) for k, d in (("a", 2.0), ("b", 0.5), ("k_B", 1.0)))
    margin = float(params.get("bulk_margin", 2.0))
    bulk = bulk_phases(
        pos, rho, T, P, h, mass, box, rho_t=1.0 / (3.0 * b), margin=margin, a=a, b=b, k_B=k_B,
        rho_coh=rho_coh,
    )  # fmt: skip
    row = {
        f"bulk_{q}_{ph}": bulk[f"{q}_{ph}"]
        for q in ("rho", "T", "P", "mu", "rho_coh")
        for ph in ("liq", "vap")
    }
    row.update({f"bulk_n_{ph}": bulk[f"n_bulk_{ph}"] for ph in ("liq", "vap")})
    row.update({k: bulk[k] for k in ("x_liq", "x_liq_slab", "phi_liq", "x_rise", "x_fall")})
    return {k: row[k] for k in SERIES_COLUMNS}


SLAB = register(
    Scene(
        name="slab",
        summary=(
            "liquid slab in its vapour at T0 = 0.8 (thermostat), starting at the binodal "
            "densities (rho_liq, rho_vap keys); 2D N = 3000, 3D N = 6000: phase coexistence"
        ),
        defaults=_defaults,
        build=lambda params: build("slab", params),
        keys=KEYS,
        series=(SERIES_COLUMNS, series_row),
    )
)
