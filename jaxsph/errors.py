"""Run-time failure reporting: error codes set inside jit, decoded on the host."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

NAN = 1
DENSITY = 2
TEMPERATURE = 4
H_SOLVE = 8
TIMESTEP = 16

MESSAGES = {
    NAN: "NaN or Inf in the particle state",
    DENSITY: "density reached 1/b (van der Waals excluded volume)",
    TEMPERATURE: "temperature fell to <= 0 (u <= u_min)",
    H_SOLVE: "smoothing-length iteration did not converge",
    TIMESTEP: "timestep collapsed below dt_min",
}

N_REPORTED = 5


class Status(NamedTuple):
    """Failure record carried through the scan (code 0: healthy).

    On failure the step is not committed: the carried state is the last good one.
    """

    code: jnp.ndarray
    step: jnp.ndarray
    time: jnp.ndarray
    count: jnp.ndarray
    first: jnp.ndarray

    @staticmethod
    def healthy(dtype=jnp.float64) -> Status:
        return Status(
            code=jnp.zeros((), jnp.int32),
            step=jnp.zeros((), jnp.int32),
            time=jnp.zeros((), dtype),
            count=jnp.zeros((), jnp.int32),
            first=jnp.full((N_REPORTED,), -1, jnp.int32),
        )


class SimulationError(RuntimeError):
    """A run stopped by a numerical failure; names the step, time and particles."""

    def __init__(self, message, *, code, step, time, count, particles):
        super().__init__(message)
        self.code, self.step, self.time = code, step, time
        self.count, self.particles = count, particles


def raise_if_failed(status: Status) -> None:
    """Raise :class:`SimulationError` on the host if ``status`` records a failure."""
    code = int(status.code)
    if code == 0:
        return
    first = [int(i) for i in np.asarray(status.first) if i >= 0]
    what = "; ".join(m for c, m in MESSAGES.items() if code & c)
    msg = (
        f"run stopped at step {int(status.step)}, t = {float(status.time):.6g}: {what} "
        f"({int(status.count)} particles, first {first})"
    )
    raise SimulationError(
        msg,
        code=code,
        step=int(status.step),
        time=float(status.time),
        count=int(status.count),
        particles=first,
    )
