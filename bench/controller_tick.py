"""Microseconds per whole-body controller tick and per closed-loop control period, as ratios to ``pin.aba``.

Every figure is printed in µs and as a ratio to ``pin.aba`` on the two-wheel model (the plain call, the anchor of
every ratio in ``bench/``), measured in the same run and interleaved call by call: one ``pin.aba`` is timed right
after each controller tick (or control period), so that the VM's changing speed, which varies several-fold within a
run on a shared machine, affects both alike; each ratio is the median of the per-tick ratios, the best of the rounds.

1. **controller tick** per method ("paper", "nullspace", "qp") and of the enhanced design
   (:class:`~wbc_twmm.enhanced.EnhancedController` with :func:`~wbc_twmm.enhanced.enhanced_gains`, issue #17):
   the measurements of a closed-loop rough-floor run
   with the default drive (no QP bound is active on it) are replayed into a fresh controller each round (the
   controller is deterministic, so it computes the run's commands again; the watchdog runs as in the loop); the
   median µs per tick. A breakdown gives the part of the paper's controller spent in Pinocchio's three calls
   (``nonLinearEffects``, ``jacobianSubtreeCenterOfMass``, ``getJointJacobian``, timed alone on the replay's
   states); the rest is the compiled kernels and the glue. The enhanced design's tick is Python around its
   observers and Pinocchio calls (no breakdown, no target: it is not the real-time core's).
2. **one 1 ms control period of the closed loop** (``simulate``: the measurement, the controller, 10 plant steps,
   the log row), per method and for the enhanced design: a short rough-floor run per round, wall time per control
   tick.
3. **numba compile and load**: a first process with an empty ``NUMBA_CACHE_DIR`` runs
   :func:`wbc_twmm.precompile.use_every_kernel` (it steps a plant, ticks a controller of every method, solves the
   two-wheel stack and a generic one (ur5: a 3-row COM over a posture, the stack's ``hierarchy_solve``) and steps
   the observers: compiling every kernel, the target of ≤ 20 s in all),
   a second process does the same from that cache; both print the wall and CPU seconds of the imports and of the
   first use. ``--per-kernel`` adds each kernel's own compile time (CPU s, from numba's compile events).

Equivalence check across versions (e.g. before and after an optimisation of the controller):

- ``--save FILE``: closed-loop runs (the three methods with the drive profile, and "paper" without RRC and drive)
  with the current code; stores each tick's measurement, command, :class:`ControllerState` and controller state
  vector in an ``.npz`` file;
- ``--check FILE``: feeds the stored measurements into fresh controllers of the current code and prints, per
  case, the largest difference of the commands [A], of the ControllerState fields and of the state vectors, and
  the number of ticks whose stack status differs. Closed loops are never compared with each other (the quantised
  sensors amplify rounding differences); only the same measurements are fed to both versions.

Run: ``python bench/controller_tick.py [--duration 12] [--rounds 7] [--no-compile-times | --compile-times-only]
[--per-kernel] [--save FILE | --check FILE]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import pinocchio as pin

from wbc_twmm import load_robot
from wbc_twmm.balance import DriveProfile
from wbc_twmm.controller import METHODS, ControllerState, WholeBodyController
from wbc_twmm.enhanced import EnhancedController, enhanced_gains
from wbc_twmm.plant import Command, Measurement, Plant, SensorParams
from wbc_twmm.simulation import simulate
from wbc_twmm.terrain import rough_floor

_ns = time.perf_counter_ns


DESIGNS = (*METHODS, "enhanced")
"""The rows: the paper's controller per stack method, and the enhanced design (issue #17)."""


def new_controller(design: str, sensors: SensorParams) -> WholeBodyController | EnhancedController:
    """A fresh controller of ``design`` (a stack method, or ``"enhanced"``) on the nominal model, default drive.

    ``sensors``: the plant's sensor model (the enhanced design reads where its accelerometer is mounted).
    """
    robot = load_robot()
    if design == "enhanced":
        height = sensors.accelerometer_height
        return EnhancedController(robot, enhanced_gains(robot), drive=DriveProfile(), accelerometer_height=height)
    return WholeBodyController(robot, method=design, drive=DriveProfile())


class _Recorder:
    """Keeps each tick's measurement and command of ``controller`` (its ``update`` is wrapped in place)."""

    def __init__(self, controller: WholeBodyController | EnhancedController) -> None:
        self.measurements: list[Measurement] = []
        self.commands: list[Command] = []
        update = controller.update

        def recorded(m: Measurement) -> Command:
            command = update(m)
            self.measurements.append(m)
            self.commands.append(command)
            return command

        controller.update = recorded


def closed_loop(design: str, duration: float) -> tuple[str, _Recorder]:
    """(status, recorder) of a rough-floor run of ``design`` with the drive profile."""
    plant = Plant(load_robot(), terrain=rough_floor())
    controller = new_controller(design, plant.sensors)
    recorder = _Recorder(controller)
    return simulate(plant, controller, duration).status, recorder


class _Aba:
    """``pin.aba`` on the two-wheel model at a plant state (the anchor of every ratio)."""

    def __init__(self) -> None:
        plant = Plant(load_robot(), terrain=rough_floor())
        self.model = plant.robot.model
        self.data = self.model.createData()
        self.q, self.v, self.tau = plant.q.copy(), plant.v.copy(), np.zeros(self.model.nv)

    def us(self, calls: int = 2000) -> float:
        """Median µs per call over a few batches."""
        model, data, q, v, tau = self.model, self.data, self.q, self.v, self.tau
        batches = []
        for _ in range(5):
            t0 = _ns()
            for _ in range(calls // 5):
                pin.aba(model, data, q, v, tau)
            batches.append((_ns() - t0) / (calls // 5) / 1e3)
        return statistics.median(batches)


def replay_us(design: str, measurements: list[Measurement], reference: list[Command], aba: _Aba) -> tuple:
    """(median µs per tick, median µs per aba, median of the per-tick ratios, µs per warm aba) of a fresh controller
    fed the recorded measurements, one ``pin.aba`` timed right after each tick; checks it reproduces the commands.

    The warm aba is a batch of calls right after the replay: a tick that touches much memory (the enhanced design's)
    leaves the aba after it with a cold cache, which slows that aba and understates the per-tick ratio.
    """
    controller = new_controller(design, SensorParams())  # the closed loop's plant's sensors
    model, data, q, v, tau = aba.model, aba.data, aba.q, aba.v, aba.tau
    ticks, abas = [], []
    worst = 0.0
    for m, ref in zip(measurements, reference, strict=True):
        t0 = _ns()
        command = controller.update(m)
        t1 = _ns()
        pin.aba(model, data, q, v, tau)
        t2 = _ns()
        ticks.append(t1 - t0)
        abas.append(t2 - t1)
        worst = max(
            worst,
            float(np.abs(command.arm_currents - ref.arm_currents).max()),
            abs(command.wheel_current - ref.wheel_current),
        )
    if worst > 1e-9:
        print(f"  warning: replay of {design!r} differs from the closed-loop run by {worst:.3g} A")
    ratios = [t / a for t, a in zip(ticks[1:], abas[1:], strict=True)]
    tick_us, aba_us = statistics.median(ticks[1:]) / 1e3, statistics.median(abas[1:]) / 1e3
    return tick_us, aba_us, statistics.median(ratios), aba.us(500)


def pinocchio_us(measurements: list[Measurement], method: str) -> float:
    """Median µs of the tick's three Pinocchio calls alone, at the states a replay visits."""
    controller = WholeBodyController(load_robot(), method=method, drive=DriveProfile())
    model, data = controller._model, controller._model.createData()
    body = model.getJointId("body")
    states = []
    for m in measurements[:: max(len(measurements) // 500, 1)]:
        controller.update(m)
        states.append((controller._q.copy(), controller._v.copy()))
    times = []
    for q, v in states:
        t0 = _ns()
        pin.nonLinearEffects(model, data, q, v)
        pin.jacobianSubtreeCenterOfMass(model, data, q, body)
        pin.getJointJacobian(model, data, body, pin.LOCAL_WORLD_ALIGNED)
        times.append(_ns() - t0)
    return statistics.median(times) / 1e3


def period_us(design: str, duration: float, aba: _Aba) -> tuple:
    """(median µs per 1 ms control period of ``simulate``, median µs per aba, median per-period ratio, status).

    The rough floor with the drive profile. After each period ``on_tick`` times one ``pin.aba``; its own time is
    left out of the next period's.
    """
    plant = Plant(load_robot(), terrain=rough_floor())
    controller = new_controller(design, plant.sensors)
    model, data, q, v, tau = aba.model, aba.data, aba.q, aba.v, aba.tau
    periods, abas = [], []
    last = [_ns()]

    def on_tick(_plant, _controller) -> None:
        t1 = _ns()
        pin.aba(model, data, q, v, tau)
        t2 = _ns()
        periods.append(t1 - last[0])
        abas.append(t2 - t1)
        last[0] = _ns()

    log = simulate(plant, controller, duration, on_tick=on_tick)
    ratios = [p / a for p, a in zip(periods[1:], abas[1:], strict=True)]
    return (
        statistics.median(periods[1:]) / 1e3,
        statistics.median(abas[1:]) / 1e3,
        statistics.median(ratios),
        log.status,
    )


_FIRST_TICKS = """
import collections, json, sys, time
clocks = (time.perf_counter, time.process_time)
t0 = [c() for c in clocks]
costs, stack = collections.defaultdict(float), []
if "--per-kernel" in sys.argv:  # CPU seconds of each dispatcher's compilation, less the kernels it compiles inside
    import numba.core.event as event

    class Costs(event.Listener):
        def on_start(self, e):
            f = e.data["dispatcher"].py_func
            stack.append([f"{f.__module__}.{f.__name__}", time.process_time(), 0.0])

        def on_end(self, e):
            name, start, inner = stack.pop()
            spent = time.process_time() - start
            costs[name] += spent - inner
            if stack:
                stack[-1][2] += spent

    event.register("numba:compile", Costs())
from wbc_twmm import load_robot
from wbc_twmm.precompile import use_every_kernel
robot = load_robot()
t1 = [c() for c in clocks]
use_every_kernel(robot)
t2 = [c() for c in clocks]
times = [b[k] - a[k] for a, b in ((t0, t1), (t1, t2)) for k in range(2)]
print(json.dumps({"times": times, "costs": costs}))
"""


def compile_times(per_kernel: bool = False) -> None:
    """Print the kernels' compile time (first process) and load time (second process), fresh numba cache.

    The first use of every kernel, :func:`wbc_twmm.precompile.use_every_kernel`. Wall and CPU seconds (on a shared
    machine the wall time also counts other processes' load). ``per_kernel``: also the CPU seconds of each kernel's
    compilation (the kernels it compiles inside excluded), largest first.
    """
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = []
        for _ in range(2):
            flags = ["--per-kernel"] if per_kernel and not runs else []
            out = subprocess.run([sys.executable, "-c", _FIRST_TICKS, *flags], env=env, capture_output=True, text=True)
            if out.returncode != 0:
                raise RuntimeError(out.stderr)
            runs.append(json.loads(out.stdout.splitlines()[-1]))
    (wall_a, cpu_a, wall_b, cpu_b), (wall_c, cpu_c, wall_d, cpu_d) = runs[0]["times"], runs[1]["times"]
    first, second = (wall_a + wall_b, cpu_a + cpu_b), (wall_c + wall_d, cpu_c + cpu_d)
    print(
        "first use of every kernel (wbc_twmm.precompile: a plant step and advance, the first tick of every controller\n"
        "method and of the enhanced design, two stacks, the observers) in a new process, imports and model included\n"
        "(kernels with a signature compile on import):\n"
        f"  empty numba cache {first[0]:.2f} s ({first[1]:.2f} s CPU), cache filled {second[0]:.2f} s "
        f"({second[1]:.2f} s CPU; the imports and the model {wall_c:.2f} s, loading the kernels and the first use "
        f"{wall_d:.2f} s)\n"
        f"  compilation: {first[0] - second[0]:.2f} s ({first[1] - second[1]:.2f} s CPU); "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    if per_kernel:
        costs = sorted(runs[0]["costs"].items(), key=lambda item: -item[1])
        print(f"per kernel, CPU s of its own compilation (sum {sum(c for _, c in costs):.2f} s):")
        for name, cost in costs:
            if cost >= 0.05:
                print(f"  {cost:6.2f}  {name}")


_CASES = {
    "paper": {"method": "paper"},
    "nullspace": {"method": "nullspace"},
    "qp": {"method": "qp"},
    "paper-no-rrc-no-drive": {"method": "paper", "rrc": False, "drive": None},
}
"""The equivalence cases: controller keyword arguments (drive: the default DriveProfile unless given)."""
_STATE_FIELDS = tuple(f.name for f in dataclasses.fields(ControllerState) if f.name != "stack_status")


def _controller(case: str) -> WholeBodyController:
    kwargs = {"drive": DriveProfile(), **_CASES[case]}
    return WholeBodyController(load_robot(), **kwargs)


def _measurement_row(m: Measurement) -> list[float]:
    return [m.t, *m.motor_angles, m.wheel_angle, m.body_angle, m.body_rate, *m.arm_currents, m.wheel_current]


def _measurement(row: np.ndarray) -> Measurement:
    return Measurement(row[0], row[1:4].copy(), row[4], row[5], row[6], row[7:10].copy(), row[10])


def _tick_record(c: WholeBodyController, command: Command) -> tuple[list[float], list[float], str, np.ndarray]:
    """(command, ControllerState fields flattened, stack status, state vector) after one tick."""
    state = c.last
    fields = np.concatenate([np.atleast_1d(np.asarray(getattr(state, f), dtype=float)) for f in _STATE_FIELDS])
    return [*command.arm_currents, command.wheel_current], fields.tolist(), state.stack_status, c.state_vector()


def save_reference(path: str, duration: float) -> None:
    """Closed-loop runs of every case with the current code, stored tick by tick (see the module docstring)."""
    arrays = {}
    for case in _CASES:
        plant = Plant(load_robot(), terrain=rough_floor())
        c = _controller(case)
        recorder = _Recorder(c)
        log = simulate(plant, c, duration)
        records = [None] * len(recorder.measurements)
        replayed = _controller(case)  # the closed loop's state after each tick, from a replay of its measurements
        for k, m in enumerate(recorder.measurements):
            records[k] = _tick_record(replayed, replayed.update(m))
        commands, fields, status, states = zip(*records, strict=True)
        arrays[f"{case}/measurements"] = np.array([_measurement_row(m) for m in recorder.measurements])
        arrays[f"{case}/commands"] = np.array(commands)
        arrays[f"{case}/fields"] = np.array(fields)
        arrays[f"{case}/status"] = np.array(status)
        arrays[f"{case}/states"] = np.array(states)
        closed = np.array([[*x.arm_currents, x.wheel_current] for x in recorder.commands])
        gap = _worst(closed, commands)
        print(f"{case}: {log.status}, {len(recorder.measurements)} ticks, replay vs closed loop {gap:.1e} A")
    np.savez_compressed(path, **arrays)
    print(f"saved {path}")


def _worst(a, b) -> float:
    """Largest absolute difference; NaN when the layouts differ (e.g. a state added to the controller)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return float("nan")
    return float(np.max(np.abs(a - b))) if a.size else 0.0


def check_reference(path: str) -> None:
    """Feed the stored measurements into the current controller and print the differences from the stored run."""
    ref = np.load(path)
    print(f"current code vs {path}: largest differences over every tick")
    print(f"{'case':<24}{'commands [A]':>14}{'state fields':>14}{'state vector':>14}{'status':>8}  (ticks)")
    print("(nan: the layout differs from the file's, e.g. the controller gained a state)")
    for case in _CASES:
        c = _controller(case)
        rows = ref[f"{case}/measurements"]
        records = [_tick_record(c, c.update(_measurement(row))) for row in rows]
        commands, fields, status, states = zip(*records, strict=True)
        fields_diff = _worst(fields, ref[f"{case}/fields"])
        states_diff = _worst(states, ref[f"{case}/states"])
        status_diff = int(np.sum(np.array(status) != ref[f"{case}/status"]))
        diffs = f"{_worst(commands, ref[f'{case}/commands']):>14.2e}{fields_diff:>14.2e}{states_diff:>14.2e}"
        print(f"{case:<24}{diffs}{status_diff:>8}  ({len(rows)})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=12.0, help="closed-loop run length for the replays [s]")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds per figure")
    parser.add_argument("--period-duration", type=float, default=2.0, help="closed-loop run per round [s]")
    parser.add_argument("--no-compile-times", action="store_true", help="skip the compile/load measurement")
    parser.add_argument("--compile-times-only", action="store_true", help="only the compile/load measurement")
    parser.add_argument("--per-kernel", action="store_true", help="with the compile times: each kernel's share")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--save", metavar="FILE", help="store closed-loop runs of the current code for --check")
    group.add_argument("--check", metavar="FILE", help="compare the current code with a --save file")
    args = parser.parse_args()
    if args.save:
        save_reference(args.save, args.duration)
        return
    if args.check:
        check_reference(args.check)
        return
    if args.compile_times_only:
        compile_times(args.per_kernel)
        return
    aba = _Aba()
    aba.us()
    runs = {}
    for design in DESIGNS:
        status, recorder = closed_loop(design, args.duration)
        runs[design] = (recorder.measurements, recorder.commands, status)
    rows = {}
    for design in DESIGNS:
        ticks, commands, status = runs[design]
        samples = [replay_us(design, ticks, commands, aba) for _ in range(args.rounds)]
        breakdown = ""
        if design in METHODS:
            pin_us = pinocchio_us(ticks, design)
            breakdown = f"{pin_us:.2f} µs = {pin_us / statistics.median(s[1] for s in samples):.2f}x"
        loop = [period_us(design, args.period_duration, aba) for _ in range(max(args.rounds // 2, 2))]
        rows[design] = (samples, breakdown, loop, status, len(ticks))
    targets = {"paper": "5x", "nullspace": "6x", "qp": "8x", "enhanced": "-"}
    print(f"controller update, rough floor + DriveProfile(), {args.duration:g} s replayed, {args.rounds} rounds")
    print("(each tick timed with one pin.aba right after it; ratio: median of the per-tick ratios, best round)")
    print("(warm: tick µs over a batch of pin.aba right after the round, for ticks that leave the cache cold)")
    header = f"{'design':<10}{'aba µs':>8}{'tick µs':>9}{'tick/aba':>10}{'warm aba µs':>13}{'tick/warm':>11}"
    print(f"{header}{'target':>8}{'of which Pinocchio':>22}  run")
    for design, (samples, breakdown, _, status, n) in rows.items():
        us, a, ratio, warm = min(samples, key=lambda s: s[2])
        figures = f"{design:<10}{a:>8.2f}{us:>9.2f}{ratio:>9.2f}x{warm:>13.2f}{us / warm:>10.2f}x"
        print(f"{figures}{targets[design]:>8}{breakdown:>22}  {status} ({n} ticks)")
    print(
        f"\none 1 ms control period of simulate() (measurement + controller + 10 plant steps + log row), "
        f"{args.period_duration:g} s runs"
    )
    print(f"{'design':<10}{'aba µs':>8}{'period µs':>11}{'period/aba':>12}{'target':>8}{'real time':>11}  status")
    for design, (_, _, loop, _, _) in rows.items():
        us, a, ratio, loop_status = min(loop, key=lambda s: s[2])
        target = "25x" if design in METHODS else "-"
        print(f"{design:<10}{a:>8.2f}{us:>11.1f}{ratio:>11.1f}x{target:>8}{1000.0 / us:>10.1f}x  {loop_status}")
    if not args.no_compile_times:
        print()
        compile_times(args.per_kernel)


if __name__ == "__main__":
    main()
