"""Sharded ensembles on forced host devices, run in a fresh process (see test_sharded.py).

XLA reads ``--xla_force_host_platform_device_count`` once, when JAX initialises, so the
test runs this script with ``subprocess``:

    python tests/sharded_ensemble_run.py local OUT.json [CACHE]
        4 forced devices; 4- and 6-member ensembles (dynamic, thermostat) and a 6-member
        overflow redo (static conduction), each sharded over the 4 devices and unsharded;
        the largest member difference, shapes and compile counts go to OUT.json, and the
        unsharded 4-member end state to OUT.json's ``.npz`` sibling.
    python tests/sharded_ensemble_run.py export OUT.mlir
        4 forced devices; the sharded chunk of a 6-member ensemble (padded to 8) exported for
        CUDA with ``jax.export``; its StableHLO text goes to OUT.mlir, the device count to
        OUT.mlir's ``.json`` sibling.
    python tests/sharded_ensemble_run.py process ID PORT OUT.npz [CACHE]
        process ID of 2 joined by ``jax.distributed`` (CPU collectives over gloo, coordinator
        on localhost:PORT), 2 forced devices each; the 4-member ensemble sharded over all 4;
        process 0 writes the end state to OUT.npz.
"""

import json
import os
import sys

MODE = sys.argv[1]
DEVICES = 2 if MODE == "process" else 4
os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={DEVICES}"
)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platforms", "cpu")
CACHE = sys.argv[3] if MODE == "local" and len(sys.argv) > 3 else None
if MODE == "process" and len(sys.argv) > 5:
    CACHE = sys.argv[5]
if CACHE:
    jax.config.update("jax_compilation_cache_dir", CACHE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
if MODE == "process":  # before anything initialises the XLA backend
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    PID = int(sys.argv[2])
    jax.distributed.initialize(f"localhost:{sys.argv[3]}", num_processes=2, process_id=PID)

import numpy as np  # noqa: E402
from jax.sharding import NamedSharding, PartitionSpec  # noqa: E402

import jaxsph  # noqa: E402

DYNAMIC = jaxsph.Config(dim=2, n_ngb=20, T0=0.8, thermostat=True, dt_max=1e-3)
STATIC = jaxsph.Config(dim=2, n_ngb=20, fixed_particles=True, dt_max=2e-3)
T_END = 0.02


def starts(size: int):
    """``size`` members on different jittered lattices (100 particles) at different T0."""
    pos = np.stack([jaxsph.lattice(10, 2, jitter=0.25, seed=s) for s in range(size)])
    T0 = [0.7 + 0.05 * b for b in range(size)]
    return pos, 0.5 / pos.shape[1], T0


def dynamic_run(size: int, devices):
    pos, mass, T0 = starts(size)
    ens, carry = jaxsph.setup_ensemble(DYNAMIC, pos, mass, T=T0, devices=devices)
    params = jaxsph.ensemble_params(DYNAMIC, size, T0=T0, alpha=[1.0 + 0.1 * b for b in T0])
    return jaxsph.advance_ensemble(ens, carry, T_END, params=params)


def overflow_run(size: int, devices):
    """A deliberately narrow common list (k_max = 8): the first chunk overflows and is redone
    for every member with a larger spec."""
    pos, mass, _ = starts(size)
    u = 0.9 + 0.2 * (pos[:, :, 0] < 0.5)
    ens, carry = jaxsph.setup_ensemble(STATIC, pos, mass, u=u, devices=devices)
    narrow = jaxsph.Ensemble(STATIC, ens.spec.grown(k_max=8, blocks=()), ens.n, size, devices)
    carry = carry._replace(nbrs=narrow.fresh_neighbours(carry))
    grown, out = jaxsph.advance_ensemble(narrow, carry, 0.1)
    assert grown.spec.k_max > 8  # the redo happened
    return grown, out


def state_arrays(carry) -> dict:
    s = carry.state
    return {k: np.asarray(getattr(s, k)) for k in ("pos", "vel", "u", "rho", "h", "time", "step")}


def largest_difference(a, b) -> float:
    """max over fields of max |a - b| / max(1, max |b|)."""
    x, y = state_arrays(a), state_arrays(b)
    return max(
        float(np.max(np.abs(x[k] - y[k])) / max(1.0, float(np.max(np.abs(y[k]))))) for k in x
    )


def local(out_json: str):
    assert len(jax.devices()) == 4
    report = {}
    for name, run, size in (
        ("dynamic4", dynamic_run, 4),
        ("dynamic6", dynamic_run, 6),
        ("overflow6", overflow_run, 6),
    ):
        ens1, plain = run(size, 1)
        ens4, sharded = run(size, None)  # default: every device
        compiled = [p._cache_size() for p in ens4.chunk_programs.values()]
        report[name] = {
            "difference": largest_difference(sharded, plain),
            "rows": int(sharded.state.pos.shape[0]),
            "padded": ens4.padded_size,
            "devices": len(ens4.devices),
            "compiled": compiled,
            "steps": np.asarray(sharded.state.step).tolist(),
            "rebuilds_equal": bool(
                np.array_equal(
                    np.asarray(sharded.nbrs.n_rebuilds), np.asarray(plain.nbrs.n_rebuilds)
                )
            ),
        }
        if name == "dynamic4":
            np.savez(out_json.replace(".json", ".npz"), **state_arrays(plain))
    with open(out_json, "w") as f:
        json.dump(report, f)


def export_sharded(out_mlir: str):
    from jax import export  # noqa: PLC0415

    pos, mass, T0 = starts(6)
    ens, carry = jaxsph.setup_ensemble(DYNAMIC, pos, mass, T=T0)
    params = jaxsph.ensemble_params(DYNAMIC, 6, T0=T0)
    rows = NamedSharding(ens.mesh, PartitionSpec("members"))

    def padded(x):
        shape = (ens.padded_size, *np.shape(x)[1:])
        return jax.ShapeDtypeStruct(shape, np.asarray(x).dtype, sharding=rows)

    t = jax.ShapeDtypeStruct((), np.float64, sharding=NamedSharding(ens.mesh, PartitionSpec()))
    program = ens.chunk_program(1)
    args = (jax.tree_util.tree_map(padded, carry), jax.tree_util.tree_map(padded, params), t)
    exp = export.export(program, platforms=("cuda",))(*args)
    with open(out_mlir, "w") as f:
        f.write(exp.mlir_module())
    with open(out_mlir.replace(".mlir", ".json"), "w") as f:
        json.dump({"devices": exp.nr_devices, "platforms": list(exp.platforms)}, f)


def process(pid: int, out_npz: str):
    assert len(jax.local_devices()) == 2 and len(jax.devices()) == 4
    ens, out = dynamic_run(4, None)
    assert len(ens.devices) == 4
    if pid == 0:
        np.savez(out_npz, **state_arrays(out))
    jax.distributed.shutdown()


if __name__ == "__main__":
    if MODE == "local":
        local(sys.argv[2])
    elif MODE == "export":
        export_sharded(sys.argv[2])
    else:
        process(PID, sys.argv[4])
