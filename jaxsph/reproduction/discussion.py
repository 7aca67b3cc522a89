"""Canned remarks of the report: whether a main-table row agrees, and why it may not.

:data:`MISMATCH_REASONS` explains, at a reduced scale, each kind of quantity that can differ
from the paper; :func:`remarks` turns the analyses into the report's "Remarks" section.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from jaxsph.reproduction.paper import PAPER_T_D_08
from jaxsph.reproduction.tables import fmt

_REL = re.compile(r"\(([+-]?\d+)%\)")

_SPLIT_REASON = (
    "the phase split freezes soon after t_ξ: the liquid mass fraction stays short of the "
    "lever rule (see the row), so volume conservation holds the vapour dense, and both "
    "phases sit at one common pressure above P_sat (mechanical but not Maxwell "
    "equilibrium); in our 2D runs neither a longer run, nor N = 4000 or 8000, nor N_ngb = 48 "
    "moves the split (`benchmarks/phase_density_convergence.py`). The `slab` scene shows why "
    "(`benchmarks/slab_coexistence.py`, 2D N = 3000, T0 = 0.8): a flat interface exchanges "
    "no mass in the paper's model, so a slab started at the Maxwell densities stays there "
    "(1.458 / 0.073, P 0.050) and one started in the frozen state stays there too "
    "(1.462 / 0.114, P 0.071, μ_l - μ_v = -0.22); the model supports a family of "
    "mechanically balanced states and a run's history picks one (the same in 3D, N = 6000: "
    "vapour 0.078 and 0.118 from the two starts, no particle crossing). With the cohesion "
    "split (`cohesion_range = 2`, Nugent & Posch 2000) mass crosses the interface and both "
    "starts converge on the binodal from either side (2D N = 2000, t = 4: vapour 0.0766 "
    "from the frozen start, 0.0675 from the Maxwell start, binodal 0.0717; 3D N = 6000 with "
    "`cohesion_range = 1.5`, t = 5: 0.0786 and 0.0694; README, Phase coexistence)"
)

#: Why a quantity can differ at a reduced scale (keyed by a fragment of the row's name).
MISMATCH_REASONS = (
    (
        "α_",
        "the Fig. 10 exponents are fits of t_D, t_ξ, t_x against the quench depth, so they "
        "inherit the unconverged 2D t_D (see the t_D remark; each marker is one run); the "
        "`large` scale runs all ten T0 in the paper's set-up",
    ),
    (
        "α(",
        "growth exponents: our runs are 2D with N = 2000 in a box of side 1, start from a "
        "different t_D and end well before t = 20-50, so the paper's fit windows fall on "
        "other stages of our runs (formation, finite-size saturation) and 2D coarsening need "
        "not follow 3D laws; the 3D `large` scale (N = 1e5, t = 20-50) is needed",
    ),
    (
        "t_D",
        "t_D is set by how long the initial density noise takes to grow to ρ_c: the model "
        "has no length of its own, the fastest-growing modes sit at the kernel scale h, and "
        "t_D falls like h^1.5 (2D T0 = 0.8, three glasses each: 1.39 at N = 500, 0.82 at "
        "1000, 0.50 at 2000; `benchmarks/error_vs_runtime.py`); the paper's glass noise "
        "(1.1e-3, the default) moves it only from 0.535 to 0.506 at N = 2000, so t_D is a "
        "property of the resolution; `large` has the paper's glass and kernel",
    ),
    (
        "t_ξ",
        "t_ξ follows t_D (same seeding argument); the paper's values are only inferred from "
        "the start of its fit intervals",
    ),
    ("ρ_", _SPLIT_REASON),
    ("mass fraction", _SPLIT_REASON),
    ("P_liq", _SPLIT_REASON),
    (
        "late mean T",
        "the no-thermostat run stops before t = 20, while the paper's last heating stage "
        "lasts to t ~ 10-20; a run to t = 20 (`large`, or small with a longer t_end) is needed",
    ),
    (
        "conduction",
        "the conduction error is resolution limited (binned SPH noise); see the table below",
    ),
    ("E_kin", "E_kin scales with the dimension and box (2D here)"),
)


def agreement(row: Sequence[str]) -> str:
    """'yes' / 'no' / '–' for a main-table row (see the report's legend)."""
    quantity, paper, ours, d = row[:4]
    if paper.startswith("yes") and ours in ("yes", "no"):
        return ours
    if d == "–":
        return "–"
    if "α" in quantity:
        try:
            return "yes" if abs(float(d.split()[0])) <= 0.05 else "no"
        except ValueError:
            return "–"
    rel = [abs(int(m)) for m in _REL.findall(d)]
    return ("yes" if max(rel) <= 15 else "no") if rel else "–"


def remarks(analyses, scale, rows=()) -> list[str]:
    """Automatic remarks on what matched and what did not."""
    out = []
    off = [r for r in rows if agreement(r) == "no"]
    if off and (scale is None or scale.name != "large"):
        out.append(f"- {len(off)} main-table rows do not agree; why, at this scale:")
        hits: dict[str, list[str]] = {}  # one bullet per reason, in the table's key order
        for key, reason in MISMATCH_REASONS:
            hits.setdefault(reason, []).extend(r[0] for r in off if key in r[0])
            off = [r for r in off if key not in r[0]]
        for reason, hit in hits.items():
            if hit:
                out.append(f"  - {'; '.join(hit)}: {reason}.")
        for r in off:
            out.append(f"  - {r[0]}: see the note in the table.")
    a = analyses.get("sd_T0.80_wt")
    if a is not None and np.isfinite(a["t_D"]):
        rel = a["t_D"] / PAPER_T_D_08 - 1.0
        out.append(
            f"- t_D(0.8) = {fmt(a['t_D'])} is {100 * rel:+.0f}% from the paper's 0.31. t_D is "
            "the time the fastest spinodal mode needs to grow from the initial density noise "
            "to ρ_c, so it depends on the glass noise amplitude, i.e. on N, N_ngb and the "
            "dimension: agreement or not, it is not a resolution-converged number."
        )
    if a is not None and np.isfinite(a["late_rho_med_liq"]):
        out.append(
            f"- Late phase densities (T0 = 0.8, thermostat): liquid {a['late_rho_med_liq']:.3f}, "
            f"vapour {a['late_rho_med_vap']:.4f} against the binodal 1.457 / 0.0717; the phase "
            f"temperatures are {fmt(a['late_T_liq'])} / {fmt(a['late_T_vap'])}, not T0 — the "
            "thermostat fixes only the mean."
        )
    if a is not None and "split_rho_vap" in a:
        out.append(
            f"- Phase split (T0 = 0.8, thermostat): {100 * a['liquid_fraction_end']:.1f}% of "
            f"the particles are liquid at t_end against {100 * a['lever_liquid_fraction']:.1f}% "
            "by the lever rule. At that split and the late ρ_liq, volume conservation gives "
            f"ρ_vap = {a['split_rho_vap']:.4f} (measured median {a['late_rho_med_vap']:.4f}): "
            "the vapour density follows from how much mass stayed in the vapour, not from "
            "ongoing condensation (the liquid fraction changed by "
            f"{a['late_liquid_fraction_drift']:+.4f} over t ≥ {fmt(a['late_t_from'])}). "
            f"Pressures at the medians: liquid {a['late_P_liq']:.4f}, vapour "
            f"{a['late_P_vap']:.4f}, P_sat {a['P_sat']:.4f}."
        )
    c = analyses.get("sd_T1.10_wt")
    if c is not None and not np.isfinite(c["t_D"]) and scale is not None and scale.name != "large":
        out.append(
            f"- T0 = 1.1 did not demix by t = {fmt(c['t_last'])}: max ρ stalled at "
            f"{fmt(c['rho_max_final'], 4)} (ρ0 = 0.5). The quench is just inside the spinodal "
            "(c_T² = −0.044 at ρ0 = 0.5) and in this set-up no fluctuation grows or nucleates "
            "a droplet; the paper sees nucleation in 3D with N = 1e5 (a stable droplet by "
            "t ≈ 40), i.e. the `large` scale to t = 50."
        )
    b = analyses.get("sd_T0.80_nt")
    if b is not None and b["t_last"] < 19.0:
        out.append(
            f"- The no-thermostat run ends at t = {fmt(b['t_last'])}, before the paper's t = 20 "
            "read-out; the renewed heating stage lasts to t ~ 10, so the late T̄ is a lower "
            "bound (the energy-balance value is the end point)."
        )
    if scale is not None and scale.name != "large":
        out.append(
            "- The `large` scale (3D, N = 1e5, N_ngb = 250, fixed dt = 1e-4, t = 20-50) is the "
            "one that can be compared number for number with Tables I and II and Fig. 10."
        )
    return (["## Remarks", ""] + out + [""]) if out else []


__all__ = ["MISMATCH_REASONS", "agreement", "remarks"]
