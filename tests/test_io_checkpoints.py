"""Checkpoints: bitwise round trip of nested pytrees, structure checks, damaged files."""

from typing import NamedTuple

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.io import Checkpoint, CheckpointError, load_checkpoint, save_checkpoint


class Inner(NamedTuple):
    u: jax.Array
    count: jax.Array


class State(NamedTuple):
    pos: jax.Array
    vel: jax.Array
    inner: Inner
    flags: jax.Array
    table: np.ndarray


CAPACITY = {"neighbours": 4096, "per_particle": 64}
CONFIG = {"scene": "spinodal", "dim": 2, "kappa": 0.1, "dtype": "float64", "box": [1.0, 1.0]}


def _state(rng, n=8):
    """A nested state with float32, float64, int and bool leaves (values with full mantissas)."""
    return State(
        pos=jnp.asarray(rng.random((n, 2))),
        vel=jnp.asarray(rng.standard_normal((n, 2)).astype(np.float32)),
        inner=Inner(
            u=jnp.asarray(rng.random(n) * 1e-300),
            count=jnp.asarray(rng.integers(-(2**40), 2**40, n), dtype=jnp.int64),
        ),
        flags=jnp.asarray(rng.random(n) > 0.5),
        table=rng.integers(0, 255, (3, 4)).astype(np.uint8),
    )


def _save(path, state, key, **kwargs):
    """Save ``state`` with fixed step, capacity and config."""
    return save_checkpoint(
        path, state=state, step=1234, key=key, capacity=CAPACITY, config=CONFIG, **kwargs
    )


def _assert_bitwise_equal(a, b):
    """Same structure, dtypes, shapes and bytes."""
    assert jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape
        assert x.tobytes() == y.tobytes()


def test_bitwise_round_trip(tmp_path, rng):
    state = _state(rng)
    key = jax.random.PRNGKey(42)
    extra = {"snapshot_index": 7, "t_next_output": np.float64(0.25)}
    _save(tmp_path / "ckpt.h5", state, key, extra=extra)
    loaded = load_checkpoint(tmp_path / "ckpt.h5", _state(np.random.default_rng(0)))
    assert isinstance(loaded, Checkpoint)
    restored, step, key2, capacity, config, extra2 = loaded
    _assert_bitwise_equal(restored, state)
    assert isinstance(restored.pos, jax.Array) and isinstance(restored.table, np.ndarray)
    assert restored.vel.dtype == jnp.float32 and restored.pos.dtype == jnp.float64
    assert step == 1234 and capacity == CAPACITY and config == CONFIG
    assert extra2 == {"snapshot_index": 7, "t_next_output": 0.25}
    assert key2.dtype == jnp.uint32 and np.array_equal(key2, key)
    np.testing.assert_array_equal(jax.random.uniform(key2, (3,)), jax.random.uniform(key, (3,)))


def test_typed_key_and_eval_shape_template(tmp_path, rng):
    state = _state(rng)
    key = jax.random.key(3)
    _save(tmp_path / "ckpt.h5", state, key)
    like = jax.eval_shape(lambda: state)  # shapes and dtypes only, as at a restart
    restored, _, key2, *_ = load_checkpoint(tmp_path / "ckpt.h5", like)
    _assert_bitwise_equal(restored, state)
    assert jax.dtypes.issubdtype(key2.dtype, jax.dtypes.prng_key)
    np.testing.assert_array_equal(jax.random.key_data(key2), jax.random.key_data(key))


def test_treedef_mismatch_refused(tmp_path, rng):
    state = _state(rng)
    path = _save(tmp_path / "ckpt.h5", state, jax.random.PRNGKey(0))
    with pytest.raises(CheckpointError, match="structure differs") as info:
        load_checkpoint(path, state._replace(inner=(state.inner.u, state.inner.count)))
    assert "\n" not in str(info.value)
    with pytest.raises(CheckpointError, match="structure differs"):
        load_checkpoint(path, {"pos": state.pos})


def test_dtype_mismatch_refused(tmp_path, rng):
    state = _state(rng)
    path = _save(tmp_path / "ckpt.h5", state, jax.random.PRNGKey(0))
    with pytest.raises(CheckpointError, match=r"\.pos is float64 in the file but float32"):
        load_checkpoint(path, state._replace(pos=state.pos.astype(jnp.float32)))


def test_truncated_file_refused(tmp_path, rng):
    path = _save(tmp_path / "ckpt.h5", _state(rng, n=500), jax.random.PRNGKey(0))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="ckpt.h5") as info:
        load_checkpoint(path, _state(rng))
    assert "\n" not in str(info.value)


def test_foreign_missing_and_non_hdf5_refused(tmp_path, rng):
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("state", data=np.zeros(3))
    with pytest.raises(CheckpointError, match="not a jaxsph checkpoint"):
        load_checkpoint(foreign, _state(rng))
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "absent.h5", _state(rng))
    text = tmp_path / "text.h5"
    text.write_text("hello")
    with pytest.raises(CheckpointError, match="not an HDF5 file"):
        load_checkpoint(text, _state(rng))
    assert issubclass(CheckpointError, ValueError)


def test_failed_save_leaves_previous_checkpoint(tmp_path, rng):
    state = _state(rng)
    path = _save(tmp_path / "ckpt.h5", state, jax.random.PRNGKey(0))
    with pytest.raises(TypeError, match="config"):
        save_checkpoint(
            path, state=state, step=1, key=jax.random.PRNGKey(1), capacity={}, config={"f": len}
        )
    assert load_checkpoint(path, state).step == 1234
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt.h5"]
