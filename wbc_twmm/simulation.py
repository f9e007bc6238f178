"""Fixed-step closed-loop simulation: physics steps inside each control period, zero-order hold, logging.

Each control period: the controller reads ``plant.measure()`` and returns a command, which the plant holds for
``round(period / plant.dt)`` physics steps. One log row per control tick (arrays of :class:`~wbc_twmm.logs.RunLog`,
keys in ``docs/log_format.md``). A run stops early, with its status, when the body falls (|θ0| above
``fall_limit``), the state becomes non-finite, or the controller reports a sensor fault.
"""

from __future__ import annotations

import math

import numpy as np
from tqdm import tqdm

from .controller import SensorFault, WholeBodyController
from .logs import RunLog
from .plant import Command, Plant

FALL_LIMIT = 0.5
"""|θ0| [rad] beyond which a run counts as a fall."""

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


class _Recorder:
    """Preallocated log rows (one per control tick): the plant's raw state now, its ground truth after the run.

    Per tick only copies are made (the plant's :meth:`~wbc_twmm.plant.Plant.write_truth_row` and the controller's
    estimates); :meth:`trimmed` turns the raw rows into the truth arrays with the plant's own model, so that a tick
    costs no kinematics.
    """

    def __init__(self, rows: int, plant: Plant) -> None:
        self._plant = plant
        self.raw = np.zeros((rows, plant.truth_row_size))
        widths = {"cog_cmd": 2, "cog_measured": 2, "tau_reac_est": 3, "command": 4}
        keys = ("cog_cmd", "cog_measured", "x_wheel_cmd", "x_wheel_measured", "tau_reac_est", "command")
        self.arrays = {k: np.zeros((rows, widths[k])) if k in widths else np.zeros(rows) for k in keys}
        self.count = 0

    def record(self, plant: Plant, controller: WholeBodyController, command: Command) -> None:
        state, a, i = controller.last, self.arrays, self.count
        plant.write_truth_row(self.raw[i])
        a["cog_cmd"][i] = state.cog_command
        a["cog_measured"][i] = state.cog_measured
        a["x_wheel_cmd"][i] = state.x_cmd
        a["x_wheel_measured"][i] = state.x_wheel
        a["tau_reac_est"][i] = state.tau_reac
        row = a["command"][i]
        row[:3] = command.arm_currents
        row[3] = command.wheel_current
        self.count += 1

    def trimmed(self) -> dict[str, np.ndarray]:
        truth = self._plant.truth_from_rows(self.raw[: self.count])
        arrays = {k: v[: self.count].copy() for k, v in self.arrays.items()}
        for key, (field, columns) in _TRUTH_KEYS.items():
            value = truth[field]
            arrays[key] = value.copy() if columns is None else value[:, columns].copy()
        return {k: arrays[k] for k in _LOG_KEYS}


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
        The log; ``log.status`` is ``completed``, ``fell``, ``nonfinite`` or ``sensor_fault``.

    Raises:
        ValueError: a non-positive duration, or a control period that is not a whole number of physics steps.
    """
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    period = controller.gains.period
    substeps = round(period / plant.dt)
    if substeps < 1 or abs(substeps * plant.dt - period) > 1e-9 * period:
        raise ValueError(f"control period {period} s is not a whole number of physics steps of {plant.dt} s")
    ticks = int(round(duration / period))
    recorder = _Recorder(ticks, plant)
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
            for _ in range(substeps):
                plant.step(command)
            recorder.record(plant, controller, command)
            if on_tick is not None:
                on_tick(plant, controller)
            bar.update()
            if not math.isfinite(float(plant.q @ plant.q) + float(plant.v @ plant.v)):  # NaN/inf anywhere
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
        "nominal_params": controller.robot.params.as_dict(),
        "plant_params": plant.robot.params.as_dict(),
        "terrain": plant.terrain.as_list(),
        "drive": None if controller.drive is None else vars(controller.drive),
        **(metadata or {}),
    }
    return RunLog(recorder.trimmed(), meta)
