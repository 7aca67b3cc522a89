"""Test configuration: every test runs in float64 on the CPU."""

import os

# Most of the suite's time is XLA compiling small programs that then run for milliseconds, so
# LLVM's optimisation passes are skipped (set before JAX loads; a flag already given wins).
# The arithmetic is IEEE either way (no fast-math at any level): the tests' tolerances hold,
# and two runs compared bitwise are compiled alike. Measured on test_gradients.py and
# test_cohesion.py on 2 cores, cold cache: 163 s at the default level, 120 s without.
_FLAG = "--xla_backend_optimization_level"
_USER_XLA_FLAGS = os.environ.get("XLA_FLAGS")
if _FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_FLAG}=0".strip()

import jax  # noqa: E402 (after XLA_FLAGS)
import numpy as np  # noqa: E402
import pytest  # noqa: E402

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


@pytest.fixture(autouse=True)
def _user_flags_in_user_runs(request, monkeypatch):
    """The notebooks and the README's examples (marked ``notebooks``) run as a user runs
    them: in processes of their own, at XLA's default optimisation level."""
    if request.node.get_closest_marker("notebooks"):
        if _USER_XLA_FLAGS is None:
            monkeypatch.delenv("XLA_FLAGS", raising=False)
        else:
            monkeypatch.setenv("XLA_FLAGS", _USER_XLA_FLAGS)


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
