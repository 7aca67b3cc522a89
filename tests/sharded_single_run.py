"""One run sharded over 4 forced host devices, run in a fresh process (see test_sharded.py).

    python tests/sharded_single_run.py OUT.json [CACHE]

For each case a run is advanced on one device and, from the same start, sharded over the 4
devices (``jaxsph.shard``); the largest difference, the steps and rebuilds, and how the
arrays were placed go to OUT.json. Cases: 2D with thermostat, conduction and viscosity; the
cohesion option; 3D; a deliberately narrow list whose first chunk overflows and is redone;
the passes swept in pieces of 32 rows; a run that fails at its first step;
the gradient of an observable through a 10-step ``rollout`` with respect to κ and α; and the
sharded chunk lowered for CUDA (``jax.export``), its text to OUT.json's ``.mlir`` sibling.
"""

import json
import os
import sys

os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platforms", "cpu")
if len(sys.argv) > 2:
    jax.config.update("jax_compilation_cache_dir", sys.argv[2])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxsph  # noqa: E402

FIELDS = ("pos", "vel", "u", "rho", "h", "T", "time", "step")


def start(cfg, side, dim):
    pos = jaxsph.lattice(side, dim, jitter=0.25 if dim == 2 else 0.1, seed=1)
    return jaxsph.setup(cfg, pos, 0.5 / len(pos), T=0.8)


def difference(a, b) -> float:
    """max over fields of max |a - b| / max(1, max |b|)."""
    out = 0.0
    for k in FIELDS:
        x, y = np.asarray(getattr(a.state, k)), np.asarray(getattr(b.state, k))
        out = max(out, float(np.max(np.abs(x - y)) / max(1.0, float(np.max(np.abs(y))))))
    return out


def split(x) -> bool:
    """Is ``x`` split over the devices (not replicated)?"""
    return not x.sharding.is_fully_replicated


def report(plain, sharded, sim):
    blocks = sharded.nbrs.pairs.blocks
    return {
        "difference": difference(sharded, plain),
        "steps": [int(plain.state.step), int(sharded.state.step)],
        "rebuilds": [int(plain.nbrs.n_rebuilds), int(sharded.nbrs.n_rebuilds)],
        "devices": 0 if sim.devices is None else len(sim.devices),
        "state_split": all(split(getattr(sharded.state, k)) for k in ("pos", "u", "h")),
        "lists_split": all(split(b.idx) and split(b.mask) for b in blocks),
        "block_rows": [int(b.idx.shape[0]) for b in blocks],
        "k_max": int(sim.spec.k_max),
    }


def run_case(cfg, side, dim, t_end, narrow=False):
    sim, carry = start(cfg, side, dim)
    if narrow:  # a list too narrow for the start: the first chunk overflows and is redone
        sim = jaxsph.Simulation(cfg, sim.spec.grown(k_max=8, blocks=()), sim.n)
        carry = carry._replace(nbrs=sim.fresh_neighbours(carry.state))
    _, plain = jaxsph.advance(sim, carry, t_end)
    ssim, scarry = jaxsph.shard(sim, carry)
    ssim, sharded = jaxsph.advance(ssim, scarry, t_end)
    return report(plain, sharded, ssim)


def pieces_case(cfg):
    """The 2D case with the pair passes swept 32 rows at a time (each device's share of the
    larger block in pieces, the last overlapping), as blocks of more than ROW_CHUNK rows are;
    its own configuration, so that nothing compiled with the default piece size is reused."""
    from jaxsph.neighbours import pairs  # noqa: PLC0415

    default, pairs.ROW_CHUNK = pairs.ROW_CHUNK, 32
    try:
        return run_case(cfg, 20, 2, 0.02)
    finally:
        pairs.ROW_CHUNK = default


def gradient_case(cfg, side):
    sim, carry = start(cfg, side, 2)
    params = cfg.params()

    def observable(sim, carry):
        def f(kappa, alpha):
            out = jaxsph.rollout(sim, carry, params._replace(kappa=kappa, alpha=alpha), 10)
            return jnp.sum(out.state.u**2) + jnp.sum(out.state.vel**2)

        return jax.jit(jax.grad(f, argnums=(0, 1)))(params.kappa, params.alpha)

    plain = [float(g) for g in observable(sim, carry)]
    sharded = [float(g) for g in observable(*jaxsph.shard(sim, carry))]
    return {
        "plain": plain,
        "sharded": sharded,
        "relative": max(abs(a / b - 1.0) for a, b in zip(sharded, plain, strict=True)),
    }


def failure_case(cfg, side):
    """A run told that every time step is too short (``dt_min`` above any Δt): the one-device
    and the sharded run stop at their first step with the same error."""
    sim, carry = start(cfg, side, 2)
    params = cfg.params()._replace(dt_min=jnp.asarray(1.0))
    messages = []
    for s, c in ((sim, carry), jaxsph.shard(sim, carry)):
        try:
            jaxsph.advance(s, c, 0.01, params=params)
            messages.append("")
        except jaxsph.SimulationError as err:
            messages.append(str(err))
    return messages


def refusal(cfg, side):
    """The one-line refusal of a device count that does not divide N (400 over 3)."""
    sim, carry = start(cfg, side, 2)
    try:
        jaxsph.shard(sim, carry, devices=3)
    except jaxsph.ConfigError as err:
        return str(err)
    return ""


def export_sharded(cfg, side, out_mlir):
    """The chunk of the sharded 2D run lowered for CUDA (``jax.export``), its StableHLO text
    to ``out_mlir``; returns (devices, platforms)."""
    sim, carry = jaxsph.shard(*start(cfg, side, 2))
    from jax import export  # noqa: PLC0415

    def abstract(x):
        return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding)

    t = jnp.asarray(1.0)
    exp = export.export(sim.chunk_fn(2), platforms=("cuda",))(
        jax.tree.map(abstract, carry), cfg.params(), t
    )
    with open(out_mlir, "w") as f:
        f.write(exp.mlir_module())
    return [exp.nr_devices, list(exp.platforms)]


def main(out_json):
    assert len(jax.devices()) == 4
    base = {"n_ngb": 20, "T0": 0.8, "thermostat": True, "dt_max": 1e-3}
    cfg2 = jaxsph.Config(dim=2, **base)
    result = {
        "2d": run_case(cfg2, 20, 2, 0.03),
        "cohesion": run_case(jaxsph.Config(dim=2, cohesion_range=1.5, **base), 20, 2, 0.03),
        "3d": run_case(jaxsph.Config(dim=3, **{**base, "n_ngb": 30}), 8, 3, 0.01),
        "overflow": run_case(cfg2, 20, 2, 0.01, narrow=True),
        "pieces": pieces_case(jaxsph.Config(dim=2, **{**base, "dt_max": 1.1e-3})),
        "gradient": gradient_case(cfg2, 16),
        "refused": refusal(cfg2, 20),
        "failure": failure_case(cfg2, 20),
        "export": export_sharded(cfg2, 20, out_json.replace(".json", ".mlir")),
    }
    with open(out_json, "w") as f:
        json.dump(result, f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1])
