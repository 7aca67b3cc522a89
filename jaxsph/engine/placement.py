"""Where a run's arrays live on several devices: the device choice shared by ensembles and
sharded single runs, and the particle placement of a sharded single run.

A single run is spread over D devices by placing its carry, not by a second engine: every
array with one row per particle (or per row of a neighbour-list block) is split along that
axis over a one-axis :class:`jax.sharding.Mesh` ("particles"), everything else is
replicated, and the same jitted chunk then compiles to one SPMD program (XLA's partitioner
inserts the all-gathers the pair passes need). See docs/devices.md for what this divides and
what it does not.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxsph.config import ConfigError


def pick_devices(devices) -> tuple:
    """The devices to use: all (None), the first ``devices`` (an int) or those given."""
    every = jax.devices()
    if devices is None:
        return tuple(every)
    if isinstance(devices, int):
        if not 1 <= devices <= len(every):
            raise ConfigError(f"invalid devices = {devices}: {len(every)} available")
        return tuple(every[:devices])
    return tuple(devices)


def particle_mesh(devices) -> Mesh:
    """The one-axis ("particles") mesh of ``devices``."""
    return Mesh(np.asarray(devices), ("particles",))


def on_mesh(fn, devices):
    """``fn`` traced under the abstract mesh of ``devices`` (``jax.sharding.use_abstract_mesh``,
    usable inside ``jit``): the row splits of the neighbour layer
    (:func:`jaxsph.neighbours.pairs.split_rows`) then keep each device on its own rows."""
    mesh = particle_mesh(devices).abstract_mesh

    def traced(*args):
        with jax.sharding.use_abstract_mesh(mesh):
            return fn(*args)

    return traced


def place_particles(tree, devices):
    """``tree`` on ``devices``: every array whose first axis the device count divides is
    split along it (per-particle fields, list blocks of a row count that is a multiple of D),
    the rest (scalars, small tables) is replicated on every device. Over the devices of
    several processes (``jax.distributed``), each process places its own devices' shards."""
    mesh = particle_mesh(devices)
    split = NamedSharding(mesh, PartitionSpec("particles"))
    whole = NamedSharding(mesh, PartitionSpec())
    d = len(devices)

    def put(x):
        if not hasattr(x, "shape"):
            return x
        divisible = np.ndim(x) >= 1 and x.shape[0] >= d and x.shape[0] % d == 0
        sharding = split if divisible else whole
        if not sharding.is_fully_addressable and getattr(x, "is_fully_addressable", True):
            # devices of other processes too: each process fills its own devices' shards
            # from its copy of the array (every process must hold the same one)
            host = np.asarray(x)
            return jax.make_array_from_callback(host.shape, sharding, lambda i: host[i])
        return jax.device_put(x, sharding)

    return jax.tree.map(put, tree)


def on_host(tree):
    """``tree`` readable on this host: an array split over devices of other processes too
    (a sharded run under ``jax.distributed``) is gathered from all of them
    (``multihost_utils.process_allgather``, which every process must call alike), every other
    leaf is returned as it is."""

    def get(x):
        if isinstance(x, jax.Array) and not (x.is_fully_addressable or x.is_fully_replicated):
            return multihost_utils.process_allgather(x, tiled=True)
        return x

    return jax.tree.map(get, tree)


__all__ = ["on_host", "on_mesh", "particle_mesh", "pick_devices", "place_particles"]
