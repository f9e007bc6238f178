"""Fixed-step closed-loop simulation: physics steps inside each control period, zero-order hold, logging.

Each control period: the controller reads ``plant.measure()`` and returns a command, which the plant holds for
``round(period / plant.dt)`` physics steps. One log row per control tick (arrays of :class:`~wbc_twmm.logs.RunLog`,
keys in ``docs/log_format.md``). A run stops early, with its status, when the body falls (|θ0| above
``fall_limit``), the state becomes non-finite, or the controller reports a sensor fault.
"""

from __future__ import annotations

import math
import numbers
import os
from functools import partial
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .controller import LOG_ROW, SensorFault, WholeBodyController
from .enhanced import EnhancedController
from .logs import RunLog
from .plant import Command, Plant

FALL_LIMIT = 0.5
"""|θ0| [rad] beyond which a run counts as a fall."""

MEMORY_SHARE = 0.25
"""Largest share of the machine's memory (or of the process's cgroup limit) one run's log may take."""

_LOG_KEYS = (
    "t",
    "cog",
    "cog_cmd",
    "cog_measured",
    "theta_body",
    "body_rate",
    "q_link",
    "q_motor",
    "x_wheel",
    "x_wheel_cmd",
    "x_wheel_measured",
    "tau_reac_est",
    "tau_reac_true",
    "spring_torque",
    "contact_force",
    "slip",
    "command",
    "q",
)


_TRUTH_KEYS = {  # log key: field of Plant.truth_from_rows (and a column selection)
    "t": ("t", None),
    "cog": ("cog", None),
    "theta_body": ("q_body_arm", 0),
    "body_rate": ("v_body_arm", 0),
    "q_link": ("q_body_arm", slice(1, None)),
    "q_motor": ("motor_angles", None),
    "x_wheel": ("x_axle", 0),
    "tau_reac_true": ("reaction_torque", None),
    "spring_torque": ("spring_torque", None),
    "contact_force": ("contact_force", None),
    "slip": ("slip_velocity", None),
    "q": ("q", None),
}


_ESTIMATE_KEYS = {  # ControllerState field (controller.LOG_ROW): log key
    "cog_command": "cog_cmd",
    "cog_measured": "cog_measured",
    "x_cmd": "x_wheel_cmd",
    "x_wheel": "x_wheel_measured",
    "tau_reac": "tau_reac_est",
}


class _Recorder:
    """Preallocated log rows (one per control tick): the plant's raw state now, its ground truth after the run.

    Per tick only copies are made (the plant's :meth:`~wbc_twmm.plant.Plant.write_truth_row`, the controller's
    :meth:`~wbc_twmm.controller.WholeBodyController.write_log_row`, or its ``last`` for a controller without that
    method, and the command); :meth:`trimmed` turns the raw rows into the truth arrays with the plant's own model,
    so that a tick costs no kinematics.
    """

    def __init__(self, rows: int, plant: Plant, controller: WholeBodyController | EnhancedController) -> None:
        self._plant = plant
        self.raw = np.zeros((rows, plant.truth_row_size))
        self.estimates = np.zeros((rows, sum(width for _, width in LOG_ROW)))
        self.commands = np.zeros((rows, 4))
        write = getattr(controller, "write_log_row", None)
        self._write_estimates = write if write is not None else partial(_write_last, controller)
        self.count = 0

    def record(self, plant: Plant, command: Command) -> None:
        i = self.count
        plant.write_truth_row(self.raw[i])
        self._write_estimates(self.estimates[i])
        row = self.commands[i]
        row[:3] = command.arm_currents
        row[3] = command.wheel_current
        self.count += 1

    def trimmed(self) -> dict[str, np.ndarray]:
        n = self.count
        truth = self._plant.truth_from_rows(self.raw[:n])
        arrays, start = {"command": self.commands[:n].copy()}, 0
        for name, width in LOG_ROW:
            columns = self.estimates[:n, start : start + width]
            arrays[_ESTIMATE_KEYS[name]] = columns.copy() if width > 1 else columns[:, 0].copy()
            start += width
        for key, (field, columns) in _TRUTH_KEYS.items():
            value = truth[field]
            arrays[key] = value.copy() if columns is None else value[:, columns].copy()
        return {k: arrays[k] for k in _LOG_KEYS}


def _write_last(controller: WholeBodyController | EnhancedController, row: np.ndarray) -> None:
    """``controller.last``'s :data:`~wbc_twmm.controller.LOG_ROW` fields into ``row``."""
    state, start = controller.last, 0
    for name, width in LOG_ROW:
        row[start : start + width] = getattr(state, name)
        start += width


def _require_number(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"simulate: {name} must be a number, got {type(value).__name__} {value!r}")


def memory_limit() -> int:
    """Bytes this process may use: the machine's physical memory, or its cgroup's limit if that is lower."""
    limit = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    try:
        cgroup = Path("/sys/fs/cgroup/memory.max").read_text().strip()
    except OSError:
        return limit
    return min(limit, int(cgroup)) if cgroup.isdigit() else limit


def bytes_per_row(truth_row_size: int) -> int:
    """Peak memory one log row takes [bytes]: its raw row and estimates, the truth arrays and their copies (4x)."""
    return 4 * 8 * (truth_row_size + 13)


def log_rows(duration: float, period: float, truth_row_size: int) -> int:
    """Number of log rows (control ticks) of a run of ``duration`` [s] at ``period`` [s], checked.

    Raises:
        TypeError: a duration that is not a number.
        ValueError: a duration that is not positive and finite, that gives no row (shorter than half a period), or
            whose log would take more than :data:`MEMORY_SHARE` of :func:`memory_limit` (the message gives the
            longest duration that fits).
    """
    _require_number("duration", duration)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    ticks = int(round(duration / period))
    if ticks < 1:
        raise ValueError(
            f"duration {duration!r} s is shorter than half a control period ({period} s): the run would log no row"
        )
    per_row = bytes_per_row(truth_row_size)
    limit = int(MEMORY_SHARE * memory_limit()) // per_row
    if ticks > limit:
        raise ValueError(
            f"duration {duration!r} s needs {ticks:.3g} log rows ({ticks * per_row / 1e9:.3g} GB); the limit is "
            f"{limit} rows ({limit * period:.0f} s), {MEMORY_SHARE:.0%} of this machine's memory"
        )
    return ticks


def simulate(
    plant: Plant,
    controller: WholeBodyController,
    duration: float,
    *,
    fall_limit: float = FALL_LIMIT,
    progress: bool | str = False,
    metadata: dict | None = None,
    on_tick=None,
) -> RunLog:
    """Run the closed loop for ``duration`` seconds of simulated time.

    Args:
        plant: the simulated robot, already reset.
        controller: the controller (fresh, or reset by the caller).
        duration: simulated time [s].
        fall_limit: |θ0| [rad] that ends the run as a fall.
        progress: show a tqdm progress bar (a string is its label).
        metadata: extra JSON-ready metadata stored with the log.
        on_tick: optional callback ``f(plant, controller)`` after every control tick (e.g. a live viewer).

    Returns:
        The log; ``log.status`` is ``completed``, ``fell``, ``nonfinite`` or ``sensor_fault``. Its metadata holds
        the run's settings and, for an :class:`~wbc_twmm.enhanced.EnhancedController`, what it identified at
        switch-on (``identified``: :meth:`~wbc_twmm.enhanced.EnhancedController.identified`).

    Raises:
        TypeError: an argument of the wrong type (the message names it; ``True`` is not a number).
        ValueError: a duration that gives no log row or a log too large for memory (:func:`log_rows`), a fall
            limit that is not a positive finite angle, or a control period that is not a whole number of physics
            steps.
    """
    if not isinstance(plant, Plant):
        raise TypeError(f"simulate: plant must be a Plant, got {type(plant).__name__}")
    if not isinstance(controller, (WholeBodyController, EnhancedController)):
        raise TypeError(
            f"simulate: controller must be a WholeBodyController or EnhancedController, got {type(controller).__name__}"
        )
    _require_number("duration", duration)
    _require_number("fall_limit", fall_limit)
    if not (math.isfinite(fall_limit) and fall_limit > 0.0):
        raise ValueError(f"simulate: fall_limit must be a positive finite angle [rad], got {fall_limit!r}")
    if not isinstance(progress, (bool, str)):
        raise TypeError(f"simulate: progress must be a bool or a label, got {type(progress).__name__}")
    if metadata is not None and not isinstance(metadata, dict):
        raise TypeError(f"simulate: metadata must be a dict or None, got {type(metadata).__name__}")
    if on_tick is not None and not callable(on_tick):
        raise TypeError(f"simulate: on_tick must be callable or None, got {type(on_tick).__name__}")
    period = controller.gains.period
    substeps = round(period / plant.dt)
    if substeps < 1 or abs(substeps * plant.dt - period) > 1e-9 * period:
        raise ValueError(f"control period {period} s is not a whole number of physics steps of {plant.dt} s")
    ticks = log_rows(duration, period, plant.truth_row_size)
    recorder = _Recorder(ticks, plant, controller)
    status, detail = "completed", ""
    bar = tqdm(total=ticks, desc=progress if isinstance(progress, str) else "simulating", disable=not progress)
    body = plant.robot.joints["body"].idx_q
    try:
        for _ in range(ticks):
            try:
                command = controller.update(plant.measure())
            except SensorFault as fault:
                status, detail = "sensor_fault", str(fault)
                break
            plant.advance(command, substeps)
            recorder.record(plant, command)
            if on_tick is not None:
                on_tick(plant, controller)
            bar.update()
            if not plant.state_is_finite():  # NaN/inf anywhere
                status, detail = "nonfinite", f"non-finite state at t = {plant.t:.4f} s"
                break
            if abs(plant.q[body]) > fall_limit:
                status, detail = "fell", f"|θ0| = {abs(plant.q[body]):.3f} rad > {fall_limit} at t = {plant.t:.3f} s"
                break
    finally:
        bar.close()
    meta = {
        "status": status,
        "status_detail": detail,
        "duration": duration,
        "control_period": period,
        "physics_step": plant.dt,
        "method": controller.method,
        "rrc": controller.rrc,
        "gains": controller.gains.as_dict(),
        **({"identified": controller.identified()} if isinstance(controller, EnhancedController) else {}),
        "nominal_params": controller.robot.params.as_dict(),
        "plant_params": plant.robot.params.as_dict(),
        "terrain": plant.terrain.as_list(),
        "drive": None if controller.drive is None else vars(controller.drive),
        **(metadata or {}),
    }
    return RunLog(recorder.trimmed(), meta)
