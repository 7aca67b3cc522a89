"""Gadget-style HDF5 snapshots, one file per output (layout in docs/conventions.md).

Files are readable without conversion by yt (Gadget-HDF5 frontend), pynbody and SPLASH: a
``/Header`` without cosmology, ``/Units`` all 1.0 (reduced units), one gas particle type
``/PartType0`` and a ``/Parameters`` group holding every run parameter as an attribute.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from jaxsph.io.atomic import atomic_path

SNAPSHOT_PATTERN = re.compile(r"snapshot_(\d{4,})\.hdf5")

UNIT_NAMES = ("UnitLength_in_cm", "UnitMass_in_g", "UnitVelocity_in_cm_per_s", "UnitTime_in_s")

# Snapshot field -> /PartType0 dataset, for the fields with one value per particle.
SCALAR_FIELDS = {
    "ids": "ParticleIDs",
    "mass": "Masses",
    "u": "InternalEnergy",
    "rho": "Density",
    "h": "SmoothingLength",
    "T": "Temperature",
    "P": "Pressure",
}
VECTOR_FIELDS = {"pos": "Coordinates", "vel": "Velocities"}
# Optional per-particle fields: written when given, None when a file lacks them.
OPTIONAL_FIELDS = {"rho_coh": "CohesiveDensity"}

HEADER_ATTRS = (
    "NumPart_ThisFile",
    "NumPart_Total",
    "NumPart_Total_HighWord",
    "MassTable",
    "Time",
    "Redshift",
    "BoxSize",
    "NumFilesPerSnapshot",
    "Flag_DoublePrecision",
    "Dimension",
)

_FIX_WRITE = "write it with jaxsph.io.write_snapshot"


class SnapshotError(ValueError):
    """A snapshot file is missing, truncated, or not a jaxsph Gadget-style snapshot."""


@dataclasses.dataclass(frozen=True, eq=False)
class Snapshot:
    """One snapshot read back from disk; arrays are numpy, ``pos`` and ``vel`` are [N, dim]."""

    pos: np.ndarray
    vel: np.ndarray
    ids: np.ndarray
    mass: np.ndarray
    u: np.ndarray
    rho: np.ndarray
    h: np.ndarray
    T: np.ndarray
    P: np.ndarray
    time: float
    box: float
    dim: int
    parameters: dict[str, Any]
    rho_coh: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.ids.shape[0])


# ---------------------------------------------------------------------------------------------
# Paths


def snapshot_path(outdir: str | os.PathLike, index: int) -> Path:
    """``OUTDIR/snapshot_0000.hdf5`` for ``index`` 0, and so on (at least four digits)."""
    index = int(index)
    if index < 0:
        raise ValueError(f"snapshot index must be >= 0, got {index}")
    return Path(outdir) / f"snapshot_{index:04d}.hdf5"


def list_snapshots(outdir: str | os.PathLike) -> list[Path]:
    """Snapshot files in ``outdir``, sorted by index; empty if the directory does not exist."""
    outdir = Path(outdir)
    if not outdir.is_dir():
        return []
    found = []
    for entry in outdir.iterdir():
        match = SNAPSHOT_PATTERN.fullmatch(entry.name)
        if match and entry.is_file():
            found.append((int(match.group(1)), entry))
    return [path for _, path in sorted(found)]


# ---------------------------------------------------------------------------------------------
# Writing


def _per_particle(name: str, value, n: int, dtype) -> np.ndarray:
    """``value`` as a length-``n`` array of ``dtype``; a scalar is broadcast to every particle."""
    arr = np.asarray(value)
    if arr.ndim == 0:
        arr = np.broadcast_to(arr, (n,))
    if arr.shape != (n,):
        raise ValueError(f"snapshot field {name!r} has shape {arr.shape}, expected ({n},)")
    return np.ascontiguousarray(arr, dtype=dtype)


def _padded_vectors(name: str, value, n: int, dim: int, dtype) -> np.ndarray:
    """[N, dim] (or [N] in 1D) vectors as an [N, 3] array with unused components zero."""
    arr = np.asarray(value)
    if dim == 1 and arr.ndim == 1:
        arr = arr[:, None]
    if arr.shape != (n, dim):
        raise ValueError(f"snapshot field {name!r} has shape {arr.shape}, expected ({n}, {dim})")
    out = np.zeros((n, 3), dtype=dtype)
    out[:, :dim] = arr
    return out


def _particle_ids(ids, n: int) -> np.ndarray:
    """Particle ids as uint64, refusing negative values rather than wrapping them."""
    arr = np.asarray(ids)
    if arr.shape != (n,):
        raise ValueError(f"snapshot field 'ids' has shape {arr.shape}, expected ({n},)")
    if not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"snapshot field 'ids' must be integers, got dtype {arr.dtype}")
    if arr.size and np.issubdtype(arr.dtype, np.signedinteger) and arr.min() < 0:
        raise ValueError("snapshot field 'ids' has negative values; ids must be >= 0")
    return arr.astype(np.uint64)


def _scalar_box(box) -> float:
    """The box side as a float; a per-axis box is accepted only if all sides are equal."""
    arr = np.asarray(box, dtype=np.float64)
    if arr.ndim > 1 or arr.size == 0 or not np.all(arr == arr.flat[0]):
        raise ValueError(f"BoxSize must be one scalar side length (cubic box), got {box!r}")
    return float(arr.flat[0])


def _flatten_parameters(parameters: Mapping, prefix: str = "") -> dict[str, Any]:
    """Nested mappings flattened to ``outer.inner`` keys."""
    flat = {}
    for key, value in parameters.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten_parameters(value, prefix=f"{name}."))
        else:
            flat[name] = value
    return flat


def _parameter_attr(name: str, value):
    """A parameter value as something h5py stores as an attribute (see ``write_snapshot``)."""
    if value is None:
        return "none"
    if isinstance(value, str | os.PathLike):
        return os.fspath(value)
    if isinstance(value, bool | np.bool_):
        return np.bool_(value)
    if isinstance(value, tuple | list) and value and all(isinstance(v, str) for v in value):
        return np.array(value, dtype=h5py.string_dtype())
    arr = np.asarray(value)
    if arr.dtype.kind not in "biufc":
        raise TypeError(
            f"parameter {name!r} = {value!r} cannot be stored in a snapshot; "
            "pass numbers, bools, strings, None, or sequences of them"
        )
    return arr if arr.ndim else arr[()]


def _write_header(f: h5py.File, n: int, time, box: float, dim: int, double: bool) -> None:
    """The ``/Header`` group: particle counts, time, box; no cosmology attributes."""
    counts = np.zeros(6, dtype=np.int64)
    counts[0] = n
    header = f.create_group("Header")
    header.attrs["NumPart_ThisFile"] = counts.astype(np.int32)
    header.attrs["NumPart_Total"] = counts.astype(np.uint32)
    header.attrs["NumPart_Total_HighWord"] = np.zeros(6, dtype=np.uint32)
    header.attrs["MassTable"] = np.zeros(6, dtype=np.float64)
    header.attrs["Time"] = np.float64(time)
    header.attrs["Redshift"] = np.float64(0.0)
    header.attrs["BoxSize"] = np.float64(box)
    header.attrs["NumFilesPerSnapshot"] = np.int32(1)
    header.attrs["Flag_DoublePrecision"] = np.int32(1 if double else 0)
    header.attrs["Dimension"] = np.int32(dim)


def _write_units(f: h5py.File) -> None:
    """The ``/Units`` group: reduced units, so every conversion factor is 1.0."""
    units = f.create_group("Units")
    for name in UNIT_NAMES:
        units.attrs[name] = np.float64(1.0)


def _write_parameters(f: h5py.File, parameters: Mapping, box: float) -> None:
    """The ``/Parameters`` group: one attribute per (flattened) run parameter.

    ``BoxSize`` is mirrored here from the header: pynbody reads it from ``/Parameters`` whenever
    that group is non-empty (the Gadget-4 layout).
    """
    flat = _flatten_parameters(parameters)
    if "BoxSize" in flat and _scalar_box(flat["BoxSize"]) != box:
        raise ValueError(f"parameter 'BoxSize' = {flat['BoxSize']!r} differs from box = {box!r}")
    group = f.create_group("Parameters")
    for name, value in flat.items():
        group.attrs[name] = _parameter_attr(name, value)
    group.attrs["BoxSize"] = np.float64(box)


def write_snapshot(
    path: str | os.PathLike,
    *,
    pos,
    vel,
    ids,
    mass,
    u,
    rho,
    h,
    T,
    P,
    time,
    box,
    dim: int,
    parameters: Mapping[str, Any],
    double: bool | None = None,
    rho_coh=None,
) -> Path:
    """Write one Gadget-style HDF5 snapshot, atomically.

    **Arguments:**
    - `path`: destination, usually `snapshot_path(outdir, index)`.
    - `pos`, `vel`: [N, dim] (or [N] in 1D); stored as [N, 3] with unused components zero.
    - `ids`: [N] non-negative integers, stored as uint64.
    - `mass`, `u`, `rho`, `h`, `T`, `P`: [N] or scalars (broadcast). `h` is the support radius.
    - `time`, `box`: simulated time and the (cubic) box side.
    - `dim`: 1, 2 or 3.
    - `parameters`: run parameters; nested mappings become `outer.inner` attributes, None is
      stored as the string "none", bools as numpy bools, sequences as arrays. `BoxSize` is
      added (a copy of the header's, for pynbody).
    - `double`: store floats as float64; by default, when `pos` is float64.
    - `rho_coh`: [N] the long-range density rho_bar of the cohesion option
      (``CohesiveDensity``), or None (not written).

    Inputs may be numpy or JAX arrays.

    **Returns:** the path written.
    """
    dim = int(dim)
    if dim not in (1, 2, 3):
        raise ValueError(f"dim must be 1, 2 or 3, got {dim}")
    pos_arr = np.asarray(pos)
    if double is None:
        double = pos_arr.dtype == np.float64
    dtype = np.float64 if double else np.float32
    n = pos_arr.shape[0] if pos_arr.ndim else 0
    box = _scalar_box(box)

    datasets = {
        "Coordinates": _padded_vectors("pos", pos_arr, n, dim, dtype),
        "Velocities": _padded_vectors("vel", vel, n, dim, dtype),
        "ParticleIDs": _particle_ids(ids, n),
    }
    fields = {"mass": mass, "u": u, "rho": rho, "h": h, "T": T, "P": P}
    for field, value in fields.items():
        datasets[SCALAR_FIELDS[field]] = _per_particle(field, value, n, dtype)
    if rho_coh is not None:
        datasets[OPTIONAL_FIELDS["rho_coh"]] = _per_particle("rho_coh", rho_coh, n, dtype)

    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            _write_header(f, n, time, box, dim, double)
            _write_units(f)
            gas = f.create_group("PartType0")
            for name, data in datasets.items():
                gas.create_dataset(name, data=data)
            _write_parameters(f, parameters, box)
    return path


# ---------------------------------------------------------------------------------------------
# Reading


def _python_value(value):
    """An attribute read back from /Parameters as a plain Python value where possible."""
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str):
        return None if value == "none" else value
    if isinstance(value, np.generic):
        return value.item()
    return value


def _check_layout(f: h5py.File) -> str | None:
    """What is missing from a jaxsph snapshot layout, or None when complete."""
    for group in ("Header", "PartType0"):
        if not isinstance(f.get(group), h5py.Group):
            return f"no /{group} group"
    missing = [a for a in HEADER_ATTRS if a not in f["Header"].attrs]
    if missing:
        return f"/Header lacks {', '.join(missing)}"
    wanted = list(VECTOR_FIELDS.values()) + list(SCALAR_FIELDS.values())
    missing = [d for d in wanted if not isinstance(f["PartType0"].get(d), h5py.Dataset)]
    if missing:
        return f"/PartType0 lacks {', '.join(missing)}"
    return None


def _read_contents(f: h5py.File, path: Path) -> Snapshot:
    """Read a file whose layout has been checked."""
    header = f["Header"].attrs
    dim = int(header["Dimension"])
    n = int(np.asarray(header["NumPart_ThisFile"])[0])
    gas = f["PartType0"]
    data = {field: gas[name][()] for field, name in SCALAR_FIELDS.items()}
    for field, name in VECTOR_FIELDS.items():
        data[field] = gas[name][()][:, :dim]
    for field, name in OPTIONAL_FIELDS.items():
        if isinstance(gas.get(name), h5py.Dataset):
            data[field] = gas[name][()]
    wrong = [k for k, v in data.items() if v.shape[0] != n]
    if dim not in (1, 2, 3) or wrong:
        raise SnapshotError(
            f"{path}: inconsistent snapshot (Dimension={dim}, NumPart_ThisFile[0]={n}, "
            f"bad lengths: {', '.join(wrong) or 'none'}); {_FIX_WRITE}"
        )
    params = f.get("Parameters")
    attrs = {} if params is None else params.attrs
    parameters = {k: _python_value(v) for k, v in attrs.items() if k != "BoxSize"}
    return Snapshot(
        **data,
        time=float(header["Time"]),
        box=float(header["BoxSize"]),
        dim=dim,
        parameters=parameters,
    )


def read_snapshot(path: str | os.PathLike) -> Snapshot:
    """Read a snapshot written by ``write_snapshot``; positions trimmed back to [N, dim].

    Raises `SnapshotError` (a `ValueError`) with a one-line message when the file is missing,
    truncated, not HDF5, or HDF5 without the snapshot layout.
    """
    path = Path(path)
    if not path.is_file():
        raise SnapshotError(f"{path}: no such snapshot file; check the path or list_snapshots()")
    if not h5py.is_hdf5(path):
        raise SnapshotError(f"{path}: not an HDF5 file; pass a snapshot_NNNN.hdf5 file")
    try:
        with h5py.File(path, "r") as f:
            problem = _check_layout(f)
            if problem:
                raise SnapshotError(f"{path}: not a jaxsph snapshot ({problem}); {_FIX_WRITE}")
            return _read_contents(f, path)
    except (OSError, KeyError, ValueError) as err:
        if isinstance(err, SnapshotError):
            raise
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise SnapshotError(
            f"{path}: unreadable HDF5, probably truncated or corrupt ({reason}); "
            "delete it and rerun or restart from a checkpoint"
        ) from err
