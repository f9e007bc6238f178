"""``wbc-twmm sweep STUDY [--workers N] [--scheduler tcp://HOST:8786] [--out DIR]``: run a study, write its report.

:func:`register` adds the subcommand to ``wbc-twmm`` (listed in :data:`wbc_twmm.cli.COMMANDS`); this module
imports only the standard library, and the sweep's modules are imported when the command runs. Exit status (from
:func:`wbc_twmm.cli.main`): 0 done (failed or fallen cases are rows, not errors), 2 a bad study file, option or
scheduler (one line on stderr, before any simulation), 130 / 143 interrupted by SIGINT / SIGTERM (the rows stored so
far are kept; rerunning resumes).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from .. import cli_types


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``sweep``, its arguments and its handler to the ``wbc-twmm`` subcommands; returns its parser."""
    parser = subparsers.add_parser(
        "sweep",
        help="run a study (floors x plants x gains x pushes x sensors) on local cores or a Dask cluster",
        description="Run every case of STUDY (a .toml or .json study file, docs/sweeps.md) not yet in "
        "DIR/sweep.sqlite, storing each row as it finishes, then write summary.md/.json, rows.csv and the figures to "
        "DIR. An interrupted sweep resumes when rerun.",
    )
    parser.add_argument("study", type=Path, metavar="STUDY", help="the study file (.toml or .json)")
    parser.add_argument(
        "--workers",
        type=cli_types.positive_int,
        default=os.cpu_count() or 1,
        help="local processes (default: all cores)",
    )
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://HOST:8786")
    parser.add_argument(
        "--out", type=cli_types.output_path, default=None, help="output folder (default: out/sweep/STUDY_NAME)"
    )
    parser.add_argument("--retry-errors", action="store_true", help="rerun the cases whose stored status is error")
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    parser.set_defaults(handler=sweep_command)
    return parser


def _dask_executor(address: str):
    """(executor, client, threads) of the Dask scheduler at ``address``; raises UsageError with one line."""
    from ..cli import UsageError

    try:
        from dask.distributed import Client
    except ImportError:
        raise UsageError("argument --scheduler: needs Dask: pip install -e '.[dask]'") from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as err:
        raise UsageError(f"argument --scheduler: cannot connect to {address} ({type(err).__name__})") from None
    threads = sum(client.nthreads().values())
    if threads == 0:
        client.close()
        raise UsageError(f"argument --scheduler: {address} has no workers")
    return client.get_executor(), client, threads


def sweep_command(args: argparse.Namespace) -> int:
    """``wbc-twmm sweep``: check the study and the output folder, run the cases, print the summary, write the report.

    Raises:
        UsageError: a bad study file, an output path that is not a folder, an unusable scheduler.
    """
    from ..cli import UsageError
    from .report import format_summary, summarise, write_report
    from .runner import run_sweep
    from .study import StudyError, load_study

    try:
        study = load_study(args.study)
    except StudyError as err:
        raise UsageError(f"argument STUDY: {err}") from None
    out = args.out or Path("out") / "sweep" / study.name
    if out.exists() and not out.is_dir():
        raise UsageError(f"argument --out: {out} exists and is not a folder")
    client, executor, threads = None, None, args.workers
    if args.scheduler is not None:
        executor, client, threads = _dask_executor(args.scheduler)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "study.json").write_text(json.dumps(study.as_dict(), indent=2, sort_keys=True) + "\n")
        result = run_sweep(
            study,
            executor,
            out / "sweep.sqlite",
            workers=args.workers,
            max_in_flight=2 * threads,
            progress=args.progress,
            rerun=("lost", "error") if args.retry_errors else ("lost",),
        )
    finally:
        if client is not None:
            client.close()
    print(f"{len(result.computed)} case(s) run, {len(result.skipped)} already stored, {len(result.rows)} in all")
    summary = summarise(result.rows, study.group_by)
    print(format_summary(summary))
    written = write_report(result.rows, study.group_by, out)
    print(f"wrote {', '.join(p.name for p in written)} to {out}/")
    return 0
