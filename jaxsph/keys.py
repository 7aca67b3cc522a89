"""What every run key means and what it allows, and the one-line error for a mistyped key.

:data:`KEY_DOCS` maps every key a run accepts (each :class:`~jaxsph.config.Config` field and
each scene key) to ``(allowed, meaning)``. It imports nothing heavy, so the command line can
explain keys and suggest corrections before JAX is loaded; :mod:`jaxsph.drivers.reference` builds
``docs/configuration.md`` from it.
"""

from __future__ import annotations

import difflib

#: Config fields: name -> (allowed values, meaning).
CONFIG_DOCS = {
    "dim": ("1, 2 or 3 (scenes: 2 or 3)", "dimension of the run"),
    "box": ("> 0", "side L of the periodic box"),
    "n_ngb": (
        "> 1, < n; the support must stay under box/2",
        "neighbour number N_ngb of the fixed-kernel-mass condition (paper Eq. 7)",
    ),
    "kappa": (">= 0", "thermal conductivity κ (paper Eq. 9); 0 compiles no conduction pass"),
    "alpha": (">= 0", "artificial-viscosity strength α (paper Eq. 10); 0 compiles no viscosity"),
    "a": (">= 0", "van der Waals attraction a (paper Eq. 11)"),
    "b": ("> 0", "van der Waals excluded volume b (paper Eq. 11); densities stay below 1/b"),
    "k_B": ("> 0", "Boltzmann's constant k (paper Eqs. 11, 12)"),
    "T0": ("> 0", "thermostat target and quench temperature T0 (paper Eq. 14)"),
    "thermostat": ("true, false", "apply the scaling thermostat at every step (paper Eq. 14)"),
    "thermostat_tau": (
        "none or >= 0",
        "relaxation time τ_T of a Berendsen-type thermostat; none (or 0): the paper's "
        "instantaneous scaling",
    ),
    "quench_from": (
        "none or > 0",
        "start temperature T_s of a finite quench to T0 (none: T0 from the start); "
        "needs the thermostat",
    ),
    "quench_time": (
        ">= 0 (> 0 with quench_from)",
        "duration τ_q of the finite quench (linear), or its e-folding time",
    ),
    "quench_exponential": (
        "true, false",
        "finite quench as T0 + (T_s - T0) exp(-t/τ_q) instead of linear in t",
    ),
    "conduction": ("true, false", "compile the conduction pass (paper Eq. 9)"),
    "viscosity": ("true, false", "compile the artificial viscosity (paper Eq. 10)"),
    "fixed_particles": (
        "true, false",
        "hold the particles at rest (the static conduction test): no momentum equation, no drift",
    ),
    "bias_correction": (
        "true, false, none",
        "density self-contribution correction of Dehnen & Aly (paper Eq. 5); none: on in 3D, "
        "off in 1D and 2D",
    ),
    "bias_dh_consistent": (
        "true, false",
        "include the correction's h-derivative in ∂ρ/∂h, so the force is the gradient of "
        "the energy (false: Gadget-4's choice)",
    ),
    "cohesion_range": (
        ">= 1; λ h < box/2",
        "λ = H/h: the cohesive terms from a density smoothed over H = λ h (1: the paper's "
        "model, no extra pass)",
    ),
    "eta_acc": ("> 0", "η_1 of the acceleration criterion (paper Eq. 13)"),
    "eta_courant": ("> 0", "η_2 of the Courant criterion (paper Eq. 13)"),
    "eta_u": ("> 0", "η_3 of the internal-energy criterion (paper Eq. 13)"),
    "eta_cond": ("> 0", "factor of the explicit-conduction limit Δt <= η ρ k h² / κ"),
    "dt_max": ("> 0", "largest time step Δt_max (paper Eq. 13)"),
    "dt_min": (
        "in (0, dt_max]",
        "smallest time step: a criterion below it stops the run",
    ),
    "fixed_dt": ("true, false", "always step with dt_max"),
    "dt_overshoot": (
        "> 0",
        "with fixed_dt: stop once dt_max exceeds this many times a particle's Eq. 13 step",
    ),
    "h_linearised": (
        "true, false",
        "per-step h solve as one density sum plus a linearised Newton correction",
    ),
    "h_iters": (">= 1", "Newton iterations of the per-step h solve when not linearised"),
    "h_extra_iters": (">= 1", "further iterations for particles not yet converged"),
    "h_init_iters": (">= 1", "iterations of the first h solve from the nominal h"),
    "h_tol": ("> 0", "relative tolerance of the h solve"),
    "h_margin": ("> 0", "relative growth of h allowed between neighbour-list rebuilds"),
    "skin": ("> 0", "skin of the cell-based neighbour list, as a fraction of the mean h"),
    "compact_skin": (
        "none or in (0, skin]",
        "skin of the compact list that the pair passes use, as a fraction of the mean h "
        "(none: one level)",
    ),
    "capacity_multiplier": (">= 1", "neighbour capacity over the largest measured count"),
    "neighbour_blocks": (
        ">= 1",
        "row blocks of different widths in the neighbour list (1: every row padded to the "
        "largest count)",
    ),
    "memory_limit_gb": (
        "none or > 0",
        "refuse a run whose neighbour search needs more memory (GB; none: what is available)",
    ),
    "devices": (
        ">= 0",
        "local devices a batched sweep's ensemble is sharded over (0: all of them)",
    ),
}

#: Scene keys: name -> (allowed values, meaning).
SCENE_DOCS = {
    "n": ("> 0", "number of particles (lattice scenes round it to whole layers)"),
    "rho0": ("in (0, 1/b)", "mean density ρ0"),
    "t_end": ("> 0", "end time of the run"),
    "out_every": ("in (0, t_end]", "time between outputs (snapshot and series row)"),
    "seed": (">= 0", "seed of the initial glass or lattice jitter"),
    "dtype": ("float32, float64", "floating-point precision of the run"),
    "glass_noise": (
        "in [0, 0.1)",
        "relative density noise σ_ρ/ρ at which the glass's relaxation stops (0: fully relaxed)",
    ),
    "T0s": ("a list of numbers > 0", "quench temperatures of the sweep, one member each"),
    "seeds": ("a list of integers >= 0", "glass seeds of the sweep, one member each"),
    "batched": ("true, false", "advance the sweep's members together in one compiled vmap"),
    "T_left": ("> 0", "initial temperature for x < L/2"),
    "T_right": ("> 0", "initial temperature for x > L/2"),
    "rho_liq": (
        "0, or rho_vap < rho_liq < 1/b",
        "initial liquid density of the slab or droplets (0: the binodal value at T0)",
    ),
    "rho_vap": (
        "0, or 0 < rho_vap < rho_liq",
        "initial vapour density around them (0: the binodal value at T0)",
    ),
    "radius": ("in (0, box/2); 4 radius < box for two", "droplet radius R"),
    "mode_amplitude": (
        "in [0, 1)",
        "ε of an initial n = 2 shape mode: x -> x (1 + ε), y -> y / (1 + ε) about the centre",
    ),
    "gap": (">= 0", "distance between the two droplets' liquid lattices, in liquid spacings"),
    "jitter": (">= 0", "random displacement of the lattice points, in lattice spacings"),
    "bulk_margin": (
        ">= 0",
        "the series' bulk phases start this many support radii from the interfaces",
    ),
    "rho_liquid": ("in (rho_vapour, 1/b)", "density of the two liquid slabs"),
    "rho_vapour": ("in (0, rho_liquid)", "density of the vapour between the slabs"),
    "width": ("in (0, box/2)", "width of each liquid slab"),
    "v_impact": ("any number", "speed of each slab towards the other along x"),
}

#: Every run key: name -> (allowed values, meaning).
KEY_DOCS = {**CONFIG_DOCS, **SCENE_DOCS}


def suggest(key: str, known) -> list[str]:
    """The known keys closest to a mistyped ``key`` (at most three, best first)."""
    known = list(known)
    folded = {k.lower(): k for k in known}
    close = difflib.get_close_matches(key.lower(), list(folded), n=3, cutoff=0.7)
    return [folded[k] for k in close]


def unknown_key_message(key: str, value, where: str, known) -> str:
    """The one-line error for a key that ``where`` does not accept."""
    close = suggest(key, known)
    hint = f"; did you mean {' or '.join(close)}?" if close else ""
    return (
        f"unknown key {key!r} (= {value!r}) for {where}{hint} "
        "(`jaxsph scenes NAME` lists the allowed keys)"
    )


__all__ = ["CONFIG_DOCS", "KEY_DOCS", "SCENE_DOCS", "suggest", "unknown_key_message"]
