"""Parameter fitting with optax on top of the differentiable run.

A fit here is a one-parameter inverse problem: run the simulation with a trial value, compare an
observable with a "measurement", and let optax (L-BFGS by default, Adam on request) move the
parameter. The parameter is fitted in log space (it is positive and the loss is much closer to
quadratic in log κ or log α than in κ or α), every run has a fixed number of steps and, for a
smooth loss, the configuration should use ``fixed_dt=True`` (an adaptive Δt is a minimum over
particles, so its derivative jumps whenever the limiting particle changes).

- :func:`fit_conductivity`: κ from a measured static conduction profile (scene ``conduction``,
  ``Config(fixed_particles=True, fixed_dt=True, ...)``; docs/equations.md §8).
- :func:`fit_viscosity`: the artificial-viscosity strength α from a measured E_kin(t) curve of a
  damped flow.
- :func:`fit_parameter`: the optimiser loop both use, for any scalar loss ``loss(value)``.

The forward models :func:`conduction_temperature` and :func:`kinetic_energy_curve` are pure JAX
functions of :class:`~jaxsph.config.Params`, used both to make a synthetic measurement and
inside the loss. Gradients are reverse mode through :func:`jaxsph.rollout`
(checkpointed, so memory grows like sqrt(steps)).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxsph.config import Params
from jaxsph.core.state import kinetic_energy
from jaxsph.engine.differentiable import healthy, trajectory
from jaxsph.engine.differentiable import rollout as _rollout

__all__ = [
    "ParameterFit",
    "conduction_loss",
    "conduction_temperature",
    "fit_conductivity",
    "fit_parameter",
    "fit_viscosity",
    "kinetic_energy_curve",
    "viscosity_loss",
]


class ParameterFit(NamedTuple):
    """The result of a one-parameter fit.

    - ``value``: the fitted parameter; ``loss``: the loss there.
    - ``loss_history``, ``value_history``: [iterations + 1] arrays, the start first.
    - ``iterations``: optimiser steps taken; ``converged``: a stopping test was met (otherwise
      ``max_iter`` ran out); ``wall_time``: seconds, compilation included.
    """

    value: float
    loss: float
    loss_history: np.ndarray
    value_history: np.ndarray
    iterations: int
    converged: bool
    wall_time: float


def _run(sim, carry, params: Params, n_steps: int, levels: int = 2):
    return _rollout(sim, carry, params, n_steps, levels=levels)


def _optimizer(optimizer, learning_rate):
    if isinstance(optimizer, optax.GradientTransformation):
        return optimizer, False
    if optimizer == "lbfgs":
        # a backtracking (Armijo) line search needs loss values only, so the reverse-mode
        # program is compiled once (the zoom search would compile a second copy of it)
        ls = optax.scale_by_backtracking_linesearch(max_backtracking_steps=30)
        return optax.lbfgs(linesearch=ls), "values"
    if optimizer == "lbfgs-zoom":
        return optax.lbfgs(), "zoom"
    if optimizer == "adam":
        return optax.adam(0.1 if learning_rate is None else learning_rate), False
    raise ValueError(f"optimizer = {optimizer!r}: allowed 'lbfgs', 'adam' or an optax transform")


def fit_parameter(
    loss: Callable,
    x0: float,
    *,
    log: bool = True,
    optimizer="lbfgs",
    learning_rate: float | None = None,
    max_iter: int = 50,
    xtol: float = 1e-6,
    gtol: float = 1e-9,
    ftol: float = 0.0,
) -> ParameterFit:
    """Minimise the scalar ``loss(x)`` over one positive parameter with optax.

    **Arguments:**

    - ``loss``: a JAX-traceable function of the parameter value (a 0-d array) to a scalar.
    - ``x0``: the starting value.
    - ``log``: optimise y = log x (default; x stays positive), else x itself.
    - ``optimizer``: ``"lbfgs"`` (default; optax's L-BFGS with its zoom line search),
      ``"adam"`` (``learning_rate`` in y, default 0.1) or any
      :class:`optax.GradientTransformation`.
    - ``max_iter``: at most this many optimiser steps.
    - ``xtol``, ``gtol``, ``ftol``: stop when a step changes y by less than ``xtol``, when
      |dloss/dy| < ``gtol``, or when the loss falls below ``ftol``.

    **Returns:** a :class:`ParameterFit`.
    """
    start = time.perf_counter()
    to_x = jnp.exp if log else (lambda y: y)

    def f(y):
        return loss(to_x(y[0]))

    opt, linesearch = _optimizer(optimizer, learning_rate)
    y = jnp.atleast_1d(jnp.log(x0) if log else jnp.asarray(x0, float))
    y = y.astype(jnp.result_type(float))
    state = opt.init(y)

    if linesearch:
        if linesearch == "zoom":
            vg = optax.value_and_grad_from_state(f)
        else:
            plain = jax.value_and_grad(f)
            vg = lambda y, state: plain(y)

        @jax.jit
        def step(y, state):
            value, grad = vg(y, state=state)
            updates, state = opt.update(grad, state, y, value=value, grad=grad, value_fn=f)
            return optax.apply_updates(y, updates), state, value, grad

    else:
        vg = jax.value_and_grad(f)

        @jax.jit
        def step(y, state):
            value, grad = vg(y)
            updates, state = opt.update(grad, state, y)
            return optax.apply_updates(y, updates), state, value, grad

    ys, losses, converged, it = [float(y[0])], [], False, 0
    for it in range(1, max_iter + 1):
        y_new, state, value, grad = step(y, state)
        losses.append(float(value))  # the loss at y (before this step)
        if not np.isfinite(losses[-1]):
            raise FloatingPointError(
                f"fit: loss is {losses[-1]} at x = {float(to_x(y[0]))!r}: the run failed or its "
                "neighbour list overflowed there (its observable is NaN); start elsewhere, or "
                "check the run at that value with jaxsph.check(jaxsph.rollout(...))"
            )
        if abs(float(grad[0])) < gtol or losses[-1] <= ftol:
            converged, it = True, it - 1
            break
        step_size = abs(float(y_new[0] - y[0]))
        y = y_new
        ys.append(float(y[0]))
        if step_size < xtol:
            converged = True
            break
    final = float(jax.jit(f)(y))
    if len(losses) < len(ys):
        losses.append(final)
    ys = np.asarray(ys)
    xs = np.exp(ys) if log else ys
    return ParameterFit(
        value=float(xs[-1]),
        loss=final,
        loss_history=np.asarray(losses),
        value_history=xs,
        iterations=it,
        converged=converged,
        wall_time=time.perf_counter() - start,
    )


# ---------------------------------------------------------------------------------------------
# κ from a static conduction profile


def _bin_matrix(x, n_bins: int, box: float, dtype):
    """[n_bins, N] averaging matrix of the equal-width bins of ``x`` over [0, box) (the bins
    of :func:`jaxsph.analysis.binned_profile`); empty bins get a zero row."""
    x = jnp.mod(jnp.asarray(x, dtype), box)
    idx = jnp.minimum((x / box * n_bins).astype(jnp.int32), n_bins - 1)
    m = jax.nn.one_hot(idx, n_bins, dtype=dtype).T
    count = jnp.sum(m, axis=1, keepdims=True)
    return m / jnp.maximum(count, 1.0)


def conduction_temperature(sim, carry, params: Params, n_steps: int, *, n_bins=None):
    """The temperature after ``n_steps`` steps: per particle [N], or with ``n_bins`` the
    binned profile along x [n_bins] (mean T per bin, as :func:`~jaxsph.analysis.binned_profile`;
    the particles must be fixed, ``Config(fixed_particles=True)``, for the bins to stay put).

    **Arguments:** ``sim``, ``carry``: from :func:`jaxsph.setup` or
    :func:`jaxsph.setup_scene`; ``params``: the run's :class:`~jaxsph.config.Params`;
    ``n_steps``: a Python int.

    **Returns:** a JAX array, differentiable in ``params``; NaN when the run failed or its
    neighbour list overflowed (:func:`~jaxsph.engine.differentiable.healthy`), so a loss
    never sees a truncated run.
    """
    out = _run(sim, carry, params, n_steps)
    T = jnp.where(healthy(out), out.state.T, jnp.nan)  # a failed run: NaN, never truncated
    if n_bins is None:
        return T
    m = _bin_matrix(carry.state.pos[:, 0], n_bins, sim.cfg.box, T.dtype)
    return m @ T


def conduction_loss(sim, carry, T_measured, n_steps: int, *, params=None, n_bins=None):
    """``loss(kappa)``: mean squared difference of the model profile and ``T_measured``, in
    units of the measured range (max - min) squared.

    **Arguments:** as :func:`fit_conductivity`. **Returns:** a function of κ (traceable).
    """
    params = sim.cfg.params(carry.state.T.dtype) if params is None else params
    target = jnp.asarray(T_measured, carry.state.T.dtype)
    scale = float(jnp.max(target) - jnp.min(target)) or 1.0

    def loss(kappa):
        T = conduction_temperature(sim, carry, params._replace(kappa=kappa), n_steps, n_bins=n_bins)
        return jnp.mean((T - target) ** 2) / scale**2

    return loss


def fit_conductivity(
    sim,
    carry,
    T_measured,
    n_steps: int,
    *,
    kappa0: float = 0.003,
    params: Params | None = None,
    n_bins: int | None = None,
    **fit_options,
) -> ParameterFit:
    """Recover the conductivity κ from a measured static conduction profile.

    The model is the static conduction run of ``sim`` from ``carry`` over ``n_steps`` steps
    (build it with ``Config(fixed_particles=True, fixed_dt=True, kappa=<any κ > 0>, ...)``, as
    in the ``conduction`` scene, so that the conduction pass is compiled and Δt does not
    depend on κ). The loss is the mean squared temperature difference after ``n_steps``; κ is
    fitted in log space.

    **Arguments:**

    - ``sim``, ``carry``: the set-up (particles fixed).
    - ``T_measured``: the measured temperatures after ``n_steps`` steps, per particle [N] or,
      with ``n_bins``, the binned profile along x [n_bins].
    - ``n_steps``: steps of each model run (a Python int).
    - ``kappa0``: the starting guess (0.003).
    - ``params``: the other parameters (default ``sim.cfg.params()``); κ is replaced.
    - ``n_bins``: compare binned profiles (the bins of
      :func:`~jaxsph.analysis.binned_profile`) instead of particles.
    - ``fit_options``: passed to :func:`fit_parameter` (``optimizer``, ``max_iter``, ...).

    **Returns:** a :class:`ParameterFit`; ``value`` is κ.
    """
    loss = conduction_loss(sim, carry, T_measured, n_steps, params=params, n_bins=n_bins)
    return fit_parameter(loss, kappa0, **fit_options)


# ---------------------------------------------------------------------------------------------
# α from a measured E_kin(t) curve


def kinetic_energy_curve(
    sim, carry, params: Params, n_samples: int, steps_per_sample: int, *, levels: int = 2
):
    """E_kin after each of ``n_samples`` segments of ``steps_per_sample`` steps.

    **Arguments:** ``sim``, ``carry``, ``params`` as :func:`conduction_temperature`; the counts
    are Python ints (:func:`jaxsph.trajectory` with ``save_every``: one ``lax.scan`` over the
    segments, so the compile time does not grow with ``n_samples``); ``levels``: checkpoint
    nesting of each segment (0 compiles fastest, holds every step for reverse mode).

    **Returns:** ``(t, E)``: the sample times and kinetic energies, JAX arrays [n_samples],
    differentiable in ``params``; E is NaN from the first sample after a failure or a
    neighbour-list overflow on.
    """

    run = trajectory(
        sim,
        carry,
        params,
        n_samples * steps_per_sample,
        observe=lambda s, _: kinetic_energy(s),
        save_every=steps_per_sample,
        levels=levels,
    )
    # from a failure on the samples are NaN (the steps after it were skipped)
    return run.ts, jnp.where(run.ok, run.ys, jnp.nan)


def viscosity_loss(sim, carry, E_measured, steps_per_sample: int, *, params=None, levels=2):
    """``loss(alpha)``: mean squared difference of the model E_kin curve and ``E_measured``
    relative to the mean square of ``E_measured``.

    **Arguments:** as :func:`fit_viscosity`. **Returns:** a function of α (traceable).
    """
    params = sim.cfg.params(carry.state.T.dtype) if params is None else params
    target = jnp.asarray(E_measured, carry.state.T.dtype)
    norm = float(jnp.mean(target**2)) or 1.0

    def loss(alpha):
        p = params._replace(alpha=alpha)
        _, e = kinetic_energy_curve(sim, carry, p, target.shape[0], steps_per_sample, levels=levels)
        return jnp.mean((e - target) ** 2) / norm

    return loss


def fit_viscosity(
    sim,
    carry,
    E_measured,
    steps_per_sample: int,
    *,
    alpha0: float = 0.5,
    params: Params | None = None,
    levels: int = 2,
    **fit_options,
) -> ParameterFit:
    """Recover the artificial-viscosity strength α from a measured kinetic-energy curve.

    The model is the run of ``sim`` from ``carry`` (moving particles; build it with
    ``Config(fixed_dt=True, alpha=<any α > 0>, ...)`` so that the viscosity is compiled and Δt
    does not depend on α), sampled every ``steps_per_sample`` steps as in
    :func:`kinetic_energy_curve`. A start with a coherent flow (a sound or shear wave) gives a
    loss with one clear minimum; α is fitted in log space.

    **Arguments:**

    - ``sim``, ``carry``: the set-up.
    - ``E_measured``: [K] measured E_kin after 1, 2, ..., K segments.
    - ``steps_per_sample``: steps per segment (a Python int).
    - ``alpha0``: the starting guess (0.5).
    - ``params``: the other parameters (default ``sim.cfg.params()``); α is replaced.
    - ``levels``: checkpoint nesting (see :func:`kinetic_energy_curve`).
    - ``fit_options``: passed to :func:`fit_parameter`.

    **Returns:** a :class:`ParameterFit`; ``value`` is α.
    """
    loss = viscosity_loss(sim, carry, E_measured, steps_per_sample, params=params, levels=levels)
    return fit_parameter(loss, alpha0, **fit_options)
