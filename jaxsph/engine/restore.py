"""Restoring a run from its checkpoint: the neighbour capacities a checkpoint records and the
simulation and carry rebuilt from it (bitwise the saved state, same compiled step)."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.config import Config
from jaxsph.core.state import State
from jaxsph.engine.errors import Status
from jaxsph.engine.memory import guard
from jaxsph.engine.simulation import Simulation
from jaxsph.engine.step import Carry
from jaxsph.io import CheckpointError, load_checkpoint
from jaxsph.io.checkpoints import FORMAT_NAME
from jaxsph.neighbours.lists import NeighbourSpec
from jaxsph.physics.kernel import nominal_h


def capacity(sim: Simulation, carry: Carry) -> dict[str, Any]:
    """Neighbour sizes a restart needs to rebuild the same compiled step."""
    del carry  # the spec holds every static size of the lists
    return {"n": int(sim.n), "spec": dataclasses.asdict(sim.spec)}


def read_checkpoint_meta(path) -> dict[str, Any]:
    """The JSON parts (config, capacity, extra) of a checkpoint, without its arrays.

    Raises :class:`CheckpointError` with a one-line message for a missing, truncated or foreign
    file.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file; pass a run's output directory")
    if not h5py.is_hdf5(path):
        raise CheckpointError(f"{path}: not an HDF5 file; pass a checkpoint written by jaxsph")
    try:
        with h5py.File(path, "r") as f:
            fmt = f.attrs.get("format")
            fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
            if fmt != FORMAT_NAME:
                raise CheckpointError(f"{path}: not a jaxsph checkpoint (no format mark)")
            meta = {k: json.loads(f.attrs[k]) for k in ("config", "capacity", "extra")}
            leaves = f["state"]
            meta["leaf_dtypes"] = [leaves[f"leaf_{i:05d}"].dtype for i in range(len(leaves))]
    except CheckpointError:
        raise
    except (OSError, KeyError, ValueError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise CheckpointError(
            f"{path}: unreadable checkpoint, probably truncated ({reason})"
        ) from None
    try:
        meta["config"]["scene"], meta["config"]["parameters"]["dtype"]
        NeighbourSpec(**meta["capacity"]["spec"])
        int(meta["extra"]["output_index"])
    except (KeyError, TypeError) as err:
        raise CheckpointError(f"{path}: not a jaxsph run checkpoint (lacks {err})") from None
    return meta


def restore(path, meta: Mapping[str, Any], cfg: Config, dtype):
    """(sim, carry, checkpoint) rebuilt from ``path`` with the saved neighbour spec and list."""
    cap = meta["capacity"]
    if np.dtype(meta["leaf_dtypes"][0]) != np.dtype(dtype):
        raise CheckpointError(
            f"{path}: positions are {meta['leaf_dtypes'][0]} but the run's dtype is "
            f"{np.dtype(dtype)}; the checkpoint does not belong to this run"
        )
    spec = NeighbourSpec(**cap["spec"])
    guard(cfg, spec, int(cap["n"]), itemsize=np.dtype(dtype).itemsize)  # before any allocation
    sim = Simulation(cfg, spec, int(cap["n"]))
    ck = load_checkpoint(path, _template_carry(sim, cap, meta["leaf_dtypes"]))
    return sim, ck.state, ck


def _template_carry(sim: Simulation, cap: Mapping[str, Any], leaf_dtypes) -> Carry:
    """A Carry of the saved tree structure: scalar placeholders of the stored leaf dtypes, the
    row blocks and search buffers of this simulation's spec."""
    n, dim, box = sim.n, sim.cfg.dim, sim.cfg.box
    dtype = jnp.dtype(leaf_dtypes[0])
    rng = np.random.default_rng(0)
    pos = jnp.asarray(rng.uniform(0.0, box, (n, dim)), dtype)
    h = jnp.full((n,), nominal_h(1.0, box**dim / n, sim.cfg.n_ngb, dim), dtype)
    nbrs = jax.eval_shape(sim.builder.allocate, pos, h)  # the tree structure, not computed
    fields = dict.fromkeys(State._fields, 0)
    if not sim.cfg.use_cohesion:
        fields["rho_coh"] = None  # no leaf: the default run's checkpoint is unchanged
    like = Carry(State(**fields), nbrs, Status(*[0] * len(Status._fields)))
    leaves, treedef = jax.tree_util.tree_flatten(like)
    if len(leaves) != len(leaf_dtypes):
        raise CheckpointError(
            f"checkpoint holds {len(leaf_dtypes)} arrays, this jaxsph's run state has "
            f"{len(leaves)}; restart with the jaxsph version that wrote it"
        )
    return jax.tree_util.tree_unflatten(treedef, [np.zeros((), d) for d in leaf_dtypes])
