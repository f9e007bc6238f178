"""The ``wbc-twmm`` command: run the paper's studies, replay and plot logs, analyse the gains, benchmark.

::

    wbc-twmm run rough-floor [--out DIR] [--plates X0:LEN:THICK,...] [--duration S] [--method paper|nullspace|qp]
                             [--no-rrc | --rrc-only] [--view] [--seed N] [--noise] [--no-progress]
                             [--kvd-hf K] [--kvd-hf-corner W] [--accelerometer H] [--body-angle-crossover W]
                             [--design paper|enhanced|all]
    wbc-twmm run paper-sim   [--out DIR] [--lines 1,2,3,4] [--duration S] [--method ...] [--no-progress]
    wbc-twmm replay LOG.npz  [--out FILE.html] [--fps F] [--serve] [--port N]
    wbc-twmm plot LOG.npz [LOG.npz ...] [--out DIR]
    wbc-twmm analyze         [--no-certificate]
    wbc-twmm bench           [--only plant|controller|stack]

``examples/rough_floor.py`` is :func:`rough_floor_main` and ``examples/parameter_variation.py`` is
:func:`paper_sim_main`: the same code as ``run rough-floor`` and ``run paper-sim``.

This module is the command line only: what it prints and writes comes from the library (:mod:`wbc_twmm.report`,
:mod:`wbc_twmm.logs`, :mod:`wbc_twmm.outputs`, :mod:`wbc_twmm.viewer`, :mod:`wbc_twmm.plots`). It imports nothing
but the standard library at module level: ``wbc-twmm --help`` loads no numerical package, and each command imports
what it needs when it runs (``bench/cli_startup.py`` measures it).

Outputs: ``run`` and ``plot`` write their files as one set (:mod:`wbc_twmm.outputs`): staged beside the output
folder and swapped in when complete, with a manifest ``runset.json``; an interrupted or failed run leaves the
earlier set as it was. The output folder is checked before any simulation.

Exit status: 0 done (also when a run fell: its status is in the table and in ``summary.json``), 1 an unusable log
file, a failed benchmark or a failed write (one line on stderr), 2 bad arguments or an unusable output path (one
line on stderr, before any simulation), 130 interrupted by SIGINT (Ctrl-C), 143 by SIGTERM, at any stage, the
imports included (one line on stderr, no traceback). ``replay --serve`` stops serving on SIGINT or SIGTERM with 0.

Adding a command: list it in :data:`COMMANDS` as ``NAME: (MODULE, HELP)``. ``wbc-twmm --help`` shows NAME and
HELP without importing MODULE; when NAME is on the command line, MODULE is imported and its
``register(subparsers)`` is called with a stand-in whose ``add_parser(NAME, description=...)`` returns NAME's own
parser, so the usual ``register`` (add the parser, its arguments and ``set_defaults(handler=COMMAND)``) works
unchanged, and MODULE may import what it likes. ``COMMAND(args) -> int`` returns the exit status (raise
:class:`UsageError` for a bad argument found late). It runs under this module's signal handling: SIGINT and SIGTERM
raise :class:`Interrupted` (a ``KeyboardInterrupt``); a command that catches it and returns 130 or 143 prints its
own message. Within this module, ``add_parser(NAME, configure=FUNCTION)`` defers ``FUNCTION(parser)`` (the
arguments) the same way. An option of ``run rough-floor`` goes in :func:`_add_rough_floor_arguments` and is read in
:func:`run_rough_floor`.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import functools
import gc
import importlib
import math
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn

from . import cli_types

NOISE = {"body_angle_noise": 2.0e-4, "body_rate_noise": 2.0e-3}
"""Sensor noise of ``--noise``: inclinometer 0.2 mrad and gyro 2 mrad/s standard deviations (Gaussian)."""
ACCELEROMETER_CROSSOVER = 0.5
"""Body-angle estimator crossover [rad/s] with ``--accelerometer`` (docs/results.md, "Sensor noise and bias")."""

ROUGH_FLOOR_RUNS = (("with_rrc", "with RRC", True), ("without_rrc", "without RRC", False))
"""(file stem, label, rrc) of the rough-floor study's two runs."""

DESIGN_RUNS = (
    ("without_rrc", "paper baseline", "paper", False),
    ("with_rrc", "paper + RRC", "paper", True),
    ("enhanced", "enhanced", "enhanced", True),
)
"""(file stem, label, design, rrc) of ``run rough-floor --design all``: the designs side by side (issue #17)."""

BENCHMARKS = {"plant": "plant_step.py", "controller": "controller_tick.py", "stack": "stack_tick.py"}
"""``bench --only`` name -> script in the repository's ``bench/`` folder."""

COMMANDS = {
    "sweep": ("wbc_twmm.sweep.cli", "run a study (floors x plants x gains x pushes x sensors) on local cores or Dask"),
}
"""Subcommands of other modules: name -> (module with ``register(subparsers)``, one-line help); see the docstring."""

EXIT_INTERRUPTED = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""Exit status of a run stopped by a signal: 128 + its number."""

_BENCH_DIR = Path(__file__).resolve().parents[1] / "bench"


# -- signals --------------------------------------------------------------------------------------------------------
class Interrupted(KeyboardInterrupt):
    """Raised in the main thread by SIGINT or SIGTERM while a command runs.

    Attributes:
        signum: the signal's number.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_RECEIVED: list[int] = []
"""Signals received while the current command runs (the first one decides the exit status)."""


@contextlib.contextmanager
def _signals_interrupt() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` in this block; a second signal is only recorded (cleanup runs).

    A compiled extension may turn the exception into another one (pybind11 reports "incompatible function
    arguments" when a signal lands while it converts arguments) or swallow it: the signal is recorded in
    :data:`_RECEIVED` all the same, :func:`_check_interrupted` raises it again before a set is committed, and
    :func:`_run` exits with its status whatever the exception.
    """
    _RECEIVED.clear()

    def handler(signum: int, frame: FrameType | None) -> None:
        _RECEIVED.append(signum)
        if len(_RECEIVED) == 1:
            raise Interrupted(signum)

    try:
        previous = {s: signal.signal(s, handler) for s in EXIT_INTERRUPTED}
    except ValueError:  # not the main thread: leave the signals alone
        yield
        return
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


def _check_interrupted() -> None:
    """Raise :class:`Interrupted` if a signal came (and its exception was lost in a compiled extension)."""
    if _RECEIVED:
        raise Interrupted(_RECEIVED[0])


class UsageError(Exception):
    """A bad argument found after parsing (exit status 2, one line on stderr)."""


class CommandError(Exception):
    """A command that cannot do its work, e.g. an unusable log (exit status 1, one line on stderr)."""


@contextlib.contextmanager
def _log_errors() -> Iterator[None]:
    """A :class:`~wbc_twmm.logs.LogFormatError` in this block becomes a :class:`CommandError`."""
    from .logs import LogFormatError

    try:
        yield
    except LogFormatError as err:
        raise CommandError(str(err)) from None


# -- argument parsing ---------------------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (and exit status 2), configured on first use.

    Args:
        configure: ``f(parser)`` that adds the arguments; called once, before the parser parses or prints help.
    """

    def __init__(self, *args: Any, configure: Callable[[argparse.ArgumentParser], None] | None = None, **kw: Any):
        super().__init__(*args, **kw)
        self._configure = configure

    def _configured(self) -> None:
        configure, self._configure = self._configure, None
        if configure is not None:
            configure(self)

    def parse_known_args(self, args: Sequence[str] | None = None, namespace: Any = None) -> Any:
        """Configure, then parse."""
        self._configured()
        return super().parse_known_args(args, namespace)

    def format_help(self) -> str:
        """Configure, then format the help."""
        self._configured()
        return super().format_help()

    def format_usage(self) -> str:
        """Configure, then format the usage line."""
        self._configured()
        return super().format_usage()

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print ``PROG: error: MESSAGE (see PROG --help)`` and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def parse_plates(text: str) -> list[tuple[float, float, float]]:
    """Iron plates from ``"X0:LEN:THICK,X0:LEN:THICK,..."`` [m], ``"flat"`` (or ``""``), or ``"random:SEED"``.

    ``"random:SEED"`` is the seeded layout of :func:`~wbc_twmm.terrain.random_rough_floor`.

    Returns:
        (x_start, length, thickness) triples [m], checked by :class:`~wbc_twmm.terrain.Terrain`.

    Raises:
        ValueError: a plate that is not three numbers, a non-positive length or thickness, overlapping plates, a
            seed that is not an integer.
    """
    from .terrain import Terrain, random_rough_floor

    text = text.strip()
    if text in ("", "flat"):
        return []
    if text.startswith("random:"):
        seed = text.removeprefix("random:").strip()
        if not seed.lstrip("-").isdigit():
            raise ValueError(f"'random:SEED' needs an integer seed, got {seed!r}")
        return [(x, length, thickness) for x, length, thickness in random_rough_floor(int(seed)).as_list()]
    plates = []
    for i, item in enumerate(text.split(",")):
        fields = item.split(":")
        try:
            if len(fields) != 3:
                raise ValueError
            plate = tuple(float(f) for f in fields)
        except ValueError:
            raise ValueError(f"plate {i + 1} {item.strip()!r} is not X0:LEN:THICK (three numbers in metres)") from None
        plates.append(plate)
    Terrain(plates)
    return plates


def _plates_type(text: str) -> list[tuple[float, float, float]]:
    try:
        return parse_plates(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _lines_type(text: str) -> list[int]:
    from .scenarios import PAPER_LINES

    try:
        lines = [int(item) for item in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of line numbers") from None
    bad = [line for line in lines if line not in PAPER_LINES]
    if bad or len(set(lines)) != len(lines):
        raise argparse.ArgumentTypeError(f"lines must be distinct numbers among {sorted(PAPER_LINES)}, got {text!r}")
    return lines


def _add_output_folder(p: argparse.ArgumentParser, default: Path) -> None:
    """``--out DIR`` of a ``run`` study (checked, with the folder's contents, before any simulation)."""
    p.add_argument(
        "--out", type=cli_types.output_path, default=default, metavar="DIR", help="output folder (default: %(default)s)"
    )


def _add_rough_floor_arguments(p: argparse.ArgumentParser) -> None:
    from .controller import METHODS
    from .enhanced import BODY_DAMPING_CORNER, BODY_DAMPING_HF
    from .gains import Gains
    from .scenarios import DESIGNS, ROUGH_FLOOR_DURATION

    _add_output_folder(p, Path("out/rough_floor"))
    p.add_argument(
        "--plates",
        type=_plates_type,
        default=None,
        metavar="X0:LEN:THICK,...",
        help="iron plates [m], e.g. 0.6:0.3:0.004,1.4:0.25:0.005 ('flat': none; 'random:SEED': a seeded layout; "
        "default: the paper-like floor)",
    )
    p.add_argument(
        "--design",
        choices=(*DESIGNS, "all"),
        default="paper",
        help="the controller: 'paper' (the paper's, WholeBodyController with the designed gains) or 'enhanced' "
        "(beyond the paper: EnhancedController with enhanced_gains, docs/enhanced.md; --method does not apply; "
        "the gain options below modify the chosen design's gains); 'all': the paper baseline, the paper with RRC "
        "and the enhanced design, each with its own gains, side by side with the full-information bound "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--kvd-hf",
        type=cli_types.positive_float,
        default=None,
        metavar="K",
        help="extra body damping K_vd,hf [1/s] above --kvd-hf-corner (Gains.kvd_hf, beyond the paper; default: the "
        f"design's: off with --design paper, {BODY_DAMPING_HF} with --design enhanced)",
    )
    p.add_argument(
        "--kvd-hf-corner",
        type=cli_types.positive_float,
        default=None,
        metavar="W",
        help=f"corner of --kvd-hf [rad/s] (default: the design's: {Gains().kvd_hf_corner} with --design paper, "
        f"{BODY_DAMPING_CORNER} with --design enhanced)",
    )
    p.add_argument(
        "--accelerometer",
        type=cli_types.non_negative_float,
        default=None,
        metavar="H",
        help="the inclinometer is an accelerometer H m above the axle on the body, reading the apparent vertical "
        "(SensorParams.inclinometer_height); the controller fuses it with the gyro and adds the drive's "
        "acceleration back (default: an ideal angle sensor)",
    )
    p.add_argument(
        "--body-angle-crossover",
        type=cli_types.positive_float,
        default=None,
        metavar="W",
        help="fuse inclinometer and gyro at W rad/s (Gains.body_angle_crossover, beyond the paper; default: off, "
        f"{ACCELEROMETER_CROSSOVER} with --accelerometer)",
    )
    p.add_argument(
        "--duration",
        type=cli_types.duration,
        default=ROUGH_FLOOR_DURATION,
        metavar="S",
        help="simulated time [s] (default: %(default)s: 1 s standing, the 8 s drive of 3.8 m, then settling)",
    )
    p.add_argument("--method", choices=METHODS, default="paper", help="task-stack method (default: %(default)s)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--no-rrc", action="store_true", help="only the run without resonance ratio control")
    which.add_argument("--rrc-only", action="store_true", help="only the run with resonance ratio control")
    p.add_argument(
        "--view",
        action="store_true",
        help="live Meshcat view (prints its URL; paced to real time; if it fails, the run goes on without it)",
    )
    p.add_argument(
        "--seed",
        type=cli_types.non_negative_int,
        default=0,
        metavar="N",
        help="seed of the sensor noise of --noise, >= 0 (default: %(default)s)",
    )
    p.add_argument(
        "--noise",
        action="store_true",
        help="small sensor noise: inclinometer 0.2 mrad, gyro 2 mrad/s (default: noise-free sensors)",
    )
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bars")
    p.set_defaults(handler=run_rough_floor)


def _add_paper_sim_arguments(p: argparse.ArgumentParser) -> None:
    from .controller import METHODS
    from .scenarios import PAPER_LINES, ROUGH_FLOOR_DURATION

    _add_output_folder(p, Path("out/paper_sim"))
    p.add_argument(
        "--lines",
        type=_lines_type,
        default=sorted(PAPER_LINES),
        metavar="1,2,3,4",
        help="lines of Figs 11-12: 1 nominal, 2 heavier, 3 longer, 4 nominal without RRC (default: all)",
    )
    p.add_argument("--duration", type=cli_types.duration, default=ROUGH_FLOOR_DURATION, metavar="S", help="[s]")
    p.add_argument("--method", choices=METHODS, default="paper", help="task-stack method (default: %(default)s)")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bars")
    p.set_defaults(handler=run_paper_sim)


def _add_replay_arguments(p: argparse.ArgumentParser) -> None:
    from .viewer import DEFAULT_FPS

    p.add_argument("log", type=Path, metavar="LOG.npz", help="a log written by 'wbc-twmm run' (with its .json)")
    p.add_argument(
        "--out", type=cli_types.output_path, default=None, help="the .html file (default: LOG.html next to the log)"
    )
    p.add_argument("--fps", type=cli_types.positive_float, default=DEFAULT_FPS, help="frames per second [1/s]")
    p.add_argument(
        "--serve", action="store_true", help="serve the page (only it) on http://127.0.0.1:PORT/ until Ctrl-C"
    )
    p.add_argument(
        "--port", type=cli_types.port, default=8765, help="port of --serve (0: any free one; default %(default)s)"
    )
    p.set_defaults(handler=replay_command)


def _add_plot_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", type=Path, nargs="+", metavar="LOG.npz", help="logs to draw on the same figures")
    p.add_argument(
        "--out", type=cli_types.output_path, default=None, help="output folder (default: LOG_plots next to the log)"
    )
    p.set_defaults(handler=plot_command)


def _add_analyze_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-certificate", dest="certificate", action="store_false", help="skip the certificate")
    p.set_defaults(handler=analyze_command)


def _add_bench_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--only", choices=sorted(BENCHMARKS), action="append", help="run only this one (repeatable)")
    p.set_defaults(handler=bench_command)


_EXAMPLES = """examples:
  wbc-twmm run rough-floor                      the main job: with and without RRC, to out/rough_floor/
  wbc-twmm run rough-floor --duration 3 --view  a short run, watched live in a browser
  wbc-twmm run paper-sim --lines 1,4            Figs 11-12, nominal robot with and without RRC
  wbc-twmm plot out/rough_floor/with_rrc.npz    Figs 13-18 of one log
  wbc-twmm replay out/rough_floor/with_rrc.npz  the HTML replay of one log
  wbc-twmm analyze                              gains and closed-loop eigenvalues

exit status: 0 done, 1 unusable log or failed write, 2 bad arguments, 130 SIGINT, 143 SIGTERM"""


def _register_builtin(commands: argparse._SubParsersAction) -> None:
    """The commands of this module: run (rough-floor, paper-sim), replay, plot, analyze, bench."""
    run = commands.add_parser("run", help="run a study, write its logs, table, figures", description="Run a study.")
    studies = run.add_subparsers(dest="study", required=True, metavar="STUDY", parser_class=_Parser)
    studies.add_parser(
        "rough-floor",
        help="Section VII: 3.8 m over iron plates, with and without RRC (Figs 13-18)",
        description="The rough-floor study (paper Section VII, Figs 13-18): runs with and without resonance ratio "
        "control, prints the metrics, writes with_rrc/without_rrc .npz/.json, summary.json, the figures, "
        "replay.html and runset.json to --out, as one set (the earlier set stays until the new one is complete).",
        configure=_add_rough_floor_arguments,
    )
    studies.add_parser(
        "paper-sim",
        help="Section VI: lines 1-4 of Figs 11-12 (parameter variation)",
        description="The parameter-variation simulation (paper Section VI, Figs 11-12): the nominal, heavier and "
        "longer robots with RRC and the nominal one without; writes line_N .npz/.json, summary.json, the figures "
        "and runset.json, as one set.",
        configure=_add_paper_sim_arguments,
    )
    commands.add_parser(
        "replay",
        help="write (or serve) the self-contained HTML replay of a log",
        description="Write a self-contained Meshcat HTML replay of LOG.npz (opens offline in a browser); "
        "--serve also serves that page, and nothing else, on 127.0.0.1.",
        configure=_add_replay_arguments,
    )
    commands.add_parser(
        "plot",
        help="figures (Figs 13-18 style) of one or more logs",
        description="Draw Figs 13-18 (COG x/z, wheel, link angles) of the logs, one colour per log, as PNGs "
        "(written as one set, with runset.json).",
        configure=_add_plot_arguments,
    )
    commands.add_parser(
        "analyze",
        help="designed gains, RRC design, wheel-loop and closed-loop eigenvalues",
        description="Print the designed gains, the per-joint RRC design (eq 15-20), the passive-joint loop's "
        "eigenvalues for Tables VI/VII and the designed gains (eq 38-42), and the full closed-loop certificate.",
        configure=_add_analyze_arguments,
    )
    commands.add_parser(
        "bench",
        help="run the benchmarks in bench/",
        description="Run the benchmarks of the repository's bench/ folder (plant step, controller tick, stack tick).",
        configure=_add_bench_arguments,
    )


def build_parser(prog: str = "wbc-twmm") -> argparse.ArgumentParser:
    """The ``wbc-twmm`` argument parser with its subcommands (each configured when it is used)."""
    parser = _Parser(
        prog=prog,
        description="Whole-body control of a two-wheel mobile manipulator: run the paper's studies, replay and plot\n"
        "their logs, analyse the gains, benchmark. 'wbc-twmm COMMAND --help' describes each command.",
        epilog=_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    _register_builtin(commands)
    for name, (module, help_text) in COMMANDS.items():
        configure = functools.partial(_register_from, module)
        commands.add_parser(name, help=help_text, description=help_text, configure=configure)
    return parser


class _OneParser:
    """Stands in for the subcommand action in a module's ``register``: ``add_parser`` returns the given parser."""

    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self._parser = parser

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:
        """The parser of ``name``, with the description and epilog given here."""
        for key in ("description", "epilog"):
            if key in kwargs:
                setattr(self._parser, key, kwargs[key])
        return self._parser


def _register_from(module: str, parser: argparse.ArgumentParser) -> None:
    """Import ``module`` and let its ``register`` fill ``parser`` in."""
    importlib.import_module(module).register(_OneParser(parser))


# -- studies --------------------------------------------------------------------------------------------------------
def _rough_floor_gains(args: argparse.Namespace) -> Any:
    """The design's gains with the options of ``run rough-floor``; ``None`` when none is given (the default).

    ``--design paper`` starts from :func:`~wbc_twmm.gains.designed`, ``--design enhanced`` from
    :func:`~wbc_twmm.enhanced.enhanced_gains` (on the nominal robot, as :func:`~wbc_twmm.scenarios.rough_floor`).

    Raises:
        UsageError: ``--design enhanced`` with ``--accelerometer`` or ``--body-angle-crossover``: the enhanced
            controller has no body-angle estimator (it reads the inclinometer as an ideal angle sensor).
    """
    from dataclasses import replace

    from .enhanced import enhanced_gains
    from .gains import designed
    from .model import load_robot

    if args.design == "all":
        gain_options = ("kvd_hf", "kvd_hf_corner", "accelerometer", "body_angle_crossover")
        given = [f"--{k.replace('_', '-')}" for k in gain_options if getattr(args, k) is not None]
        given += ["--no-rrc"] * args.no_rrc + ["--rrc-only"] * args.rrc_only
        if given:
            raise UsageError(f"argument {given[0]}: not with --design all (each design runs with its own gains)")
        return None
    if args.design == "enhanced" and (args.accelerometer is not None or args.body_angle_crossover is not None):
        given = "--accelerometer" if args.accelerometer is not None else "--body-angle-crossover"
        raise UsageError(
            f"argument {given}: not with --design enhanced (it has no body-angle estimator: it reads the "
            "inclinometer as an ideal angle sensor); use --design paper"
        )
    options: dict = {}
    if args.kvd_hf is not None:
        options["kvd_hf"] = args.kvd_hf
    if args.kvd_hf_corner is not None:
        options["kvd_hf_corner"] = args.kvd_hf_corner
    crossover = args.body_angle_crossover
    if args.accelerometer is not None:
        crossover = ACCELEROMETER_CROSSOVER if crossover is None else crossover
        options["inclinometer_apparent_vertical"] = True
    if crossover is not None:
        options["body_angle_crossover"] = crossover
    if not options:
        return None
    start = enhanced_gains if args.design == "enhanced" else designed
    return replace(start(load_robot()), **options)


@contextlib.contextmanager
def _setting_errors() -> Iterator[None]:
    """A ValueError or TypeError of the library while the options become its objects is a :class:`UsageError`."""
    try:
        yield
    except (ValueError, TypeError) as err:
        raise UsageError(str(err).splitlines()[0]) from None


def _check_duration(duration: float, gains: Any, plant: Any) -> None:
    """``--duration`` gives at least one log row and a log that fits in memory (before any simulation)."""
    from .gains import Gains
    from .simulation import log_rows

    try:
        log_rows(duration, (gains or Gains()).period, plant.truth_row_size)
    except ValueError as err:
        raise UsageError(f"argument --duration: {err}") from None


def _rough_floor_files(design: str = "paper") -> set[str]:
    from .plots import ROUGH_FLOOR_FIGURES

    stems = [r[0] for r in (DESIGN_RUNS if design == "all" else ROUGH_FLOOR_RUNS)]
    logs = {f"{stem}{suffix}" for stem in stems for suffix in (".npz", ".json")}
    return logs | {f"{stem}.png" for stem in ROUGH_FLOOR_FIGURES} | {"summary.json", "replay.html"}


def _output_set(out: Path, kind: str, names: set[str], manifest: bool = True) -> Any:
    from .outputs import OutputPathError, OutputSet

    try:
        return OutputSet(out, kind, names, command=sys.argv, manifest=manifest)
    except OutputPathError as err:
        raise UsageError(f"argument --out: {err}") from None


def _commit(outputs: Any, noun: str = "files") -> None:
    """Commit the output set (unless a signal came), then print ``wrote N NOUN to DIR/: NAME, ...``."""
    _check_interrupted()
    written = outputs.commit()
    print(f"wrote {len(written)} {noun} to {outputs.out}/: " + ", ".join(p.name for p in written), flush=True)


def _write_summary(folder: Path, summary: dict) -> Path:
    import json

    from .logs import atomic_write_text
    from .report import json_ready

    path = folder / "summary.json"
    return atomic_write_text(path, json.dumps(json_ready(summary), indent=2, allow_nan=False) + "\n")


def _open_viewer(terrain: Any) -> Any:
    """A live viewer of the rough-floor run, or ``None`` (with a one-line warning) if it cannot start."""
    from .balance import DriveProfile
    from .model import load_robot
    from .viewer import LiveViewer, ViewerError

    try:
        viewer = LiveViewer(load_robot(), terrain, x_span=(0.0, DriveProfile().distance))
    except (ViewerError, OSError) as err:
        print(f"warning: no live viewer ({str(err).splitlines()[0]}); the run goes on without it", file=sys.stderr)
        return None
    print(f"live viewer: {viewer.url}", flush=True)
    return viewer


def _wait_for_enter(prompt: str) -> None:
    """Wait for Enter; Ctrl-C, SIGTERM or the end of input end the wait too (the results are written by then)."""
    try:
        input(prompt)
    except (Interrupted, EOFError):
        _RECEIVED.clear()
        print()


def run_rough_floor(args: argparse.Namespace) -> int:
    """The rough-floor study (``run rough-floor`` and ``examples/rough_floor.py``); see the module docstring."""
    from dataclasses import asdict

    outputs = _output_set(args.out, "rough_floor", _rough_floor_files(args.design))
    with outputs:
        from .model import load_robot
        from .plant import Plant, SensorParams
        from .report import compare_designs, compare_rrc, format_design_comparison, format_table, run_metrics
        from .scenarios import rough_floor
        from .terrain import Terrain
        from .terrain import rough_floor as default_rough_floor

        with _setting_errors():
            terrain = default_rough_floor() if args.plates is None else Terrain(args.plates)
            noise = NOISE if args.noise else {}
            sensors = SensorParams(seed=args.seed, inclinometer_height=args.accelerometer, **noise)
            gains = _rough_floor_gains(args)
            plant = Plant(load_robot(), terrain=terrain, sensors=sensors)
        _check_duration(args.duration, gains, plant)
        if args.design == "all":
            runs = list(DESIGN_RUNS)
        else:
            chosen = [r for r in ROUGH_FLOOR_RUNS if not (args.no_rrc and r[2]) and not (args.rrc_only and not r[2])]
            runs = [(stem, label, args.design, rrc) for stem, label, rrc in chosen]
        folder = outputs.path
        viewer = _open_viewer(terrain) if args.view else None
        if viewer is not None:
            from .viewer import live_view_callback
        logs = {}
        try:
            for stem, label, design, rrc in runs:
                log = rough_floor(
                    rrc=rrc,
                    plates=terrain,
                    method=args.method,
                    duration=args.duration,
                    gains=gains,
                    sensors=sensors,
                    progress=label if args.progress else False,
                    on_tick=None if viewer is None else live_view_callback(viewer),
                    design=design,
                )
                log.metadata.update({"label": label, "sensors": asdict(sensors), "noise": args.noise})
                log.save(folder / stem)
                logs[label] = log
            results = {label: run_metrics(log) for label, log in logs.items()}
            print(format_table(results))
            summary = {
                "scenario": "rough_floor",
                "duration": args.duration,
                "design": args.design,
                "method": args.method,
                "terrain": terrain.as_list(),
                "sensors": asdict(sensors),
                "runs": {stem: results[label] for stem, label, _, _ in runs},
            }
            if args.design == "all":
                comparison = compare_designs(results, _edge_costs(args.method))
                print(format_design_comparison(comparison))
                summary["designs"] = comparison
            elif len(results) == 2:
                comparison = compare_rrc(results["with RRC"], results["without RRC"])
                summary.update(comparison)
                reduction = comparison["vibration_reduction_percent"]
                print(
                    f"vibration reduction by RRC: x {reduction['x']:.1f} %, z {reduction['z']:.1f} %; "
                    f"arrival with RRC not slower: {comparison['arrival_not_slower']}"
                )
            _write_summary(folder, summary)
            # matplotlib and meshcat only now: a run stopped while it simulates never loads them
            from .plots import rough_floor_figures
            from .viewer import save_log_replay

            rough_floor_figures(logs, folder)
            replayed = logs.get("enhanced") or logs.get("with RRC") or next(iter(logs.values()))
            save_log_replay(replayed, folder / "replay.html", terrain)
            _commit(outputs)
            if viewer is not None and viewer.is_open and sys.stdin.isatty():
                _wait_for_enter(f"runs done; the live viewer stays at {viewer.url} until you press Enter ")
        finally:
            if viewer is not None:
                viewer.close()
    return 0


def _edge_costs(method: str) -> dict:
    """Per-edge RMS (x, z) [m·√tick] of the three designs' linearised loops and of the full-information bound.

    One 5 mm plate edge at 0.6 m/s on the nominal plant in the driving regime (:func:`wbc_twmm.bound.sliding`),
    the currents within the motors' limits (:func:`wbc_twmm.bound.full_information_bound`); ``docs/enhanced.md``.
    """
    import numpy as np

    from .bound import closed_loop_cost, current_limits, edge_system, full_information_bound, linearise_plant, sliding
    from .controller import WholeBodyController
    from .enhanced import EnhancedController
    from .model import load_robot

    robot = load_robot()
    plant = sliding(robot)
    makers = {
        "paper baseline": lambda _: WholeBodyController(robot, rrc=False, method=method),
        "paper + RRC": lambda _: WholeBodyController(robot, method=method),
        "enhanced": lambda _: EnhancedController(robot),
    }
    costs = {label: np.sqrt(closed_loop_cost(make, plant)) for label, make in makers.items()}
    system = edge_system(linearise_plant(plant), plant)
    costs["bound"] = np.sqrt(full_information_bound(system, current_limits(robot)).cost)
    return costs


def run_paper_sim(args: argparse.Namespace) -> int:
    """The parameter-variation study (``run paper-sim`` and ``examples/parameter_variation.py``)."""
    from .gains import Gains
    from .model import load_robot
    from .plant import Plant
    from .plots import PARAMETER_VARIATION_FIGURES, parameter_variation_figures
    from .report import format_table, run_metrics
    from .scenarios import PAPER_LINES, paper_simulation

    names = {f"line_{line}{suffix}" for line in PAPER_LINES for suffix in (".npz", ".json")}
    names |= {f"{stem}.png" for stem in PARAMETER_VARIATION_FIGURES} | {"summary.json"}
    outputs = _output_set(args.out, "paper_simulation", names)
    with outputs:
        _check_duration(args.duration, Gains(), Plant(load_robot()))
        logs = {}
        stems: dict[str, str] = {}
        for line in args.lines:
            label = f"line {line}: {PAPER_LINES[line][0]}"
            log = paper_simulation(line, args.duration, args.method, progress=label if args.progress else False)
            stems[label] = f"line_{line}"
            log.save(outputs.path / stems[label])
            logs[label] = log
        results = {label: run_metrics(log) for label, log in logs.items()}
        print(format_table(results))
        summary = {
            "scenario": "paper_simulation",
            "duration": args.duration,
            "method": args.method,
            "runs": {stems[label]: {"label": label, **results[label]} for label in logs},
        }
        _write_summary(outputs.path, summary)
        parameter_variation_figures(logs, outputs.path)
        _commit(outputs)
    return 0


# -- logs -----------------------------------------------------------------------------------------------------------
def _check_html_path(path: Path) -> None:
    """``replay --out``: a new file or an HTML page, in a folder where a file can be created (probed before work)."""
    import tempfile

    if path.is_dir():
        raise UsageError(f"argument --out: {path} is a folder")
    if path.exists():
        try:
            with path.open("rb") as f:
                head = f.read(64).lstrip().lower()
        except OSError as err:
            raise UsageError(f"argument --out: cannot read {path}: {err.strerror or err}") from None
        if not head.startswith((b"<!doctype html", b"<html")):
            raise UsageError(f"argument --out: {path} exists and is not an HTML page (it is not overwritten)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path.parent):
            pass
    except OSError as err:
        raise UsageError(f"argument --out: cannot write in {path.parent}: {err.strerror or err}") from None


def _page_server(port: int) -> Any:
    """A loopback HTTP server on ``port`` that will serve one page (bound now, so a busy port fails before work)."""
    import http.server

    class PageHandler(http.server.BaseHTTPRequestHandler):
        """Serves ``server.page`` at ``/`` and ``/NAME``; anything else is 404 (no listing of its folder)."""

        def _send(self, body: bool) -> None:
            page, name = self.server.page  # type: ignore[attr-defined]
            path = self.path.split("?", 1)[0].split("#", 1)[0]
            if path not in ("/", f"/{name}"):
                self.send_error(404, "only the replay page is served here")
                return
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(page)))
            self.end_headers()
            if body:
                self.wfile.write(page)

        def do_GET(self) -> None:  # noqa: N802 - http.server's name
            """The page, or 404."""
            self._send(body=True)

        def do_HEAD(self) -> None:  # noqa: N802 - http.server's name
            """The page's headers, or 404."""
            self._send(body=False)

        def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - http.server's signature
            """Quiet: no line per request."""

    try:
        return http.server.ThreadingHTTPServer(("127.0.0.1", port), PageHandler)
    except OSError as err:
        reason = "already in use" if err.errno == errno.EADDRINUSE else (err.strerror or str(err))
        raise UsageError(f"argument --port: cannot listen on 127.0.0.1:{port}: {reason}") from None


def replay_command(args: argparse.Namespace) -> int:
    """``wbc-twmm replay``: write LOG.html (or ``--out``) and optionally serve it (that page only)."""
    from .logs import load_log, log_terrain
    from .viewer import save_log_replay

    source = args.log.with_suffix(".npz")
    out = args.out or source.with_suffix(".html")
    server = _page_server(args.port) if args.serve else None
    try:
        _check_html_path(out)
        with _log_errors():
            log = load_log(args.log)
            path = save_log_replay(log, out, log_terrain(log.metadata, source), args.fps, source)
        print(f"wrote {path} (open it in a browser; it plays offline)")
        if server is not None:
            server.page = (path.read_bytes(), path.name)
            print(f"serving http://127.0.0.1:{server.server_address[1]}/ (Ctrl-C stops)", flush=True)
            try:
                server.serve_forever()
            except Interrupted:
                _RECEIVED.clear()  # the documented way to stop serving: not an interruption of work
                print("stopped serving", flush=True)
    finally:
        if server is not None:
            server.server_close()
    return 0


def plot_command(args: argparse.Namespace) -> int:
    """``wbc-twmm plot``: Figs 13-18 of the logs, as one set."""
    from .logs import load_log
    from .plots import ROUGH_FLOOR_FIGURES, rough_floor_figures

    first = args.logs[0].with_suffix("")
    figures = {f"{stem}.png" for stem in ROUGH_FLOOR_FIGURES}
    outputs = _output_set(args.out or first.parent / f"{first.name}_plots", "plot", figures, manifest=False)
    with outputs, _log_errors():
        logs = {}
        for path in args.logs:
            log = load_log(path)
            label = str(log.metadata.get("label") or path.stem)
            logs[label if label not in logs else f"{label} ({path.stem})"] = log
        rough_floor_figures(logs, outputs.path)
        _commit(outputs, "figures")
    return 0


# -- analysis -------------------------------------------------------------------------------------------------------
def _format_complex(values: Any) -> str:
    """Complex numbers at 2 decimals; an imaginary part below 0.1 % of |z| (root-finding noise) is dropped."""
    return ", ".join(f"{z.real:.2f}{z.imag:+.2f}j" if abs(z.imag) > 1e-3 * abs(z) else f"{z.real:.2f}" for z in values)


def _print_certificate(label: str, cert: Any, modes: int = 6) -> None:
    verdict = "STABLE" if cert.stable else "UNSTABLE"
    print(
        f"{label}: {verdict}, spectral radius {cert.spectral_radius:.6f}, {cert.marginal} marginal mode(s), "
        f"equilibrium residual {cert.equilibrium_residual:.1e}; slowest {modes} modes (|z| largest):"
    )
    print(f"    {'|z|':>10} {'Re s [1/s]':>12} {'f [Hz]':>9} {'damping':>8}")
    shown = 0
    for z, s in zip(cert.eigenvalues, cert.continuous, strict=True):
        if shown == modes:
            break
        if z.imag < -1e-12:  # the conjugate of the mode just shown
            continue
        damping = f"{-s.real / abs(s):.3f}" if abs(s) > 1e-9 else "-"
        print(f"    {abs(z):>10.6f} {s.real:>12.3f} {abs(s.imag) / (2 * math.pi):>9.3f} {damping:>8}")
        shown += 1


def analyze_command(args: argparse.Namespace) -> int:
    """``wbc-twmm analyze``: the gains and the eigenvalues that justify them."""
    import numpy as np

    from .certificate import closed_loop_eigenvalues
    from .controller import WholeBodyController
    from .gains import designed, table_vi, table_vii
    from .model import load_robot
    from .rrc import characteristic_polynomial, effective_arm_inertia, motor_resonance, resonance_ratio
    from .wheel import closed_loop_eigenvalues as wheel_loop_eigenvalues

    robot = load_robot()
    gains = designed(robot)
    print("designed gains (wbc_twmm.gains.designed, nominal robot):")
    for name, value in gains.as_dict().items():
        text = ", ".join(f"{v:.4g}" for v in value) if isinstance(value, list) else f"{value:.4g}"
        print(f"  {name:<22} {text}")

    print("\nresonance ratio control per arm joint (eq 15-20; poles: roots of Λ below eq 19 with these gains):")
    inertia = effective_arm_inertia(robot)
    stiffness = np.array([a.stiffness for a in robot.params.arm])
    print(
        f"  {'joint':<6}{'Ma [kg·m²]':>12}{'Kf [N·m/rad]':>14}{'ωa [rad/s]':>12}{'ωm [rad/s]':>12}{'K':>7}  poles [1/s]"
    )
    for k in range(3):
        ma, kf, kr = inertia[k], stiffness[k], gains.kr[k]
        poles = np.sort_complex(np.roots(characteristic_polynomial(ma, kf, kr, gains.kpn[k], gains.kvn[k])))
        wm, ratio = float(motor_resonance(ma, kf, kr)), float(resonance_ratio(ma, kr))
        row = f"{ma:>12.4f}{kf:>14.2f}{math.sqrt(kf / ma):>12.2f}{wm:>12.2f}{ratio:>7.3f}"
        print(f"  arm{k + 1:<3}{row}  {_format_complex(poles)}")

    print("\npassive-joint loop through the wheel (eq 38-42, corrected gravity sign), eigenvalues [1/s]:")
    for label, g in (("Table VI", table_vi()), ("Table VII", table_vii()), ("designed", gains)):
        eig = wheel_loop_eigenvalues(robot, g.kpd, g.kvd)
        verdict = "stable" if np.all(eig.real < 0.0) else "UNSTABLE"
        print(f"  {label:<10} Kpd = {g.kpd:7.2f}, Kvd = {g.kvd:6.2f}: {_format_complex(eig)}  ({verdict})")

    if args.certificate:
        print("\nclosed-loop certificate (plant + controller linearised about standing upright, wbc_twmm.certificate):")
        for label, rrc in (("with RRC", True), ("without RRC", False)):
            cert = closed_loop_eigenvalues(
                lambda r, rrc=rrc: WholeBodyController(load_robot(), gains, rrc=rrc), load_robot()
            )
            _print_certificate(f"  {label}", cert)
    return 0


def bench_command(args: argparse.Namespace) -> int:
    """``wbc-twmm bench``: run the benchmark scripts of ``bench/`` one after the other."""
    import subprocess

    names = args.only or list(BENCHMARKS)
    failed = []
    for name in names:
        script = _BENCH_DIR / BENCHMARKS[name]
        if not script.is_file():
            print(f"wbc-twmm bench: error: {script} not found (bench/ is in the source repository)", file=sys.stderr)
            failed.append(name)
            continue
        print(f"== {name}: {script.name}", flush=True)
        if subprocess.run([sys.executable, str(script)], check=False).returncode != 0:
            failed.append(name)
    if failed:
        print(f"wbc-twmm bench: error: failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


# -- entry points ---------------------------------------------------------------------------------------------------
def _interrupted(prog: str, signum: int) -> int:
    print(f"{prog}: interrupted by {signal.Signals(signum).name}; earlier results kept", file=sys.stderr)
    return EXIT_INTERRUPTED[signum]


def _run(build: Callable[[], argparse.ArgumentParser], argv: Sequence[str] | None) -> int:
    """Parse and run a command under SIGINT/SIGTERM handling; every failure is one line on stderr."""
    prog = "wbc-twmm"
    with _signals_interrupt():
        try:
            parser = build()
            prog = parser.prog
            args = parser.parse_args(argv)
            status = args.handler(args)
            if _RECEIVED and status not in EXIT_INTERRUPTED.values():  # the signal's exception was swallowed
                return _interrupted(prog, _RECEIVED[0])
            return status
        except Interrupted as stop:
            return _interrupted(prog, stop.signum)
        except KeyboardInterrupt:  # raised by a handler other than ours
            return _interrupted(prog, signal.SIGINT)
        except UsageError as err:
            if _RECEIVED:
                return _interrupted(prog, _RECEIVED[0])
            print(f"{prog}: error: {err} (see {prog} --help)", file=sys.stderr)
            return 2
        except (CommandError, OSError) as err:  # an unusable log, a failed write
            if _RECEIVED:
                return _interrupted(prog, _RECEIVED[0])
            print(f"{prog}: error: {err}".replace("\n", " "), file=sys.stderr)
            return 1
        except BaseException:
            if _RECEIVED:  # the signal's exception, turned into another one by a compiled extension
                return _interrupted(prog, _RECEIVED[0])
            raise
        finally:
            outputs = sys.modules.get(f"{__package__}.outputs")
            if outputs is not None:  # a signal that came between a set's last use and its discard
                outputs.discard_open_sets()


def main(argv: Sequence[str] | None = None) -> int:
    """The ``wbc-twmm`` command; returns the exit status."""
    return _run(build_parser, argv)


def console_main() -> NoReturn:
    """The ``wbc-twmm`` console script: :func:`main` on ``sys.argv``, ended by :func:`exit_program`."""
    exit_program(main())


def _standalone(prog: str, description: str, add_arguments: Callable, argv: Sequence[str] | None) -> int:
    return _run(lambda: _Parser(prog=prog, description=description, configure=add_arguments), argv)


def rough_floor_main(argv: Sequence[str] | None = None) -> int:
    """``examples/rough_floor.py``: ``wbc-twmm run rough-floor`` with the same options."""
    description = "The rough-floor study (paper Section VII, Figs 13-18), as 'wbc-twmm run rough-floor'."
    return _standalone("rough_floor.py", description, _add_rough_floor_arguments, argv)


def paper_sim_main(argv: Sequence[str] | None = None) -> int:
    """``examples/parameter_variation.py``: ``wbc-twmm run paper-sim`` with the same options."""
    description = "The parameter-variation simulation (paper Section VI, Figs 11-12), as 'wbc-twmm run paper-sim'."
    return _standalone("parameter_variation.py", description, _add_paper_sim_arguments, argv)


def exit_program(status: int) -> NoReturn:
    """End a program that ran one command (``wbc-twmm``, the examples, ``python -m wbc_twmm.cli``) with ``status``.

    ``raise SystemExit(status)``, after ``gc.freeze()``: the interpreter's teardown then skips collecting the
    reference cycles numba, scipy and matplotlib leave behind (0.5-1 s after a run; the process's memory goes back
    to the system anyway). Every output is written and closed by then; atexit handlers (the live viewer's server)
    and the flush of stdout and stderr still run. Not for a process that goes on: frozen objects are never freed.
    """
    gc.freeze()
    raise SystemExit(status)


if __name__ == "__main__":
    exit_program(main())
