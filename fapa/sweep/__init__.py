"""Push-recovery sweeps: many runs over scenes × plants × adaptation modes × pushes.

A TOML spec (format: experiments/sweeps/README.md) expands into cases, each
run at a list of push magnitudes or bisected on the magnitude, in worker
processes on a local pool or a Dask cluster; every run is stored as a Parquet
part file as it finishes, and ``summary.md`` gives the tolerated push per case.
"""

from fapa.sweep.bisection import Bisection, BisectionState, bisection_state
from fapa.sweep.cases import FORMAT_VERSION, Case, expand_cases, seed_offset
from fapa.sweep.outcomes import RUN_OUTCOMES, SURVIVED, survived
from fapa.sweep.report import CaseResult, cell, push_label, summarize, summary_markdown
from fapa.sweep.runner import SweepResult, default_runner, run_sweep
from fapa.sweep.spec import SweepSpec, load_spec, parse_spec
from fapa.sweep.storage import VOLATILE_COLUMNS, read_rows, sweep_info

__all__ = [
    "FORMAT_VERSION",
    "RUN_OUTCOMES",
    "SURVIVED",
    "VOLATILE_COLUMNS",
    "Bisection",
    "BisectionState",
    "Case",
    "CaseResult",
    "SweepResult",
    "SweepSpec",
    "bisection_state",
    "cell",
    "default_runner",
    "expand_cases",
    "load_spec",
    "parse_spec",
    "push_label",
    "read_rows",
    "run_sweep",
    "seed_offset",
    "summarize",
    "summary_markdown",
    "survived",
    "sweep_info",
]
