"""A scene compiles only the physics it needs (checked on the traced step, not by timing)."""

import jax
import jax.numpy as jnp

from jaxsph.config import Config

from ._systems import setup_system


def _step_jaxpr(cfg, **kw):
    sim, carry = setup_system(cfg, 12, **kw)
    return str(jax.make_jaxpr(lambda c: sim.step(c, cfg.params(), jnp.asarray(1.0)))(carry))


def test_static_conduction_step_has_no_momentum_and_no_rebuild():
    cfg = Config(dim=2, n_ngb=20, fixed_particles=True, thermostat=False)
    # the conduction scene's liquid (rho0 = 1.5, 3/4 of 1/b): little lattice noise, or some
    # particles start above 1/b and set-up refuses the start
    text = _step_jaxpr(cfg, rho0=1.5, T=0.9, jitter=0.05)
    assert "name=conduction_pass" in text
    for absent in ("name=hydro_pass", "name=rebuild", "name=solve_h", "name=apply_thermostat"):
        assert absent not in text, absent


def test_kappa_zero_has_no_conduction_pass_and_thermostat_is_optional():
    dyn = Config(dim=2, n_ngb=20, kappa=0.0, thermostat=True)
    text = _step_jaxpr(dyn, T=0.9)
    assert "name=hydro_pass" in text and "name=rebuild" in text
    assert "name=apply_thermostat" in text
    assert "name=conduction_pass" not in text
    # inside the hydro pass the conduction term is absent too: T is not gathered for it
    with_k = _step_jaxpr(dyn.replace(kappa=0.01, thermostat=False), T=0.9)
    assert "name=apply_thermostat" not in with_k
    assert with_k.count("gather") > text.count("gather")
