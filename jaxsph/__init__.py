"""jaxsph: differentiable SPH of van der Waals fluids in pure JAX.

The public surface, enough for a notebook (this runs as written, in about two minutes on
two CPU cores)::

    import jax
    jax.config.update("jax_enable_x64", True)  # the scenes run in float64
    import jaxsph
    sim, carry = jaxsph.setup_scene("spinodal", n=400)              # a scene's start, one call
    sim, carry = jaxsph.advance(sim, carry, 0.05)                   # host loop, redoes overflows
    out = jaxsph.rollout(sim, carry, sim.cfg.params(), 20)          # pure, differentiable run
    jaxsph.check(out)                                               # raise if it failed
    s = jaxsph.build_scene("spinodal", n=400)                       # config, positions, masses
    p = jaxsph.ensemble_params(s.config, 2, T0=[0.7, 0.8])        # one value per member
    ens, c = jaxsph.setup_ensemble(s.config, s.pos, s.mass, params=p)  # a vmapped batch
    params = jaxsph.scene_parameters("spinodal", n=400, t_end=0.05, out_every=0.05)
    jaxsph.run_scene("spinodal", params, "runs/sd")                 # a run directory
    snap = jaxsph.read_snapshot("runs/sd/snapshot_0001.hdf5")

The package in layers, each importing only from those before it: :mod:`jaxsph.core` (the
state pytree), :mod:`jaxsph.neighbours`, :mod:`jaxsph.physics` (one module per term),
:mod:`jaxsph.config` with :mod:`jaxsph.presets` and :mod:`jaxsph.keys`, :mod:`jaxsph.io`,
:mod:`jaxsph.engine`, :mod:`jaxsph.analysis`, :mod:`jaxsph.scenes`, :mod:`jaxsph.drivers` (run
directories, the command line), :mod:`jaxsph.studies` (optax fits, error against run time) and
:mod:`jaxsph.reproduction` (the paper's experiments). The names above are the public face;
every module can also be imported by its path, e.g. ``jaxsph.physics.eos``.
"""

__version__ = "0.1.0"

from jaxsph.core.lazy import lazy_attributes  # noqa: E402 (after the version)

#: Public names -> the module that defines them, imported on first use.
_NAMES = {
    "build_scene": "jaxsph.scenes.start",
    "scene_parameters": "jaxsph.scenes.start",
    "setup_scene": "jaxsph.scenes.start",
    "Config": "jaxsph.config",
    "ConfigError": "jaxsph.config",
    "Params": "jaxsph.config",
    "check": "jaxsph.engine.differentiable",
    "healthy": "jaxsph.engine.differentiable",
    "rollout": "jaxsph.engine.differentiable",
    "trajectory": "jaxsph.engine.differentiable",
    "Trajectory": "jaxsph.engine.differentiable",
    "Ensemble": "jaxsph.engine.ensemble",
    "advance_ensemble": "jaxsph.engine.ensemble",
    "ensemble_params": "jaxsph.engine.ensemble",
    "member": "jaxsph.engine.ensemble",
    "setup_ensemble": "jaxsph.engine.ensemble",
    "NeighbourListError": "jaxsph.engine.errors",
    "SimulationError": "jaxsph.engine.errors",
    "Status": "jaxsph.engine.errors",
    "list_snapshots": "jaxsph.io",
    "read_series": "jaxsph.io",
    "read_snapshot": "jaxsph.io",
    "restart": "jaxsph.drivers.launch",
    "run_scene": "jaxsph.drivers.launch",
    "glass": "jaxsph.scenes.glass",
    "lattice": "jaxsph.scenes.lattice",
    "Simulation": "jaxsph.engine.simulation",
    "advance": "jaxsph.engine.simulation",
    "setup": "jaxsph.engine.simulation",
    "shard": "jaxsph.engine.simulation",
    "State": "jaxsph.core.state",
    "internal_energy_total": "jaxsph.core.state",
    "kinetic_energy": "jaxsph.core.state",
    "Carry": "jaxsph.engine.step",
}


__getattr__ = lazy_attributes(__name__, _NAMES)


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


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
    "Trajectory",
    "advance",
    "advance_ensemble",
    "analysis",
    "build_scene",
    "check",
    "core",
    "drivers",
    "engine",
    "ensemble_params",
    "glass",
    "healthy",
    "internal_energy_total",
    "io",
    "kinetic_energy",
    "lattice",
    "list_snapshots",
    "member",
    "neighbours",
    "physics",
    "presets",
    "read_series",
    "read_snapshot",
    "reproduction",
    "restart",
    "rollout",
    "run_scene",
    "scene_parameters",
    "scenes",
    "setup",
    "setup_ensemble",
    "setup_scene",
    "shard",
    "studies",
    "trajectory",
]
