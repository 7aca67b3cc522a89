"""Reproduction of Pütz & Nielaba, PRE 91, 032303 (2015) at a chosen scale.

The paper's experiments, each an ordinary ``jaxsph run`` of a registered scene
(:func:`jaxsph.drivers.launch.run_scene`), compared with the paper's numbers in a Markdown report:

- **conduction** (Sec. III A, docs/equations.md §8): the static slab (rho0 = 1.5,
  T 0.8 | 1.0), with and without the thermostat; binned T(x) against the analytic
  two-interface solution per N;
- **spinodal decomposition** (Sec. III B) at rho0 = 0.5 quenched to T0: T0 = 0.8 with and
  without thermostat (t_D, Table I exponents, late T, late phase densities against the
  binodal) and the quench sweep with thermostat (t_D, t_xi, t_x against the quench depth,
  Table II exponents, E_kin peaks, nucleation at T0 = 1.1).

Modules: :mod:`.paper` (the paper's numbers), :mod:`.scales` (plans, scales, experiments),
:mod:`.runs` (running and reading back run directories), :mod:`.analyse` (derived quantities),
:mod:`.tables` (the main table), :mod:`.discussion` (remarks), :mod:`.figures`, :mod:`.report`.

Library use::

    from jaxsph import reproduction as rp
    records = rp.run_all("small", "out/")      # out/<experiment>/ run dirs + out/report.md
    rp.write_report(rp.load_results("out/"), "out/", rp.SCALES["small"])   # rebuild

Every experiment leaves ``out/<name>/`` with snapshots, series.csv, checkpoint.hdf5 and
run.json: ``jaxsph analyze out/<name>`` and ``jaxsph run --restart out/<name>`` work on it.
"""

from jaxsph.reproduction.analyse import (
    analyse_conduction,
    analyse_spinodal,
    analyse_sweep,
    phase_balance,
)
from jaxsph.reproduction.paper import (
    ENERGY_BALANCE_T_NT,
    PAPER_FIG10,
    PAPER_T0S,
    PAPER_T_D_08,
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    RHO_C,
    T_C,
    energy_balance_temperature,
    epsilon,
    paper_t_D,
    paper_t_xi,
)
from jaxsph.reproduction.record import Record
from jaxsph.reproduction.report import write_report
from jaxsph.reproduction.runs import load_record, load_results, run_all, run_experiment, run_info
from jaxsph.reproduction.scales import (
    SCALES,
    ConductionPlan,
    Experiment,
    Scale,
    SpinodalPlan,
    experiments,
    scene_parameters,
)
from jaxsph.reproduction.tables import main_rows

__all__ = [
    "ENERGY_BALANCE_T_NT",
    "PAPER_FIG10",
    "PAPER_T0S",
    "PAPER_TABLE_I",
    "PAPER_TABLE_II",
    "PAPER_T_D_08",
    "RHO_C",
    "SCALES",
    "T_C",
    "ConductionPlan",
    "Experiment",
    "Record",
    "Scale",
    "SpinodalPlan",
    "analyse_conduction",
    "analyse_spinodal",
    "analyse_sweep",
    "energy_balance_temperature",
    "epsilon",
    "experiments",
    "load_record",
    "load_results",
    "main_rows",
    "paper_t_D",
    "paper_t_xi",
    "phase_balance",
    "run_all",
    "run_experiment",
    "run_info",
    "scene_parameters",
    "write_report",
]

from jaxsph.core.lazy import lazy_attributes  # noqa: E402 (submodules not imported above)

__getattr__ = lazy_attributes(__name__)
