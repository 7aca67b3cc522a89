"""The memory guard: its estimate of the cell search against XLA's own buffer assignment, and
every path that allocates neighbour lists refused in one line when they cannot fit: set-up,
growth after an overflow, restart, ensembles (all members at once) and the glass builder; and
(slow) the estimate against a run's measured peak memory."""

import json
import math
import re
import subprocess
import sys
import types
from pathlib import Path

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.config import Config, ConfigError
from jaxsph.drivers.cli import main
from jaxsph.engine import memory
from jaxsph.engine.ensemble import setup_ensemble
from jaxsph.engine.simulation import setup
from jaxsph.neighbours import cell_fill, cell_search, pairs
from jaxsph.neighbours.lists import NeighbourBuilder, plan_blocks
from jaxsph.scenes.collision import two_slabs
from jaxsph.scenes.glass import relax_glass

from ._systems import set_args

TINY_GB = 1e-4  # 100 kB: below any list of a few hundred particles


def above_state_gb(n: int, itemsize: int = 8) -> float:
    """A limit 1 MB above what a run of n particles needs before any list (its state and the
    compilation, memory.state_estimate): the start passes, and the first neighbour list
    (whose search buffers alone are several MB) is refused."""
    return (memory.state_estimate(n, itemsize).bytes + 1e6) / 1e9


@pytest.fixture(scope="module")
def slabs():
    """Two liquid slabs (rho 1.45) in vapour (rho 0.1), 2D, 1922 points: (pos, mass)."""
    pos, _, mass = two_slabs(2000, 2, 1.45, 0.1, 0.2)
    return pos, mass


@pytest.fixture(scope="module")
def started(slabs):
    pos, mass = slabs
    return setup(Config(dim=2, n_ngb=20), pos, mass, T=0.8)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_search_estimate_matches_xla_buffer_assignment(slabs, dtype):
    # the search's own figure (search_bytes) against XLA's temp + output buffers of the
    # compiled search on the CPU: a fit, so within the 25 % the guard promises
    pos = jnp.asarray(slabs[0], dtype)
    h = jnp.where(pos[:, 0] < 0.5, 0.02, 0.05).astype(dtype)  # unequal radii
    grid = cell_search.plan_grid(pos, h, 1.0)
    compiled = jax.jit(cell_search.search, static_argnames="grid").lower(pos, h, grid).compile()
    stats = compiled.memory_analysis()
    xla = stats.temp_size_in_bytes + stats.output_size_in_bytes
    est = cell_search.search_bytes(grid, len(pos), 2, jnp.dtype(dtype).itemsize)
    assert est == pytest.approx(xla, rel=0.25)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_fill_estimate_matches_xla_buffer_assignment(slabs, dtype):
    # the one-level fill's figure (fill_bytes, besides the lists it returns) against XLA's
    # temp buffers of the compiled fill: within the 25 % the guard promises
    pos = jnp.asarray(slabs[0], dtype)
    h = jnp.where(pos[:, 0] < 0.5, 0.02, 0.05).astype(dtype)
    grid = cell_search.plan_grid(pos, h, 1.0, candidates=cell_search.FILL_CANDIDATES)
    counts = jnp.sort(cell_fill.list_counts(pos, h, (), grid)[1][0])
    k_max, blocks = plan_blocks(np.asarray(counts), 3, 1.15)
    layout = (*blocks, (len(pos) - sum(r for r, _ in blocks), k_max))
    slots = sum(r * k for r, k in layout)
    fill = jax.jit(cell_fill.fill_lists, static_argnums=(3, 4))
    stats = fill.lower(pos, h, (), grid, (layout,)).compile().memory_analysis()
    est = cell_fill.fill_bytes(grid, len(pos), slots)
    assert est == pytest.approx(stats.temp_size_in_bytes, rel=0.25)


def test_set_up_is_refused_before_any_list_is_allocated(slabs, monkeypatch):
    pos, mass = slabs
    calls = []
    monkeypatch.setattr(NeighbourBuilder, "allocate", lambda *a: calls.append(a))
    limit = above_state_gb(len(pos))
    with pytest.raises(ConfigError) as err:
        setup(Config(dim=2, n_ngb=20, memory_limit_gb=limit), pos, mass, T=0.8)
    msg = str(err.value)
    assert "\n" not in msg and len(calls) == 0
    assert f"N = {len(pos)} needs about " in msg
    assert f"{limit:.3g} GB allowed by memory_limit_gb" in msg


def test_cli_refuses_in_one_line_with_exit_code_2(tmp_path, capsys):
    args = set_args(
        {"dim": 2, "n": 400, "n_ngb": 20, "t_end": 1e-3, "out_every": 1e-3},
        memory_limit_gb=above_state_gb(400),
    )
    assert main(["run", "collision", *args, "--out", str(tmp_path / "o"), "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    n = int(re.search(r"N = (\d+) needs about [0-9.e+-]+ GB \(neighbour search", lines[0])[1])
    assert n == pytest.approx(400, rel=0.05)  # the scene's lattice layers round n


def test_a_run_too_large_is_refused_before_its_start_is_built(tmp_path, capsys, monkeypatch):
    # The paper's preset (3D, N = 1e5, float32) under a 0.5 GB limit: its state and the
    # compilation alone need more (memory.state_estimate), so the command line refuses in one
    # line before the glass is relaxed (none is written to the cache) or any list is searched.
    monkeypatch.setenv("JAXSPH_CACHE_DIR", str(tmp_path / "cache"))
    out = ["--out", str(tmp_path / "o"), "--quiet"]
    args = ["run", "spinodal", "--preset", "paper", "--set", "memory_limit_gb=0.5", *out]
    assert main(args) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    least = memory.state_estimate(100_000, 4).bytes / 1e9
    assert len(lines) == 1 and f"N = 100000 needs at least {least:.3g} GB" in lines[0]
    assert "before any neighbour list), 0.5 GB allowed by memory_limit_gb" in lines[0]
    assert not list((tmp_path / "cache").glob("glass_*"))


def test_the_start_check_never_refuses_what_the_list_check_admits(started):
    # state_estimate is the least any list could add to: every full estimate of the same run
    # (one member or three) is at least as large, so the early refusal is never the only one
    sim, _ = started
    for members in (1, 3):
        least = memory.state_estimate(sim.n, 8, members).bytes
        assert 0 < least <= memory.estimate(sim.spec, sim.n, 2, 8, members).bytes


def test_growth_allocation_is_checked(started):
    """A new list during a run (``advance`` after an overflow) goes through the check too."""
    sim, carry = started
    limited = type(sim)(sim.cfg.replace(memory_limit_gb=TINY_GB), sim.spec, sim.n)
    state = types.SimpleNamespace(pos=carry.state.pos, h=carry.state.h)
    with pytest.raises(ConfigError, match=rf"^N = {sim.n} needs about "):
        limited.fresh_neighbours(state)


@pytest.mark.slow  # a run and a restart through the CLI, ~55 s
def test_restart_is_checked(tmp_path, capsys):
    # a run written on a larger machine, restarted where memory_limit_gb is tiny (the
    # checkpoint's configuration edited as a smaller machine's settings would be)
    out = tmp_path / "run"
    args = set_args({"dim": 2, "n": 400, "n_ngb": 20, "t_end": 1e-3, "out_every": 1e-3})
    assert main(["run", "collision", *args, "--out", str(out), "--quiet"]) == 0
    with h5py.File(out / "checkpoint.hdf5", "r+") as f:
        config = json.loads(f.attrs["config"])
        config["parameters"]["memory_limit_gb"] = TINY_GB
        f.attrs["config"] = json.dumps(config)
    capsys.readouterr()
    assert main(["run", "--restart", str(out), "--set", "t_end=2e-3", "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "needs about" in lines[0]


def test_ensemble_counts_every_member(slabs):
    # The guard's figure for m members, written out here from the list layout (not taken
    # from memory.estimate): the compilation's fixed part once plus the fitted factor times
    # m members' buffers, each member's counted as lists slots x 4 bytes (an int32 index per
    # slot; the mask is computed from it), pass temporaries swept slots x PASS_BYTES_PER_FLOAT
    # float64s, state N x STATE_FLOATS float64s and the one-level search the fill's figure
    # (checked against XLA's buffer assignment above). A limit at 2.5 members' figure: three
    # members are refused at once, and the refusal reports three members' figure and the
    # parts.
    pos, mass = slabs
    # one level: the set-up's first lists (one level, 1.3 times the first h) then stay below
    # the limit of 2.5 final members, so the refusal is the batch's
    cfg = Config(dim=2, n_ngb=20, compact_skin=None)
    spec = setup(cfg, pos, mass, T=0.8)[0].spec
    assert not spec.two_level and not spec.split
    n, slots, itemsize = len(pos), spec.slots(len(pos)), 8  # float64
    lists = 4 * slots
    # a pass sweeps a block's rows ROW_CHUNK at a time: its temporaries hold that many rows
    swept = sum(min(r, pairs.ROW_CHUNK) * k for r, k in spec.layout(n))
    passes = swept * memory.PASS_BYTES_PER_FLOAT * itemsize
    state = n * memory.STATE_FLOATS * itemsize
    search = cell_fill.fill_bytes(spec.grid, n, slots)
    per_member = search + lists + passes + state

    def figure(members):
        return memory.ONE_LEVEL_FIXED_BYTES + memory.ONE_LEVEL_PEAK_FACTOR * members * per_member

    limit = figure(2.5) / 1e9
    with pytest.raises(ConfigError, match=rf"^3 members of N = {n} needs about") as err:
        setup_ensemble(cfg.replace(memory_limit_gb=limit), pos, mass, T=[0.7, 0.8, 0.9])
    msg = str(err.value)
    # the members the reported figure counts: (needed - fixed) / (factor x one member's
    # buffers). The message prints GB to 3 significant digits (0.736 GB here), so needed is
    # known to half a unit of the third digit, 0.5 MB: 0.04 of a member's 12 MB (measured)
    text = re.search(r"needs about ([0-9.e+-]+) GB", msg)[1]
    needed = float(text) * 1e9
    half_digit = 0.5 * 10.0 ** (math.floor(math.log10(float(text))) - 2) * 1e9
    one = memory.ONE_LEVEL_PEAK_FACTOR * per_member
    counted = (needed - memory.ONE_LEVEL_FIXED_BYTES) / one
    assert counted == pytest.approx(3.0, abs=half_digit / one + 1e-9)
    parts = (("neighbour search", search), ("lists", lists), ("passes", passes), ("state", state))
    for name, part in parts:
        assert f"{name} {part / 1e9:.3g} GB" in msg, msg


def test_glass_builder_is_checked():
    with pytest.raises(ConfigError, match=r"^N = 2000 needs about"):
        relax_glass(2, 2000, 20, seed=0, memory_limit_gb=TINY_GB)


def test_default_limit_is_the_available_memory(started):
    sim, _ = started
    est = memory.estimate(sim.spec, sim.n, 2, 8)
    avail = memory.available_bytes()
    with open("/proc/meminfo") as fh:
        total = int(next(x for x in fh if x.startswith("MemTotal:")).split()[1]) * 1024
    assert 0 < avail <= total
    assert est.bytes < avail  # a 2000-particle run fits any machine that runs the tests
    assert memory.check(est) is est
    with pytest.raises(ConfigError, match=r"GB available: use fewer particles"):
        memory.check(est._replace(bytes=2 * avail))


def test_on_an_accelerator_the_limit_is_the_device_memory(monkeypatch):
    free = 3 * 2**30
    device = types.SimpleNamespace(
        platform="gpu", memory_stats=lambda: {"bytes_limit": free + 2**30, "bytes_in_use": 2**30}
    )
    monkeypatch.setattr(jax, "devices", lambda *a: [device])
    assert memory.available_bytes() == free


def test_a_sharded_run_is_guarded_per_device(started):
    # A run split over D devices holds a D-th of its lists, pass temporaries and state on
    # each, and a whole search on each. Host devices share the host's memory: all D shares
    # count, so 4 of them need more than one device (three more searches). Devices with
    # memories of their own are checked one share against the least free memory among them.
    sim, _ = started
    cpu = jax.devices()[0]
    one = memory.estimate(sim.spec, sim.n, 2, 8)
    hosts = memory.guard(sim.cfg, sim.spec, sim.n, itemsize=8, devices=(cpu,) * 4)
    split = one.lists + one.passes + one.state
    factor = memory.ONE_LEVEL_PEAK_FACTOR if not sim.spec.two_level else memory.PEAK_FACTOR
    assert hosts.bytes - one.bytes == pytest.approx(factor * 3 * one.search, abs=2)
    share = memory.estimate(sim.spec, sim.n, 2, 8, devices=4, per_device=True)
    assert one.bytes - share.bytes == pytest.approx(factor * 0.75 * split, abs=2)
    # a limit between one device's figure and four host devices': refused in one line
    limit = (one.bytes + hosts.bytes) / 2 / 1e9
    cfg = sim.cfg.replace(memory_limit_gb=limit)
    assert memory.guard(cfg, sim.spec, sim.n, itemsize=8).bytes == one.bytes
    with pytest.raises(ConfigError, match=rf"^N = {sim.n} on 4 devices needs about"):
        memory.guard(cfg, sim.spec, sim.n, itemsize=8, devices=(cpu,) * 4)
    # accelerators: the least free memory among the run's devices is the limit
    gpus = [
        types.SimpleNamespace(
            platform="gpu", memory_stats=lambda f=f: {"bytes_limit": f, "bytes_in_use": 0}
        )
        for f in (5 * 2**30, 3 * 2**30, 4 * 2**30)
    ]
    assert memory.available_bytes(gpus) == 3 * 2**30
    with pytest.raises(ConfigError, match=r"on 4 devices needs about .* GB per device"):
        memory.check(share._replace(bytes=4 * 2**30), None, gpus)


def test_memory_limit_is_validated():
    with pytest.raises(ConfigError, match=r"^invalid memory_limit_gb = 0: allowed None or > 0"):
        Config(memory_limit_gb=0).validate()


@pytest.mark.slow
@pytest.mark.parametrize("compact_skin", ["null", "0.03"])
def test_estimate_is_within_a_quarter_of_the_measured_peak(compact_skin):
    # The guard's figure against what a run really holds: a 2D slab of 1e4 particles in its
    # vapour (float32, N_ngb 30), set up and stepped in a fresh process as the command line
    # runs it (benchmarks/memory_scaling.py); the peak resident memory above the process's
    # start-up must lie within 25 % of the estimate, one level and two levels. The estimate
    # is a fit of measured peaks (docs/performance.md), so this is the check that the fit
    # still describes the code: a change that holds more memory, or frees much, fails it.
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "memory_scaling.py"
    cmd = [sys.executable, str(script), "--json", "--n", "10000", "--steps", "5"]
    proc = subprocess.run(
        [*cmd, "--set", f"compact_skin={compact_skin}"],
        capture_output=True, text=True, check=True, timeout=1500,
    )  # fmt: skip
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "error" not in r, r
    above = r["peak"] - r["base"]
    assert 0.75 * above <= r["estimate"] <= 1.25 * above, (r["estimate"], above)
