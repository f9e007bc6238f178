"""The ``wbc-twmm`` command: run the paper's studies, replay and plot logs, analyse the gains, benchmark.

::

    wbc-twmm run rough-floor [--out DIR] [--plates X0:LEN:THICK,...] [--duration S] [--method paper|nullspace|qp]
                             [--no-rrc | --rrc-only] [--view] [--seed N] [--noise] [--no-progress]
                             [--kvd-hf K [--kvd-hf-corner W]] [--accelerometer H] [--body-angle-crossover W]
    wbc-twmm run paper-sim   [--out DIR] [--lines 1,2,3,4] [--duration S] [--method ...] [--no-progress]
    wbc-twmm replay LOG.npz  [--out FILE.html] [--fps F] [--serve] [--port N]
    wbc-twmm plot LOG.npz [LOG.npz ...] [--out DIR]
    wbc-twmm analyze         [--no-certificate]
    wbc-twmm bench           [--only plant|controller|stack]

``examples/rough_floor.py`` is :func:`rough_floor_main` and ``examples/parameter_variation.py`` is
:func:`paper_sim_main`: the same code as ``run rough-floor`` and ``run paper-sim``.

Exit status: 0 done (also when a run fell: its status is in the table and in ``summary.json``), 1 an unusable log
file or a failed benchmark, 2 bad arguments (one line on stderr), 130 interrupted.
"""

from __future__ import annotations

import argparse
import functools
import http.server
import json
import math
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from .balance import DriveProfile
from .certificate import Certificate, closed_loop_eigenvalues
from .controller import METHODS, WholeBodyController
from .gains import Gains, designed, table_vi, table_vii
from .logs import LogFormatError, RunLog, atomic_write_text, load_log, log_terrain
from .model import load_robot
from .plant import SensorParams
from .plots import parameter_variation_figures, rough_floor_figures
from .report import compare_rrc, format_table, json_ready, run_metrics
from .rrc import characteristic_polynomial, effective_arm_inertia, motor_resonance, resonance_ratio
from .scenarios import PAPER_LINES, ROUGH_FLOOR_DURATION, paper_simulation, rough_floor
from .terrain import Terrain, random_rough_floor
from .terrain import rough_floor as default_rough_floor
from .viewer import DEFAULT_FPS, LiveViewer, save_log_replay
from .wheel import closed_loop_eigenvalues as wheel_loop_eigenvalues

NOISE = {"body_angle_noise": 2.0e-4, "body_rate_noise": 2.0e-3}
"""Sensor noise of ``--noise``: inclinometer 0.2 mrad and gyro 2 mrad/s standard deviations (Gaussian)."""
ACCELEROMETER_CROSSOVER = 0.5
"""Body-angle estimator crossover [rad/s] with ``--accelerometer`` (docs/results.md, "Sensor noise and bias")."""

ROUGH_FLOOR_RUNS = (("with_rrc", "with RRC", True), ("without_rrc", "without RRC", False))
"""(file stem, label, rrc) of the rough-floor study's two runs."""

BENCHMARKS = {"plant": "plant_step.py", "controller": "controller_tick.py", "stack": "stack_tick.py"}
"""``bench --only`` name -> script in the repository's ``bench/`` folder."""

_BENCH_DIR = Path(__file__).resolve().parents[1] / "bench"


# -- argument parsing ---------------------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (and exit status 2)."""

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


def _duration_type(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _positive_float_type(text: str) -> float:
    value = _number(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
    return value


def _non_negative_float_type(text: str) -> float:
    value = _number(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def _lines_type(text: str) -> list[int]:
    try:
        lines = [int(item) for item in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of line numbers") from None
    bad = [line for line in lines if line not in PAPER_LINES]
    if bad or len(set(lines)) != len(lines):
        raise argparse.ArgumentTypeError(f"lines must be distinct numbers among {sorted(PAPER_LINES)}, got {text!r}")
    return lines


def _add_rough_floor_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out", type=Path, default=Path("out/rough_floor"), metavar="DIR", help="output folder (default: %(default)s)"
    )
    p.add_argument(
        "--plates",
        type=_plates_type,
        default=None,
        metavar="X0:LEN:THICK,...",
        help="iron plates [m], e.g. 0.6:0.3:0.004,1.4:0.25:0.005 ('flat': none; 'random:SEED': a seeded layout; "
        "default: the paper-like floor)",
    )
    p.add_argument(
        "--kvd-hf",
        type=_positive_float_type,
        default=None,
        metavar="K",
        help="extra body damping K_vd,hf [1/s] above --kvd-hf-corner (Gains.kvd_hf, beyond the paper; default: off)",
    )
    p.add_argument(
        "--kvd-hf-corner",
        type=_positive_float_type,
        default=Gains().kvd_hf_corner,
        metavar="W",
        help="corner of --kvd-hf [rad/s] (default: %(default)s)",
    )
    p.add_argument(
        "--accelerometer",
        type=_non_negative_float_type,
        default=None,
        metavar="H",
        help="the inclinometer is an accelerometer H m above the axle on the body, reading the apparent vertical "
        "(SensorParams.inclinometer_height); the controller fuses it with the gyro and adds the drive's "
        "acceleration back (default: an ideal angle sensor)",
    )
    p.add_argument(
        "--body-angle-crossover",
        type=_positive_float_type,
        default=None,
        metavar="W",
        help="fuse inclinometer and gyro at W rad/s (Gains.body_angle_crossover, beyond the paper; default: off, "
        f"{ACCELEROMETER_CROSSOVER} with --accelerometer)",
    )
    p.add_argument(
        "--duration",
        type=_duration_type,
        default=ROUGH_FLOOR_DURATION,
        metavar="S",
        help="simulated time [s] (default: %(default)s: 1 s standing, the 8 s drive of 3.8 m, then settling)",
    )
    p.add_argument("--method", choices=METHODS, default="paper", help="task-stack method (default: %(default)s)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--no-rrc", action="store_true", help="only the run without resonance ratio control")
    which.add_argument("--rrc-only", action="store_true", help="only the run with resonance ratio control")
    p.add_argument("--view", action="store_true", help="live Meshcat view (prints its URL; paced to real time)")
    p.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of the sensor noise of --noise (default: %(default)s)"
    )
    p.add_argument(
        "--noise",
        action="store_true",
        help="small sensor noise: inclinometer 0.2 mrad, gyro 2 mrad/s (default: noise-free sensors)",
    )
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bars")


def _add_paper_sim_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out", type=Path, default=Path("out/paper_sim"), metavar="DIR", help="output folder (default: %(default)s)"
    )
    p.add_argument(
        "--lines",
        type=_lines_type,
        default=sorted(PAPER_LINES),
        metavar="1,2,3,4",
        help="lines of Figs 11-12: 1 nominal, 2 heavier, 3 longer, 4 nominal without RRC (default: all)",
    )
    p.add_argument("--duration", type=_duration_type, default=ROUGH_FLOOR_DURATION, metavar="S", help="[s]")
    p.add_argument("--method", choices=METHODS, default="paper", help="task-stack method (default: %(default)s)")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bars")


_EXAMPLES = """examples:
  wbc-twmm run rough-floor                      the main job: with and without RRC, to out/rough_floor/
  wbc-twmm run rough-floor --duration 3 --view  a short run, watched live in a browser
  wbc-twmm run paper-sim --lines 1,4            Figs 11-12, nominal robot with and without RRC
  wbc-twmm plot out/rough_floor/with_rrc.npz    Figs 13-18 of one log
  wbc-twmm replay out/rough_floor/with_rrc.npz  the HTML replay of one log
  wbc-twmm analyze                              gains and closed-loop eigenvalues"""


def build_parser(prog: str = "wbc-twmm") -> argparse.ArgumentParser:
    """The ``wbc-twmm`` argument parser with its subcommands."""
    parser = _Parser(
        prog=prog,
        description="Whole-body control of a two-wheel mobile manipulator: run the paper's studies, replay and plot\n"
        "their logs, analyse the gains, benchmark. 'wbc-twmm COMMAND --help' describes each command.",
        epilog=_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = commands.add_parser("run", help="run a study, write its logs, table, figures", description="Run a study.")
    studies = run.add_subparsers(dest="study", required=True, metavar="STUDY")
    rough = studies.add_parser(
        "rough-floor",
        help="Section VII: 3.8 m over iron plates, with and without RRC (Figs 13-18)",
        description="The rough-floor study (paper Section VII, Figs 13-18): runs with and without resonance ratio "
        "control, prints the metrics, writes with_rrc/without_rrc .npz/.json, summary.json, the figures and "
        "replay.html to --out.",
    )
    _add_rough_floor_arguments(rough)
    rough.set_defaults(handler=run_rough_floor)
    paper = studies.add_parser(
        "paper-sim",
        help="Section VI: lines 1-4 of Figs 11-12 (parameter variation)",
        description="The parameter-variation simulation (paper Section VI, Figs 11-12): the nominal, heavier and "
        "longer robots with RRC and the nominal one without; writes line_N .npz/.json, summary.json and the figures.",
    )
    _add_paper_sim_arguments(paper)
    paper.set_defaults(handler=run_paper_sim)

    replay = commands.add_parser(
        "replay",
        help="write (or serve) the self-contained HTML replay of a log",
        description="Write a self-contained Meshcat HTML replay of LOG.npz (opens offline in a browser); "
        "--serve also serves it on 127.0.0.1.",
    )
    replay.add_argument("log", type=Path, metavar="LOG.npz", help="a log written by 'wbc-twmm run' (with its .json)")
    replay.add_argument("--out", type=Path, default=None, help="the HTML file (default: LOG.html next to the log)")
    replay.add_argument("--fps", type=_positive_float_type, default=DEFAULT_FPS, help="frames per second [1/s]")
    replay.add_argument("--serve", action="store_true", help="serve the replay on http://127.0.0.1:PORT/ until Ctrl-C")
    replay.add_argument("--port", type=int, default=8765, help="port of --serve (0: any free one; default %(default)s)")
    replay.set_defaults(handler=replay_command)

    plot = commands.add_parser(
        "plot",
        help="figures (Figs 13-18 style) of one or more logs",
        description="Draw Figs 13-18 (COG x/z, wheel, link angles) of the logs, one colour per log, as PNGs.",
    )
    plot.add_argument("logs", type=Path, nargs="+", metavar="LOG.npz", help="logs to draw on the same figures")
    plot.add_argument("--out", type=Path, default=None, help="output folder (default: LOG_plots next to the log)")
    plot.set_defaults(handler=plot_command)

    analyze = commands.add_parser(
        "analyze",
        help="designed gains, RRC design, wheel-loop and closed-loop eigenvalues",
        description="Print the designed gains, the per-joint RRC design (eq 15-20), the passive-joint loop's "
        "eigenvalues for Tables VI/VII and the designed gains (eq 38-42), and the full closed-loop certificate.",
    )
    analyze.add_argument("--no-certificate", dest="certificate", action="store_false", help="skip the certificate")
    analyze.set_defaults(handler=analyze_command)

    bench = commands.add_parser(
        "bench",
        help="run the benchmarks in bench/",
        description="Run the benchmarks of the repository's bench/ folder (plant step, controller tick, stack tick).",
    )
    bench.add_argument("--only", choices=sorted(BENCHMARKS), action="append", help="run only this one (repeatable)")
    bench.set_defaults(handler=bench_command)
    return parser


# -- studies --------------------------------------------------------------------------------------------------------
def _live_view_callback(viewer: LiveViewer) -> Callable:
    """``on_tick`` that shows ~30 frames per simulated second, paced so that simulated time runs at real time."""
    start = time.monotonic()

    def on_tick(plant, controller) -> None:
        state = controller.last
        if viewer.maybe_display(plant.t, plant.q, cog=state.cog_measured, cog_cmd=state.cog_command):
            ahead = plant.t - (time.monotonic() - start)
            if ahead > 0.0:
                time.sleep(ahead)

    return on_tick


def _rough_floor_gains(args: argparse.Namespace) -> Gains | None:
    """The designed gains with the options of ``run rough-floor``; ``None`` when none is given (the default)."""
    options: dict = {}
    if args.kvd_hf is not None:
        options.update(kvd_hf=args.kvd_hf, kvd_hf_corner=args.kvd_hf_corner)
    crossover = args.body_angle_crossover
    if args.accelerometer is not None:
        crossover = ACCELEROMETER_CROSSOVER if crossover is None else crossover
        options["inclinometer_apparent_vertical"] = True
    if crossover is not None:
        options["body_angle_crossover"] = crossover
    return replace(designed(load_robot()), **options) if options else None


def run_rough_floor(args: argparse.Namespace) -> int:
    """The rough-floor study (``run rough-floor`` and ``examples/rough_floor.py``); see the module docstring."""
    out: Path = args.out
    terrain = default_rough_floor() if args.plates is None else Terrain(args.plates)
    sensors = SensorParams(seed=args.seed, inclinometer_height=args.accelerometer, **(NOISE if args.noise else {}))
    runs = [r for r in ROUGH_FLOOR_RUNS if not (args.no_rrc and r[2]) and not (args.rrc_only and not r[2])]
    gains = _rough_floor_gains(args)
    viewer = None
    if args.view:
        viewer = LiveViewer(load_robot(), terrain, x_span=(0.0, DriveProfile().distance))
        print(f"live viewer: {viewer.url}", flush=True)
    logs: dict[str, RunLog] = {}
    written: list[Path] = []
    try:
        for stem, label, rrc in runs:
            log = rough_floor(
                rrc=rrc,
                plates=terrain,
                method=args.method,
                duration=args.duration,
                gains=gains,
                sensors=sensors,
                progress=label if args.progress else False,
                on_tick=None if viewer is None else _live_view_callback(viewer),
            )
            log.metadata.update({"label": label, "sensors": asdict(sensors), "noise": args.noise})
            written += log.save(out / stem)
            logs[label] = log
        if viewer is not None and sys.stdin.isatty():
            input(f"runs done; the live viewer stays at {viewer.url} until you press Enter ")
    finally:
        if viewer is not None:
            viewer.close()
    results = {label: run_metrics(log) for label, log in logs.items()}
    print(format_table(results))
    summary = {
        "scenario": "rough_floor",
        "duration": args.duration,
        "method": args.method,
        "terrain": terrain.as_list(),
        "sensors": asdict(sensors),
        "runs": {stem: results[label] for stem, label, _ in runs},
    }
    if len(results) == 2:
        comparison = compare_rrc(results["with RRC"], results["without RRC"])
        summary.update(comparison)
        reduction = comparison["vibration_reduction_percent"]
        print(
            f"vibration reduction by RRC: x {reduction['x']:.1f} %, z {reduction['z']:.1f} %; "
            f"arrival with RRC not slower: {comparison['arrival_not_slower']}"
        )
    summary_path = out / "summary.json"
    atomic_write_text(summary_path, json.dumps(json_ready(summary), indent=2, allow_nan=False) + "\n")
    written.append(summary_path)
    written += rough_floor_figures(logs, out)
    replayed = logs.get("with RRC") or next(iter(logs.values()))
    written.append(save_log_replay(replayed, out / "replay.html", terrain))
    print(f"wrote {len(written)} files to {out}/: " + ", ".join(p.name for p in written))
    return 0


def run_paper_sim(args: argparse.Namespace) -> int:
    """The parameter-variation study (``run paper-sim`` and ``examples/parameter_variation.py``)."""
    out: Path = args.out
    logs: dict[str, RunLog] = {}
    stems: dict[str, str] = {}
    written: list[Path] = []
    for line in args.lines:
        label = f"line {line}: {PAPER_LINES[line][0]}"
        log = paper_simulation(line, args.duration, args.method, progress=label if args.progress else False)
        stems[label] = f"line_{line}"
        written += log.save(out / stems[label])
        logs[label] = log
    results = {label: run_metrics(log) for label, log in logs.items()}
    print(format_table(results))
    summary = {
        "scenario": "paper_simulation",
        "duration": args.duration,
        "method": args.method,
        "runs": {stems[label]: {"label": label, **results[label]} for label in logs},
    }
    summary_path = out / "summary.json"
    atomic_write_text(summary_path, json.dumps(json_ready(summary), indent=2, allow_nan=False) + "\n")
    written.append(summary_path)
    written += parameter_variation_figures(logs, out)
    print(f"wrote {len(written)} files to {out}/: " + ", ".join(p.name for p in written))
    return 0


# -- logs -----------------------------------------------------------------------------------------------------------
def replay_command(args: argparse.Namespace) -> int:
    """``wbc-twmm replay``: write LOG.html (or ``--out``) and optionally serve it."""
    log = load_log(args.log)
    source = args.log.with_suffix(".npz")
    out = args.out or source.with_suffix(".html")
    out.parent.mkdir(parents=True, exist_ok=True)
    path = save_log_replay(log, out, log_terrain(log.metadata, source), args.fps, source)
    print(f"wrote {path} (open it in a browser; it plays offline)")
    if args.serve:
        handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(path.parent.resolve()))
        with http.server.ThreadingHTTPServer(("127.0.0.1", args.port), handler) as server:
            print(f"serving http://127.0.0.1:{server.server_address[1]}/{path.name} (Ctrl-C stops)", flush=True)
            try:
                server.serve_forever()
            except KeyboardInterrupt:
                pass
    return 0


def plot_command(args: argparse.Namespace) -> int:
    """``wbc-twmm plot``: Figs 13-18 of the logs."""
    logs: dict[str, RunLog] = {}
    for path in args.logs:
        log = load_log(path)
        label = str(log.metadata.get("label") or path.stem)
        logs[label if label not in logs else f"{label} ({path.stem})"] = log
    first = args.logs[0].with_suffix("")
    out = args.out or first.parent / f"{first.name}_plots"
    written = rough_floor_figures(logs, out)
    print(f"wrote {len(written)} figures to {out}/: " + ", ".join(p.name for p in written))
    return 0


# -- analysis -------------------------------------------------------------------------------------------------------
def _format_complex(values: np.ndarray) -> str:
    """Complex numbers at 2 decimals; an imaginary part below 0.1 % of |z| (root-finding noise) is dropped."""
    return ", ".join(f"{z.real:.2f}{z.imag:+.2f}j" if abs(z.imag) > 1e-3 * abs(z) else f"{z.real:.2f}" for z in values)


def _print_certificate(label: str, cert: Certificate, modes: int = 6) -> None:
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
            cert = closed_loop_eigenvalues(lambda r, rrc=rrc: _controller(gains, rrc), load_robot())
            _print_certificate(f"  {label}", cert)
    return 0


def _controller(gains: Gains, rrc: bool) -> WholeBodyController:
    return WholeBodyController(load_robot(), gains, rrc=rrc)


def bench_command(args: argparse.Namespace) -> int:
    """``wbc-twmm bench``: run the benchmark scripts of ``bench/`` one after the other."""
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
def _dispatch(args: argparse.Namespace, prog: str) -> int:
    try:
        return args.handler(args)
    except LogFormatError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def main(argv: Sequence[str] | None = None) -> int:
    """The ``wbc-twmm`` command; returns the exit status."""
    parser = build_parser()
    return _dispatch(parser.parse_args(argv), parser.prog)


def _standalone(prog: str, description: str, add_arguments: Callable, handler: Callable, argv) -> int:
    parser = _Parser(prog=prog, description=description)
    add_arguments(parser)
    parser.set_defaults(handler=handler)
    return _dispatch(parser.parse_args(argv), prog)


def rough_floor_main(argv: Sequence[str] | None = None) -> int:
    """``examples/rough_floor.py``: ``wbc-twmm run rough-floor`` with the same options."""
    description = "The rough-floor study (paper Section VII, Figs 13-18), as 'wbc-twmm run rough-floor'."
    return _standalone("rough_floor.py", description, _add_rough_floor_arguments, run_rough_floor, argv)


def paper_sim_main(argv: Sequence[str] | None = None) -> int:
    """``examples/parameter_variation.py``: ``wbc-twmm run paper-sim`` with the same options."""
    description = "The parameter-variation simulation (paper Section VI, Figs 11-12), as 'wbc-twmm run paper-sim'."
    return _standalone("parameter_variation.py", description, _add_paper_sim_arguments, run_paper_sim, argv)


if __name__ == "__main__":
    sys.exit(main())
