"""Time integration, the public face: set up a run, advance it, run steps differentiably.

The pieces live in their own modules: :mod:`jaxsph.step` (one KDK step from the enabled terms),
:mod:`jaxsph.scan` (the chunked ``lax.scan``), :mod:`jaxsph.simulation` (the compiled
simulation, ``setup`` and the host loop ``advance``) and :mod:`jaxsph.sizing` (neighbour-list
sizing).
"""

from .scan import make_chunk
from .simulation import Simulation, advance, setup
from .step import Carry, initial_rates, neighbour_trouble, refresh_eos

__all__ = [
    "Carry",
    "Simulation",
    "advance",
    "initial_rates",
    "make_chunk",
    "neighbour_trouble",
    "refresh_eos",
    "setup",
]
