"""Median microseconds per whole-body controller tick, per stack method, and the closed loop's real-time factor.

For each method ("paper", "nullspace", "qp"):

1. a closed-loop run on the rough floor with the default drive profile (:func:`wbc_twmm.simulation.simulate`,
   plant + controller + logging), timed as a whole: its real-time factor is simulated time / wall time. Every
   ``WholeBodyController.update`` of the run is timed as well (median over the run: the tick as it runs in the loop);
2. the run's measurements are replayed into a fresh controller, which reproduces the run's commands exactly (the
   controller is deterministic): median µs per tick on a warm cache;
3. a breakdown of the tick: the same replay, with a timer wrapped around each part the controller calls (its
   observers, Configuration, tasks, stack, wheel stabiliser, ``pin.nonLinearEffects``); the rest of the tick is
   the controller's own glue code.

Equivalence check across versions (e.g. before and after an optimisation of the controller):

- ``--save FILE``: closed-loop runs (the three methods with the drive profile, and "paper" without RRC and drive)
  with the current code; stores each tick's measurement, command, :class:`ControllerState` and controller state
  vector in an ``.npz`` file;
- ``--check FILE``: feeds the stored measurements into fresh controllers of the current code and prints, per
  case, the largest difference of the commands [A], of the ControllerState fields and of the state vectors, and
  the number of ticks whose stack status differs. Closed loops are never compared with each other (the quantised
  sensors amplify rounding differences); only the same measurements are fed to both versions.

Run: ``python bench/controller_tick.py [--duration 12] [--repeat 3] [--save FILE | --check FILE]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
import types
from collections import defaultdict

import numpy as np

import wbc_twmm.controller as controller_module
from wbc_twmm import load_robot
from wbc_twmm.balance import DriveProfile
from wbc_twmm.controller import METHODS, ControllerState, WholeBodyController
from wbc_twmm.plant import Command, Measurement, Plant
from wbc_twmm.simulation import simulate
from wbc_twmm.terrain import rough_floor

_ns = time.perf_counter_ns


class _RecordingController(WholeBodyController):
    """The controller, with each tick's measurement kept and its update timed (for the closed-loop run)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.measurements: list[Measurement] = []
        self.commands: list[Command] = []
        self.tick_ns: list[int] = []

    def update(self, m: Measurement) -> Command:
        t0 = _ns()
        command = super().update(m)
        self.tick_ns.append(_ns() - t0)
        self.measurements.append(m)
        self.commands.append(command)
        return command


def closed_loop(method: str, duration: float) -> tuple[float, str, _RecordingController]:
    """(wall time [s], status, controller) of a rough-floor run with the drive profile."""
    robot = load_robot()
    plant = Plant(load_robot(), terrain=rough_floor())
    controller = _RecordingController(robot, method=method, drive=DriveProfile())
    t0 = time.perf_counter()
    log = simulate(plant, controller, duration)
    return time.perf_counter() - t0, log.status, controller


def replay(method: str, measurements: list[Measurement], reference: list[Command]) -> list[int]:
    """Per-tick ns of a fresh controller fed the recorded measurements; checks it reproduces the commands."""
    controller = WholeBodyController(load_robot(), method=method, drive=DriveProfile())
    times = []
    worst = 0.0
    for m, ref in zip(measurements, reference, strict=True):
        t0 = _ns()
        command = controller.update(m)
        times.append(_ns() - t0)
        worst = max(worst, float(np.abs(command.arm_currents - ref.arm_currents).max()))
        worst = max(worst, abs(command.wheel_current - ref.wheel_current))
    if worst > 1e-9:
        print(f"  warning: replay of {method!r} differs from the closed-loop run by {worst:.3g} A")
    return times


def _timer(fn, sink: list[int]):
    def timed(*args, **kwargs):
        t0 = _ns()
        result = fn(*args, **kwargs)
        sink.append(_ns() - t0)
        return result

    return timed


def breakdown(method: str, measurements: list[Measurement]) -> dict[str, float]:
    """Median µs per tick of each part the controller calls, timed by wrapping those calls (not a copy of update).

    Each wrapper adds its own call overhead, measured on an empty function and subtracted; "controller glue" is the
    whole tick minus the parts (indexing, clipping, ControllerState, Command).
    """
    c = WholeBodyController(load_robot(), method=method, drive=DriveProfile())
    per_tick: dict[str, list[int]] = {name: [] for name in _PARTS}
    sinks: dict[str, list[int]] = defaultdict(list)
    wrapped = {
        "pseudo-differentiators": [(c._arm_rate, "update_floats"), (c._wheel_rate, "update_floats")],
        "drive profile sample": [(c.drive, "sample")],
        "CoMTask.set_target": [(c._cog_task, "set_target")],
        "Configuration.update": [(c._config, "update")],
        "DOBs (arm + wheel)": [(c._arm_dob, "update_floats"), (c._wheel_dob, "update_floats")],
        "RTOB": [(c._rtob, "update_floats")],
        "RRC set_reaction_torque": [(c._rrc_task, "set_reaction_torque")],
        "current bounds (qp)": [(c, "_set_current_bounds")],
        "TaskStack.solve": [(c._stack, "solve")],
        "wheel stabiliser": [(c._wheel, "demand"), (c._wheel, "update")],
    }
    for name, targets in wrapped.items():
        for obj, attr in targets:
            object.__setattr__(obj, attr, _timer(getattr(obj, attr), sinks[name]))
    real_pin, real_check = controller_module.pin, controller_module._sensor_floats
    pin_proxy = types.SimpleNamespace(**{k: getattr(real_pin, k) for k in dir(real_pin) if not k.startswith("__")})
    pin_proxy.nonLinearEffects = _timer(real_pin.nonLinearEffects, sinks["pin.nonLinearEffects"])
    controller_module.pin = pin_proxy
    controller_module._sensor_floats = _timer(real_check, sinks["check measurement"])
    overhead_sink: list[int] = []
    empty = _timer(lambda: None, overhead_sink)
    totals = []
    try:
        for m in measurements:
            for sink in sinks.values():
                sink.clear()
            t0 = _ns()
            c.update(m)
            totals.append(_ns() - t0)
            empty()
            overhead = overhead_sink.pop()
            parts = 0
            for name in _PARTS[:-1]:
                calls = sinks[name]
                spent = sum(calls) - overhead * len(calls)
                per_tick[name].append(spent)
                parts += spent + 2 * overhead * len(calls)  # the wrappers' cost is not the controller's
            per_tick["controller glue"].append(totals[-1] - parts)
    finally:
        controller_module.pin, controller_module._sensor_floats = real_pin, real_check
    return {name: statistics.median(values) / 1e3 for name, values in per_tick.items()}


_PARTS = (
    "check measurement",
    "pseudo-differentiators",
    "drive profile sample",
    "CoMTask.set_target",
    "Configuration.update",
    "DOBs (arm + wheel)",
    "pin.nonLinearEffects",
    "RTOB",
    "RRC set_reaction_torque",
    "current bounds (qp)",
    "TaskStack.solve",
    "wheel stabiliser",
    "controller glue",
)


_CASES = {
    "paper": {"method": "paper"},
    "nullspace": {"method": "nullspace"},
    "qp": {"method": "qp"},
    "paper-no-rrc-no-drive": {"method": "paper", "rrc": False, "drive": None},
}
"""The equivalence cases: controller keyword arguments (drive: the default DriveProfile unless given)."""
_STATE_FIELDS = tuple(f.name for f in dataclasses.fields(ControllerState) if f.name != "stack_status")


def _controller(case: str, cls: type[WholeBodyController] = WholeBodyController) -> WholeBodyController:
    kwargs = {"drive": DriveProfile(), **_CASES[case]}
    return cls(load_robot(), **kwargs)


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
        c = _controller(case, _RecordingController)
        log = simulate(plant, c, duration)
        records = [None] * len(c.measurements)
        replayed = _controller(case)  # the closed loop's state after each tick, from a replay of its measurements
        for k, m in enumerate(c.measurements):
            records[k] = _tick_record(replayed, replayed.update(m))
        commands, fields, status, states = zip(*records, strict=True)
        arrays[f"{case}/measurements"] = np.array([_measurement_row(m) for m in c.measurements])
        arrays[f"{case}/commands"] = np.array(commands)
        arrays[f"{case}/fields"] = np.array(fields)
        arrays[f"{case}/status"] = np.array(status)
        arrays[f"{case}/states"] = np.array(states)
        closed = np.array([[*x.arm_currents, x.wheel_current] for x in c.commands])
        gap = _worst(closed, commands)
        print(f"{case}: {log.status}, {len(c.measurements)} ticks, replay vs closed loop {gap:.1e} A")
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
    parser.add_argument("--duration", type=float, default=12.0, help="closed-loop run length [s]")
    parser.add_argument("--repeat", type=int, default=3, help="replays per method (the best median is kept)")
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
    rows = []
    parts = {}
    for method in METHODS:
        wall, status, controller = closed_loop(method, args.duration)
        ticks = controller.measurements
        in_loop = statistics.median(controller.tick_ns) / 1e3
        replayed = min(statistics.median(replay(method, ticks, controller.commands)) for _ in range(args.repeat)) / 1e3
        simulated = len(ticks) * controller.gains.period
        rows.append((method, in_loop, replayed, wall, simulated / wall, status, len(ticks)))
        parts[method] = breakdown(method, ticks)
    print(f"WholeBodyController.update, rough floor + DriveProfile(), {args.duration:g} s closed loop")
    print(f"{'method':<10}{'µs/tick loop':>14}{'µs/tick replay':>16}{'run [s]':>10}{'real-time':>11}  status (ticks)")
    for method, in_loop, replayed, wall, rtf, status, n in rows:
        print(f"{method:<10}{in_loop:>14.1f}{replayed:>16.1f}{wall:>10.2f}{rtf:>10.1f}x  {status} ({n})")
    print("\nbreakdown: median µs per tick and part (replay, wrapped calls; medians do not add up exactly)")
    print(f"{'part':<28}" + "".join(f"{m:>11}" for m in METHODS))
    for name in _PARTS:
        print(f"{name:<28}" + "".join(f"{parts[m][name]:>11.2f}" for m in METHODS))


if __name__ == "__main__":
    main()
