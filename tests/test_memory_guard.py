"""The memory guard (issue #10): the estimate of a jax-md neighbour rebuild against XLA's own
figure, and a run that cannot fit refused in one line before any list is allocated."""

import os
import re
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import memory
from jaxsph.cli import main
from jaxsph.config import Config, ConfigError
from jaxsph.density import nominal_h
from jaxsph.neighbours import NeighbourBuilder, NeighbourSpec, _jaxmd_fn, quiet_jaxmd
from jaxsph.scenes.collision import two_slabs
from jaxsph.simulation import Simulation, setup
from jaxsph.sizing import _fit_neighbours, _sized_spec

from ._systems import set_args


@pytest.fixture(scope="module")
def slabs():
    """Two liquid slabs (rho 1.45) in vapour (rho 0.1), 2D, 1922 points: (pos, mass)."""
    pos, _, mass = two_slabs(2000, 2, 1.45, 0.1, 0.2)
    return pos, mass


def _spec(r_list):
    return NeighbourSpec(
        box=1.0, r_list=r_list, skin=0.1 * r_list, margin=0.04, k_max=8, capacity_multiplier=1.15
    )


@pytest.mark.parametrize("r_list", [0.1, 0.3], ids=["cells", "all-pairs"])
def test_estimate_matches_xla_buffer_assignment(slabs, r_list):
    pos = jnp.asarray(slabs[0])
    n = pos.shape[0]
    spec = _spec(r_list)
    fn = _jaxmd_fn(spec, n, 2)
    with quiet_jaxmd():
        big = fn.allocate(pos)
        mem = jax.jit(fn.update).lower(pos, big).compile().memory_analysis()
    xla = mem.temp_size_in_bytes + mem.output_size_in_bytes
    est = memory.search_estimate(pos, spec, 2, pos.dtype)
    # the candidate width M is jax-md's own rule, reproduced exactly (3^d C or N)
    cells = big.cell_list_capacity
    assert est.candidates == (9 * cells if cells else n)
    assert (est.cell_side is None) == (cells is None)
    # measured est / XLA = 1.03 (cells) and 1.06 (all pairs; the list width K is overestimated
    # from the fullest cell): never below XLA's figure, at most 10 % above it
    assert 1.0 <= est.bytes / xla <= 1.10


def test_tiny_limit_refuses_before_any_allocation(slabs, monkeypatch):
    pos, mass = slabs
    calls = []
    monkeypatch.setattr(NeighbourBuilder, "allocate", lambda *a: calls.append(a))
    cfg = Config(dim=2, n_ngb=20, memory_limit_gb=1e-4)
    with pytest.raises(ConfigError) as err:
        setup(cfg, pos, mass, T=0.8)
    msg = str(err.value)
    assert "\n" not in msg
    assert len(calls) == 0  # refused by the check before the h solve's first list
    assert f"N = {len(pos)} needs about " in msg
    assert "0.0001 GB allowed by memory_limit_gb" in msg
    # the quoted figure is the estimate for the list the solve needs at the vapour's h
    n = len(pos)
    h0 = nominal_h(mass * n, mass, cfg.n_ngb, 2)
    first = _sized_spec(cfg, np.full(1, 1.4 * h0), 8)
    h_big = memory.largest_h(pos, mass, 1.0, cfg.n_ngb, 2)
    est = memory.search_estimate(pos, _sized_spec(cfg, np.array([h_big]), 8, first), 2, "f8")
    quoted = float(re.search(r"needs about ([0-9.e+-]+) GB", msg).group(1))
    assert quoted == pytest.approx(est.bytes / 1e9, rel=5e-3)  # printed to 3 digits


def test_cli_refuses_in_one_line_with_exit_code_2(tmp_path, capsys):
    args = set_args(
        {"dim": 2, "n": 400, "n_ngb": 20, "t_end": 1e-3, "out_every": 1e-3}, memory_limit_gb=1e-4
    )
    assert main(["run", "collision", *args, "--out", str(tmp_path / "o"), "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    n = int(re.search(r"N = (\d+) needs about [0-9.e+-]+ GB for the neighbour search", lines[0])[1])
    assert n == pytest.approx(400, rel=0.05)  # the scene's lattice layers round n


def test_every_sizing_allocation_is_checked(slabs, monkeypatch):
    """The h solve's allocations (and their regrowth) go through the check first."""
    pos, _ = slabs
    calls = []
    monkeypatch.setattr(NeighbourBuilder, "allocate", lambda *a: calls.append(a))
    cfg = Config(dim=2, n_ngb=20, memory_limit_gb=1e-4)
    h = jnp.full(len(pos), 0.05)
    with pytest.raises(ConfigError, match=rf"^N = {len(pos)} needs about "):
        _fit_neighbours(cfg, jnp.asarray(pos), h, _spec(0.1))
    assert len(calls) == 0


def test_growth_allocation_is_checked(slabs):
    """A new list during a run (``advance`` after an overflow) goes through the check too."""
    pos, _ = slabs
    cfg = Config(dim=2, n_ngb=20, memory_limit_gb=1e-4)
    sim = Simulation(cfg, _spec(0.1), len(pos))
    state = types.SimpleNamespace(pos=jnp.asarray(pos), h=jnp.full(len(pos), 0.05))
    with pytest.raises(ConfigError, match=rf"^N = {len(pos)} needs about "):
        sim.fresh_neighbours(state)


def test_default_limit_is_the_available_memory(slabs):
    est = memory.search_estimate(slabs[0], _spec(0.1), 2, "f8")
    avail = memory.available_bytes()
    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert 0 < avail <= total
    # this 53 MB search fits any machine that can run the test suite: not refused
    assert est.bytes < 0.1 * avail
    assert memory.check_search(est) is est
    with pytest.raises(ConfigError, match=r"GB available: use fewer particles"):
        memory.check_search(est._replace(bytes=2 * avail))


def test_largest_h_is_the_vapour_h(slabs):
    """The pre-check's h: the vapour's fixed-kernel-mass h (rho 0.1), from host cells."""
    pos, mass = slabs
    h_vapour = nominal_h(0.1, mass, 20, 2)
    # the lowest-density block holds >= n_ngb = 20 points: its density is ~ 1.5 sigma of
    # 1/sqrt(20) = 22 % low among the ~ 10 vapour blocks, so h ~ rho^-1/2 is up to ~ 17 % high
    assert memory.largest_h(pos, mass, 1.0, 20, 2) == pytest.approx(h_vapour, rel=0.2)


def test_memory_limit_is_validated():
    with pytest.raises(ConfigError, match=r"^invalid memory_limit_gb = 0: allowed None or > 0"):
        Config(memory_limit_gb=0).validate()
