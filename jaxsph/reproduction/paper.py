"""The paper's numbers (Pütz & Nielaba, PRE 91, 032303 (2015); docs/equations.md §10).

Constants quoted from the text, Table I (T0 = 0.8), Table II (thermostat, rho0 = 0.5) and the
Fig. 10 power-law fits against the quench depth eps = 1 - T0/T_c, plus the two values inferred
from them (t_D from the Fig. 10 law, t_xi from the start of the Table II fit intervals) and the
energy-balance temperature of the run without thermostat (docs/equations.md §6).
"""

from __future__ import annotations

import numpy as np

from jaxsph.analysis import thermo
from jaxsph.physics.eos import critical_point
from jaxsph.scenes.spinodal import PAPER_T0S

T_C, RHO_C, P_C = critical_point()

#: Demixing time at T0 = 0.8, the same with and without thermostat (Sec. III B1).
PAPER_T_D_08 = 0.31
#: Mean temperature at t = 20 without thermostat (Sec. III B1) and the energy balance
#: (docs/equations.md §6).
PAPER_T_NT = 1.1
ENERGY_BALANCE_T_NT = 1.108
#: Fig. 10 fits (exponent, stderr) against eps (T0 = 1.1 excluded); the t_x value is unresolved.
PAPER_FIG10 = {"t_D": (-2.28, 0.08), "t_xi": (-2.29, 0.08), "t_x": (0.174, 0.18)}

#: Table I (T0 = 0.8): (thermostat, phase, t_lo, t_hi, alpha, stderr).
PAPER_TABLE_I = (
    (False, "l", 1.00, 3.30, 0.333, 0.001),
    (False, "l", 3.31, 6.00, 0.509, 0.001),
    (False, "l", 6.01, 10.3, 0.667, 0.008),
    (False, "v", 1.00, 4.30, 0.419, 0.001),
    (False, "v", 4.31, 11.3, 0.502, 0.002),
    (True, "l", 0.65, 7.00, 0.329, 0.001),
    (True, "l", 7.01, 10.9, 0.671, 0.006),
    (True, "v", 0.65, 7.00, 0.424, 0.001),
    (True, "v", 7.01, 9.90, 0.621, 0.004),
)

#: Table II (thermostat, rho0 = 0.5): (T0, phase, t_lo, t_hi, alpha, stderr).
PAPER_TABLE_II = (
    (0.60, "l", 0.40, 9.00, 0.365, 0.001),
    (0.60, "v", 0.40, 9.20, 0.390, 0.002),
    (0.70, "l", 0.47, 10.00, 0.352, 0.001),
    (0.70, "v", 0.47, 10.20, 0.379, 0.001),
    (0.75, "l", 0.55, 8.70, 0.333, 0.001),
    (0.75, "l", 10.7, 13.7, 0.443, 0.002),
    (0.75, "v", 0.55, 8.70, 0.403, 0.001),
    (0.80, "l", 0.65, 7.00, 0.329, 0.001),
    (0.80, "l", 7.01, 10.9, 0.671, 0.006),
    (0.80, "v", 0.65, 7.00, 0.424, 0.001),
    (0.80, "v", 7.01, 9.90, 0.621, 0.004),
    (0.85, "l", 0.81, 5.70, 0.404, 0.001),
    (0.85, "l", 8.6, 11.90, 0.659, 0.004),
    (0.85, "v", 0.80, 5.30, 0.442, 0.001),
    (0.90, "l", 1.20, 3.6, 0.417, 0.002),
    (0.90, "l", 3.90, 5.40, 0.619, 0.002),
    (0.90, "v", 1.20, 9.60, 0.482, 0.002),
    (0.95, "l", 1.70, 3.10, 0.386, 0.003),
    (0.95, "l", 3.11, 7.2, 0.582, 0.002),
    (0.95, "v", 1.72, 10.00, 0.487, 0.002),
    (1.00, "l", 2.90, 6.40, 0.652, 0.002),
    (1.00, "v", 2.9, 8.70, 0.617, 0.001),
    (1.05, "l", 6.00, 14.0, 0.687, 0.002),
    (1.05, "v", 6.00, 16.5, 0.766, 0.001),
)

#: Crossover times LS -> IH read off Table II (start of the second xi_l interval).
PAPER_T_X = {0.75: 10.7, 0.80: 7.0, 0.85: 8.6, 0.90: 3.9, 0.95: 3.1}


def epsilon(T0):
    """Quench depth eps = 1 - T0/T_c (paper Fig. 10)."""
    return 1.0 - np.asarray(T0, dtype=np.float64) / T_C


def paper_t_D(T0: float) -> float:
    """t_D implied by the Fig. 10 power law alpha_D = -2.28 anchored at t_D(0.8) = 0.31."""
    return PAPER_T_D_08 * float((epsilon(T0) / epsilon(0.8)) ** PAPER_FIG10["t_D"][0])


def paper_t_xi(T0: float) -> float:
    """t_xi as read from the start of the Table II fit intervals (the fits start at t_xi)."""
    starts = [r[2] for r in PAPER_TABLE_II if abs(r[0] - T0) < 1e-9 and r[1] == "v"]
    return float(starts[0]) if starts else float("nan")


def paper_rows(T0: float, thermostat: bool):
    """The paper's growth-law rows (phase, t_lo, t_hi, alpha, stderr) for this run: Table I
    (T0 = 0.8) or Table II (thermostat); none otherwise."""
    if abs(T0 - 0.8) < 1e-9:
        return [r[1:] for r in PAPER_TABLE_I if r[0] == thermostat]
    if thermostat:
        return [r[1:] for r in PAPER_TABLE_II if abs(r[0] - T0) < 1e-9]
    return []


def energy_balance_temperature(u_mean: float, rho0: float = 0.5, a=2.0, b=0.5, k_B=1.0) -> float:
    """Final T of a two-phase state with mean specific energy ``u_mean`` (docs/equations.md §6).

    u_mean = k T - a <rho>_m (Eq. 12) with <rho>_m the mass-averaged density of the lever-rule
    state at T (rho0 itself outside the binodal). Kinetic and interface energies are neglected.
    u_mean = -0.2 (T0 = 0.8, rho0 = 0.5) gives 1.108.
    """
    from scipy.optimize import brentq

    T_c = critical_point(a, b, k_B)[0]

    def mean_u(T):
        rho_m = rho0
        if T < T_c:
            rho_v, rho_l, _ = thermo.binodal(T, a, b, k_B)
            if rho_v < rho0 < rho_l:
                x = thermo.lever_rule(rho0, T, a, b, k_B)[1]
                rho_m = x * rho_l + (1.0 - x) * rho_v
        return k_B * T - a * rho_m

    return float(brentq(lambda T: mean_u(T) - u_mean, 0.3, 3.0, xtol=1e-10))


__all__ = [
    "ENERGY_BALANCE_T_NT",
    "PAPER_FIG10",
    "PAPER_T0S",
    "PAPER_TABLE_I",
    "PAPER_TABLE_II",
    "PAPER_T_D_08",
    "PAPER_T_NT",
    "PAPER_T_X",
    "RHO_C",
    "T_C",
    "energy_balance_temperature",
    "epsilon",
    "paper_rows",
    "paper_t_D",
    "paper_t_xi",
]
