"""series.csv: header on first write, exact round trip, strict keys, truncation on restart."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.io import (
    REQUIRED_COLUMNS,
    SeriesError,
    SeriesWriter,
    append_row,
    read_series,
    series_path,
    truncate_after,
)


def _row(step, **extra):
    """A complete row for ``step`` with awkward but exactly representable values."""
    row = {name: 0.1 * step + i / 3.0 for i, name in enumerate(REQUIRED_COLUMNS)}
    row |= {"step": step, "n_flagged": step % 3, "time": 1e-7 * step}
    return row | extra


def test_round_trip_keeps_order_and_values(tmp_path):
    writer = SeriesWriter(tmp_path, columns=(*REQUIRED_COLUMNS, "n_clamped"))
    rows = [_row(s, n_clamped=np.int32(s)) for s in range(5)]
    rows[2]["E_tot"] = jnp.float64(-1.0 / 7.0)
    rows[3]["T_liq"] = np.float32(0.1)
    rows[4]["xi_v"] = float("nan")
    for row in rows:
        writer.append(dict(reversed(row.items())))  # key order of a row does not matter
    series = read_series(series_path(tmp_path))
    assert list(series) == [*REQUIRED_COLUMNS, "n_clamped"]
    assert series["step"].dtype == np.int64 and series["n_flagged"].dtype == np.int64
    assert series["time"].dtype == np.float64
    for name in series:
        expected = np.array([float(r[name]) for r in rows])
        np.testing.assert_array_equal(series[name], expected, err_msg=name)


def test_append_row_writes_header_from_first_row(tmp_path):
    path = tmp_path / "out" / "series.csv"
    append_row(path, _row(0))
    append_row(path, _row(1))
    assert path.read_text().splitlines()[0] == ",".join(REQUIRED_COLUMNS)
    assert read_series(path)["step"].tolist() == [0, 1]


def test_rows_with_other_keys_refused(tmp_path):
    path = tmp_path / "series.csv"
    append_row(path, _row(0))
    with pytest.raises(SeriesError, match="extra"):
        append_row(path, _row(1, n_clamped=0))
    incomplete = _row(1)
    del incomplete["dt"]
    with pytest.raises(SeriesError, match="missing"):
        append_row(path, incomplete)
    with pytest.raises(SeriesError, match="scalar"):
        append_row(path, _row(1) | {"dt": np.ones(2)})
    assert read_series(path)["step"].tolist() == [0]


def test_required_columns_enforced(tmp_path):
    with pytest.raises(SeriesError, match="E_kin"):
        SeriesWriter(tmp_path, columns=[c for c in REQUIRED_COLUMNS if c != "E_kin"])
    with pytest.raises(SeriesError, match="required"):
        append_row(tmp_path / "series.csv", {"time": 0.0, "step": 0})


def test_writer_refuses_existing_file_with_other_header(tmp_path):
    SeriesWriter(tmp_path).append(_row(0))
    SeriesWriter(tmp_path).append(_row(1))  # a restart with the same columns appends
    with pytest.raises(SeriesError, match="differs"):
        SeriesWriter(tmp_path, columns=(*REQUIRED_COLUMNS, "extra"))
    assert read_series(series_path(tmp_path))["step"].tolist() == [0, 1]


def test_truncate_after_drops_later_rows(tmp_path):
    writer = SeriesWriter(tmp_path)
    for step in range(0, 60, 10):
        writer.append(_row(step))
    assert writer.truncate_after(25) == 3
    assert read_series(writer.path)["step"].tolist() == [0, 10, 20]
    writer.append(_row(30))
    assert read_series(writer.path)["step"].tolist() == [0, 10, 20, 30]
    assert truncate_after(writer.path, 100) == 0
    assert truncate_after(tmp_path / "absent.csv", 0) == 0


def test_torn_last_row_ignored_and_repaired(tmp_path):
    writer = SeriesWriter(tmp_path)
    writer.append(_row(0))
    writer.append(_row(1))
    text = writer.path.read_text()
    writer.path.write_text(text[: len(text) - 9])  # a killed run's half-written row
    assert read_series(writer.path)["step"].tolist() == [0]
    writer.append(_row(1))
    assert read_series(writer.path)["step"].tolist() == [0, 1]
    assert writer.path.read_text() == text


def test_damaged_and_missing_files_refused(tmp_path):
    path = tmp_path / "series.csv"
    with pytest.raises(SeriesError, match="no series file"):
        read_series(path)
    append_row(path, _row(0))
    with path.open("a") as f:
        f.write("1,2,3\n")
    with pytest.raises(SeriesError, match="line 3"):
        read_series(path)


def test_header_only_gives_empty_columns(tmp_path):
    path = tmp_path / "series.csv"
    path.write_text(",".join(REQUIRED_COLUMNS) + "\n")
    series = read_series(path)
    assert list(series) == list(REQUIRED_COLUMNS)
    assert all(v.shape == (0,) for v in series.values())
