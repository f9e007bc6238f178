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

Run: ``python bench/controller_tick.py [--duration 12] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
import types
from collections import defaultdict

import numpy as np

import wbc_twmm.controller as controller_module
from wbc_twmm import load_robot
from wbc_twmm.balance import DriveProfile
from wbc_twmm.controller import METHODS, WholeBodyController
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
        "pseudo-differentiators": [(c._arm_rate, "update"), (c._wheel_rate, "update")],
        "drive profile sample": [(c.drive, "sample")],
        "CoMTask.set_target": [(c._cog_task, "set_target")],
        "Configuration.update": [(c._config, "update")],
        "DOBs (arm + wheel)": [(c._arm_dob, "update"), (c._wheel_dob, "update")],
        "RTOB": [(c._rtob, "update")],
        "RRC set_reaction_torque": [(c._rrc_task, "set_reaction_torque")],
        "current bounds (qp)": [(c, "_set_current_bounds")],
        "TaskStack.solve": [(c._stack, "solve")],
        "wheel stabiliser": [(c._wheel, "update")],
    }
    for name, targets in wrapped.items():
        for obj, attr in targets:
            object.__setattr__(obj, attr, _timer(getattr(obj, attr), sinks[name]))
    real_pin, real_check = controller_module.pin, controller_module._check_measurement
    pin_proxy = types.SimpleNamespace(**{k: getattr(real_pin, k) for k in dir(real_pin) if not k.startswith("__")})
    pin_proxy.nonLinearEffects = _timer(real_pin.nonLinearEffects, sinks["pin.nonLinearEffects"])
    controller_module.pin = pin_proxy
    controller_module._check_measurement = _timer(real_check, sinks["check measurement"])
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
        controller_module.pin, controller_module._check_measurement = real_pin, real_check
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=12.0, help="closed-loop run length [s]")
    parser.add_argument("--repeat", type=int, default=3, help="replays per method (the best median is kept)")
    args = parser.parse_args()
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
