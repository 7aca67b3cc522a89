"""The command line: exit codes and one-line messages; a tiny spinodal run."""

import numpy as np

from jaxsph.cli import main
from jaxsph.io import read_series, read_snapshot


def test_scenes_lists_the_default(capsys):
    assert main(["scenes"]) == 0
    assert "spinodal" in capsys.readouterr().out


def test_bad_inputs_exit_2_with_one_line(capsys, tmp_path):
    for argv, word in [
        (["run", "--set", "bogus=1"], "bogus"),
        (["run", "--set", "kappa=-1"], "kappa"),
        (["run", "--set", "n=abc"], "n"),
        (["run", "--set", "dtype=float16"], "dtype"),
        (["run", "nosuchscene"], "nosuchscene"),
    ]:
        assert main(argv + ["--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and word in err


def test_tiny_run_writes_snapshots_series_and_report(tmp_path):
    argv = [
        "run",
        "--set",
        "n=400",
        "--set",
        "t_end=0.02",
        "--set",
        "out_every=0.01",
        "--out",
        str(tmp_path),
        "--quiet",
    ]
    assert main(argv) == 0
    snap = read_snapshot(tmp_path / "snapshot_0002.hdf5")
    assert abs(snap.time - 0.02) < 1e-12 and snap.n == 400
    assert snap.parameters["kappa"] == 0.01 and snap.parameters["scene"] == "spinodal"
    series = read_series(tmp_path / "series.csv")
    # the thermostat holds the mean temperature at T0 = 0.8 at every output
    np.testing.assert_allclose(series["T_mean"], 0.8, atol=1e-12)
    assert (tmp_path / "report.md").exists()
