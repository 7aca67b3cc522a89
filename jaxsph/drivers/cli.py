"""``jaxsph`` command line: a thin layer over :mod:`jaxsph.scenes`, :mod:`jaxsph.drivers.run` and
:mod:`jaxsph.drivers.report` (docs/conventions.md, "Command line").

    jaxsph run [SCENE|FILE.toml] [--preset NAME] [--set key=value ...] [--out DIR]
               [--restart DIR] [--estimate] [--quiet]
    jaxsph scenes [NAME]
    jaxsph analyze DIR
    jaxsph --version

Exit codes: 0 success; 2 bad arguments or bad input (one line naming the bad value); 1 a run
stopped by a numerical failure (its one-line message; the last good snapshot is kept).

Keys that no scene knows, and preset names that no scene has, are refused before JAX is
imported (:func:`precheck_keys`), so a typo is reported in a fraction of a second, with the
closest known names.

A run with ``--preset`` (or ``--estimate``) prints one line after its set-up, before its first
step: the memory estimate of its neighbour lists and state and the time to t_end extrapolated
from steps timed at the start (:func:`jaxsph.drivers.run.start_estimate`, :func:`estimate_line`).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import tomllib
import warnings
from pathlib import Path
from typing import Any

from jaxsph import __version__, presets
from jaxsph.keys import KEY_DOCS, unknown_key_message

DEFAULT_SCENE = "default"
DEFAULT_OUT_ROOT = Path("runs")


def input_errors() -> tuple[type[Exception], ...]:
    """Errors that mean "bad input": exit code 2 with their one-line message (imported only
    when a command gets that far, since they load JAX)."""
    from jaxsph.config import ConfigError
    from jaxsph.io import CheckpointError, SeriesError, SnapshotError

    return (ConfigError, SnapshotError, CheckpointError, SeriesError)


class UsageError(Exception):
    """A command-line problem reported as one line with exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors raised as :class:`UsageError` instead of exiting."""

    def error(self, message):
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxsph`` argument parser (subcommands run, scenes, analyze)."""
    parser = _Parser(prog="jaxsph", description="Differentiable SPH of van der Waals fluids.")
    parser.add_argument("--version", action="version", version=f"jaxsph {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run a scene (default: the embedded 2D spinodal run)")
    run.add_argument("scene", nargs="?", help="scene name (see `jaxsph scenes`) or FILE.toml")
    run.add_argument(
        "--preset",
        metavar="NAME",
        help="lay a named preset over the scene's defaults (--set keys still win); "
        f"{', '.join(presets.preset_names())} ({presets.SUMMARIES['paper']})",
    )
    run.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter (any Config field or scene key); repeatable",
    )
    run.add_argument("--out", help="output directory (default: runs/SCENE, numbered if taken)")
    run.add_argument("--restart", metavar="DIR", help="continue the run in DIR from its checkpoint")
    run.add_argument(
        "--estimate",
        action="store_true",
        help="print the memory and time estimate after the set-up (a preset run always does)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress line")
    scenes = sub.add_parser("scenes", help="list the built-in scenes, or one scene's keys")
    scenes.add_argument("name", nargs="?", help="a scene: list its keys, defaults and meanings")
    analyze = sub.add_parser("analyze", help="recompute figures and report.md from snapshots")
    analyze.add_argument("dir", help="a run's output directory")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    try:
        args = build_parser().parse_args(argv)
        if args.command == "run":
            precheck_keys(args)
    except UsageError as err:
        return _fail(str(err), 2)
    except SystemExit as err:  # --help, --version
        return int(err.code or 0)
    command = {"run": _cmd_run, "scenes": _cmd_scenes, "analyze": _cmd_analyze}[args.command]
    # jax-md's list allocation scatters int64 into int32 (harmless; the same filter as pytest's)
    warnings.filterwarnings("ignore", "scatter inputs have incompatible types", FutureWarning)
    try:
        return command(args)
    except UsageError as err:
        return _fail(str(err), 2)
    except Exception as err:
        from jaxsph.engine.errors import SimulationError

        if isinstance(err, input_errors()):
            return _fail(str(err), 2)
        if isinstance(err, SimulationError):
            return _fail(str(err), 1)
        raise


def precheck_keys(args) -> None:
    """Refuse a ``--set`` or TOML key that no scene accepts, before anything imports JAX.

    The scene-specific check (a key another scene has) follows in :func:`jaxsph.scenes.resolve`.
    """
    given = dict(parse_sets(args.sets))
    scene = args.scene
    preset = args.preset
    if scene is not None and (scene.endswith(".toml") or Path(scene).is_file()):
        written = read_toml(Path(scene))
        name = written.pop("scene", DEFAULT_SCENE)
        from_file = written.pop("preset", None)
        preset = preset if preset is not None else from_file
        given = {**written, **given}
        where = f"{scene}"
    else:
        name = scene or DEFAULT_SCENE
        where = f"scene {name}"
    for key, value in given.items():
        if key == "preset":
            raise UsageError(f"invalid --set preset={value}: a preset is chosen with --preset NAME")
        if key not in KEY_DOCS:
            raise UsageError(unknown_key_message(key, value, where, KEY_DOCS))
    if preset is not None and (not isinstance(preset, str) or preset not in presets.PRESETS):
        raise UsageError(
            presets.unknown_preset_message(str(preset), str(name), presets.scene_presets(name))
        )


# ---------------------------------------------------------------------------------------------
# Subcommands


def _cmd_scenes(args) -> int:
    from jaxsph import scenes
    from jaxsph.scenes import resolve

    if args.name is not None:
        return _show_scene(scenes.get_scene(args.name))
    names = scenes.scene_names()
    width = max(len(n) for n in names)
    print(f"{'scene':<{width}}  dim  {'N':>7}  {'n_ngb':>5}  {'t_end':>6}  summary")
    for name in names:
        scene = scenes.get_scene(name)
        p = resolve(scene, {})
        dim, n, n_ngb, t_end = p["dim"], p["n"], p["n_ngb"], p["t_end"]
        print(f"{name:<{width}}  {dim:>2}D  {n:>7}  {n_ngb:>5g}  {t_end:>6g}  {scene.summary}")
    print("Defaults run on a laptop in minutes; --set dim=3 gives each scene's 3D defaults.")
    for preset in presets.preset_names():
        have = [n for n in names if preset in scenes.get_scene(n).presets]
        print(f"--preset {preset}: {presets.SUMMARIES[preset]}; for {', '.join(have)}.")
    print("`jaxsph scenes NAME` lists a scene's keys; docs/configuration.md has them all.")
    return 0


def _show_scene(scene) -> int:
    """``jaxsph scenes NAME``: its sizes per dimension and preset, then every key with its
    kind, default and meaning."""
    from jaxsph.drivers import reference as docs_reference

    other = 3 if scene.default_dim == 2 else 2
    print(f"{scene.name}: {scene.summary}")
    print(f"default: {docs_reference.scene_size(scene)}; set a key with --set KEY=VALUE")
    print(f"--set dim={other}: {docs_reference.scene_size(scene, {'dim': other})}")
    for preset in scene.presets:
        print(f"--preset {preset}: {docs_reference.preset_size(scene, preset)}")
    rows = [("key", "kind", "default", "allowed", "meaning")]
    rows += docs_reference.scene_rows(scene)
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for row in rows:
        cells = [row[i].ljust(widths[i]) for i in range(4)]
        print("  ".join([*cells, row[4]]).rstrip())
    return 0


def _cmd_analyze(args) -> int:
    from jaxsph.drivers import report

    where = Path(args.dir)
    if not where.is_dir():
        raise UsageError(f"invalid DIR = '{where}': allowed an existing output directory")
    path = report.analyze(where)
    print(f"jaxsph: wrote {path}")
    return 0


def _cmd_run(args) -> int:
    from jaxsph.drivers import launch, run

    overrides = parse_sets(args.sets)
    progress = None if args.quiet else ProgressLine(sys.stderr)
    if args.restart is not None:
        results = _restart(args, overrides, progress)
    else:
        name, preset, params = _resolve(args.scene, overrides, args.preset)
        if progress is not None:
            progress.members = _members_in_turn(name, params)
        _enable_dtype(params["dtype"])
        out = Path(args.out) if args.out else _default_out(name)
        _say(args.quiet, f"jaxsph: running {name}{_preset_note(preset, params)} into {out}")
        on_start = None
        if args.estimate or (preset is not None and not args.quiet):
            on_start = _print_estimate(progress)
        try:
            results = launch.run_scene(name, params, out, progress=progress, on_start=on_start)
        except run.OutputError as err:
            raise UsageError(str(err)) from None
        except OSError as err:
            raise UsageError(
                f"invalid out = '{out}': cannot write ({err.strerror or err})"
            ) from err
        finally:
            if progress is not None:
                progress.close()
    for r in results:  # each run's own wall time (a batched sweep's members share theirs)
        _say(
            args.quiet,
            f"jaxsph: done {r.outdir}: N = {r.n}, t = {r.time:.6g}, {r.steps} steps, "
            f"{r.wall_s:.1f} s; report {r.outdir / 'report.md'}",
        )
    return 0


def _members_in_turn(name: str, params) -> int:
    """How many runs the progress line sees one after another: a sweep's members, unless
    they run batched (one run)."""
    from jaxsph.scenes import registry

    spec = registry.get_scene(name)
    if spec.members is None or params.get("batched"):
        return 1
    return len(spec.members(dict(params)))


def _restart(args, overrides, progress):
    """``run --restart DIR``: only t_end may change; the scene comes from the checkpoint."""
    from jaxsph.drivers import launch, run

    where = Path(args.restart)
    if args.scene is not None:
        raise UsageError(f"invalid SCENE = '{args.scene}' with --restart: allowed none")
    if args.preset is not None:
        raise UsageError(
            f"invalid --preset {args.preset} with --restart: allowed none "
            "(the parameters come from the checkpoint)"
        )
    if args.estimate:
        raise UsageError("invalid --estimate with --restart: allowed only for a new run")
    if args.out is not None and Path(args.out).resolve() != where.resolve():
        raise UsageError(f"invalid --out = '{args.out}' with --restart: allowed only DIR itself")
    extra = sorted(set(overrides) - {"t_end"})
    if extra:
        key = extra[0]
        raise UsageError(
            f"invalid --set {key}={overrides[key]} with --restart: allowed only t_end "
            "(the other parameters come from the checkpoint)"
        )
    if not where.is_dir():
        raise UsageError(f"invalid --restart = '{where}': allowed an existing run directory")
    _enable_dtype(_restart_dtype(where))
    try:
        return launch.restart(where, t_end=overrides.get("t_end"), progress=progress)
    except run.OutputError as err:
        raise UsageError(str(err)) from None
    finally:
        if progress is not None:
            progress.close()


def _restart_dtype(where: Path) -> str:
    """The dtype of the run (or first started sweep member) in ``where``."""
    import json

    from jaxsph.drivers import run

    sweep = where / run.SWEEP_INFO_NAME
    if sweep.is_file():
        try:
            return str(json.loads(sweep.read_text())["parameters"]["dtype"])
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise UsageError(
                f"invalid --restart = '{where}': unreadable sweep.json ({err})"
            ) from None
    meta = run.read_checkpoint_meta(where / run.CHECKPOINT_NAME)
    return str(meta["config"]["parameters"]["dtype"])


# ---------------------------------------------------------------------------------------------
# Parameters


def parse_sets(items: list[str]) -> dict[str, str]:
    """``["key=value", …]`` as a dict (later repeats win); UsageError for a malformed item."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UsageError(f"invalid --set {item!r}: allowed KEY=VALUE, e.g. --set n=2000")
        out[key] = value.strip()
    return out


def read_toml(path: Path) -> dict[str, Any]:
    """Top-level keys of a TOML parameter file (same keys as --set, plus ``scene``)."""
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except OSError as err:
        raise UsageError(f"invalid FILE = '{path}': cannot read ({err.strerror or err})") from None
    except tomllib.TOMLDecodeError as err:
        raise UsageError(f"invalid FILE = '{path}': not TOML ({err})") from None
    for key, value in data.items():
        if isinstance(value, dict):
            raise UsageError(f"invalid key {key!r} in {path}: allowed top-level keys, no tables")
    return data


def _resolve(scene_arg: str | None, overrides: dict[str, str], preset: str | None = None):
    """(scene name, preset, resolved parameters) from the SCENE/FILE argument, ``--preset``
    (else a TOML file's ``preset``) and --set overrides."""
    from jaxsph import scenes

    values: dict[str, Any] = {}
    name = DEFAULT_SCENE
    if scene_arg is not None and (scene_arg.endswith(".toml") or Path(scene_arg).is_file()):
        values = read_toml(Path(scene_arg))
        name = values.pop("scene", DEFAULT_SCENE)
        if not isinstance(name, str):
            raise UsageError(f"invalid scene = {name!r} in {scene_arg}: allowed a scene name")
        written = values.pop("preset", None)
        if written is not None and not isinstance(written, str):
            raise UsageError(f"invalid preset = {written!r} in {scene_arg}: allowed a preset name")
        preset = preset if preset is not None else written
    elif scene_arg is not None:
        name = scene_arg
    scene = scenes.get_scene(name)
    return name, preset, scenes.resolve(scene, {**values, **overrides}, preset=preset)


def _enable_dtype(dtype: str) -> None:
    """float64 runs need x64 switched on before any array is made; compiled steps are cached
    on disk (``$JAXSPH_CACHE_DIR/xla``, else ``~/.cache/jaxsph/xla``) unless a JAX compilation
    cache is already configured."""
    import jax

    from jaxsph.io.cache_dir import default_cache_dir

    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    if jax.config.jax_compilation_cache_dir is None:
        jax.config.update("jax_compilation_cache_dir", str(default_cache_dir() / "xla"))


def _default_out(scene: str) -> Path:
    """``runs/SCENE``, or ``runs/SCENE-2``, ``-3`` … when taken."""
    base = DEFAULT_OUT_ROOT / scene
    candidate, k = base, 1
    while candidate.exists() and any(candidate.iterdir()):
        k += 1
        candidate = base.with_name(f"{scene}-{k}")
    return candidate


# ---------------------------------------------------------------------------------------------
# Output


def _preset_note(preset: str | None, params: dict[str, Any]) -> str:
    """`` (preset paper: 3D, N = 100000, n_ngb = 250, float32, compact_skin = none)`` or ''."""
    if preset is None:
        return ""
    skin = params["compact_skin"]
    return (
        f" (preset {preset}: {params['dim']}D, N = {params['n']}, n_ngb = {params['n_ngb']:g}, "
        f"{params['dtype']}, compact_skin = {'none' if skin is None else f'{skin:g}'})"
    )


def estimate_line(est) -> str:
    """The one line a :class:`jaxsph.drivers.run.StartEstimate` is printed as."""
    m, gb = est.memory, 1e9
    who = "" if est.members == 1 else f" for {est.members} members at once"
    where = "" if est.outdir is None else f" ({est.outdir})"
    return (
        f"jaxsph: estimate{where}: memory {m.bytes / gb:.3g} GB{who} of "
        f"{est.available / gb:.3g} GB available (search {m.search / gb:.2g}, lists "
        f"{m.lists / gb:.2g}, passes {m.passes / gb:.2g}, state {m.state / gb:.2g} GB); time "
        f"{_duration(est.seconds)} to t_end = {est.t_end:g} ({est.steps:.4g} steps at dt = "
        f"{est.dt:.3g}, {est.step_s:.3g} s each as timed over {est.probe_steps} steps after "
        "the set-up; outputs not counted, longer if dt shrinks)"
    )


def _print_estimate(progress):
    """An ``on_start`` that writes :func:`estimate_line` to stderr (on its own line)."""

    def show(est) -> None:
        if progress is not None:
            progress.close()
        print(estimate_line(est), file=sys.stderr, flush=True)

    return show


def _fail(message: str, code: int) -> int:
    line = " ".join(str(message).split())  # exactly one line
    print(f"jaxsph: error: {line}", file=sys.stderr)
    return code


def _say(quiet: bool, message: str) -> None:
    if not quiet:
        print(message, file=sys.stderr)


class ProgressLine:
    """Progress of a run: simulated time, steps/s and ETA, after every output.

    On a terminal one line is updated in place; elsewhere (a notebook, a batch log) a plain
    line is written at most every ``every`` seconds. ``members`` > 1: the runs of a sweep,
    one after another; each new run (its step count back to that of a start) restarts the
    rate and the ETA, and the line says which member it is.
    """

    def __init__(self, stream, *, members: int = 1, every: float = 10.0, tty=None):
        self.stream = stream
        self.tty = bool(stream.isatty()) if tty is None else tty
        self.members, self.every = members, every
        self.member = 0
        self.start = None
        self.last_step = -1
        self.printed = -math.inf
        self.shown = False
        self.staged = None  # (text, wall time) of the stage under way before the first output

    def stage(self, text: str) -> None:
        """A stage before the first output begins (building the start, the set-up, the
        compilation): one line, with the time the stage before it took."""
        now = time.perf_counter()
        self.close()
        took = "" if self.staged is None else _took(now - self.staged[1])
        self.stream.write(f"jaxsph: {text}{took}\n")
        self.stream.flush()
        self.staged = (text, now)

    def __call__(self, t: float, step: int, t_end: float) -> None:
        now = time.perf_counter()
        if self.start is None or step < self.last_step:  # the first output of a run
            self.close()
            self.member += 1
            self.start, self.last_step, self.printed = (now, t, step), step, now
            if self.staged is not None:  # the end of the stages before it
                who = f"member {self.member} of {self.members}: " if self.members > 1 else ""
                took = _took(now - self.staged[1])
                self.stream.write(f"jaxsph: {who}first output at t = {t:.4g}{took}\n")
                self.stream.flush()
                self.staged = None
            return
        self.last_step = step
        wall0, t0, step0 = self.start
        elapsed = max(now - wall0, 1e-9)
        rate = (step - step0) / elapsed
        eta = (t_end - t) * elapsed / (t - t0) if t > t0 else math.inf
        who = f"member {self.member} of {self.members}: " if self.members > 1 else ""
        text = f"{who}t = {t:.4g} / {t_end:.4g}  {rate:7.1f} steps/s  ETA {_duration(eta)}"
        if self.tty:
            self.stream.write(f"\r{text}   ")
            self.shown = True
        elif now - self.printed >= self.every:
            self.stream.write(f"jaxsph: {text}\n")
            self.printed = now
        self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False


def _took(seconds: float) -> str:
    return f" (the last stage took {_duration(seconds)})"


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s"


if __name__ == "__main__":
    sys.exit(main())
