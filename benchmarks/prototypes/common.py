"""Shared set-up of the prototypes: the 3D throughput case and a timer (not part of the engine)."""

from __future__ import annotations

import os
import statistics
import sys
import time

import jax
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # benchmarks/: step_throughput, profile_step


def bench(fn, *args, repeat=20):
    """(best, median) wall seconds of ``fn(*args)`` after a compiling call."""
    jax.block_until_ready(fn(*args))
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t0)
    return min(ts), statistics.median(ts)


def interleaved(fns: dict, repeat=20):
    """{name: (best, median)} of several zero-argument callables, their calls interleaved
    (A B C A B C ...) so that a noisy machine hits them alike."""
    for f in fns.values():
        jax.block_until_ready(f())
    ts = {k: [] for k in fns}
    for _ in range(repeat):
        for k, f in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f())
            ts[k].append(time.perf_counter() - t0)
    return {k: (min(v), statistics.median(v)) for k, v in ts.items()}


def morton_order(pos, box, bits=10):
    """Permutation sorting ``pos`` [N, d] along a Morton (Z-order) curve of 2^bits cells/side."""
    pos = np.asarray(pos, np.float64)
    q = np.clip((pos / box * (1 << bits)).astype(np.int64), 0, (1 << bits) - 1)
    code = np.zeros(len(pos), np.int64)
    d = pos.shape[1]
    for b in range(bits):
        for k in range(d):
            code |= ((q[:, k] >> b) & 1) << (b * d + k)
    return np.argsort(code, kind="stable")
