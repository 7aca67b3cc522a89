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


@pytest.fixture(scope="module", autouse=True)
def _fresh_compilations():
    """Compiled programs are dropped after every test module (``jax.clear_caches``): each
    executable keeps memory mappings alive, and a full run that kept thousands of them
    segfaulted inside XLA's compiler after about 150 tests, reproducibly."""
    yield
    jax.clear_caches()


@pytest.fixture(scope="session", autouse=True)
def _caches(request):
    """Glasses are cached across test sessions in pytest's cache. JAX's persistent
    compilation cache is off: full runs that kept every executable segfaulted inside jaxlib
    (compiling or writing the cache) once the process neared the kernel's limit of memory
    mappings (see ``_fresh_compilations``); compiled programs stay cached in memory within a
    test module."""
    jax.config.update("jax_enable_compilation_cache", False)
    old = os.environ.get("JAXSPH_CACHE_DIR")
    os.environ["JAXSPH_CACHE_DIR"] = str(request.config.cache.mkdir("jaxsph-glass"))
    yield
    if old is None:
        os.environ.pop("JAXSPH_CACHE_DIR")
    else:
        os.environ["JAXSPH_CACHE_DIR"] = old
