"""Ensembles sharded over devices: members equal their unsharded runs on 4 forced host devices
and across two processes joined by ``jax.distributed``.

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

import numpy as np
import pytest

SCRIPT = Path(__file__).with_name("sharded_ensemble_run.py")
#: Members equal their unsharded runs to 1e-12 (float64): each device runs the same per-member
#: arithmetic on its block; only XLA's vectorisation over a different member count differs
#: (measured <= 1.3e-15 over 20 adaptive steps).
TOL = 1e-12


def _run(*args):
    """Start the script in a fresh process (no inherited XLA_FLAGS)."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    return subprocess.Popen(
        [sys.executable, str(SCRIPT), *map(str, args)],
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


def test_two_processes_equal_one_process(local, tmp_path):
    """Two processes with two forced devices each, joined by ``jax.distributed`` (gloo CPU
    collectives, coordinator on localhost): their 4-member ensemble, sharded over all 4
    devices, equals the single-process unsharded ensemble to 1e-12."""
    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = s.getsockname()[1]
    out = tmp_path / "two.npz"
    procs = [_run("process", pid, port, out, local[2]) for pid in (0, 1)]
    for p in procs:
        _wait(p)
    got, ref = np.load(out), np.load(str(local[0]).replace(".json", ".npz"))
    for k in ref.files:
        scale = max(1.0, float(np.max(np.abs(ref[k]))))
        assert float(np.max(np.abs(got[k] - ref[k]))) <= TOL * scale, k
    assert got["pos"].shape[0] == 4
