"""Ensembles sharded over devices: members equal their unsharded runs on 4 forced host devices
and across two processes joined by ``jax.distributed``; one run sharded over 4 forced host
devices equals its single-device run, gradients included, and so does one run sharded over
two processes.

XLA takes ``--xla_force_host_platform_device_count`` only when JAX initialises, so each case
runs ``tests/sharded_ensemble_run.py`` in a fresh process; that script compares inside its own
process and reports the numbers, which are asserted here.
"""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

SCRIPT = Path(__file__).with_name("sharded_ensemble_run.py")
SINGLE = Path(__file__).with_name("sharded_single_run.py")
TWO = Path(__file__).with_name("two_process_run.py")
#: Members equal their unsharded runs to 1e-12 (float64): each device runs the same per-member
#: arithmetic on its block; only XLA's vectorisation over a different member count differs
#: (measured <= 1.3e-15 over 20 adaptive steps).
TOL = 1e-12


def _run(*args, script=SCRIPT):
    """Start the script in a fresh process (no inherited XLA_FLAGS)."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    return subprocess.Popen(
        [sys.executable, str(script), *map(str, args)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _wait(proc, timeout=900):
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out[-3000:]


@pytest.fixture(scope="module")
def local(tmp_path_factory, request):
    """The report of the 4-device run (4- and 6-member ensembles, a 6-member overflow redo)."""
    out = tmp_path_factory.mktemp("sharded") / "local.json"
    cache = request.config.cache.mkdir("xla")  # the compiled programs, as in conftest
    _wait(_run("local", out, cache))
    return out, json.loads(out.read_text()), cache


@pytest.mark.parametrize("case", ["dynamic4", "dynamic6", "overflow6"])
@pytest.mark.slow  # 4 forced devices: a subprocess of six ensemble compiles, ~6 min
def test_sharded_members_equal_their_unsharded_runs(local, case):
    """Sharded over every device (4) by default; 6 members are padded to 8, and the padding
    never shows; one compiled program per chunk length; every member took the same steps and
    neighbour rebuilds as unsharded (the overflow case after its redo with a larger list)."""
    r = local[1][case]
    size = int(case[-1])
    assert r["devices"] == 4 and r["rows"] == size
    assert r["padded"] == (4 if size == 4 else 8)
    assert r["compiled"] == [1]
    assert r["difference"] <= TOL
    assert r["rebuilds_equal"] and len(set(r["steps"])) == 1 and r["steps"][0] > 0


@pytest.mark.slow  # two jax.distributed processes, ~3 min
def test_two_processes_equal_one_process(local, tmp_path):
    """Two processes with two forced devices each, joined by ``jax.distributed`` (gloo CPU
    collectives, coordinator on localhost): their 4-member ensemble, sharded over all 4
    devices, equals the single-process unsharded ensemble to 1e-12."""
    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = s.getsockname()[1]
    out = tmp_path / "two.npz"
    # no compilation cache for the two (see the two-process single run below)
    procs = [_run("process", pid, port, out) for pid in (0, 1)]
    for p in procs:
        _wait(p)
    got, ref = np.load(out), np.load(str(local[0]).replace(".json", ".npz"))
    for k in ref.files:
        scale = max(1.0, float(np.max(np.abs(ref[k]))))
        assert float(np.max(np.abs(got[k] - ref[k]))) <= TOL * scale, k
    assert got["pos"].shape[0] == 4


@pytest.mark.slow  # a CLI sweep on 4 forced devices, ~4 min
def test_batched_sweep_uses_every_local_device(tmp_path):
    """``jaxsph run ... batched=true`` on 4 forced host devices: by default the members are
    sharded over all 4 (2 members padded to 4), with ``devices=1`` they run unsharded; the
    snapshots agree to 1e-12, and ``devices=5`` is refused in one line (the key reaches the
    sweep, which sees the 4 local devices)."""
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    sweep = ["quench-sweep", "--set", "dim=2", "--set", "n=100", "--set", "n_ngb=20"]
    sweep += ["--set", "t_end=0.01", "--set", "out_every=0.01", "--set", "T0s=0.7,0.9"]
    sweep += ["--set", "batched=true", "--quiet"]

    def cli(*extra):
        return subprocess.run(
            [sys.executable, "-m", "jaxsph.drivers.cli", "run", *sweep, *extra],
            env=env,
            capture_output=True,
            text=True,
            timeout=900,
        )

    for name, extra in (("all", ()), ("one", ("--set", "devices=1"))):
        done = cli(*extra, "--out", str(tmp_path / name))
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    refused = cli("--set", "devices=5", "--out", str(tmp_path / "five"))
    assert refused.returncode != 0 and "invalid devices = 5: this process has 4" in refused.stderr
    largest = 0.0
    for member in ("T0_0.70", "T0_0.90"):
        with (
            h5py.File(tmp_path / "all" / member / "snapshot_0001.hdf5") as a,
            h5py.File(tmp_path / "one" / member / "snapshot_0001.hdf5") as b,
        ):
            for key in ("Coordinates", "Velocities", "InternalEnergy", "Density"):
                x, y = np.asarray(a["PartType0"][key]), np.asarray(b["PartType0"][key])
                largest = max(largest, float(np.max(np.abs(x - y))))
    assert largest <= TOL


@pytest.fixture(scope="module")
def single(tmp_path_factory, request):
    """The report of one run sharded over 4 forced devices against its one-device run."""
    out = tmp_path_factory.mktemp("single") / "single.json"
    cache = request.config.cache.mkdir("xla")
    _wait(_run(out, cache, script=SINGLE))
    return json.loads(out.read_text()) | {"mlir": str(out.with_suffix(".mlir"))}


@pytest.mark.parametrize("case", ["2d", "cohesion", "3d", "overflow", "pieces"])
@pytest.mark.slow  # 4 forced devices: a subprocess of ten run compiles, ~4 min
def test_sharded_run_equals_its_single_device_run(single, case):
    """``jaxsph.shard`` over 4 devices: the state and every list block are split over the
    devices (block rows multiples of 4), the run takes the same steps and rebuilds and ends
    within 1e-12 of the one-device run (float64; only the order of XLA's partitioned sums
    differs: measured <= 1.5e-14); the narrow list's overflow is redone on every device; with
    the passes swept in pieces, each device sweeps its own rows' pieces."""
    r = single[case]
    assert r["devices"] == 4 and r["state_split"] and r["lists_split"]
    assert all(rows % 4 == 0 for rows in r["block_rows"])
    assert r["steps"][0] == r["steps"][1] > 0 and r["rebuilds"][0] == r["rebuilds"][1]
    assert r["difference"] <= TOL
    if case == "overflow":
        assert r["k_max"] > 8  # the redo happened


@pytest.mark.slow  # shares the subprocess above
def test_sharded_rollout_gradient_equals_single_device(single):
    """d(sum u^2 + sum v^2)/d(kappa, alpha) through a 10-step rollout: sharded over 4 devices
    equal to one device within 1e-10 relative (the arithmetic is the same up to summation
    order: measured 4e-16); a device count that does not divide N is refused in one line."""
    g = single["gradient"]
    assert g["relative"] <= 1e-10 and all(abs(x) > 0 for x in g["plain"])
    assert single["refused"].startswith("invalid devices = 3: N = 400 particles")


@pytest.mark.slow  # shares the subprocess above
def test_sharded_run_stops_as_its_single_device_run(single):
    """A failure on any device stops the sharded run with the one-device run's error: the
    same step, time, count and first particles (Δt below a dt_min of 1 at the first step)."""
    plain, sharded = single["failure"]
    assert plain and plain == sharded
    assert "run stopped at step 1" in plain and "timestep collapsed" in plain


@pytest.mark.slow  # shares the subprocess above
def test_sharded_run_chunk_lowers_for_cuda(single):
    """The chunk of the 2D run sharded over 4 forced host devices lowers for CUDA with no
    host callback, no CPU-only custom call and no dtype a GPU lacks."""
    from tests.test_cuda_lowering import GPU_CUSTOM_CALLS, GPU_DTYPES, _audit

    assert single["export"] == [4, ["cuda"]]
    text = Path(single["mlir"]).read_text()
    calls, dtypes = _audit(text)
    assert calls <= GPU_CUSTOM_CALLS and "callback" not in text
    assert dtypes <= GPU_DTYPES and "f64" in dtypes


@pytest.mark.slow  # a reference process, then two jax.distributed processes, ~4 min
def test_sharded_run_over_two_processes_equals_one_device(tmp_path, request):
    """One run sharded over two processes joined by ``jax.distributed`` (gloo CPU
    collectives), two forced devices each, equals the one-process, one-device run within
    1e-12 (float64; as on one host, only the order of XLA's partitioned sums differs:
    measured 1.5e-14): 32 steps of the 2D run with thermostat, conduction and viscosity
    through 3 neighbour rebuilds, and a list too narrow for its start whose overflow both
    processes redo alike; a run that fails at its first step stops with the same error; and
    the gradient of an observable through a 10-step ``rollout`` with respect to kappa and
    alpha equals the one-device gradient within 1e-10 relative."""
    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = s.getsockname()[1]
    cache = request.config.cache.mkdir("xla")
    ref, got = tmp_path / "one.npz", tmp_path / "two.npz"
    _wait(_run("reference", ref, cache, script=TWO))
    # no compilation cache for the two: a process that found a program there would run ahead
    # of its peer compiling it, and gloo gives up waiting for a peer after 30 s
    procs = [_run("process", pid, port, got, script=TWO) for pid in (0, 1)]
    outs = [p.communicate(timeout=900)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], "\n----\n".join(o[-3000:] for o in outs)
    ref, got = np.load(ref), np.load(got)
    for case in ("run", "overflow"):
        assert int(ref[f"{case}.devices"]) == 1 and int(got[f"{case}.devices"]) == 4
        for key in ("step", "rebuilds", "k_max"):
            assert int(got[f"{case}.{key}"]) == int(ref[f"{case}.{key}"]), (case, key)
        for key in ("pos", "vel", "u", "rho", "h", "T", "time"):
            x, y = got[f"{case}.{key}"], ref[f"{case}.{key}"]
            assert x.shape == y.shape
            scale = max(1.0, float(np.max(np.abs(y))))
            assert float(np.max(np.abs(x - y))) <= TOL * scale, (case, key)
    assert int(ref["run.step"]) > 20 and int(ref["run.rebuilds"]) >= 1
    assert int(ref["overflow.k_max"]) > 8  # the redo happened
    assert str(got["failure"]) == str(ref["failure"])
    assert "run stopped at step 1" in str(ref["failure"])
    # reverse mode through a sharded rollout across both processes: the same arithmetic up to
    # summation order, so within 1e-10 relative as on one host (measured there: 4e-16)
    g, g_ref = got["gradient"], ref["gradient"]
    assert np.all(np.abs(g_ref) > 0) and float(np.max(np.abs(g / g_ref - 1.0))) <= 1e-10
