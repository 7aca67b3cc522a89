"""The command-line options the multi-device benchmarks share, and the forced host devices
they set up before JAX initialises (``sharded_ensemble.py``, ``sharded_run.py``)."""

from __future__ import annotations

import argparse
import os


def parser(description: str, *, n_side: int, steps: int, dtype: str) -> argparse.ArgumentParser:
    """An argument parser with the shared options (devices, size, dimension, N_ngb, steps,
    forced host devices, dtype, JSON output) and these defaults."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--devices", type=int, nargs="+", default=None)
    ap.add_argument("--n-side", type=int, default=n_side)
    ap.add_argument("--dim", type=int, choices=[2, 3], default=2)
    ap.add_argument("--n-ngb", type=float, default=None)
    ap.add_argument("--steps", type=int, default=steps)
    ap.add_argument("--force-host", type=int, default=0)
    ap.add_argument("--dtype", choices=["float32", "float64"], default=dtype)
    ap.add_argument("--json", default=None)
    return ap


def start_jax(args):
    """JAX with ``--force-host`` CPU devices (``XLA_FLAGS``, read once when JAX initialises)
    and x64 for ``--dtype float64``; returns the jax module."""
    if args.force_host:
        flag = f"--xla_force_host_platform_device_count={args.force_host}"
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {flag}"
        os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import jax  # noqa: PLC0415

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    return jax
