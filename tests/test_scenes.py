"""Scenes as data: defaults per dimension, overrides, masses and the initial fields."""

import numpy as np
import pytest

from jaxsph import integrate, scenes
from jaxsph.config import ConfigError
from jaxsph.scenes import registry
from jaxsph.scenes.conduction import step_temperature
from jaxsph.scenes.spinodal import PAPER_T0S

TINY = {"dim": 2, "n": 400, "n_ngb": 20, "t_end": 4e-3, "out_every": 2e-3, "dt_max": 1e-3}


def test_every_scene_is_listed_with_default_first():
    names = scenes.scene_names()
    assert names[0] == "default"
    assert set(names) == {
        "default",
        "collision",
        "slab",
        "conduction",
        "conduction-dynamic",
        "spinodal",
        "quench-sweep",
        "seed-sweep",
        "nucleation",
        "droplet",
        "coalescence",
    }


def test_3d_defaults_are_the_papers_and_2d_defaults_are_small():
    p3 = scenes.resolve(scenes.get_scene("spinodal"))
    assert (p3["dim"], p3["n"], p3["n_ngb"], p3["dt_max"]) == (3, 100_000, 250.0, 1e-4)
    assert (p3["rho0"], p3["T0"], p3["kappa"], p3["alpha"], p3["thermostat"]) == (
        0.5,
        0.8,
        0.01,
        1.0,
        True,
    )
    p2 = scenes.resolve(scenes.get_scene("spinodal"), {"dim": "2"})
    assert p2["dim"] == 2 and p2["n_ngb"] < 60 and p2["n"] < 10_000
    c = scenes.resolve(scenes.get_scene("conduction"))
    assert (c["rho0"], c["T0"], c["T_left"], c["T_right"]) == (1.5, 0.9, 0.8, 1.0)
    assert c["fixed_particles"] and not c["thermostat"]
    assert not scenes.resolve(scenes.get_scene("conduction-dynamic"))["fixed_particles"]
    assert scenes.resolve(scenes.get_scene("nucleation"))["T0"] == 1.1
    assert scenes.resolve(scenes.get_scene("default"))["dim"] == 2


def test_overrides_are_coerced_from_strings_and_toml_values():
    scene = scenes.get_scene("spinodal")
    p = scenes.resolve(
        scene,
        {"dim": "2", "n": "1e3", "thermostat": "off", "T0": "0.7", "bias_correction": "none"},
    )
    assert p["n"] == 1000 and isinstance(p["n"], int)
    assert p["thermostat"] is False and p["T0"] == 0.7 and p["bias_correction"] is None
    q = scenes.resolve(scene, {"dim": 2, "n": 1000, "kappa": 0, "thermostat": True})
    assert q["kappa"] == 0.0 and isinstance(q["kappa"], float)


@pytest.mark.parametrize(
    "overrides, key",
    [
        ({"nosuch": "1"}, "nosuch"),
        ({"n": "abc"}, "n"),
        ({"n": "12.5"}, "n"),
        ({"thermostat": "maybe"}, "thermostat"),
        ({"dim": "4"}, "dim"),
        ({"dim": "2", "n": "100", "n_ngb": "90"}, "n_ngb"),
        ({"dim": "2", "rho0": "2.5"}, "rho0"),
        ({"dim": "2", "kappa": "-1"}, "kappa"),
        ({"dim": "2", "dtype": "float16"}, "dtype"),
        ({"dim": "2", "out_every": "30"}, "out_every"),
        ({"dim": "2", "T0": "nan"}, "T0"),
    ],
)
def test_bad_overrides_name_the_key_and_value(overrides, key):
    with pytest.raises(ConfigError) as err:
        scenes.resolve(scenes.get_scene("spinodal"), overrides)
    message = str(err.value)
    assert key in message and "allowed" in message and "\n" not in message


def test_quench_sweep_members_default_to_the_paper_list():
    scene = scenes.get_scene("quench-sweep")
    members = scene.members(scenes.resolve(scene, {"dim": 2}))
    assert [p["T0"] for _, p in members] == list(PAPER_T0S)
    assert members[3][0] == "T0_0.80" and members[2][0] == "T0_0.75"
    two = scene.members(scenes.resolve(scene, {"dim": 2, "T0s": "0.8, 1.05"}))
    assert [(m, p["T0"]) for m, p in two] == [("T0_0.80", 0.8), ("T0_1.05", 1.05)]
    with pytest.raises(ConfigError, match="T0s"):
        scene.members(scenes.resolve(scene, {"dim": 2, "T0s": "0.8,0.8"}))


def _setup(name, **changes):
    scene = scenes.get_scene(name)
    data = scene.build(scenes.resolve(scene, {**TINY, **changes}))
    sim, carry = integrate.setup(data.config, data.pos, data.mass, u=data.u, T=data.T)
    return data, carry.state


def test_conduction_start_is_the_step_within_density_noise():
    data, s = _setup("conduction")
    rho, T, x = (np.asarray(a) for a in (s.rho, s.T, s.pos[:, 0]))
    np.testing.assert_allclose(np.asarray(s.mass), 1.5 / 400, rtol=0, atol=1e-15)
    T_init = step_temperature(x, 1.0, 0.8, 1.0)
    # u from the nominal rho0: T_i - T_init(x_i) = a (rho_i - rho0) / k exactly
    np.testing.assert_allclose(T - T_init, 2.0 * (rho - 1.5), atol=1e-12)
    offset = T - T_init
    # the SPH density of a 2D glass is ~1 % high (docs/equations.md §8: the paper sees the same
    # bias); around that offset the step is sharp to the glass noise
    assert 0.0 < np.mean(offset) < 0.05
    assert np.std(offset) < 0.002 and np.max(np.abs(offset - np.mean(offset))) < 0.01
    left, right = x < 0.5, x >= 0.5
    assert abs(np.mean(T[left]) - 0.8 - np.mean(offset)) < 1e-3
    assert abs(np.mean(T[right]) - 1.0 - np.mean(offset)) < 1e-3
    assert data.config.fixed_particles and data.T is None


def test_spinodal_start_is_exactly_at_T0_with_equal_masses():
    data, s = _setup("spinodal", T0=0.75)
    np.testing.assert_allclose(np.asarray(s.T), 0.75, rtol=0, atol=1e-12)
    assert abs(float(np.mean(np.asarray(s.T))) - 0.75) < 1e-13
    np.testing.assert_allclose(np.asarray(s.mass), 0.5 / 400, rtol=0, atol=1e-16)
    assert abs(np.mean(np.asarray(s.rho)) - 0.5) < 0.01
    assert data.u is None and data.T == 0.75 and data.config.thermostat


def test_particle_mass_is_rho0_volume_over_n():
    m = registry.particle_mass(0.5, 2.0, 3, 1000)
    assert m.shape == (1000,) and m[0] == 0.5 * 8.0 / 1000
