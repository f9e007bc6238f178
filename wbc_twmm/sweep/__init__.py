"""Monte Carlo sweeps of the rough-floor study over floors, plants, gains, pushes and sensors, on any executor.

A :class:`Study` (a TOML or JSON file, ``docs/sweeps.md``) expands into cases; :func:`run_sweep` runs them on a local
process pool, in this process or on a Dask cluster, storing one row per case in SQLite (:class:`Store`) as it
finishes; :mod:`wbc_twmm.sweep.report` turns the rows into RRC's reductions with bootstrap confidence intervals and
figures, :mod:`wbc_twmm.sweep.threshold` bisects the largest push survived.

The names below are imported on first use (PEP 562), so that ``wbc-twmm --help`` (which imports
:mod:`wbc_twmm.sweep.cli`) loads no numerical package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_MODULES = {
    "SerialExecutor": "runner",
    "Store": "store",
    "Study": "study",
    "StudyError": "study",
    "SweepResult": "runner",
    "case_key": "study",
    "load_study": "study",
    "run_case": "case",
    "run_sweep": "runner",
    "study_from_dict": "study",
}
"""Public name -> the submodule that defines it."""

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

if TYPE_CHECKING:
    from .case import run_case
    from .runner import SerialExecutor, SweepResult, run_sweep
    from .store import Store
    from .study import Study, StudyError, case_key, load_study, study_from_dict


def __getattr__(name: str) -> Any:
    if name not in _MODULES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_MODULES[name]}", __name__), name)
    globals()[name] = value
    return value
