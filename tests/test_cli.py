"""The command line: every scene runs at a tiny size; bad input exits 2 with one line."""

import io
import json
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

import jaxsph
from jaxsph import scenes
from jaxsph.drivers.cli import ProgressLine, build_parser, main, read_toml
from jaxsph.drivers.run import STAGE_BUILD, STAGE_COMPILE, STAGE_SETUP, output_times
from jaxsph.engine.memory import FIXED_BYTES
from jaxsph.io import list_snapshots, read_series, read_snapshot

from ._systems import set_args

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: Two outputs after t = 0, two steps each (dt_max binds at this size): seconds per run.
TINY = {"dim": 2, "n": 400, "n_ngb": 20, "dt_max": 1e-3, "out_every": 2e-3, "t_end": 4e-3}


def sets(**changes):
    """``--set`` arguments of the tiny size with ``changes``."""
    return set_args(TINY, **changes)


@pytest.fixture(scope="module")
def spinodal_run(tmp_path_factory):
    """A tiny spinodal run shared by the output checks."""
    out = tmp_path_factory.mktemp("cli") / "sd"
    assert main(["run", "spinodal", *sets(T0=0.75), "--out", str(out), "--quiet"]) == 0
    return out


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


# ---------------------------------------------------------------------------------------------
# Listing


def test_scenes_prints_one_line_per_scene(capsys):
    assert main(["scenes"]) == 0
    header, *lines = capsys.readouterr().out.strip().splitlines()
    assert header.split()[:5] == ["scene", "dim", "N", "n_ngb", "t_end"]
    names = scenes.scene_names()
    lines, footer = lines[: len(names)], lines[len(names) :]
    assert [line.split()[0] for line in lines] == names and names[0] == "default"
    built_in = ["collision", "conduction", "conduction-dynamic", "slab", "spinodal"]
    assert set(built_in + ["quench-sweep", "seed-sweep", "nucleation"]) <= set(names)
    assert "one after another" in lines[names.index("quench-sweep")]
    # dimension, N, n_ngb and t_end of each scene's default: every one 2D, laptop-sized
    row = {line.split()[0]: line.split()[1:5] for line in lines}
    assert row["default"] == ["2D", "2000", "30", "3"]
    assert row["spinodal"] == ["2D", "2000", "30", "5"]
    assert row["quench-sweep"] == row["seed-sweep"] == ["2D", "2000", "30", "1.5"]
    assert row["nucleation"] == ["2D", "2000", "30", "5"]
    assert row["conduction"] == row["conduction-dynamic"] == ["2D", "4096", "40", "5"]
    assert row["slab"] == ["2D", "3000", "30", "4"]
    assert all(r[0] == "2D" and int(r[1]) <= 5000 for r in row.values())
    assert "jaxsph scenes NAME" in footer[-1]
    (paper,) = [line for line in footer if line.startswith("--preset paper:")]
    assert "N = 1e5" in paper and "n_ngb = 250" in paper and "float32" in paper
    assert "spinodal" in paper and "slab" not in paper


def test_scenes_name_lists_every_key_with_kind_default_and_meaning(capsys):
    assert main(["scenes", "slab"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("slab: ") and "2D, N = 3000, n_ngb = 30, t_end = 4" in out[1]
    assert out[2] == "--set dim=3: 3D, N = 6000, n_ngb = 60, t_end = 4"
    assert out[3].split()[:2] == ["key", "kind"]
    rows = {line.split()[0]: line for line in out[4:]}
    assert set(rows) == set(scenes.get_scene("slab").allowed_keys())
    assert rows["n"].split()[1:5] == ["int", "2D:", "3000,", "3D:"]
    assert "binodal" in rows["rho_liq"] and "thermal conductivity" in rows["kappa"]


def test_scenes_name_shows_the_sizes_per_dimension_and_preset(capsys):
    assert main(["scenes", "spinodal"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].startswith("default: 2D, N = 2000, n_ngb = 30, t_end = 5;")
    assert out[2] == "--set dim=3: 3D, N = 8000, n_ngb = 60, t_end = 5"
    assert out[3] == (
        "--preset paper: 3D, N = 100000, n_ngb = 250, t_end = 20, float32, compact_skin = none"
    )
    assert main(["scenes", "quench-sweep"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].startswith("default: 2D, N = 2000, n_ngb = 30, t_end = 1.5, 4 members;")
    assert out[3].startswith("--preset paper: 3D, N = 100000, n_ngb = 250, t_end = 20, 10 members")


def test_scenes_name_refuses_an_unknown_scene(capsys):
    assert main(["scenes", "nosuchscene"]) == 2
    assert "allowed" in one_line_error(capsys)


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        build_parser().parse_args(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"jaxsph {jaxsph.__version__}"
    assert main(["--version"]) == 0


@pytest.mark.parametrize(
    "args, closest",
    [
        (["--set", "kapa=0.1"], "did you mean kappa?"),
        (["--set", "N_NGB=30"], "did you mean n_ngb"),
        (["slab", "--set", "rho_liquid=1.4"], "did you mean rho_liq"),  # a key of another scene
    ],
)
def test_unknown_key_suggests_the_closest(args, closest, tmp_path, capsys):
    assert main(["run", *args, "--out", str(tmp_path / "o")]) == 2
    line = one_line_error(capsys)
    assert "unknown key" in line and closest in line, line
    assert not (tmp_path / "o").exists()


def test_an_unknown_key_or_preset_is_refused_before_jax_is_imported(tmp_path):
    program = (
        "import sys\n"
        "from jaxsph.drivers.cli import main\n"
        "rc = main(['run', 'spinodal', '--set', 'nosuchkey=1'])\n"
        "rc2 = main(['run', 'spinodal', '--preset', 'nosuchpreset'])\n"
        "print(rc, rc2, 'jax' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert done.stdout.split() == ["2", "2", "False"], done.stderr
    assert "unknown key 'nosuchkey'" in done.stderr
    assert "unknown preset 'nosuchpreset' for scene spinodal: allowed paper" in done.stderr


@pytest.mark.parametrize(
    "args, words",
    [
        (["spinodal", "--preset", "papr"], ["unknown preset 'papr'", "did you mean paper?"]),
        (["--preset", "Paper"], ["unknown preset 'Paper' for scene default", "allowed paper"]),
        (["slab", "--preset", "paper"], ["unknown preset 'paper' for scene slab", "allowed none"]),
        (["--set", "preset=paper"], ["invalid --set preset=paper", "--preset NAME"]),
        (["defualt"], ["unknown scene 'defualt'", "did you mean default?", "allowed collision"]),
    ],
)
def test_an_unknown_preset_exits_2_with_one_line(args, words, tmp_path, capsys):
    assert main(["run", *args, "--out", str(tmp_path / "o")]) == 2
    line = one_line_error(capsys)
    assert line.startswith("jaxsph: error: ") and "Traceback" not in line
    for word in words:
        assert word in line, line
    assert not (tmp_path / "o").exists()


def test_a_preset_in_a_toml_file_is_checked_and_restart_refuses_one(tmp_path, capsys):
    path = tmp_path / "run.toml"
    path.write_text('scene = "spinodal"\npreset = "papers"\nn = 400\n')
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "unknown preset 'papers' for scene spinodal: allowed paper" in one_line_error(capsys)
    (tmp_path / "r").mkdir()
    assert main(["run", "--restart", str(tmp_path / "r"), "--preset", "paper"]) == 2
    assert "--preset paper with --restart" in one_line_error(capsys)


@pytest.mark.parametrize("example", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.stem)
def test_example_files_are_valid_as_written(example):
    """Every TOML file in examples/ resolves to the scene and values it writes, and its start
    builds for the slab (a lattice; the glass scenes' starts are built by the runs below)."""
    written = tomllib.loads(example.read_text())
    values = read_toml(example)
    name = values.pop("scene")
    assert values == {k: v for k, v in written.items() if k != "scene"}
    params = scenes.resolve(scenes.get_scene(name), values)
    written.pop("scene")
    for key, value in written.items():
        assert params[key] == value, key
    if name == "slab":
        start = scenes.get_scene(name).build(params)
        assert abs(len(start.pos) - params["n"]) < 0.05 * params["n"]


@pytest.mark.parametrize("stem", ["spinodal_2d", "conduction_2d"])
@pytest.mark.slow  # two full example runs, ~3 min
def test_example_files_run(stem, tmp_path):
    """An example runs through ``jaxsph run FILE`` with the tiny size on top."""
    example, out = EXAMPLES / f"{stem}.toml", tmp_path / stem
    tiny = {k: v for k, v in TINY.items() if k != "dim"}
    assert main(["run", str(example), *set_args(tiny), "--out", str(out), "--quiet"]) == 0
    last = read_snapshot(list_snapshots(out)[-1])
    written = tomllib.loads(example.read_text())
    assert last.parameters["scene"] == written["scene"] and last.n == 400
    assert last.parameters["dtype"] == written["dtype"] == "float32"


@pytest.mark.slow  # a subprocess start; test_scenes_prints_one_line_per_scene runs main()
def test_python_m_jaxsph_scenes():
    done = subprocess.run(
        [sys.executable, "-m", "jaxsph", "scenes"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0 and "conduction-dynamic" in done.stdout


# ---------------------------------------------------------------------------------------------
# Every scene runs


@pytest.mark.parametrize(
    "scene",
    [
        "default",
        "conduction",
        pytest.param("conduction-dynamic", marks=pytest.mark.slow),
        pytest.param("nucleation", marks=pytest.mark.slow),
    ],
)
def test_scene_runs_from_the_command_line(scene, tmp_path):
    out = tmp_path / scene
    assert main(["run", scene, *sets(), "--out", str(out), "--quiet"]) == 0
    snaps = list_snapshots(out)
    assert [p.name for p in snaps] == [f"snapshot_000{i}.hdf5" for i in range(3)]
    last = read_snapshot(snaps[-1])
    assert abs(last.time - 4e-3) < 1e-15 and last.n == 400
    assert last.parameters["scene"] == scene
    series = read_series(out / "series.csv")
    np.testing.assert_array_equal(series["step"], [0, 2, 4])
    assert (out / "checkpoint.hdf5").is_file() and (out / "report.md").is_file()
    assert json.loads((out / "run.json").read_text())["status"] == "finished"
    if scene.startswith("conduction"):
        assert (out / "conduction.png").is_file()
        first = read_snapshot(snaps[0])
        x, T = first.pos[:, 0], first.T
        # the step in T within the density noise a (rho - rho0) / k
        np.testing.assert_allclose(T, np.where(x < 0.5, 0.8, 1.0) + 2.0 * (first.rho - 1.5))
        if scene == "conduction":
            np.testing.assert_array_equal(last.pos, first.pos)  # particles held at rest
    else:
        np.testing.assert_allclose(series["T_mean"], last.parameters["T0"], atol=1e-12)
        assert (out / "density_0002.png").is_file()


def test_spinodal_outputs(spinodal_run):
    snap = read_snapshot(spinodal_run / "snapshot_0002.hdf5")
    p = snap.parameters
    assert (p["kappa"], p["alpha"], p["T0"], p["scene"], p["dtype"]) == (
        0.01,
        1.0,
        0.75,
        "spinodal",
        "float64",
    )
    assert p["kernel"] == "wendland_c4" and p["seed"] == 0 and p["n"] == 400
    assert p["thermostat"] is True and p["rho0"] == 0.5 and "version" in p
    series = read_series(spinodal_run / "series.csv")
    assert list(series)[:14] == [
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
    ]
    np.testing.assert_allclose(series["time"], [0.0, 2e-3, 4e-3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(series["T_mean"], 0.75, atol=1e-12)  # thermostat holds T0
    np.testing.assert_array_equal(series["xi_v"], 1.0)  # no liquid yet: xi_v = L
    np.testing.assert_allclose(series["E_kin"][0], 0.0, atol=0)
    report = (spinodal_run / "report.md").read_text()
    assert "binodal at T0 = 0.75" in report and "| particles | 400 |" in report


def test_estimate_line_comes_before_the_steps_and_leaves_the_run_unchanged(
    spinodal_run, tmp_path, capsys
):
    out = tmp_path / "sd"
    argv = ["run", "spinodal", *sets(T0=0.75), "--out", str(out), "--estimate"]
    assert main(argv) == 0
    progress = ("jaxsph: t = ", "jaxsph: member ")  # plain progress lines, off a terminal
    every = capsys.readouterr().err.splitlines()
    err = [x for x in every if not x.startswith(progress) and not _is_stage(x)]
    assert err[0] == f"jaxsph: running spinodal into {out}"
    line = err[1]
    # the estimate comes after the set-up, before the compilation
    assert every.index(line) == _stage_index(every, STAGE_SETUP) + 1
    assert every.index(line) + 1 == _stage_index(every, STAGE_COMPILE)
    assert line.startswith(f"jaxsph: estimate ({out}): memory ") and "GB available" in line
    memory_gb = float(line.split("memory ")[1].split(" GB")[0])
    fixed_gb = FIXED_BYTES / 1e9  # the guard's fixed part (compiling), plus MB for 400 particles
    assert fixed_gb <= memory_gb < fixed_gb + 0.1
    # 4e-3 at dt_max = 1e-3: 4 steps; the first chunk is 3 steps long (2e-3 / 1e-3, rounded up)
    assert "to t_end = 0.004 (4 steps at dt = 0.001," in line and "over 3 steps" in line
    assert err[2].startswith(f"jaxsph: done {out}: N = 400, t = 0.004, 4 steps")
    # the timed steps ran on copies of the start: the run is the run without them, bitwise
    for i in (1, 2):
        a = read_snapshot(out / f"snapshot_000{i}.hdf5")
        b = read_snapshot(spinodal_run / f"snapshot_000{i}.hdf5")
        np.testing.assert_array_equal(a.pos, b.pos)
        np.testing.assert_array_equal(a.u, b.u)


@pytest.mark.slow  # a batched sweep's compilation: minutes on two loaded cores
def test_a_batched_sweep_prints_one_estimate_for_all_members(tmp_path, capsys):
    out = tmp_path / "seeds"
    argv = ["run", "seed-sweep", *sets(seeds="0,1", n=100), "--out", str(out), "--estimate"]
    assert main(argv) == 0
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("jaxsph: estimate")]
    assert len(lines) == 1 and lines[0].startswith(f"jaxsph: estimate ({out}): memory ")
    assert "GB for 2 members at once of" in lines[0] and "to t_end = 0.004 (4 steps" in lines[0]
    assert [p.name for p in list_snapshots(out / "seed_1")][-1] == "snapshot_0002.hdf5"


@pytest.mark.slow  # a float32 engine compiled for one run: ~41 s on 2 loaded cores
def test_float32_run_lands_on_the_output_times(tmp_path):
    out = tmp_path / "f32"
    assert main(["run", "spinodal", *sets(dtype="float32"), "--out", str(out), "--quiet"]) == 0
    with h5py.File(out / "snapshot_0002.hdf5", "r") as f:
        assert f["PartType0/Coordinates"].dtype == np.float32
        assert f["Header"].attrs["Flag_DoublePrecision"] == 0
    series = read_series(out / "series.csv")
    np.testing.assert_array_equal(series["step"], [0, 2, 4])
    np.testing.assert_allclose(series["time"], [0.0, 2e-3, 4e-3], rtol=1e-7)
    np.testing.assert_allclose(series["T_mean"], 0.8, rtol=1e-6)


def test_quench_sweep_runs_members_in_subdirectories(tmp_path):
    out = tmp_path / "sweep"
    argv = ["run", "quench-sweep", *sets(T0s="0.8,1.05"), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    for member, T0 in (("T0_0.80", 0.8), ("T0_1.05", 1.05)):
        snap = read_snapshot(out / member / "snapshot_0002.hdf5")
        assert snap.parameters["T0"] == T0 and snap.parameters["scene"] == "quench-sweep"
        assert (out / member / "report.md").is_file()
    summary = (out / "report.md").read_text()
    assert "2 of 2 members" in summary and "| T0_1.05 | 1.05 |" in summary
    assert "| T0_0.80 | 0.8 | 0.004 |" in summary and "| 1.457 |" in summary  # binodal liquid


def test_toml_file_takes_the_same_keys(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text(
        'scene = "nucleation"\n'
        + "".join(f"{k} = {v}\n" for k, v in {**TINY, "t_end": 2e-3}.items())
        + "thermostat = false\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(path), "--set", "T0=1.05", "--out", str(out), "--quiet"]) == 0
    p = read_snapshot(out / "snapshot_0001.hdf5").parameters
    assert p["scene"] == "nucleation" and p["T0"] == 1.05 and p["thermostat"] is False


def test_analyze_recomputes_the_report(spinodal_run, tmp_path, capsys):
    copy = tmp_path / "copy"
    shutil.copytree(spinodal_run, copy)
    (copy / "report.md").unlink()
    (copy / "density_0002.png").unlink()
    assert main(["analyze", str(copy)]) == 0
    assert (copy / "density_0002.png").is_file()
    assert (copy / "report.md").read_text().startswith("# jaxsph run report: spinodal")


# ---------------------------------------------------------------------------------------------
# Bad input: exit 2 and one line naming the key and value


@pytest.mark.parametrize(
    "args, words",
    [
        (["--set", "bogus=1"], ["bogus", "allowed"]),
        (["--set", "n=abc"], ["n = 'abc'", "integer"]),
        (["--set", "thermostat=perhaps"], ["thermostat", "perhaps", "true or false"]),
        (["--set", "dim=2", "--set", "kappa=-1"], ["kappa = -1.0", ">= 0"]),
        (["--set", "dim=2", "--set", "n_ngb=0.5"], ["n_ngb = 0.5", "> 1"]),
        (["--set", "dim=2", "--set", "n=100", "--set", "n_ngb=90"], ["n_ngb = 90.0", "<"]),
        (["--set", "dtype=float16"], ["dtype = 'float16'", "float32 or float64"]),
        (["--set", "dim=4"], ["dim = 4", "2 or 3"]),
        (["--set", "rho0=3"], ["rho0 = 3.0", "1/b"]),
        (["--set", "T0=-1"], ["T0 = -1.0", "> 0"]),
        (["--set", "t_end=1", "--set", "out_every=2"], ["out_every = 2.0", "t_end"]),
        (["--set", "noequals"], ["noequals", "KEY=VALUE"]),
        (["nosuchscene"], ["nosuchscene", "allowed", "spinodal"]),
        (["--bogus-flag"], ["--bogus-flag"]),
    ],
)
def test_bad_run_input_exits_2_with_one_line(args, words, tmp_path, capsys):
    assert main(["run", *args, "--out", str(tmp_path / "o")]) == 2
    line = one_line_error(capsys)
    for word in words:
        assert word in line, line
    assert not (tmp_path / "o").exists()


def test_bad_toml_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("n = = 3\n")
    assert main(["run", str(bad)]) == 2
    assert "not TOML" in one_line_error(capsys)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text('scene = "spinodal"\nfoo = 1\n')
    assert main(["run", str(unknown)]) == 2
    assert "unknown key 'foo'" in one_line_error(capsys)
    typed = tmp_path / "typed.toml"
    typed.write_text("thermostat = 3\n")
    assert main(["run", str(typed)]) == 2
    assert "invalid thermostat = 3" in one_line_error(capsys)


def test_existing_output_directory_is_refused(spinodal_run, capsys):
    assert main(["run", "spinodal", *sets(), "--out", str(spinodal_run), "--quiet"]) == 2
    assert "--restart" in one_line_error(capsys)


def test_analyze_refuses_missing_and_damaged_snapshots(spinodal_run, tmp_path, capsys):
    assert main(["analyze", str(tmp_path / "nowhere")]) == 2
    assert "nowhere" in one_line_error(capsys)
    assert main(["analyze", str(tmp_path)]) == 2
    assert "no snapshot" in one_line_error(capsys)
    damaged = tmp_path / "damaged"
    shutil.copytree(spinodal_run, damaged)
    data = (damaged / "snapshot_0001.hdf5").read_bytes()
    (damaged / "snapshot_0001.hdf5").write_bytes(data[: len(data) // 2])
    assert main(["analyze", str(damaged)]) == 2
    assert "snapshot_0001.hdf5" in one_line_error(capsys)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    with h5py.File(foreign / "snapshot_0000.hdf5", "w") as f:
        f["x"] = 1
    assert main(["analyze", str(foreign)]) == 2
    assert "not a jaxsph snapshot" in one_line_error(capsys)


# ---------------------------------------------------------------------------------------------
# Numerical failure: exit 1, last good snapshot kept


def test_numerical_failure_exits_1_and_keeps_the_last_good_snapshot(tmp_path, capsys):
    out = tmp_path / "fail"
    # eta_acc tiny: the Eq. 13 acceleration step falls below dt_min at the first step
    argv = ["run", "spinodal", *sets(dt_min=1e-3, eta_acc=1e-14), "--out", str(out), "--quiet"]
    assert main(argv) == 1
    line = one_line_error(capsys)
    assert "step 1" in line and "timestep collapsed below dt_min" in line
    assert [p.name for p in list_snapshots(out)] == ["snapshot_0000.hdf5"]
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "failed" and "dt_min" in info["message"]


# ---------------------------------------------------------------------------------------------
# Pieces


def test_output_times_are_multiples_of_out_every():
    np.testing.assert_array_equal(output_times(0.3, 0.1), [0.0, 0.1, 0.2, 0.30000000000000004])
    np.testing.assert_array_equal(output_times(0.25, 0.1), [0.0, 0.1, 0.2, 0.25])
    assert len(output_times(5.0, 0.1)) == 51


@pytest.mark.parametrize(
    "scene, size",
    [
        ("slab", {"n": 600, "n_ngb": 30, "jitter": 0.05}),  # coarser: a density reaches 1/b
        pytest.param("collision", {}, marks=pytest.mark.slow),
    ],
)
def test_scenes_with_phases_apart_get_their_own_report(scene, size, tmp_path):
    """A slab (or colliding slabs) reports its own measurements over time beside the
    binodal at T0, not a demixing it does not have (~45 s for the slab)."""
    out = tmp_path / scene
    assert main(["run", scene, *sets(**size), "--out", str(out), "--quiet"]) == 0
    report = (out / "report.md").read_text()
    assert f"{scene} measurements over time" in report and "t_D" not in report
    # the binodal at T0 = 0.8 (docs/equations.md: rho_v = 0.0717, rho_l = 1.457)
    assert "| binodal rho vapour, liquid at T0 = 0.8 | 0.0717, 1.457 |" in report
    table = report.split("measurements over time")[1].split("\n\n")[1].splitlines()
    head, rows = table[0], table[2:]
    assert len(rows) == 3  # one per output: t = 0, 2e-3, 4e-3
    if scene == "slab":
        assert head.startswith("| t | bulk rho liquid | bulk rho vapour |")
        # it starts at the Maxwell densities: the bulk liquid within 3% of 1.457 (the SPH sum
        # over a jittered lattice reads high by up to 2.5%, tests/test_slab.py), the vapour too
        first = [float(v) for v in rows[0].strip("| ").split(" | ")]
        assert first[1] == pytest.approx(1.4573, rel=0.03)
        assert first[2] == pytest.approx(0.0717, rel=0.03)


def test_progress_line_shows_time_rate_and_eta():
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    stream = Terminal()
    line = ProgressLine(stream)
    line(0.0, 0, 1.0)
    line(0.5, 100, 1.0)
    line.close()
    text = stream.getvalue()
    assert text.startswith("\rt = 0.5 / 1") and "steps/s" in text and "ETA" in text
    assert text.endswith("\n")


def test_progress_off_a_terminal_is_plain_lines_and_names_the_member():
    stream = io.StringIO()  # not a terminal: a notebook or a log
    line = ProgressLine(stream, members=2, every=0.0)
    line(0.1, 10, 1.0)  # the first output of member 1: the reference of its rate
    line(0.5, 50, 1.0)
    line(0.1, 12, 1.0)  # the step count falls back: member 2 starts, its rate restarts
    line(1.0, 102, 1.0)
    line.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2 and "\r" not in stream.getvalue()
    assert lines[0].startswith("jaxsph: member 1 of 2: t = 0.5 / 1 ")
    assert lines[1].startswith("jaxsph: member 2 of 2: t = 1 / 1 ") and "ETA 0m00s" in lines[1]
    quiet = io.StringIO()
    slow = ProgressLine(quiet, every=3600.0)  # at most one line an hour: none in this test
    slow(0.0, 0, 1.0)
    slow(0.5, 5, 1.0)
    assert quiet.getvalue() == ""


def _is_stage(line: str) -> bool:
    stages = (STAGE_BUILD, STAGE_SETUP, STAGE_COMPILE, "first output at t = ")
    return line.startswith(tuple("jaxsph: " + s for s in stages))


def _stage_index(lines, stage: str) -> int:
    return next(i for i, x in enumerate(lines) if x.startswith("jaxsph: " + stage))


def test_progress_names_each_stage_before_the_first_output(tmp_path, capsys):
    """Off a terminal a run says, in order, when it builds its start, sets up, and compiles,
    with the time each stage took, before its progress lines (the same tiny conduction run
    as above: its programs are compiled already)."""
    out = tmp_path / "conduction"
    assert main(["run", "conduction", *sets(), "--out", str(out)]) == 0
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("jaxsph: ")]
    stages = [STAGE_BUILD, STAGE_SETUP, STAGE_COMPILE, "first output at t = 0.002"]
    where = [_stage_index(lines, s) for s in stages]
    assert where == sorted(where) and where[0] == 1  # after "running conduction into ..."
    assert all("(the last stage took " in lines[i] for i in where[1:])
    assert lines[-1].startswith(f"jaxsph: done {out}")


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["conduction", "spinodal"])
def test_3d_scene_runs(scene, tmp_path):
    out = tmp_path / scene
    argv = ["run", scene, *sets(dim=3, n=1000, n_ngb=40), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    snap = read_snapshot(out / "snapshot_0002.hdf5")
    assert snap.dim == 3 and snap.pos.shape == (1000, 3) and snap.parameters["dim"] == 3
    np.testing.assert_allclose(snap.mass, (1.5 if scene == "conduction" else 0.5) / 1000)
