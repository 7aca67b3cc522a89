"""Test configuration: every test runs in float64 on the CPU."""

import os

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platforms", "cpu")


@pytest.hookimpl(trylast=True)
def pytest_configure(config):
    """Compiled XLA programs are cached on disk, in pytest's cache (or in
    ``$JAX_COMPILATION_CACHE_DIR`` where it is set, so that CI's notebook step reuses the
    suite's programs). Most of the suite's time is XLA compiling the same few engines for
    systems of the same shapes: with the cache each is compiled once per run, not once per
    test. Set here, before collection compiles anything, because JAX reads the setting at its
    first compile. Compiled programs in memory are still dropped after every module
    (``_fresh_compilations``), which keeps the process below the kernel's limit of memory
    mappings."""
    if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        jax.config.update("jax_compilation_cache_dir", str(config.cache.mkdir("xla")))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)


@pytest.fixture
def rng():
    """A seeded numpy generator, so every test is reproducible."""
    return np.random.default_rng(12345)


@pytest.fixture(scope="module", autouse=True)
def _fresh_compilations():
    """Compiled programs are dropped after every test module (``jax.clear_caches``): each
    executable keeps memory mappings alive, and a full run that kept thousands of them
    segfaulted inside XLA's compiler after about 150 tests, reproducibly."""
    yield
    jax.clear_caches()


@pytest.fixture(scope="session", autouse=True)
def _caches(request):
    """Glasses are cached across test sessions in pytest's cache."""
    old = os.environ.get("JAXSPH_CACHE_DIR")
    os.environ["JAXSPH_CACHE_DIR"] = str(request.config.cache.mkdir("jaxsph-glass"))
    yield
    if old is None:
        os.environ.pop("JAXSPH_CACHE_DIR")
    else:
        os.environ["JAXSPH_CACHE_DIR"] = old
