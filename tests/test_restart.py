"""``jaxsph run --restart DIR`` continues a run bitwise; bad checkpoints are refused."""

import math
import shutil

import h5py
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph import scenes
from jaxsph.drivers.cli import main
from jaxsph.engine import errors
from jaxsph.engine.errors import SimulationError
from jaxsph.io import list_snapshots, read_series, read_snapshot

from ._systems import set_args

FIELDS = ("pos", "vel", "ids", "mass", "u", "rho", "h", "T", "P")
TINY = {"dim": 2, "n": 400, "n_ngb": 20, "dt_max": 1e-3, "out_every": 2e-3}


def sets(**changes):
    return set_args(TINY, **changes)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """(uninterrupted 4 outputs, 2 outputs then restarted to 4): the two output directories."""
    root = tmp_path_factory.mktemp("restart")
    whole, halves = root / "whole", root / "halves"
    assert main(["run", "spinodal", *sets(t_end=8e-3), "--out", str(whole), "--quiet"]) == 0
    assert main(["run", "spinodal", *sets(t_end=4e-3), "--out", str(halves), "--quiet"]) == 0
    shutil.copytree(halves, root / "first-half")
    # a run killed after output 2 may have written a series row and a snapshot past it
    with (halves / "series.csv").open("a") as f:
        f.write(",".join(["9e-3", "9", *["0.5"] * 15]) + "\n")
    shutil.copy(halves / "snapshot_0002.hdf5", halves / "snapshot_0007.hdf5")
    assert main(["run", "--restart", str(halves), "--set", "t_end=8e-3", "--quiet"]) == 0
    return whole, halves, root / "first-half"


def test_restart_gives_the_bitwise_same_state(runs):
    whole, halves, _ = runs
    assert [p.name for p in list_snapshots(halves)] == [p.name for p in list_snapshots(whole)]
    for index in (3, 4):
        a = read_snapshot(whole / f"snapshot_{index:04d}.hdf5")
        b = read_snapshot(halves / f"snapshot_{index:04d}.hdf5")
        assert a.time == b.time
        for field in FIELDS:
            assert np.array_equal(getattr(a, field), getattr(b, field)), field


def test_restart_truncates_the_series_to_the_checkpoint(runs):
    whole, halves, _ = runs
    a, b = read_series(whole / "series.csv"), read_series(halves / "series.csv")
    np.testing.assert_array_equal(b["step"], [0, 2, 4, 6, 8])
    for column in a:
        np.testing.assert_array_equal(a[column], b[column])


def test_restart_refuses_other_keys_and_a_scene(runs, capsys):
    _, _, first = runs
    assert main(["run", "--restart", str(first), "--set", "n=500"]) == 2
    line = capsys.readouterr().err.strip()
    assert "n=500" in line and "only t_end" in line and len(line.splitlines()) == 1
    assert main(["run", "spinodal", "--restart", str(first)]) == 2
    assert "with --restart" in capsys.readouterr().err
    assert main(["run", "--restart", str(first), "--set", "t_end=1e-3"]) == 2
    assert "checkpoint time" in capsys.readouterr().err


@pytest.mark.parametrize("damage", ["missing", "truncated", "foreign", "not-hdf5"])
def test_restart_refuses_a_bad_checkpoint(damage, runs, tmp_path, capsys):
    _, _, first = runs
    where = tmp_path / "run"
    shutil.copytree(first, where)
    path = where / "checkpoint.hdf5"
    if damage == "missing":
        path.unlink()
    elif damage == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 3])
    elif damage == "foreign":
        shutil.copy(where / "snapshot_0000.hdf5", path)
    else:
        path.write_text("hello\n")
    assert main(["run", "--restart", str(where), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "checkpoint.hdf5" in err, err


def test_checkpoint_holds_carry_key_spec_and_config(runs):
    _, halves, _ = runs
    with h5py.File(halves / "checkpoint.hdf5", "r") as f:
        assert int(f.attrs["step"]) == 8
        np.testing.assert_array_equal(f["key"][()], [0, 0])  # PRNGKey(seed = 0)
        assert '"k_max"' in f.attrs["capacity"] and '"kappa": 0.01' in f.attrs["config"]
        paths = [f["state"][name].attrs["path"] for name in f["state"]]
    assert any(".nbrs.pairs.blocks[0].idx" in p for p in paths) and any(
        ".status.code" in p for p in paths
    )


def test_a_failed_h_solve_is_redone_with_larger_lists(monkeypatch):
    """``advance`` redoes a chunk whose h solve failed with wider lists (pairs dropped by a full
    list can fail the solve before the overflow flag is seen); the redone run equals a run that
    never failed, and other failures are raised at once."""
    scene = scenes.get_scene("spinodal")
    data = scene.build(scenes.resolve(scene, {**TINY, "t_end": 4e-3}))
    sim, carry = jaxsph.setup(data.config, data.pos, data.mass, T=data.T)
    _, plain = jaxsph.advance(sim, carry, 2e-3)
    real = jaxsph.Simulation.chunk_fn
    specs = []

    def failing_once(code):
        def chunk_fn(self, n_steps):
            specs.append(self.spec)
            fn = real(self, n_steps)
            if len(specs) > 1:
                return fn

            def failed(c, p, t):
                out = fn(c, p, t)
                return out._replace(status=out.status._replace(code=jnp.asarray(code)))

            return failed

        return chunk_fn

    monkeypatch.setattr(jaxsph.Simulation, "chunk_fn", failing_once(errors.H_SOLVE))
    new_sim, new_carry = jaxsph.advance(sim, carry, 2e-3)
    assert specs[0] == sim.spec and specs[1] == new_sim.spec
    assert new_sim.spec.k_max == math.ceil(1.25 * sim.spec.k_max)
    assert new_sim.spec.grid.cand_cap > sim.spec.grid.cand_cap  # and the search buffers
    # the same physics on a wider list: only the summation order of padded slots can differ
    np.testing.assert_allclose(new_carry.state.pos, plain.state.pos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(new_carry.state.u, plain.state.u, rtol=1e-12)

    specs.clear()
    monkeypatch.setattr(jaxsph.Simulation, "chunk_fn", failing_once(errors.TIMESTEP))
    with pytest.raises(SimulationError):
        jaxsph.advance(sim, carry, 2e-3)
    assert len(specs) == 1  # other failures are not retried
