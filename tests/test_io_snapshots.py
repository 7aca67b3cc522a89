"""Gadget-style HDF5 snapshots: exact layout, round trips, refusal of damaged or foreign files."""

import h5py
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.io import (
    Snapshot,
    SnapshotError,
    list_snapshots,
    read_snapshot,
    snapshot_path,
    write_snapshot,
)

PARAMETERS = {
    "kappa": 0.5,
    "alpha": 1.0,
    "n_ngb": 50,
    "thermostat": True,
    "kernel": "wendland_c4",
    "seed": 7,
    "t_end": None,
    "shape": (4, 8),
    "species": ["liquid", "vapour"],
    "eos": {"a": 2.0, "b": 0.5},
}


def _fields(rng, n, dim, dtype):
    """Per-particle fields of ``dtype`` for ``n`` particles in ``dim`` dimensions."""
    f = lambda *shape: rng.random(shape).astype(dtype)
    return dict(
        pos=f(n, dim),
        vel=f(n, dim) - 0.5,
        ids=np.arange(n, dtype=np.int64)[::-1].copy(),
        mass=np.full(n, 1.0 / n, dtype=dtype),
        u=f(n),
        rho=f(n),
        h=f(n),
        T=f(n),
        P=f(n),
    )


def _write(path, fields, dim, **kwargs):
    """Write ``fields`` with a fixed time, box and parameters."""
    return write_snapshot(
        path, **fields, time=1.25, box=1.0, dim=dim, parameters=PARAMETERS, **kwargs
    )


def test_layout_attribute_by_attribute(tmp_path, rng):
    n = 10
    fields = _fields(rng, n, 3, np.float64)
    path = _write(snapshot_path(tmp_path, 3), fields, 3)
    assert path.name == "snapshot_0003.hdf5"
    with h5py.File(path, "r") as f:
        assert set(f.keys()) == {"Header", "Units", "PartType0", "Parameters"}
        hdr = f["Header"].attrs
        assert set(hdr.keys()) == {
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
        }
        expected_counts = [n, 0, 0, 0, 0, 0]
        for name, dtype in [("NumPart_ThisFile", np.int32), ("NumPart_Total", np.uint32)]:
            assert hdr[name].dtype == dtype and hdr[name].shape == (6,)
            assert hdr[name].tolist() == expected_counts
        assert hdr["NumPart_Total_HighWord"].tolist() == [0] * 6
        assert hdr["MassTable"].dtype == np.float64 and hdr["MassTable"].tolist() == [0.0] * 6
        assert hdr["Time"] == 1.25 and hdr["Redshift"] == 0.0
        assert np.ndim(hdr["BoxSize"]) == 0 and hdr["BoxSize"] == 1.0
        assert hdr["NumFilesPerSnapshot"] == 1
        assert hdr["Flag_DoublePrecision"] == 1
        assert hdr["Dimension"] == 3
        for forbidden in ("Omega0", "OmegaLambda", "HubbleParam", "Code"):
            assert forbidden not in hdr
        assert "Config" not in f and "Constants" not in f

        units = f["Units"].attrs
        assert set(units.keys()) == {
            "UnitLength_in_cm",
            "UnitMass_in_g",
            "UnitVelocity_in_cm_per_s",
            "UnitTime_in_s",
        }
        assert all(units[k] == 1.0 for k in units)

        gas = f["PartType0"]
        assert gas["Coordinates"].shape == (n, 3) and gas["Velocities"].shape == (n, 3)
        assert gas["ParticleIDs"].dtype == np.uint64
        np.testing.assert_array_equal(gas["ParticleIDs"][()], fields["ids"])
        for name, field in [
            ("Masses", "mass"),
            ("InternalEnergy", "u"),
            ("Density", "rho"),
            ("SmoothingLength", "h"),
            ("Temperature", "T"),
            ("Pressure", "P"),
        ]:
            assert gas[name].shape == (n,) and gas[name].dtype == np.float64
            np.testing.assert_array_equal(gas[name][()], fields[field])

        par = f["Parameters"].attrs
        assert par["kappa"] == 0.5 and par["n_ngb"] == 50 and par["seed"] == 7
        assert par["thermostat"] == np.bool_(True)
        assert par["kernel"] == "wendland_c4" and par["t_end"] == "none"
        assert par["shape"].tolist() == [4, 8]
        assert list(par["species"]) == ["liquid", "vapour"]
        assert par["eos.a"] == 2.0 and par["eos.b"] == 0.5
        assert par["BoxSize"] == 1.0  # mirrored for pynbody, which reads it from /Parameters


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_round_trip(tmp_path, rng, dim, dtype):
    fields = _fields(rng, 17, dim, dtype)
    path = _write(tmp_path / "snapshot_0000.hdf5", fields, dim)
    snap = read_snapshot(path)
    assert isinstance(snap, Snapshot)
    assert snap.dim == dim and snap.time == 1.25 and snap.box == 1.0 and snap.n == 17
    with h5py.File(path, "r") as f:
        assert f["Header"].attrs["Flag_DoublePrecision"] == int(dtype == np.float64)
    for name, value in fields.items():
        got = getattr(snap, name)
        assert got.shape == value.shape, name
        if name != "ids":
            assert got.dtype == dtype, name
        np.testing.assert_array_equal(got, value, err_msg=name)
    assert snap.parameters["thermostat"] is True
    assert snap.parameters["t_end"] is None
    assert snap.parameters["kernel"] == "wendland_c4"
    assert snap.parameters["eos.a"] == 2.0


def test_cohesive_density_is_optional(tmp_path, rng):
    fields = _fields(rng, 9, 2, np.float64)
    assert read_snapshot(_write(tmp_path / "snapshot_0000.hdf5", fields, 2)).rho_coh is None
    rho_bar = rng.random(9)
    snap = read_snapshot(_write(tmp_path / "snapshot_0001.hdf5", fields, 2, rho_coh=rho_bar))
    np.testing.assert_array_equal(snap.rho_coh, rho_bar)


def test_2d_is_padded_with_zero_z_and_jax_inputs_accepted(tmp_path, rng):
    fields = {k: jnp.asarray(v) for k, v in _fields(rng, 6, 2, np.float64).items()}
    path = _write(tmp_path / "s.hdf5", fields, 2)
    with h5py.File(path, "r") as f:
        coords, vels = f["PartType0/Coordinates"][()], f["PartType0/Velocities"][()]
        assert f["Header"].attrs["Dimension"] == 2
    assert coords.shape == (6, 3) and np.all(coords[:, 2] == 0.0) and np.all(vels[:, 2] == 0.0)
    np.testing.assert_array_equal(coords[:, :2], np.asarray(fields["pos"]))
    assert read_snapshot(path).pos.shape == (6, 2)


def test_double_flag_overrides_input_dtype(tmp_path, rng):
    path = _write(tmp_path / "s.hdf5", _fields(rng, 4, 3, np.float64), 3, double=False)
    with h5py.File(path, "r") as f:
        assert f["Header"].attrs["Flag_DoublePrecision"] == 0
        assert f["PartType0/Density"].dtype == np.float32


def test_scalar_mass_is_broadcast(tmp_path, rng):
    fields = _fields(rng, 5, 3, np.float64) | {"mass": 0.2}
    assert np.all(read_snapshot(_write(tmp_path / "s.hdf5", fields, 3)).mass == 0.2)


def test_bad_shapes_refused(tmp_path, rng):
    fields = _fields(rng, 5, 3, np.float64)
    with pytest.raises(ValueError, match="'rho'"):
        _write(tmp_path / "s.hdf5", fields | {"rho": np.ones(4)}, 3)
    with pytest.raises(ValueError, match="'pos'"):
        _write(tmp_path / "s.hdf5", fields, 2)
    assert not list(tmp_path.iterdir())


def test_truncated_file_refused(tmp_path, rng):
    path = _write(tmp_path / "snapshot_0000.hdf5", _fields(rng, 200, 3, np.float64), 3)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(SnapshotError, match="snapshot_0000.hdf5") as info:
        read_snapshot(path)
    assert "\n" not in str(info.value)


def test_foreign_hdf5_refused(tmp_path):
    path = tmp_path / "other.hdf5"
    with h5py.File(path, "w") as f:
        f.create_dataset("data", data=np.arange(3))
    with pytest.raises(SnapshotError, match=r"other\.hdf5.*Header") as info:
        read_snapshot(path)
    assert "\n" not in str(info.value)


def test_partial_layout_refused(tmp_path, rng):
    path = _write(tmp_path / "s.hdf5", _fields(rng, 4, 3, np.float64), 3)
    with h5py.File(path, "a") as f:
        del f["PartType0/Density"]
    with pytest.raises(SnapshotError, match="Density"):
        read_snapshot(path)


def test_non_hdf5_and_missing_refused(tmp_path):
    path = tmp_path / "snapshot_0000.hdf5"
    path.write_text("time,step\n0.0,0\n")
    with pytest.raises(SnapshotError, match="not an HDF5 file"):
        read_snapshot(path)
    with pytest.raises(SnapshotError, match="no such snapshot"):
        read_snapshot(tmp_path / "missing.hdf5")
    assert issubclass(SnapshotError, ValueError)


def test_list_snapshots_sorted_and_filtered(tmp_path, rng):
    fields = _fields(rng, 3, 3, np.float64)
    for index in (10, 2, 10000, 0):
        _write(snapshot_path(tmp_path, index), fields, 3)
    (tmp_path / "snapshot_1.hdf5").write_text("not ours")
    (tmp_path / "series.csv").write_text("")
    names = [p.name for p in list_snapshots(tmp_path)]
    assert names == [
        "snapshot_0000.hdf5",
        "snapshot_0002.hdf5",
        "snapshot_0010.hdf5",
        "snapshot_10000.hdf5",
    ]
    assert list_snapshots(tmp_path / "absent") == []


@pytest.mark.filterwarnings("ignore:Assuming default value", "ignore:Unable to infer units")
def test_loads_in_pynbody(tmp_path, rng):
    import pynbody  # a test dependency (pyproject's `test` extra): missing is a failure

    fields = _fields(rng, 64, 3, np.float64)
    path = _write(tmp_path / "snapshot_0000.hdf5", fields, 3)
    sim = pynbody.load(str(path))
    gas = sim.gas
    order = np.argsort(np.asarray(gas["iord"]))
    expected = np.argsort(fields["ids"])
    np.testing.assert_allclose(np.asarray(gas["pos"])[order], fields["pos"][expected])
    np.testing.assert_allclose(np.asarray(gas["rho"])[order], fields["rho"][expected])
    assert float(sim.properties["boxsize"]) == pytest.approx(1.0)


def test_loads_in_yt(tmp_path, rng):
    import yt  # a test dependency (pyproject's `test` extra): missing is a failure

    fields = _fields(rng, 64, 3, np.float64)
    path = _write(tmp_path / "snapshot_0000.hdf5", fields, 3)
    ds = yt.load(str(path))
    ad = ds.all_data()
    order = np.argsort(np.asarray(ad["PartType0", "ParticleIDs"]))
    expected = np.argsort(fields["ids"])
    pos = np.asarray(ad["PartType0", "Coordinates"].to("code_length"))
    np.testing.assert_allclose(pos[order], fields["pos"][expected])
    rho = np.asarray(ad["PartType0", "Density"].to("code_mass/code_length**3"))
    np.testing.assert_allclose(rho[order], fields["rho"][expected])
    assert float(ds.domain_width.to("code_length")[0]) == pytest.approx(1.0)
