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
:mod:`jaxsph.fitting` (optax), :mod:`jaxsph.scenes`, :mod:`jaxsph.presets` (named sets of keys,
e.g. ``preset="paper"``), :mod:`jaxsph.io` and one module per physical term.
"""

__version__ = "0.1.0"

#: Public names -> the module that defines them, imported on first use.
_NAMES = {
    "build_scene": "jaxsph.api",
    "scene_parameters": "jaxsph.api",
    "setup_scene": "jaxsph.api",
    "Config": "jaxsph.config",
    "ConfigError": "jaxsph.config",
    "Params": "jaxsph.config",
    "check": "jaxsph.differentiable",
    "healthy": "jaxsph.differentiable",
    "rollout": "jaxsph.differentiable",
    "Ensemble": "jaxsph.ensemble",
    "advance_ensemble": "jaxsph.ensemble",
    "ensemble_params": "jaxsph.ensemble",
    "member": "jaxsph.ensemble",
    "setup_ensemble": "jaxsph.ensemble",
    "NeighbourListError": "jaxsph.errors",
    "SimulationError": "jaxsph.errors",
    "Status": "jaxsph.errors",
    "list_snapshots": "jaxsph.io",
    "read_series": "jaxsph.io",
    "read_snapshot": "jaxsph.io",
    "restart": "jaxsph.run",
    "run_scene": "jaxsph.run",
    "glass": "jaxsph.scenes.glass",
    "lattice": "jaxsph.scenes.lattice",
    "Simulation": "jaxsph.simulation",
    "advance": "jaxsph.simulation",
    "setup": "jaxsph.simulation",
    "State": "jaxsph.state",
    "internal_energy_total": "jaxsph.state",
    "kinetic_energy": "jaxsph.state",
    "Carry": "jaxsph.step",
}


def __getattr__(name: str):
    """Import a public name's module on first use, so that ``import jaxsph`` (and the command
    line's argument checks) do not load JAX until something needs it."""
    import importlib

    if name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name]), name)
    elif name.startswith("_"):
        raise AttributeError(f"module 'jaxsph' has no attribute {name!r}")
    else:  # any submodule, as ``jaxsph.batching`` after ``import jaxsph``
        try:
            value = importlib.import_module(f"jaxsph.{name}")
        except ModuleNotFoundError as err:
            if err.name != f"jaxsph.{name}":
                raise
            raise AttributeError(f"module 'jaxsph' has no attribute {name!r}") from None
    globals()[name] = value
    return value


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
    "presets",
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
