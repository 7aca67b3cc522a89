"""The ``jaxsph`` command line: a thin layer over the Python API (conventions.md).

    jaxsph run [--set key=value ...] [--out DIR] [--quiet]
    jaxsph scenes

Exit codes: 0 success, 2 bad input (one line naming the value), 1 numerical failure.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

SCENES = {
    "spinodal": "2D/3D spinodal decomposition, rho0 = 0.5 quenched to T0 (default 0.8), "
    "thermostat on; the embedded default (2D)",
}

RUN_KEYS = {"n": int, "t_end": float, "out_every": float, "seed": int, "dtype": str, "rho0": float}
DEFAULTS = {
    "dim": 2,
    "n_ngb": 30.0,
    "thermostat": True,
    "dt_max": 1e-3,
    "n": 1600,
    "t_end": 3.0,
    "out_every": 0.5,
    "seed": 0,
    "dtype": "float64",
    "rho0": 0.5,
    "T0": 0.8,
}


class InputError(ValueError):
    """Bad command-line input; the message is one line."""


def _parse_value(key, text, typ):
    try:
        if typ is bool:
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError
        return typ(text)
    except ValueError:
        raise InputError(f"invalid {key} = {text!r}: expected {typ.__name__}") from None


def parse_settings(pairs):
    """``key=value`` strings to a dict of typed values (Config fields and run keys)."""
    from .config import Config

    fields = {f.name: f.type for f in dataclasses.fields(Config)}
    types = {"int": int, "float": float, "bool": bool, "bool | None": bool}
    out = dict(DEFAULTS)
    for item in pairs or []:
        if "=" not in item:
            raise InputError(f"invalid --set {item!r}: use key=value")
        key, text = item.split("=", 1)
        if key in RUN_KEYS:
            out[key] = _parse_value(key, text, RUN_KEYS[key])
        elif key in fields:
            out[key] = _parse_value(key, text, types.get(fields[key], float))
        else:
            allowed = ", ".join(sorted(set(fields) | set(RUN_KEYS)))
            raise InputError(f"unknown key {key!r}: allowed keys are {allowed}")
    if out["dtype"] not in ("float32", "float64"):
        raise InputError(f"invalid dtype = {out['dtype']!r}: allowed float32 or float64")
    for key in ("n", "t_end", "out_every", "rho0"):
        if not out[key] > 0:
            raise InputError(f"invalid {key} = {out[key]!r}: allowed > 0")
    return out


def run_spinodal(settings, out_dir: Path, quiet: bool) -> int:
    """Run the spinodal scene, writing snapshots, series.csv and report.md into ``out_dir``."""
    import jax

    if settings["dtype"] == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    from . import __version__, integrate
    from .analysis import binodal, characteristic_lengths, phase_stats
    from .config import Config
    from .io import SeriesWriter, write_snapshot
    from .scenes.lattice import lattice
    from .state import internal_energy_total, kinetic_energy

    cfg_keys = {f.name for f in dataclasses.fields(Config)}
    cfg = Config(**{k: v for k, v in settings.items() if k in cfg_keys}).validate(settings["n"])
    dim = cfg.dim
    n_side = max(2, round(settings["n"] ** (1.0 / dim)))
    pos = lattice(n_side, dim, box=cfg.box, jitter=0.1, seed=settings["seed"])
    n = len(pos)
    dtype = jnp.float64 if settings["dtype"] == "float64" else jnp.float32
    mass = settings["rho0"] * cfg.box**dim / n
    t_wall = time.perf_counter()
    sim, carry = integrate.setup(cfg, pos, mass, T=cfg.T0, dtype=dtype)
    out_dir.mkdir(parents=True, exist_ok=True)
    params = {k: v for k, v in dataclasses.asdict(cfg).items()}
    params.update(
        scene="spinodal",
        version=__version__,
        seed=settings["seed"],
        dtype=settings["dtype"],
        kernel="wendland_c4",
        rho0=settings["rho0"],
    )
    series = SeriesWriter(out_dir)
    n_out = int(round(settings["t_end"] / settings["out_every"]))
    rho_c = 1.0 / (3.0 * cfg.b)
    for k in range(n_out + 1):
        if k:
            sim, carry = integrate.advance(sim, carry, k * settings["out_every"])
        s = carry.state
        pos_np, rho_np, T_np = (np.asarray(a, np.float64) for a in (s.pos, s.rho, s.T))
        write_snapshot(
            out_dir / f"snapshot_{k:04d}.hdf5",
            pos=s.pos,
            vel=s.vel,
            ids=s.ids,
            mass=s.mass,
            u=s.u,
            rho=s.rho,
            h=s.h,
            T=s.T,
            P=s.P,
            time=float(s.time),
            box=cfg.box,
            dim=dim,
            parameters=params,
        )
        st = phase_stats(rho_np, T_np, rho_c)
        xi_l, xi_v = characteristic_lengths(pos_np, rho_np, cfg.box, rho_c)
        ek, ei = float(kinetic_energy(s)), float(internal_energy_total(s))
        series.append(
            dict(
                time=float(s.time),
                step=int(s.step),
                dt=float(s.dt),
                E_kin=ek,
                E_int=ei,
                E_tot=ek + ei,
                T_mean=float(np.mean(T_np)),
                T_liq=st["T_mean_liq"],
                T_vap=st["T_mean_vap"],
                rho_med_liq=st["rho_med_liq"],
                rho_med_vap=st["rho_med_vap"],
                xi_l=xi_l,
                xi_v=xi_v,
                n_flagged=0,
            )
        )
        if not quiet and sys.stderr.isatty():
            el = time.perf_counter() - t_wall
            print(
                f"\rt = {float(s.time):.3f} / {settings['t_end']:g}  ({el:.0f} s)",
                end="",
                file=sys.stderr,
            )
    wall = time.perf_counter() - t_wall
    rv, rl, _ = binodal(cfg.T0, cfg.a, cfg.b, cfg.k_B)
    report = [
        "# jaxsph run report: spinodal",
        "",
        f"- particles: {n} ({dim}D), n_ngb = {cfg.n_ngb:g}, dtype {settings['dtype']}",
        f"- final time: {float(carry.state.time):.4g}, steps: {int(carry.state.step)}",
        f"- wall time: {wall:.1f} s",
        f"- mean T at the end: {float(np.mean(T_np)):.6f} (T0 = {cfg.T0})",
        f"- median liquid density: {st['rho_med_liq']:.4f} (binodal {rl:.4f})",
        f"- median vapour density: {st['rho_med_vap']:.4f} (binodal {rv:.4f})",
        f"- liquid particles: {st['n_liq']} of {n}; xi_l = {xi_l:.4f}, xi_v = {xi_v:.4f}",
    ]
    (out_dir / "report.md").write_text("\n".join(report) + "\n")
    if not quiet:
        print("\n".join(report[2:]))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="jaxsph", description="van der Waals SPH in JAX")
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scene (default: 2D spinodal with thermostat)")
    run.add_argument("scene", nargs="?", default="spinodal")
    run.add_argument("--set", action="append", metavar="KEY=VALUE", default=[])
    run.add_argument("--out", default="jaxsph_out")
    run.add_argument("--quiet", action="store_true")
    sub.add_parser("scenes", help="list the built-in scenes")
    try:
        args = ap.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    if args.command == "scenes":
        for name, text in SCENES.items():
            print(f"{name:12s} {text}")
        return 0
    from .config import ConfigError
    from .errors import SimulationError

    try:
        if args.scene not in SCENES:
            raise InputError(f"unknown scene {args.scene!r}: allowed {', '.join(SCENES)}")
        settings = parse_settings(args.set)
        return run_spinodal(settings, Path(args.out), args.quiet)
    except (InputError, ConfigError) as e:
        print(f"jaxsph: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"jaxsph: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
