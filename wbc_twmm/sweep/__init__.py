"""Monte Carlo sweeps of the rough-floor study over floors, plants, gains, pushes and sensors, on any executor.

A :class:`Study` (a TOML or JSON file, ``docs/sweeps.md``) expands into cases; :func:`run_sweep` runs them on a local
process pool, in this process or on a Dask cluster, storing one row per case in SQLite (:class:`Store`) as it
finishes; :func:`summarise` and :func:`write_report` turn the rows into RRC's reductions with bootstrap confidence
intervals and figures.
"""

from .case import run_case
from .runner import SerialExecutor, SweepResult, run_sweep
from .store import Store
from .study import Study, StudyError, case_key, load_study, study_from_dict

__all__ = [
    "SerialExecutor",
    "Store",
    "Study",
    "StudyError",
    "SweepResult",
    "case_key",
    "load_study",
    "run_case",
    "run_sweep",
    "study_from_dict",
]
