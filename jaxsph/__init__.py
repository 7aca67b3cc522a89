"""jaxsph: differentiable SPH of van der Waals fluids in pure JAX.

The public surface, enough for a notebook::

    import jaxsph
    sim, carry = jaxsph.setup_scene("spinodal", dim=2, n=2000)   # a scene's start, one call
    sim, carry = jaxsph.advance(sim, carry, 0.5)                   # host loop, redoes overflows
    out = jaxsph.rollout(sim, carry, sim.cfg.params(), 100)        # pure, differentiable run
    jaxsph.check(out)                                              # raise if it failed
    ens, c = jaxsph.setup_ensemble(cfg, pos, mass, T=[0.7, 0.8])   # a vmapped batch of runs
    jaxsph.run_scene("spinodal", jaxsph.scene_parameters("spinodal", dim=2), "runs/sd")
    snap = jaxsph.read_snapshot("runs/sd/snapshot_0003.hdf5")

Submodules: :mod:`jaxsph.analysis` (phase diagram, lengths, fits, figures), :mod:`jaxsph.eos`,
:mod:`jaxsph.fitting` (optax), :mod:`jaxsph.scenes`, :mod:`jaxsph.io` and one module per
physical term.
"""

__version__ = "0.1.0"

from jaxsph import analysis as analysis
from jaxsph import eos as eos
from jaxsph import fitting as fitting
from jaxsph import scenes as scenes
from jaxsph.api import build_scene as build_scene
from jaxsph.api import scene_parameters as scene_parameters
from jaxsph.api import setup_scene as setup_scene
from jaxsph.config import Config as Config
from jaxsph.config import ConfigError as ConfigError
from jaxsph.config import Params as Params
from jaxsph.differentiable import check as check
from jaxsph.differentiable import healthy as healthy
from jaxsph.differentiable import rollout as rollout
from jaxsph.ensemble import Ensemble as Ensemble
from jaxsph.ensemble import advance_ensemble as advance_ensemble
from jaxsph.ensemble import ensemble_params as ensemble_params
from jaxsph.ensemble import member as member
from jaxsph.ensemble import setup_ensemble as setup_ensemble
from jaxsph.errors import NeighbourListError as NeighbourListError
from jaxsph.errors import SimulationError as SimulationError
from jaxsph.errors import Status as Status
from jaxsph.io import list_snapshots as list_snapshots
from jaxsph.io import read_series as read_series
from jaxsph.io import read_snapshot as read_snapshot
from jaxsph.run import restart as restart
from jaxsph.run import run_scene as run_scene
from jaxsph.scenes.glass import glass as glass
from jaxsph.scenes.lattice import lattice as lattice
from jaxsph.simulation import Simulation as Simulation
from jaxsph.simulation import advance as advance
from jaxsph.simulation import setup as setup
from jaxsph.state import State as State
from jaxsph.state import internal_energy_total as internal_energy_total
from jaxsph.state import kinetic_energy as kinetic_energy
from jaxsph.step import Carry as Carry

__all__ = [
    "Carry",
    "Config",
    "ConfigError",
    "Ensemble",
    "NeighbourListError",
    "Params",
    "Simulation",
    "SimulationError",
    "State",
    "Status",
    "advance",
    "advance_ensemble",
    "analysis",
    "build_scene",
    "check",
    "ensemble_params",
    "eos",
    "fitting",
    "glass",
    "healthy",
    "internal_energy_total",
    "kinetic_energy",
    "lattice",
    "list_snapshots",
    "member",
    "read_series",
    "read_snapshot",
    "restart",
    "rollout",
    "run_scene",
    "scene_parameters",
    "scenes",
    "setup",
    "setup_ensemble",
    "setup_scene",
]
