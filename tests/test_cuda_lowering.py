"""The step path lowers for CUDA on a machine without a GPU (``jax.export``), so that no
CPU-only operation creeps onto it: a host callback, a CPU-only custom call, a dtype a GPU
lacks. Lowered: a 10-step 2D rollout, its gradient in κ, the single-device step, and (on 4
forced host devices, in a fresh process) the member-sharded ensemble chunk."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest
from jax import export

import jaxsph

#: Element types XLA:GPU supports (float8 and the like are left out: not on every GPU).
GPU_DTYPES = {"i1", "i8", "i16", "i32", "i64", "ui8", "ui16", "ui32", "ui64"}
GPU_DTYPES |= {"f16", "bf16", "f32", "f64"}
#: Custom calls that XLA:GPU itself implements or that the partitioner consumes; anything
#: else (a host callback, a LAPACK or ducc call lowered for the CPU) is CPU-only.
GPU_CUSTOM_CALLS = {"Sharding", "SPMDFullToShardShape", "SPMDShardToFullShape"}

CFG = jaxsph.Config(dim=2, n_ngb=20, T0=0.8, thermostat=True, dt_max=1e-3)


def _audit(text: str) -> tuple[set, set]:
    """(custom-call targets, tensor element types) of a StableHLO module's text."""
    calls = set(re.findall(r"custom_call @([\w.$-]+)", text))
    dtypes = set(re.findall(r"tensor<(?:[0-9?]+x)*([a-z]+[0-9]*)>", text))
    return calls, dtypes


def _check(exp) -> None:
    assert exp.platforms == ("cuda",)
    text = exp.mlir_module()
    calls, dtypes = _audit(text)
    assert calls <= GPU_CUSTOM_CALLS, calls - GPU_CUSTOM_CALLS
    assert "callback" not in text
    assert dtypes <= GPU_DTYPES, dtypes - GPU_DTYPES
    assert "f64" in dtypes  # the float64 run was lowered, not a float32 fallback


@pytest.fixture(scope="module")
def start():
    pos = jaxsph.lattice(10, 2, jitter=0.25, seed=1)
    return jaxsph.setup(CFG, pos, 0.5 / len(pos), T=0.8)


@pytest.mark.slow  # ~26 s with its set-up; CI has no GPU, it checks the lowering only
def test_rollout_and_its_kappa_gradient_lower_for_cuda(start):
    sim, carry = start
    params = CFG.params()
    _check(
        export.export(jax.jit(lambda p: jaxsph.rollout(sim, carry, p, 10)), platforms=("cuda",))(
            params
        )
    )

    def observable(kappa):
        out = jaxsph.rollout(sim, carry, params._replace(kappa=kappa), 10)
        return jnp.var(out.state.u)

    _check(export.export(jax.jit(jax.grad(observable)), platforms=("cuda",))(params.kappa))


def test_single_device_step_lowers_for_cuda(start):
    sim, carry = start
    t = jnp.asarray(1.0)
    _check(export.export(jax.jit(sim.step), platforms=("cuda",))(carry, CFG.params(), t))


@pytest.mark.slow  # a 4-device subprocess, ~2 min
def test_sharded_ensemble_chunk_lowers_for_cuda(tmp_path):
    """The chunk of a 6-member ensemble padded to 8 and sharded over 4 forced host devices."""
    out = tmp_path / "sharded.mlir"
    script = Path(__file__).with_name("sharded_ensemble_run.py")
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    run = subprocess.run(
        [sys.executable, str(script), "export", str(out)],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta == {"devices": 4, "platforms": ["cuda"]}
    text = out.read_text()
    calls, dtypes = _audit(text)
    assert calls <= GPU_CUSTOM_CALLS and "callback" not in text
    assert dtypes <= GPU_DTYPES and "f64" in dtypes
    assert text.count("sdy.manual_computation") == 1  # the one shard_map over the members
