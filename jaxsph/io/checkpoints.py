"""Restart checkpoints: the full state pytree, step, PRNG key, neighbour capacity and config.

One HDF5 file, written atomically. The state's leaves are stored bitwise (exact dtype and shape)
as datasets ``/state/leaf_00000, …`` and restored into the structure of a template state, whose
tree structure must match the one saved (``str(treedef)``, memory addresses ignored).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any, NamedTuple

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.io.atomic import atomic_path

FORMAT_NAME = "jaxsph-checkpoint"
FORMAT_VERSION = 1

_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+|0x[0-9a-fA-F]+")


class CheckpointError(ValueError):
    """A checkpoint is missing, truncated, foreign, or does not fit the given state structure."""


class Checkpoint(NamedTuple):
    """``load_checkpoint``'s result; unpacks as ``state, step, key, capacity, config, extra``."""

    state: Any
    step: int
    key: jax.Array
    capacity: dict
    config: dict
    extra: dict


# ---------------------------------------------------------------------------------------------
# Encoding helpers


def _treedef_string(treedef) -> str:
    """``str(treedef)`` without memory addresses, which differ between processes."""
    return _ADDRESS.sub("", str(treedef))


def _is_prng_key(x) -> bool:
    """True for a typed JAX key array (``jax.random.key``), not for a raw uint32 key."""
    return hasattr(x, "dtype") and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _encode_array(x) -> tuple[np.ndarray, dict[str, str]]:
    """An array as numpy data plus attributes needed to restore it exactly."""
    if _is_prng_key(x):
        return np.asarray(jax.random.key_data(x)), {"prng_impl": str(jax.random.key_impl(x))}
    data = np.asarray(x)
    if data.dtype.kind not in "biufc":
        raise TypeError(f"cannot checkpoint an array of dtype {data.dtype}")
    return data, {}


def _decode_array(dataset: h5py.Dataset):
    """Inverse of ``_encode_array``: numpy data, or a typed key when one was stored."""
    data = dataset[()]
    impl = dataset.attrs.get("prng_impl")
    if impl is not None:
        return jax.random.wrap_key_data(data, impl=str(impl))
    return data


def _write_array(group: h5py.Group, name: str, x) -> None:
    """Store ``x`` as dataset ``name`` with its restore attributes."""
    data, attrs = _encode_array(x)
    dataset = group.create_dataset(name, data=data)
    dataset.attrs.update(attrs)


def _json_default(value):
    """JSON for numpy / JAX scalars and arrays (arrays become lists)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray | jax.Array):
        return np.asarray(value).tolist()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _to_json(name: str, value: dict) -> str:
    """``value`` as JSON text, with the field named in the error when it cannot be encoded."""
    try:
        return json.dumps(value, default=_json_default, sort_keys=True)
    except (TypeError, ValueError) as err:
        raise TypeError(f"checkpoint {name} must be JSON serialisable: {err}") from err


# ---------------------------------------------------------------------------------------------
# Save


def save_checkpoint(
    path: str | os.PathLike,
    *,
    state,
    step: int,
    key,
    capacity: dict,
    config: dict,
    extra: dict | None = None,
) -> Path:
    """Write a restart checkpoint atomically.

    **Arguments:**
    - `state`: any JAX pytree of arrays (NamedTuples, registered dataclasses, …); leaves are stored
      bitwise, typed PRNG keys included.
    - `step`: the step number the state belongs to.
    - `key`: the PRNG key, raw uint32 (`jax.random.PRNGKey`) or typed (`jax.random.key`).
    - `capacity`, `config`, `extra`: JSON-serialisable dicts (numpy scalars and arrays allowed;
      arrays come back as lists, tuples as lists).

    **Returns:** the path written.
    """
    leaves_with_paths, treedef = jax.tree_util.tree_flatten_with_path(state)
    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT_NAME
            f.attrs["format_version"] = np.int64(FORMAT_VERSION)
            f.attrs["treedef"] = _treedef_string(treedef)
            f.attrs["num_leaves"] = np.int64(len(leaves_with_paths))
            f.attrs["step"] = np.int64(int(step))
            f.attrs["capacity"] = _to_json("capacity", capacity)
            f.attrs["config"] = _to_json("config", config)
            f.attrs["extra"] = _to_json("extra", extra or {})
            _write_array(f, "key", key)
            group = f.create_group("state")
            for i, (leaf_path, leaf) in enumerate(leaves_with_paths):
                name = f"leaf_{i:05d}"
                _write_array(group, name, leaf)
                group[name].attrs["path"] = jax.tree_util.keystr(leaf_path)
    return path


# ---------------------------------------------------------------------------------------------
# Load


def _first_difference(a: str, b: str, width: int = 40) -> str:
    """A short excerpt of ``a`` and ``b`` around their first differing character."""
    i = next((k for k, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), min(len(a), len(b)))
    lo = max(0, i - width // 2)
    return f"file has ...{a[lo : i + width]!r}..., like_state has ...{b[lo : i + width]!r}..."


def _restore_leaf(stored, like, name: str, path: Path):
    """``stored`` converted to the kind of ``like`` (numpy, Python scalar or JAX array)."""
    like_dtype = like.dtype if hasattr(like, "dtype") else np.asarray(like).dtype
    if stored.dtype != like_dtype:
        raise CheckpointError(
            f"{path}: state leaf {name} is {stored.dtype} in the file but {like_dtype} in "
            "like_state; restart with the same dtype setting (jax_enable_x64) that wrote it"
        )
    if _is_prng_key(stored):
        return stored
    if isinstance(like, bool | int | float | complex):
        return stored.item()
    if isinstance(like, np.ndarray | np.generic):
        return stored if isinstance(like, np.ndarray) else stored[()]
    return jnp.asarray(stored)


def _check_format(f: h5py.File, path: Path) -> None:
    """Refuse HDF5 files that are not jaxsph checkpoints."""
    fmt = f.attrs.get("format")
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if fmt != FORMAT_NAME or "state" not in f or "key" not in f:
        raise CheckpointError(
            f"{path}: not a jaxsph checkpoint (no '{FORMAT_NAME}' format mark); "
            "pass a file written by jaxsph.io.save_checkpoint"
        )
    version = int(f.attrs.get("format_version", -1))
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {version}, this jaxsph reads {FORMAT_VERSION}; "
            "restart with the jaxsph version that wrote it"
        )


def _read_state(f: h5py.File, like_state, path: Path):
    """The stored leaves unflattened into ``like_state``'s structure."""
    like_leaves_with_paths, treedef = jax.tree_util.tree_flatten_with_path(like_state)
    stored_def = str(f.attrs["treedef"])
    expected = _treedef_string(treedef)
    if stored_def != expected:
        where = _first_difference(stored_def, expected)
        raise CheckpointError(
            f"{path}: state structure differs from like_state ({where}); "
            "restart with the scene and config that wrote the checkpoint"
        )
    group = f["state"]
    leaves = []
    for i, (leaf_path, like) in enumerate(like_leaves_with_paths):
        name = jax.tree_util.keystr(leaf_path) or f"leaf_{i:05d}"
        leaves.append(_restore_leaf(_decode_array(group[f"leaf_{i:05d}"]), like, name, path))
    return jax.tree_util.tree_unflatten(treedef, leaves)


def _read_checkpoint(f: h5py.File, like_state, path: Path) -> Checkpoint:
    """Read a file whose format mark has been checked."""
    key = _decode_array(f["key"])
    return Checkpoint(
        state=_read_state(f, like_state, path),
        step=int(f.attrs["step"]),
        key=key if _is_prng_key(key) else jnp.asarray(key),
        capacity=json.loads(f.attrs["capacity"]),
        config=json.loads(f.attrs["config"]),
        extra=json.loads(f.attrs["extra"]),
    )


def load_checkpoint(path: str | os.PathLike, like_state) -> Checkpoint:
    """Load a checkpoint into the structure of ``like_state``.

    **Arguments:**
    - `path`: a file written by `save_checkpoint`.
    - `like_state`: a state of the same tree structure (e.g. the scene's initial state or
      `jax.eval_shape` of it); leaf dtypes must match. JAX-array leaves come back as JAX arrays,
      numpy leaves as numpy, Python scalars as Python scalars. Shapes are those stored.

    **Returns:** `Checkpoint(state, step, key, capacity, config, extra)`, which unpacks as a tuple.

    Raises `CheckpointError` (a `ValueError`) with a one-line message for a missing, truncated or
    foreign file, or a structure / dtype mismatch.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file; check the output directory")
    if not h5py.is_hdf5(path):
        raise CheckpointError(f"{path}: not an HDF5 file; pass a checkpoint written by jaxsph")
    try:
        with h5py.File(path, "r") as f:
            _check_format(f, path)
            return _read_checkpoint(f, like_state, path)
    except CheckpointError:
        raise
    except (OSError, KeyError, ValueError, json.JSONDecodeError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise CheckpointError(
            f"{path}: unreadable checkpoint, probably truncated or corrupt ({reason}); "
            "restart from an earlier checkpoint"
        ) from err
