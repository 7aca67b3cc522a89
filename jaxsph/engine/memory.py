"""Memory guard: refuse, in one line, a run whose neighbour lists cannot fit in memory.

A run's memory above the start-up is dominated by its neighbour machinery, sized by the
:class:`~jaxsph.neighbours.lists.NeighbourSpec` (every buffer has a static shape):

- the cell search (:func:`jaxsph.neighbours.cell_search.search_bytes`): one chunk's candidates, the
  chunks' packed pairs (the standing big list) and the sort by cell;
- the compact list's row blocks, sum_b N_b K_b slots (a 4-byte index each: the mask is
  computed; twice over with the cohesion option's short list), and the per-pair temporaries
  of the passes over them (about ``PASS_BYTES_PER_FLOAT`` floats per slot of the rows a pass
  holds at once: a block's rows up to :data:`~jaxsph.neighbours.pairs.ROW_CHUNK`, since
  larger blocks are swept in pieces of that many rows);
- the state and its copies through a step (``STATE_FLOATS`` floats per particle).

The parts are counted from the static sizes; their sum times ``PEAK_FACTOR`` plus
``FIXED_BYTES`` (two-level lists; ``ONE_LEVEL_PEAK_FACTOR`` and ``ONE_LEVEL_FIXED_BYTES`` for
one level) is a fit to the measured peak resident memory above start-up (see
docs/performance.md, "Memory per particle", for the measurements and the ratios).
:func:`guard` is called before every fresh allocation: set-up, growth after an overflow,
restart, ensembles (``members`` at once) and the glass builder; :func:`guard_start` before a
start is built at all (the command line's runs and :func:`~jaxsph.engine.simulation.setup`),
so that a run too large for the machine is refused within seconds.

A run sharded over D devices (:func:`jaxsph.engine.simulation.shard`) splits its lists, pass
temporaries and state over them and keeps the search on each (counted whole, per device). On
accelerators, each with its own memory, the guard compares one device's share with the least
free memory among the run's devices; host devices of the CPU share the host's memory, so
there all D shares are counted against it.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import jax
import numpy as np

from jaxsph.config import ConfigError, run_dtype
from jaxsph.neighbours.cell_fill import fill_bytes
from jaxsph.neighbours.cell_search import Grid, search_bytes
from jaxsph.neighbours.pairs import ROW_CHUNK

#: Floats of per-pair temporaries per compact-list slot in the densest pass.
PASS_BYTES_PER_FLOAT = 6
#: Floats per particle of the state and its copies within a step.
STATE_FLOATS = 160
#: Measured peak above start-up over the buffers counted (set-up's h solve and fits, the
#: compaction's temporaries, copies XLA makes), and the fixed part (compiling the step): a
#: fit to 2D slabs of 2e3, 1e4 and 1e5 particles (N_ngb 30, float32, lists donated as the
#: command line runs; within 10 % of each, docs/performance.md).
PEAK_FACTOR = 2.0
FIXED_BYTES = 720_000_000
#: The same fit for one-level lists (filled by the search, no packing): 2D slabs of 1e4 to
#: 1e6 particles (N_ngb 30) and 3D lattices of 1e6 (N_ngb 64) and 1e5 (N_ngb 250, the paper's
#: configuration), float32, each within 25 % (docs/performance.md). Less than the buffers
#: counted: the set-up holds no packing temporaries, and pass temporaries are not all live at
#: once.
ONE_LEVEL_PEAK_FACTOR = 0.85
ONE_LEVEL_FIXED_BYTES = 700_000_000

_GB = 1e9


class Estimate(NamedTuple):
    """Peak bytes above the start-up of a run's neighbour machinery and state.

    ``bytes``: the estimate; ``n``: particles; ``members``: runs held at once; ``search``,
    ``lists``, ``passes``, ``state``: its parts (whole, not per device); ``itemsize``: bytes
    of the run's floats; ``devices``: the devices a sharded run is split over (1: one);
    ``per_device``: ``bytes`` is one device's share (devices with memories of their own).
    """

    bytes: int
    n: int
    members: int
    search: int
    lists: int
    passes: int
    state: int
    itemsize: int
    devices: int = 1
    per_device: bool = False


def estimate(
    spec,
    n: int,
    dim: int,
    itemsize: int,
    members: int = 1,
    devices: int = 1,
    per_device: bool = False,
) -> Estimate:
    """The :class:`Estimate` of a run of ``n`` particles with ``spec`` (a grid planned);
    ``devices`` > 1: sharded over that many devices, ``per_device``: one device's share
    (accelerators) rather than all of them in one memory (host devices; see the module
    docstring)."""
    grid: Grid = spec.grid
    slots = spec.slots(n)
    if spec.split:
        slots += sum(r * k for r, k in spec.short_layout(n))
    if spec.two_level:
        search = search_bytes(grid, n, dim, itemsize)
    else:  # the lists are filled by the search itself
        search = fill_bytes(grid, n, slots, 2 if spec.split else 1)
    lists = slots * 4
    if spec.two_level:  # the standing big list is held between rebuilds
        lists += -(-n // grid.chunk) * (grid.pair_cap + grid.extra_cap) * 8
    passes = swept_slots(spec, n) * PASS_BYTES_PER_FLOAT * itemsize
    state = n * STATE_FLOATS * itemsize
    # every member holds its own lists and state, and a rebuild under the ensemble's vmap
    # searches for all members at once; the compilation is shared
    fixed, factor = (
        (FIXED_BYTES, PEAK_FACTOR)
        if spec.two_level
        else (ONE_LEVEL_FIXED_BYTES, ONE_LEVEL_PEAK_FACTOR)
    )
    split = lists + passes + state  # divided over the devices of a sharded run
    if devices > 1 and per_device:
        held = search + split / devices
    else:  # one device, or host devices sharing one memory: each keeps its own search
        held = devices * search + split
    total = fixed + factor * members * held
    per_device = per_device and devices > 1
    return Estimate(
        int(total), n, members, search, lists, passes, state, itemsize, devices, per_device
    )


def swept_slots(spec, n: int) -> int:
    """Slots whose pass temporaries are live at once: every block's rows up to
    :data:`~jaxsph.neighbours.pairs.ROW_CHUNK` (a larger block is swept in pieces of that many
    rows) times its width, summed over the blocks of every list."""
    return sum(min(r, ROW_CHUNK) * k for layout in spec.layouts(n) for r, k in layout)


def state_estimate(n: int, itemsize: int, members: int = 1) -> Estimate:
    """The least :func:`estimate` gives for ``members`` runs of ``n`` particles whatever their
    lists: the fixed part and the state only, with whichever list scheme's fit gives less.
    Every full estimate is at least this, so a run it refuses would be refused later too."""
    state = n * STATE_FLOATS * itemsize
    least = min(
        FIXED_BYTES + PEAK_FACTOR * members * state,
        ONE_LEVEL_FIXED_BYTES + ONE_LEVEL_PEAK_FACTOR * members * state,
    )
    return Estimate(int(least), n, members, 0, 0, 0, state, itemsize)


def guard_start(cfg, n: int, members: int = 1, itemsize: int | None = None) -> Estimate:
    """:func:`check` of :func:`state_estimate` against ``cfg.memory_limit_gb``: called before
    a start is built (positions, glass, first h solve), so that a run that cannot fit is
    refused in one line within seconds, before any neighbour search."""
    if itemsize is None:
        itemsize = run_dtype().itemsize
    return check(state_estimate(n, itemsize, members), cfg.memory_limit_gb)


def available_bytes(devices=None) -> int:
    """Memory available to a new allocation: on a GPU or other accelerator the free memory
    (``jax.Device.memory_stats``) of the default device, or the least among ``devices``; on
    the CPU MemAvailable of /proc/meminfo (Linux), else the free physical pages
    (``os.sysconf``)."""
    devices = list(devices) if devices else [jax.devices()[0]]
    if devices[0].platform != "cpu":
        free = []
        for device in devices:
            stats = device.memory_stats() or {}
            if "bytes_limit" in stats:
                free.append(int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0)))
        if free:
            return min(free)
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def _gb(x: float) -> str:
    return f"{x / _GB:.3g} GB"


def check(est: Estimate, limit_gb: float | None = None, devices=None) -> Estimate:
    """Raise a one-line :class:`~jaxsph.config.ConfigError` when ``est`` exceeds
    ``limit_gb`` (None: :func:`available_bytes` of ``devices``; per device for an estimate
    of one device's share); return ``est`` otherwise."""
    limit = available_bytes(devices) if limit_gb is None else limit_gb * _GB
    if est.bytes <= limit:
        return est
    have = "available" if limit_gb is None else "allowed by memory_limit_gb"
    who = f"N = {est.n}" if est.members == 1 else f"{est.members} members of N = {est.n}"
    if est.search == est.lists == est.passes == 0:  # a state_estimate: before any list
        raise ConfigError(
            f"{who} needs at least {_gb(est.bytes)} (state {_gb(est.state)} and compilation, "
            f"before any neighbour list), {_gb(limit)} {have}: use fewer particles"
            f"{', float32' if est.itemsize > 4 else ''}"
            f"{' or fewer members' if est.members > 1 else ''} or set memory_limit_gb"
        )
    if est.devices > 1:
        who += f" on {est.devices} devices"
        have += " per device" if est.per_device else ""
    float32 = ", float32" if est.itemsize > 4 else ""
    each = " per device" if est.per_device else ""
    raise ConfigError(
        f"{who} needs about {_gb(est.bytes)}{each} (neighbour search {_gb(est.search)}, lists "
        f"{_gb(est.lists)}, passes {_gb(est.passes)}, state {_gb(est.state)}), "
        f"{_gb(limit)} {have}: use fewer particles, a smaller n_ngb{float32}"
        f"{' or fewer members' if est.members > 1 else ''} or set memory_limit_gb"
    )


def guard(
    cfg, spec, n: int, members: int = 1, itemsize: int | None = None, devices=None
) -> Estimate:
    """:func:`check` of a run with ``spec`` against ``cfg.memory_limit_gb``; call before
    every fresh allocation. ``devices``: those of a sharded run (None: one device)."""
    if itemsize is None:
        itemsize = run_dtype().itemsize
    d = len(devices) if devices else 1
    own = d > 1 and devices[0].platform != "cpu"
    est = estimate(spec, n, cfg.dim, itemsize, members, d, own)
    return check(est, cfg.memory_limit_gb, devices)


def search_estimate(pos, spec, dim: int, dtype) -> Estimate:
    """:func:`estimate` for positions ``pos`` [N, d] in a float ``dtype`` run."""
    return estimate(spec, int(np.shape(pos)[0]), dim, np.dtype(dtype).itemsize)


def check_search(est: Estimate, limit_gb: float | None = None) -> Estimate:
    """:func:`check` (the name the drivers use)."""
    return check(est, limit_gb)


def guard_search(cfg, pos, spec, members: int = 1, devices=None) -> Estimate:
    """:func:`guard` for ``members`` runs of the particles at ``pos`` in their float type
    (``devices``: those of a sharded run)."""
    n, itemsize = int(pos.shape[0]), np.dtype(pos.dtype).itemsize
    return guard(cfg, spec, n, members, itemsize, devices)


def bytes_per_particle(est: Estimate) -> float:
    """The estimate per particle and member."""
    return est.bytes / max(1, est.n * est.members)


__all__ = [
    "Estimate",
    "available_bytes",
    "bytes_per_particle",
    "check",
    "check_search",
    "estimate",
    "guard",
    "guard_search",
    "guard_start",
    "search_estimate",
    "state_estimate",
    "swept_slots",
]
