"""Appendable time series of scalars, ``OUTDIR/series.csv``, one row per output.

The header is written with the first row and fixes the column order; every later row must have
exactly the same keys. Rows are appended in one write each; a row torn by a killed run (no final
newline) is ignored when reading and removed before the next append. On restart from a
checkpoint, ``truncate_after(path, step)`` drops rows the interrupted run wrote past that step.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from jaxsph.io.atomic import atomic_write_bytes

SERIES_NAME = "series.csv"

REQUIRED_COLUMNS = (
    "time",
    "step",
    "dt",
    "E_kin",
    "E_int",
    "E_tot",
    "T_mean",
    "T_liq",
    "T_vap",
    "rho_med_liq",
    "rho_med_vap",
    "xi_l",
    "xi_v",
    "n_flagged",
)


class SeriesError(ValueError):
    """A series file or row does not match the expected columns."""


def series_path(outdir: str | os.PathLike) -> Path:
    """``OUTDIR/series.csv``."""
    return Path(outdir) / SERIES_NAME


def _check_columns(columns: Sequence[str]) -> tuple[str, ...]:
    """Validated column names: unique, CSV-safe, and including ``REQUIRED_COLUMNS``."""
    columns = tuple(str(c) for c in columns)
    bad = [c for c in columns if not c or any(ch in c for ch in ',"\n\r')]
    if bad:
        raise SeriesError(f"series column names must be non-empty without commas: {bad}")
    if len(set(columns)) != len(columns):
        raise SeriesError(f"series columns repeat a name: {list(columns)}")
    missing = [c for c in REQUIRED_COLUMNS if c not in columns]
    if missing:
        raise SeriesError(f"series columns lack required {missing}")
    return columns


def _format_value(name: str, value) -> str:
    """One value as CSV text that reads back exactly (ints as ints, floats by ``repr``)."""
    item = np.asarray(value)
    if item.ndim != 0 or item.dtype.kind not in "biuf":
        raise SeriesError(f"series value {name!r} must be a real scalar, got {value!r}")
    item = item.item()
    if isinstance(item, bool):
        return str(int(item))
    return repr(item) if isinstance(item, float) else str(item)


def _format_row(columns: Sequence[str], row: Mapping) -> str:
    """``row`` as one CSV line in ``columns`` order; keys must match the columns exactly."""
    if set(row) != set(columns):
        missing = [c for c in columns if c not in row]
        extra = [k for k in row if k not in columns]
        raise SeriesError(
            f"series row keys differ from the header: missing {missing}, extra {extra}"
        )
    return ",".join(_format_value(c, row[c]) for c in columns) + "\n"


def _complete_lines(path: Path) -> list[str]:
    """The file's lines that end in a newline (a torn final line is dropped)."""
    text = path.read_text()
    lines = text.split("\n")
    return lines[:-1]


def _read_header(path: Path) -> tuple[str, ...] | None:
    """The header of an existing series file, or None if the file is absent or empty."""
    if not path.is_file() or path.stat().st_size == 0:
        return None
    with path.open() as f:
        first = f.readline()
    if not first.endswith("\n"):
        return None
    return tuple(first.rstrip("\n").split(","))


def _drop_torn_tail(path: Path) -> None:
    """Cut a final line without newline (left by a killed write) so appends start clean."""
    with path.open("rb+") as f:
        size = f.seek(0, os.SEEK_END)
        if size == 0:
            return
        f.seek(size - 1)
        if f.read(1) == b"\n":
            return
        data = path.read_bytes()
        f.truncate(data.rfind(b"\n") + 1)


def _append_text(path: Path, text: str) -> None:
    """Append ``text`` in one write and flush it to disk."""
    with path.open("a") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def append_row(path: str | os.PathLike, row: Mapping[str, object]) -> None:
    """Append one row to a series file, writing the header (``row``'s key order) if new.

    **Arguments:**
    - `path`: the series file, usually `series_path(outdir)`.
    - `row`: column name -> real scalar (numpy and JAX scalars accepted). Must contain
      `REQUIRED_COLUMNS`; extra keys are allowed, but every row must have the header's keys.

    Raises `SeriesError` when the keys differ from the existing header or a value is not a scalar.
    """
    path = Path(path)
    header = _read_header(path)
    if header is None:
        columns = _check_columns(list(row))
        line = _format_row(columns, row)
        atomic_write_bytes(path, (",".join(columns) + "\n" + line).encode())
        return
    line = _format_row(header, row)
    _drop_torn_tail(path)
    _append_text(path, line)


def _parse_column(name: str, tokens: list[str]) -> np.ndarray:
    """A column as int64 when every value is an integer literal, else float64."""
    try:
        return np.array([int(t) for t in tokens], dtype=np.int64)
    except ValueError:
        pass
    try:
        return np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError as err:
        raise SeriesError(f"series column {name!r} has a non-numeric value ({err})") from err


def read_series(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a series file as column name -> 1D array, in header order.

    Integer columns (``step``, counts) come back as int64, the rest as float64. A torn final row
    from a killed run is ignored.
    """
    path = Path(path)
    if not path.is_file():
        raise SeriesError(f"{path}: no series file; check the output directory")
    lines = _complete_lines(path)
    if not lines:
        raise SeriesError(f"{path}: empty series file (no header); delete it and rerun")
    columns = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:] if line]
    for number, fields in enumerate(rows, start=2):
        if len(fields) != len(columns):
            raise SeriesError(
                f"{path}: line {number} has {len(fields)} values for {len(columns)} columns; "
                "the file is damaged, truncate or delete it"
            )
    return {name: _parse_column(name, [r[i] for r in rows]) for i, name in enumerate(columns)}


def truncate_after(path: str | os.PathLike, step: int) -> int:
    """Drop rows with ``step`` greater than ``step`` (and any torn row), atomically.

    Used when a run restarts from the checkpoint at ``step``, so no row is duplicated.

    **Returns:** the number of complete rows dropped (0 when the file does not exist).
    """
    path = Path(path)
    if not path.is_file():
        return 0
    lines = _complete_lines(path)
    if not lines:
        return 0
    header = lines[0].split(",")
    if "step" not in header:
        raise SeriesError(f"{path}: series header has no 'step' column; cannot truncate")
    where = header.index("step")
    rows = [line for line in lines[1:] if line]
    kept = [line for line in rows if int(float(line.split(",")[where])) <= step]
    atomic_write_bytes(path, "".join(f"{line}\n" for line in [lines[0], *kept]).encode())
    return len(rows) - len(kept)


class SeriesWriter:
    """Appends rows with a fixed column order to ``OUTDIR/series.csv``.

    **Arguments:**
    - `outdir`: output directory (created on the first write).
    - `columns`: column order; must include `REQUIRED_COLUMNS`. If the file already exists (a
      restart), its header must be the same columns.
    """

    def __init__(self, outdir: str | os.PathLike, columns: Iterable[str] = REQUIRED_COLUMNS):
        self.path = series_path(outdir)
        self.columns = _check_columns(list(columns))
        header = _read_header(self.path)
        if header is not None and header != self.columns:
            raise SeriesError(
                f"{self.path}: existing header {list(header)} differs from columns "
                f"{list(self.columns)}; use another output directory or delete the file"
            )

    def append(self, row: Mapping[str, object]) -> None:
        """Append one row; its keys must be exactly ``self.columns``."""
        _format_row(self.columns, row)
        append_row(self.path, {c: row[c] for c in self.columns})

    def truncate_after(self, step: int) -> int:
        """Drop rows past ``step``; see `truncate_after`."""
        return truncate_after(self.path, step)
