"""Scenes as data: defaults per dimension, presets, overrides, masses and the initial fields."""

import numpy as np
import pytest

import jaxsph
from jaxsph import presets, scenes
from jaxsph.config import ConfigError
from jaxsph.scenes import registry
from jaxsph.scenes.conduction import step_temperature
from jaxsph.scenes.spinodal import PAPER_T0S, SWEEP_T0S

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


#: Every scene's default (no keys given): (dim, N, n_ngb, t_end, dt_max, members).
LAPTOP_DEFAULTS = {
    "default": (2, 2000, 30.0, 3.0, 2e-3, 1),
    "spinodal": (2, 2000, 30.0, 5.0, 2e-3, 1),
    "quench-sweep": (2, 2000, 30.0, 1.5, 2e-3, 4),
    "seed-sweep": (2, 2000, 30.0, 1.5, 2e-3, 4),
    "nucleation": (2, 2000, 30.0, 5.0, 2e-3, 1),
    "conduction": (2, 4096, 40.0, 5.0, 1e-3, 1),
    "conduction-dynamic": (2, 4096, 40.0, 5.0, 1e-3, 1),
    "slab": (2, 3000, 30.0, 4.0, 2e-3, 1),
    "droplet": (2, 2000, 30.0, 2.0, 2e-3, 1),
    "coalescence": (2, 2000, 30.0, 2.0, 2e-3, 1),
    "collision": (2, 2000, 30.0, 0.3, 1e-3, 1),
}

#: Bound on members x N x n_ngb x t_end / dt_max, the pair-steps a default needs at dt_max (the
#: Eq. 13 criteria only shorten the step). The `default` scene's 9e7 takes about 3 min on two
#: CPU cores; the largest default, conduction-dynamic's 8.2e8, took 16 steps/s there under
#: load (its Courant step, 7.4e-4, sets 6800 steps: about 7 min). The paper's configuration is
#: 5e12 per run.
LAPTOP_PAIR_STEPS = 1e9


def _sizes(params, scene):
    members = len(scene.members(params)) if scene.members is not None else 1
    return (params["dim"], params["n"], params["n_ngb"], params["t_end"], params["dt_max"], members)


def test_every_default_runs_on_a_laptop():
    assert set(LAPTOP_DEFAULTS) == set(scenes.scene_names())
    for name in scenes.scene_names():
        scene = scenes.get_scene(name)
        p = scenes.resolve(scene)
        assert _sizes(p, scene) == LAPTOP_DEFAULTS[name], name
        dim, n, n_ngb, t_end, dt_max, members = LAPTOP_DEFAULTS[name]
        assert members * n * n_ngb * t_end / dt_max <= LAPTOP_PAIR_STEPS, name
        assert p["dtype"] == "float64", name


def test_3d_defaults_are_small_3d_runs():
    for name in ("default", "spinodal", "quench-sweep", "seed-sweep", "nucleation"):
        p = scenes.resolve(scenes.get_scene(name), {"dim": "3"})
        assert (p["dim"], p["n"], p["n_ngb"], p["dt_max"]) == (3, 8000, 60.0, 2e-3), name
    for name in ("conduction", "conduction-dynamic"):
        p = scenes.resolve(scenes.get_scene(name), {"dim": 3})
        assert (p["dim"], p["n"], p["n_ngb"], p["dt_max"]) == (3, 8000, 60.0, 1e-3), name
    p2 = scenes.resolve(scenes.get_scene("spinodal"))
    assert (p2["rho0"], p2["T0"], p2["kappa"], p2["alpha"], p2["thermostat"]) == (
        0.5,
        0.8,
        0.01,
        1.0,
        True,
    )
    c = scenes.resolve(scenes.get_scene("conduction"))
    assert (c["rho0"], c["T0"], c["T_left"], c["T_right"]) == (1.5, 0.9, 0.8, 1.0)
    assert c["fixed_particles"] and not c["thermostat"]
    assert not scenes.resolve(scenes.get_scene("conduction-dynamic"))["fixed_particles"]
    assert scenes.resolve(scenes.get_scene("nucleation"))["T0"] == 1.1


def test_paper_preset_is_the_papers_configuration():
    p = jaxsph.scene_parameters("spinodal", preset="paper")
    assert (p["dim"], p["n"], p["n_ngb"], p["dtype"], p["compact_skin"]) == (
        3,
        100_000,
        250.0,
        "float32",
        None,
    )
    assert (p["dt_max"], p["t_end"], p["rho0"], p["T0"], p["kappa"], p["alpha"]) == (
        1e-4,
        20.0,
        0.5,
        0.8,
        0.01,
        1.0,
    )
    assert p == scenes.resolve(scenes.get_scene("default"), preset="paper")
    assert scenes.resolve(scenes.get_scene("nucleation"), preset="paper")["t_end"] == 50.0
    sweep = scenes.get_scene("quench-sweep")
    q = scenes.resolve(sweep, preset="paper")
    assert [m["T0"] for _, m in sweep.members(q)] == list(PAPER_T0S) and not q["batched"]
    assert (q["dim"], q["n"], q["n_ngb"], q["dtype"]) == (3, 100_000, 250.0, "float32")
    seeds = scenes.resolve(scenes.get_scene("seed-sweep"), preset="paper")
    assert seeds["seeds"] == (0, 1, 2, 3) and not seeds["batched"] and seeds["n"] == 100_000
    for name in ("conduction", "conduction-dynamic"):
        c = scenes.resolve(scenes.get_scene(name), preset="paper")
        assert (c["dim"], c["n"], c["n_ngb"], c["dt_max"], c["dtype"], c["compact_skin"]) == (
            3,
            10_000,
            250.0,
            1e-4,
            "float32",
            None,
        )
    # the keys one sets still win over the preset's, and the preset's dim picks the defaults
    mine = scenes.resolve(scenes.get_scene("spinodal"), {"n": "50000", "T0": 0.7}, "paper")
    assert (mine["dim"], mine["n"], mine["n_ngb"], mine["T0"]) == (3, 50_000, 250.0, 0.7)
    assert presets.PRESETS["paper"]["spinodal"] == presets.PAPER_SPINODAL


@pytest.mark.parametrize(
    "scene, preset, words",
    [
        ("spinodal", "papr", ["unknown preset 'papr'", "allowed paper", "did you mean paper?"]),
        ("slab", "paper", ["unknown preset 'paper' for scene slab", "allowed none", "spinodal"]),
        ("droplet", "nosuch", ["unknown preset 'nosuch'", "allowed none"]),
    ],
)
def test_unknown_preset_is_refused_in_one_line(scene, preset, words):
    with pytest.raises(ConfigError) as err:
        scenes.resolve(scenes.get_scene(scene), preset=preset)
    message = str(err.value)
    assert "\n" not in message
    for word in words:
        assert word in message, message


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


def test_quench_sweep_members_default_to_four_of_the_papers_T0s():
    scene = scenes.get_scene("quench-sweep")
    members = scene.members(scenes.resolve(scene, {"dim": 2}))
    assert [p["T0"] for _, p in members] == [0.6, 0.7, 0.8, 0.9] == list(SWEEP_T0S)
    assert set(SWEEP_T0S) <= set(PAPER_T0S)
    assert members[2][0] == "T0_0.80" and members[0][0] == "T0_0.60"
    paper = scene.members(scenes.resolve(scene, preset="paper"))
    assert [m for m, _ in paper][2:4] == ["T0_0.75", "T0_0.80"]
    two = scene.members(scenes.resolve(scene, {"dim": 2, "T0s": "0.8, 1.05"}))
    assert [(m, p["T0"]) for m, p in two] == [("T0_0.80", 0.8), ("T0_1.05", 1.05)]
    with pytest.raises(ConfigError, match="T0s"):
        scene.members(scenes.resolve(scene, {"dim": 2, "T0s": "0.8,0.8"}))


def _setup(name, **changes):
    scene = scenes.get_scene(name)
    data = scene.build(scenes.resolve(scene, {**TINY, **changes}))
    sim, carry = jaxsph.setup(data.config, data.pos, data.mass, u=data.u, T=data.T)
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
    cfg = data.config
    assert (cfg.k_B, cfg.a) == (1.0, 2.0)  # the paper's units (Eq. 11)
    rho, u = np.asarray(s.rho), np.asarray(s.u)
    # u_i = k_B T0 - a rho_i with each particle's own SPH density (paper Eq. 12), written out
    # here: with the nominal rho0 = 0.5 instead, u would be off by a (rho_i - 0.5), ~1e-2
    # (the SPH densities are 0.5 + 5e-3 on average).
    # float64 values of order 1: rounding of a few 1e-16, so 1e-12
    np.testing.assert_allclose(u, 1.0 * 0.75 - 2.0 * rho, rtol=0, atol=1e-12)
    assert np.ptp(u) > 1e-3  # the densities differ (measured 8.7e-3): a constant u fails above
    # and the state's T is (u + a rho) / k_B, also written out
    np.testing.assert_allclose(np.asarray(s.T), (u + 2.0 * rho) / 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s.T), 0.75, rtol=0, atol=1e-12)
    assert abs(float(np.mean(np.asarray(s.T))) - 0.75) < 1e-13
    np.testing.assert_allclose(np.asarray(s.mass), 0.5 / 400, rtol=0, atol=1e-16)
    assert abs(np.mean(np.asarray(s.rho)) - 0.5) < 0.01
    assert data.u is None and data.T == 0.75 and data.config.thermostat


def test_particle_mass_is_rho0_volume_over_n():
    m = registry.particle_mass(0.5, 2.0, 3, 1000)
    assert m.shape == (1000,) and m[0] == 0.5 * 8.0 / 1000


def test_lattice_noise_is_bounded_whatever_the_size():
    """The coexistence starts' displacements (scenes.lattice.displace) have the stated standard
    deviation, jitter spacings (to 1 % over 2e6 draws: the standard error is 0.05 %), and never
    exceed sqrt(3) jitter spacings, so the closest pair of a 1000 x 1000 lattice is as far
    apart as the worst case of any size allows: at least (1 - 2 sqrt(3) jitter) spacings
    (0.65 at jitter 0.1). Gaussian noise of the same size put pairs within 0.2 spacings."""
    from scipy.spatial import cKDTree

    from jaxsph.scenes.lattice import displace, lattice

    rng = np.random.default_rng(0)
    d = displace(np.zeros((1_000_000, 2)), 0.1, 2.0, rng)
    assert np.std(d) == pytest.approx(0.2, rel=1e-2)
    assert np.abs(d).max() <= np.sqrt(3.0) * 0.2
    n_side = 1000
    pos = np.mod(displace(lattice(n_side, 2), 0.1, 1.0 / n_side, rng), 1.0)
    closest = cKDTree(pos, boxsize=1.0).query(pos, k=2)[0][:, 1].min() * n_side
    assert 1.0 - 2.0 * np.sqrt(3.0) * 0.1 <= closest < 0.8
