"""Our full-physics step beside PySPH on a 3D Taylor-Green peer case, in one command.

    python benchmarks/pysph_peer.py [--pysph-python PYTHON | --pysph-venv DIR]
        [--script benchmarks/pysph_tgv3d.py] [--repeat 2] [--steps 200]

PySPH side: ``pysph_tgv3d.py`` (PySPH 1.0b2, WCSPH 3D periodic Taylor-Green, 27^3 = 19,683
particles, ~65 neighbours) with ``--openmp`` and OMP_NUM_THREADS=2, run for 55 and for 5 steps;
(t_55 - t_5) / 50 is its step, start-up and code generation subtracted (an untimed 5-step run
first fills PySPH's compiled-code cache). Our side: ``step_throughput.py``'s measurement of the
spinodal step (same N, N_ngb 64, float32, thermostat, kappa 0.01, alpha 1). The two alternate
(PySPH, ours, PySPH, ...) so that a busy machine hits both alike; the ratio is of the best of
each. PySPH is looked for in ``--pysph-python``, else ``--pysph-venv``/bin/python, else
$PYSPH_VENV/bin/python, else this interpreter; without it, one line says so and only ours
runs. It is not a dependency of jaxsph: install it into an environment of its own
(``pip install pysph==1.0b2``). ``--script`` is the PySPH case, by default
``benchmarks/pysph_tgv3d.py`` beside this file.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "pysph_tgv3d.py")


def find_pysph(explicit: str | None, venv: str | None = None) -> str | None:
    """An interpreter that imports pysph (``explicit``, then ``venv``/bin/python, then
    $PYSPH_VENV/bin/python, then this one), or None."""
    cands = [explicit] if explicit else []
    for root in (venv, os.environ.get("PYSPH_VENV")):
        if root:
            cands.append(os.path.join(root, "bin", "python"))
    cands.append(sys.executable)
    for py in cands:
        if py and os.path.exists(py):
            ok = subprocess.run([py, "-c", "import pysph"], capture_output=True).returncode == 0
            if ok:
                return py
    return None


def pysph_run(py: str, script: str, steps: int, nx: int, threads: int) -> float:
    """Wall seconds of one PySPH run of ``steps`` steps (OpenMP, ``threads`` threads)."""
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    with tempfile.TemporaryDirectory() as out:
        cmd = [py, script, "--nx", str(nx), "--max-steps", str(steps), "--disable-output"]
        cmd += ["--openmp", "-d", out]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=out)
        wall = time.perf_counter() - t0
    if p.returncode:
        raise RuntimeError(f"PySPH failed: {(p.stderr or p.stdout).strip()[-300:]}")
    return wall


def pysph_step(py, script, nx, threads, long=55, short=5) -> float:
    """Seconds per PySPH step, (t_long - t_short) / (long - short)."""
    t_long = pysph_run(py, script, long, nx, threads)
    t_short = pysph_run(py, script, short, nx, threads)
    return (t_long - t_short) / (long - short)


class Ours:
    """Our step on the peer case, compiled once; :meth:`step_s` times one chunk."""

    def __init__(self, n_side: int, steps: int):
        import jax.numpy as jnp

        sys.path.insert(0, HERE)
        import step_throughput as st

        self.st = st
        _, self.sim, carry, self.params, _ = st.build(n_side, 3, jnp.float32, 64.0, 3)
        self.compiled = st.compile_chunk(self.sim, carry, self.params, steps)[0]
        self.warm, _ = st.run_chunk(self.compiled, carry, self.params)
        self.steps = steps

    def step_s(self) -> float:
        out, wall = self.st.run_chunk(self.compiled, self.warm, self.params)
        return wall / (int(out.state.step) - int(self.warm.state.step))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pysph-python", default=None, help="an interpreter that imports pysph")
    ap.add_argument("--pysph-venv", default=None, help="a virtual environment holding pysph")
    ap.add_argument("--script", default=SCRIPT, help="the PySPH case (default: %(default)s)")
    ap.add_argument("--nx", type=int, default=27)
    ap.add_argument("--threads", type=int, default=2, help="OMP_NUM_THREADS for PySPH")
    ap.add_argument("--repeat", type=int, default=2, help="PySPH/ours alternations")
    ap.add_argument("--steps", type=int, default=200, help="our timed chunk")
    args = ap.parse_args(argv)
    py = find_pysph(args.pysph_python, args.pysph_venv)
    n = args.nx**3
    if py is None or not os.path.exists(args.script):
        why = "PySPH is not installed" if py is None else f"no {args.script}"
        print(f"{why} (pip install pysph==1.0b2 into a venv, --pysph-venv DIR): running only ours")
        t = min(Ours(args.nx, args.steps).step_s() for _ in range(1))
        print(f"ours: {n / t:,.0f} particle-steps/s ({1e3 * t:.2f} ms/step)")
        return
    print(f"PySPH: {py}, OMP_NUM_THREADS={args.threads}, N = {n}")
    pysph_run(py, args.script, 5, args.nx, args.threads)  # code generation and compile cache
    me = Ours(args.nx, args.steps)
    theirs, mine = [], []
    for i in range(args.repeat):
        theirs.append(pysph_step(py, args.script, args.nx, args.threads))
        print(f"  round {i}: PySPH {1e3 * theirs[-1]:.2f} ms/step", flush=True)
        mine.append(me.step_s())
        print(f"  round {i}: ours  {1e3 * mine[-1]:.2f} ms/step ({args.steps} steps)", flush=True)
    theirs.append(pysph_step(py, args.script, args.nx, args.threads))
    print(f"  last:    PySPH {1e3 * theirs[-1]:.2f} ms/step")
    t_p, t_o = min(theirs), min(mine)
    print(f"PySPH 1.0b2 TGV3D    {n / t_p:12,.0f} particle-steps/s (best of {len(theirs)})")
    print(f"jaxsph spinodal      {n / t_o:12,.0f} particle-steps/s (best of {len(mine)})")
    spread = max(theirs) / min(theirs)
    print(f"ratio ours/PySPH     {t_p / t_o:.2f}x (goal >= 15x; PySPH spread {spread:.2f}x)")


if __name__ == "__main__":
    main()
