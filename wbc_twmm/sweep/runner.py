"""Run a study's cases on any ``concurrent.futures.Executor``, storing each row as soon as its case ends.

- The default executor is a ``ProcessPoolExecutor`` of ``workers`` local processes (``spawn`` start method: no
  forked copy of the parent's threads). Any other executor works, e.g. Dask's
  ``dask.distributed.Client(...).get_executor()``; :class:`SerialExecutor` runs the cases in this process.
- Cases already in the store are skipped, so an interrupted sweep resumes and a finished one costs nothing.
- At most ``max_in_flight`` cases are submitted at a time; a case whose future fails (its worker was killed: a
  ``BrokenProcessPool``, a lost Dask worker) is resubmitted, up to ``max_attempts`` submissions, after which it is a
  row of status ``lost``. A broken process pool is replaced by a new one.
- The case function (:func:`~wbc_twmm.sweep.case.run_case`) never raises: a failing case is a row of status
  ``error``.
"""

from __future__ import annotations

import multiprocessing
import os
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from .case import run_case
from .store import Store
from .study import Study, case_key, load_study


class SerialExecutor(Executor):
    """An executor that runs each submitted call at once, in the calling process (for debugging and tests)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:  # noqa: D102 (Executor.submit)
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as err:  # noqa: BLE001 - handed to the future, as an executor does
            future.set_exception(err)
        return future


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        rows: every case's row of the study (this run's and earlier ones), sorted by key (:meth:`Store.rows`).
        computed: keys of the cases run by this call.
        skipped: keys that were already in the store.
        store: the database file.
    """

    rows: list[dict]
    computed: list[str]
    skipped: list[str]
    store: Path


def _process_pool(workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


def run_sweep(
    study: Study | str | Path,
    executor: Executor | None = None,
    store: Store | str | Path = "sweep.sqlite",
    *,
    workers: int | None = None,
    max_in_flight: int | None = None,
    max_attempts: int = 3,
    progress: bool = True,
    on_row: Callable[[str, dict], None] | None = None,
    rerun: Sequence[str] = ("lost",),
    case_function: Callable[[dict], dict] = run_case,
) -> SweepResult:
    """Run every case of ``study`` that the store does not hold yet.

    Args:
        study: a :class:`Study` or a study file.
        executor: where the cases run (``None``: a local process pool of ``workers``, shut down at the end).
        store: the :class:`Store` or its database file.
        workers: processes of the default pool (default ``os.cpu_count()``), and the size of a replacement pool.
        max_in_flight: cases submitted at a time (default 2·``workers``); give at least the cluster's worker count.
        max_attempts: submissions of a case before a lost worker makes it a ``lost`` row.
        progress: a tqdm bar over the cases, with an ETA.
        on_row: called as ``on_row(key, row)`` in this process after each row is stored.
        rerun: statuses of stored rows to run again (default: ``lost``, a case whose workers kept dying; add
            ``error`` to retry cases that raised, e.g. after a fix).
        case_function: the module-level function a case runs (tests substitute one).

    Returns:
        The :class:`SweepResult`.

    Raises:
        ValueError: a bad ``workers``, ``max_in_flight`` or ``max_attempts``.
        StudyError: a bad study file.
    """
    study = study if isinstance(study, Study) else load_study(study)
    workers = (os.cpu_count() or 1) if workers is None else workers
    for name, value in (("workers", workers), ("max_attempts", max_attempts)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    window = 2 * workers if max_in_flight is None else max_in_flight
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise ValueError(f"max_in_flight must be a positive integer, got {max_in_flight!r}")
    cases = {case_key(c): c for c in study.cases()}
    own_store = not isinstance(store, Store)
    db = Store(store) if own_store else store
    try:
        skipped = sorted(r["key"] for r in db.rows(cases) if r["status"] not in rerun)
        sweep = _Sweep(study.name, cases, db, workers, max_attempts, case_function, on_row)
        queue = [k for k in cases if k not in set(skipped)]
        if queue:
            bar = tqdm(total=len(cases), initial=len(skipped), unit="case", desc=study.name, disable=not progress)
            try:
                sweep.run(queue, executor, window, bar)
            finally:
                bar.close()
        return SweepResult(db.rows(cases), sweep.computed, skipped, db.path)
    finally:
        if own_store:
            db.close()


class _Sweep:
    """The submission loop of :func:`run_sweep`: a window of futures, rows stored as they finish, retries."""

    def __init__(self, name, cases, db, workers, max_attempts, case_function, on_row) -> None:
        self.name, self.cases, self.db = name, cases, db
        self.workers, self.max_attempts = workers, max_attempts
        self.case_function, self.on_row = case_function, on_row
        self.computed: list[str] = []

    def run(self, keys: list[str], executor: Executor | None, window: int, bar: tqdm) -> None:
        """Run ``keys`` on ``executor`` (a pool of its own if ``None``) until each has a row."""
        queue, attempts = deque(keys), dict.fromkeys(keys, 0)
        owned = executor is None
        pool = _process_pool(self.workers) if owned else executor
        in_flight: dict[Future, str] = {}
        try:
            while queue or in_flight:
                broken = False
                while queue and len(in_flight) < window:
                    key = queue.popleft()
                    try:
                        future = pool.submit(self.case_function, self.cases[key])
                    except BrokenProcessPool:
                        queue.appendleft(key)
                        broken = True
                        break
                    attempts[key] += 1
                    in_flight[future] = key
                done = wait(in_flight, return_when=FIRST_COMPLETED).done if in_flight and not broken else ()
                for future in done:
                    key = in_flight.pop(future)
                    try:
                        row = future.result()
                    except Exception as err:  # the worker failed, not the case (run_case never raises)
                        broken = broken or isinstance(err, BrokenProcessPool)
                        if attempts[key] < self.max_attempts:
                            queue.append(key)
                            continue
                        row = {"status": "lost", "error": f"worker lost on each of {attempts[key]} attempts: {err!r}"}
                    self._store(key, row, attempts[key], bar)
                if broken:  # the futures still in flight fail with the old pool and are resubmitted to the new one
                    if not (owned or isinstance(pool, ProcessPoolExecutor)):
                        raise RuntimeError("the executor is broken and is not a process pool that can be replaced")
                    pool.shutdown(wait=False, cancel_futures=True)
                    pool, owned = _process_pool(self.workers), True
        finally:
            if owned:
                pool.shutdown(wait=False, cancel_futures=True)

    def _store(self, key: str, row: dict, attempts: int, bar: tqdm) -> None:
        self.db.put(key, self.name, self.cases[key], row, attempts)
        self.computed.append(key)
        bar.update()
        if self.on_row is not None:
            self.on_row(key, row)
