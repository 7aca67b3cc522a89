"""One run sharded over two processes joined by ``jax.distributed`` (see test_sharded.py).

    python tests/two_process_run.py reference OUT.npz [CACHE]
        one process, one device: each case advanced unsharded; its end state, steps and
        rebuilds go to OUT.npz.
    python tests/two_process_run.py process ID PORT OUT.npz [CACHE]
        process ID of 2 (CPU collectives over gloo, coordinator on localhost:PORT), 2 forced
        host devices each; each case sharded over all 4 devices (``jaxsph.shard``) and
        advanced; the state gathered from both processes, and process 0 writes it to OUT.npz.
        The test passes no CACHE here: a process that finds a compiled program in the cache
        runs ahead of its peer compiling it, and gloo stops waiting for a peer after 30 s.

Cases: "run", 2D with thermostat, conduction and viscosity (400 particles), through at least
one neighbour rebuild; "overflow", the same start with a list too narrow for it, whose first
chunk overflows on the devices of both processes and is redone with a larger list; a run
that fails at its first step (its error message goes to OUT.npz as "failure"); and the
gradient of sum u^2 + sum v^2 after a 10-step ``rollout`` with respect to kappa and alpha
("gradient").
"""

import os
import sys

MODE = sys.argv[1]
if MODE == "process":
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    )

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platforms", "cpu")
CACHE = (
    sys.argv[5 if MODE == "process" else 3]
    if len(sys.argv) > (5 if MODE == "process" else 3)
    else None
)
if CACHE:
    jax.config.update("jax_compilation_cache_dir", CACHE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
if MODE == "process":  # before anything initialises the XLA backend
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    PID = int(sys.argv[2])
    jax.distributed.initialize(f"localhost:{sys.argv[3]}", num_processes=2, process_id=PID)

import numpy as np  # noqa: E402
from jax.experimental import multihost_utils  # noqa: E402

import jaxsph  # noqa: E402

CFG = jaxsph.Config(dim=2, n_ngb=20, T0=0.8, thermostat=True, dt_max=1e-3)
FIELDS = ("pos", "vel", "u", "rho", "h", "T", "time", "step")
CASES = {"run": 0.03, "overflow": 0.01}


def start(narrow: bool):
    pos = jaxsph.lattice(20, 2, jitter=0.25, seed=1)
    vel = np.zeros_like(pos)
    vel[:, 0] = 0.5 * np.sin(2 * np.pi * pos[:, 1])  # a shear flow: the lists are rebuilt
    sim, carry = jaxsph.setup(CFG, pos, 0.5 / len(pos), vel=vel, T=0.8)
    if narrow:  # a list too narrow for the start: the first chunk overflows and is redone
        sim = jaxsph.Simulation(CFG, sim.spec.grown(k_max=8, blocks=()), sim.n)
        carry = carry._replace(nbrs=sim.fresh_neighbours(carry.state))
    return sim, carry


def result(name, sim, carry) -> dict:
    """The end state on this host: a sharded one gathered from both processes as
    docs/devices.md tells users to (``process_allgather`` of the whole state, in each)."""
    state, nbrs = carry.state, carry.nbrs
    if sim.devices is not None:
        state, nbrs = multihost_utils.process_allgather((state, nbrs), tiled=True)
    out = {f"{name}.{k}": np.asarray(getattr(state, k)) for k in FIELDS}
    out[f"{name}.rebuilds"] = np.asarray(nbrs.n_rebuilds)
    out[f"{name}.k_max"] = np.asarray(sim.spec.k_max)
    out[f"{name}.devices"] = np.asarray(1 if sim.devices is None else len(sim.devices))
    return out


def failure(sharded: bool) -> str:
    """The error of a run told that every time step is too short (``dt_min`` above any Δt):
    it stops at its first step, on every process alike."""
    sim, carry = start(False)
    if sharded:
        sim, carry = jaxsph.shard(sim, carry)
    try:
        jaxsph.advance(sim, carry, CASES["run"], params=CFG.params()._replace(dt_min=1.0))
    except jaxsph.SimulationError as err:
        return str(err)
    return ""


def gradient(sharded: bool):
    """d(sum u^2 + sum v^2)/d(kappa, alpha) through a 10-step ``rollout`` (reverse mode), the
    start sharded over every process's devices or not: a replicated pair of scalars. The
    carry is an argument of the jitted function: across processes JAX refuses to close over
    an array that spans other processes' devices (docs/devices.md)."""
    sim, carry = start(False)
    if sharded:
        sim, carry = jaxsph.shard(sim, carry)
    params = CFG.params()

    def f(kappa, alpha, carry):
        out = jaxsph.rollout(sim, carry, params._replace(kappa=kappa, alpha=alpha), 10)
        return jax.numpy.sum(out.state.u**2) + jax.numpy.sum(out.state.vel**2)

    grads = jax.jit(jax.grad(f, argnums=(0, 1)))(params.kappa, params.alpha, carry)
    return np.asarray([float(g) for g in grads])


def main(out_npz: str, sharded: bool):
    arrays = {}
    for name, t_end in CASES.items():
        sim, carry = start(name == "overflow")
        if sharded:
            sim, carry = jaxsph.shard(sim, carry)
        sim, carry = jaxsph.advance(sim, carry, t_end)
        arrays.update(result(name, sim, carry))
    arrays["failure"] = np.asarray(failure(sharded))
    arrays["gradient"] = gradient(sharded)
    if not sharded or jax.process_index() == 0:
        np.savez(out_npz, **arrays)


if __name__ == "__main__":
    if MODE == "reference":
        main(sys.argv[2], sharded=False)
    else:
        assert len(jax.local_devices()) == 2 and len(jax.devices()) == 4
        main(sys.argv[4], sharded=True)
        jax.distributed.shutdown()
