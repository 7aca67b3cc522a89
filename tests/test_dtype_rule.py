"""One dtype rule for every entry point (set-up, ensembles, scenes, run directories, memory)."""

import jax
import numpy as np
import pytest

from jaxsph import Config, ConfigError, ensemble_params, setup, setup_scene
from jaxsph.config import run_dtype
from jaxsph.scenes.lattice import lattice


def test_default_follows_x64_and_names_and_types_agree():
    # the suite runs with x64 on (conftest), so the default is float64
    assert run_dtype() == np.float64
    for given in ("float32", np.float32, jax.numpy.float32, np.dtype("float32")):
        assert run_dtype(given) == np.float32
    assert run_dtype("float64").itemsize == 8 and run_dtype("float32").itemsize == 4


@pytest.mark.parametrize("bad", ["int32", "float16", "double precision", 3])
def test_a_dtype_that_is_not_a_run_dtype_is_refused_in_one_line(bad):
    with pytest.raises(ConfigError, match="allowed float32 or float64") as err:
        run_dtype(bad)
    assert "\n" not in str(err.value)


def test_float64_without_x64_is_refused_everywhere_instead_of_silently_float32():
    cfg = Config(dim=2, n_ngb=20)
    pos = lattice(8, 2)
    jax.config.update("jax_enable_x64", False)
    try:
        assert run_dtype() == np.float32
        calls = (
            lambda: run_dtype("float64"),
            lambda: setup(cfg, pos, 0.5 / len(pos), T=1.0, dtype="float64"),
            lambda: ensemble_params(cfg, 2, dtype=np.float64),
            lambda: setup_scene("spinodal", dim=2, n=64, n_ngb=20),
        )
        for call in calls:
            with pytest.raises(ConfigError, match="jax_enable_x64") as err:
                call()
            assert "\n" not in str(err.value)
    finally:
        jax.config.update("jax_enable_x64", True)
