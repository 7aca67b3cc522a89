"""The physical terms, one module each, citing the paper's equations: the Wendland C4 kernel
(:mod:`.kernel`, Eq. 1), the density, h solve and grad-h factor (:mod:`.density`, Eqs. 5, 7),
the momentum and energy equations (:mod:`.hydro`, Eqs. 6, 8), artificial viscosity
(:mod:`.viscosity`, Eq. 10), thermal conduction (:mod:`.conduction`, Eq. 9), the van der Waals
equation of state (:mod:`.eos`, Eqs. 11, 12), the long-range cohesion option
(:mod:`.cohesion`), the one pair pass that assembles the enabled terms (:mod:`.forces`), the
time step (:mod:`.timestep`, Eq. 13) and the scaling thermostat (:mod:`.thermostat`, Eq. 14).
"""

from jaxsph.core.lazy import lazy_attributes

__getattr__ = lazy_attributes(__name__)
