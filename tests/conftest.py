"""Test configuration: every test runs in float64 on the CPU."""

import os

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platforms", "cpu")


@pytest.fixture
def rng():
    """A seeded numpy generator, so every test is reproducible."""
    return np.random.default_rng(12345)


@pytest.fixture(scope="session", autouse=True)
def _caches(request):
    """Glasses and compiled XLA programs are cached across test sessions in pytest's cache."""
    if jax.config.jax_compilation_cache_dir is None:
        jax.config.update("jax_compilation_cache_dir", str(request.config.cache.mkdir("xla")))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    old = os.environ.get("JAXSPH_CACHE_DIR")
    os.environ["JAXSPH_CACHE_DIR"] = str(request.config.cache.mkdir("jaxsph-glass"))
    yield
    if old is None:
        os.environ.pop("JAXSPH_CACHE_DIR")
    else:
        os.environ["JAXSPH_CACHE_DIR"] = old
