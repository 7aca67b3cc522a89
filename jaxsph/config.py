"""Run configuration: a frozen, typed dataclass whose defaults are the paper's values.

Static choices (dimension, which terms are on, solver settings) decide the *structure* of the
compiled step; numeric physics parameters are also collected in :class:`Params`, a pytree that
is passed to the step so that ``jax.grad`` can differentiate with respect to them (κ, α, T0 …).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.physics.kernel import nominal_h


class ConfigError(ValueError):
    """An invalid configuration; the message is one line naming the key, value and fix."""


class Params(NamedTuple):
    """Differentiable numeric parameters (leaves of a pytree).

    ``kappa`` may be a scalar or a per-particle array (paper Eq. 9 uses κ_i + κ_j).
    """

    kappa: jnp.ndarray
    alpha: jnp.ndarray
    a: jnp.ndarray
    b: jnp.ndarray
    k_B: jnp.ndarray
    T0: jnp.ndarray
    n_ngb: jnp.ndarray
    eta_acc: jnp.ndarray
    eta_courant: jnp.ndarray
    eta_u: jnp.ndarray
    eta_cond: jnp.ndarray
    dt_max: jnp.ndarray
    dt_min: jnp.ndarray
    thermostat_tau: jnp.ndarray
    quench_from: jnp.ndarray
    quench_time: jnp.ndarray


#: The :class:`Params` whose values members of one compiled ensemble may differ in: every
#: field but ``thermostat_tau`` and ``quench_from``, whose ``None`` in :class:`Config` also
#: compiles their term out (a sweep over them runs one program per on/off state).
MEMBER_FIELDS = tuple(k for k in Params._fields if k not in ("thermostat_tau", "quench_from"))


#: The float types a run computes in.
DTYPES = ("float32", "float64")


def run_dtype(dtype=None) -> np.dtype:
    """The one dtype rule of every entry point: ``dtype`` (a name, "float32" or "float64", or
    a numpy/JAX float type), by default float64 when JAX has x64 on and float32 otherwise.
    float64 needs ``jax.config.update('jax_enable_x64', True)`` first (the command line does
    this); without it JAX would compute in float32 and say nothing, so that is refused."""
    x64 = bool(jax.config.read("jax_enable_x64"))
    if dtype is None:
        return np.dtype(np.float64 if x64 else np.float32)
    try:
        d = np.dtype(dtype)
    except TypeError:
        d = None
    if d is None or d.name not in DTYPES:
        raise ConfigError(f"invalid dtype = {dtype!r}: allowed {' or '.join(DTYPES)}")
    if d == np.float64 and not x64:
        raise ConfigError(
            "invalid dtype = 'float64': allowed only after "
            "jax.config.update('jax_enable_x64', True) (the command line does this), "
            "or use dtype = 'float32'"
        )
    return d


@dataclasses.dataclass(frozen=True)
class Config:
    """Everything that defines a run. Defaults: Pütz & Nielaba (2015), docs/equations.md §10.

    **Physics** (paper units, k_B = 1, a = 2, b = 0.5):
    - ``dim``: 1, 2 or 3 (the paper: 3).
    - ``box``: periodic box side L (1.0).
    - ``n_ngb``: neighbour number of the fixed-kernel-mass condition (250; paper Eq. 7).
    - ``kappa``: thermal conductivity κ (0.01; Eq. 9). ``conduction=False`` or κ = 0 compiles
      no conduction pass.
    - ``alpha``: artificial-viscosity strength α (1.0; Eq. 10). ``viscosity=False`` drops it.
    - ``a``, ``b``, ``k_B``: van der Waals constants (2, 0.5, 1; Eq. 11).
    - ``T0``: thermostat target temperature (0.8).
    - ``thermostat``: apply the scaling thermostat of Eq. 14 at every sync point (False).
    - ``thermostat_tau``: Berendsen relaxation time τ_T of the thermostat (None: the paper's
      scaling thermostat; 0 is the same). Per step λ² = 1 + min(Δt/τ_T, 1)(T0/T_bar - 1), so
      τ_T ≤ Δt is Eq. 14 to rounding (:mod:`jaxsph.physics.thermostat`).
    - ``quench_from``, ``quench_time``, ``quench_exponential``: a finite quench, the target
      T0(t) going from ``quench_from`` T_s (None: no schedule, the constant T0) to ``T0`` over
      τ_q = ``quench_time`` (> 0 with a schedule), linearly (T0 reached at t = τ_q) or, with
      ``quench_exponential``, as T0 + (T_s - T0) exp(-t/τ_q). Start the fluid at T_s.
      τ_T, T_s and τ_q are leaves of :class:`Params` (differentiable); without a schedule or
      τ_T nothing of them is compiled.
    - ``fixed_particles``: hold particles at rest (static conduction test): no momentum
      equation, no drift, no neighbour rebuild (False).
    - ``bias_correction``: Dehnen & Aly self-contribution correction (paper Eq. 5); None means on
      in 3D and off in 1D/2D where no constants are published.
    - ``bias_dh_consistent``: include the correction's h-derivative in ∂ρ/∂h (True: the force
      is then exactly −∇ of the energy; False is Gadget-4's, 8% of max |F| off at N_ngb = 40).
    - ``cohesion_range``: λ of the Nugent & Posch (2000) split (1.0: the paper's model, no
      extra pass). λ > 1 takes the cohesive −aρ² of Eq. 11 and −aρ of Eq. 12 from a density
      ρ̄ summed with support H = λ h, in Lagrangian form (:mod:`jaxsph.physics.cohesion`); the
      neighbour list then reaches λ times farther (λ^d times the pairs in every pass).

    **Time integration** (Eq. 13):
    - ``eta_acc, eta_courant, eta_u`` = (0.0025, 0.15, 0.1); ``eta_cond`` (0.05) is the
      explicit-conduction limit Δt ≤ η_c ρ k_B h² / κ.
    - ``dt_max`` (1e-4), ``dt_min`` (1e-9: a smaller criterion stops the run).
    - ``fixed_dt``: always step with ``dt_max`` (False).
    - ``dt_overshoot`` (1.0): with ``fixed_dt``, the run stops (error naming step, time and
      particles) once ``dt_max`` exceeds ``dt_overshoot`` times a particle's Eq. 13 step; a
      forced step above the criteria is detected, not integrated into a NaN.

    **Smoothing-length solve and neighbours**:
    - ``h_linearised`` (True): per step one density summation at the predicted h plus a
      linearised Newton correction (O(g^2) from the exact sum, used only while g^2 < h_tol);
      otherwise ``h_iters`` (1) full Newton iterations. Unconverged particles (``h_tol``,
      1e-6 relative) get ``h_extra_iters`` (20) more.
    - ``h_init_iters`` (60): iterations of the first solve from the nominal h.
    - ``h_margin`` (0.04): relative growth of h allowed between neighbour rebuilds.
    - ``skin`` (0.1): skin of the standing cell-search neighbour list as a fraction of the
      mean smoothing length (at least twice the compact skin; rebuilt, a few steps' work,
      when particles travelled too far for it).
    - ``compact_skin`` (0.03): skin of the compact row-block list that the passes use, as a
      fraction of the converged mean h, in (0, ``skin``]; it is re-compacted from the standing
      list (one gather) whenever two particles may have closed this gap. None: one level,
      the compact list keeps the skin, no standing list is held and the cell search writes
      the lists itself (:mod:`jaxsph.neighbours.cell_fill`, the least memory); every refresh is a
      cell search. A two-level run whose lists the memory guard refuses is set up with one level
      instead, with a warning.
      With the cohesion option the skin is λ^d times this (at most ``skin``): a compaction
      of its long list costs about λ^d times more, the skin's extra pairs relatively less
      (liquid slabs, per step: 1.37x in 2D with λ = 2, 1.03x in 3D with λ = 1.5).
      See :mod:`jaxsph.neighbours.lists`.
    - ``capacity_multiplier`` (1.15): neighbour capacity over the measured maximum.
    - ``neighbour_blocks`` (3): at most this many row blocks of different widths in the
      neighbour list, particles sorted by neighbour count (a liquid and its vapour differ by a
      factor of up to 30); 1 pads every row to the largest count. See
      :mod:`jaxsph.neighbours.lists` for the planning rule.
    - ``memory_limit_gb`` (None: the available memory, a GPU's own): a run whose neighbour
      lists and state are estimated to need more is refused with a one-line error before it
      allocates (:mod:`jaxsph.engine.memory`); the glass builder, growth, restarts and ensembles
      are checked the same way.

    **Devices**:
    - ``devices`` (0: all local devices): how many of this process's devices a batched
      sweep's ensemble is sharded over (:class:`jaxsph.engine.ensemble.Ensemble`); single runs use
      one device.
    """

    dim: int = 3
    box: float = 1.0
    n_ngb: float = 250.0
    kappa: float = 0.01
    alpha: float = 1.0
    a: float = 2.0
    b: float = 0.5
    k_B: float = 1.0
    T0: float = 0.8
    thermostat: bool = False
    thermostat_tau: float | None = None
    quench_from: float | None = None
    quench_time: float = 0.0
    quench_exponential: bool = False
    conduction: bool = True
    viscosity: bool = True
    fixed_particles: bool = False
    bias_correction: bool | None = None
    bias_dh_consistent: bool = True
    cohesion_range: float = 1.0
    eta_acc: float = 0.0025
    eta_courant: float = 0.15
    eta_u: float = 0.1
    eta_cond: float = 0.05
    dt_max: float = 1e-4
    dt_min: float = 1e-9
    fixed_dt: bool = False
    dt_overshoot: float = 1.0
    h_linearised: bool = True
    h_iters: int = 1
    h_extra_iters: int = 20
    h_init_iters: int = 60
    h_tol: float = 1e-6
    h_margin: float = 0.04
    skin: float = 0.1
    compact_skin: float | None = 0.03
    capacity_multiplier: float = 1.15
    neighbour_blocks: int = 3
    memory_limit_gb: float | None = None
    devices: int = 0

    def replace(self, **changes) -> Config:
        """A copy with ``changes`` applied (the dataclass is frozen)."""
        return dataclasses.replace(self, **changes)

    @property
    def use_bias_correction(self) -> bool:
        return self.dim == 3 if self.bias_correction is None else bool(self.bias_correction)

    @property
    def use_conduction(self) -> bool:
        """Static: is a conduction pass compiled at all (off for κ = 0)."""
        return self.conduction and float(self.kappa) != 0.0

    @property
    def support_reach(self) -> float:
        """The widest kernel support in units of h: ``cohesion_range`` with the option, else 1."""
        return max(1.0, float(self.cohesion_range))

    def support_too_wide(self, h):
        """True where the widest support (``support_reach`` h) reaches half the box, where the
        minimum image sees only one image of a pair and pairs would be missed. ``h``: a float
        or an array. The one definition of that limit: :meth:`validate` applies it to the
        nominal h, the set-up to the start's h and every step to the step's h
        (``errors.SUPPORT``)."""
        return self.support_reach * h >= 0.5 * self.box

    @property
    def use_cohesion(self) -> bool:
        """Static: is the long-range cohesion pass compiled (λ = ``cohesion_range`` > 1)."""
        return float(self.cohesion_range) != 1.0

    @property
    def use_berendsen(self) -> bool:
        """Static: is the Berendsen relaxation compiled (thermostat on, τ_T set and > 0)."""
        return self.thermostat and self.thermostat_tau is not None and self.thermostat_tau != 0

    @property
    def use_quench(self) -> bool:
        """Static: is the target schedule T0(t) compiled (thermostat on, ``quench_from`` set)."""
        return self.thermostat and self.quench_from is not None

    @property
    def use_viscosity(self) -> bool:
        return self.viscosity and float(self.alpha) != 0.0

    def params(self, dtype=jnp.float64) -> Params:
        """The numeric parameters as a differentiable pytree."""
        unset = {"thermostat_tau": 0.0, "quench_from": self.T0}  # None: not compiled
        values = {k: getattr(self, k) for k in Params._fields}
        values.update({k: v for k, v in unset.items() if values[k] is None})
        return Params(*(jnp.asarray(values[k], dtype=dtype) for k in Params._fields))

    def validate(self, n: int | None = None) -> Config:
        """Reject invalid values with a one-line :class:`ConfigError`; return self."""
        _check(self.dim in (1, 2, 3), "dim", self.dim, "1, 2 or 3")
        _check(self.box > 0, "box", self.box, "> 0")
        _check(self.n_ngb > 1, "n_ngb", self.n_ngb, "> 1")
        if n is not None:
            _check(n > 0, "n", n, "> 0")
            # 1D lists are searched over all pairs ([n, n] arrays; jax-md cells are 2D/3D)
            _check(self.dim > 1 or n <= 20000, "n", n, "<= 20000 in dim = 1 (all-pairs search)")
            _check(self.n_ngb < n, "n_ngb", self.n_ngb, f"< the particle count n = {n}")
            # the widest support at the nominal h must stay below box / 2 (minimum image)
            h = nominal_h(n / self.box**self.dim, 1.0, self.n_ngb, self.dim)
            too_wide = self.support_too_wide(h)
            _check(
                not (too_wide and self.use_cohesion),
                "cohesion_range",
                self.cohesion_range,
                f"< box / (2 h) = {0.5 * self.box / h:.3g} at n = {n} (minimum image)",
            )
            _check(
                not too_wide,
                "n_ngb",
                self.n_ngb,
                f"< {self.n_ngb * (self.box / (2 * h)) ** self.dim:.4g} for n = {n} in dim "
                f"{self.dim} (the kernel support must be under half the box)",
            )
        _check(self.kappa >= 0, "kappa", self.kappa, ">= 0")
        _check(self.alpha >= 0, "alpha", self.alpha, ">= 0")
        _check(self.a >= 0, "a", self.a, ">= 0")
        _check(self.b > 0, "b", self.b, "> 0")
        _check(self.k_B > 0, "k_B", self.k_B, "> 0")
        _check(self.T0 > 0, "T0", self.T0, "> 0")
        _check(self.cohesion_range >= 1, "cohesion_range", self.cohesion_range, ">= 1")
        tau = self.thermostat_tau
        _check(tau is None or tau >= 0, "thermostat_tau", tau, "None or >= 0")
        T_s = self.quench_from
        _check(T_s is None or T_s > 0, "quench_from", T_s, "None or > 0")
        _check(
            T_s is None or self.quench_time > 0,
            "quench_time",
            self.quench_time,
            "> 0 when quench_from is set",
        )
        _check(self.quench_time >= 0, "quench_time", self.quench_time, ">= 0")
        _check(self.dt_max > 0, "dt_max", self.dt_max, "> 0")
        _check(0 < self.dt_min <= self.dt_max, "dt_min", self.dt_min, "in (0, dt_max]")
        _check(self.dt_overshoot > 0, "dt_overshoot", self.dt_overshoot, "> 0")
        for k in ("eta_acc", "eta_courant", "eta_u", "eta_cond", "h_tol", "h_margin", "skin"):
            _check(getattr(self, k) > 0, k, getattr(self, k), "> 0")
        _check(
            self.compact_skin is None or 0 < self.compact_skin <= self.skin,
            "compact_skin",
            self.compact_skin,
            f"None or in (0, skin = {self.skin}]",
        )
        _check(
            self.capacity_multiplier >= 1, "capacity_multiplier", self.capacity_multiplier, ">= 1"
        )
        for k in ("h_iters", "h_extra_iters", "h_init_iters", "neighbour_blocks"):
            _check(getattr(self, k) >= 1, k, getattr(self, k), ">= 1 (an integer)")
        limit = self.memory_limit_gb
        _check(limit is None or limit > 0, "memory_limit_gb", limit, "None or > 0 (GB)")
        _check(self.devices >= 0, "devices", self.devices, ">= 0 (0: all local devices)")
        return self


def _check(ok: bool, key: str, value, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"invalid {key} = {value!r}: allowed {allowed}")
