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


class _Recorder:
    """Preallocated log rows (one per control tick)."""

    def __init__(self, rows: int, nq: int) -> None:
        shapes = {
            "cog": 2,
            "cog_cmd": 2,
            "cog_measured": 2,
            "q_link": 3,
            "q_motor": 3,
            "tau_reac_est": 3,
            "tau_reac_true": 3,
            "spring_torque": 3,
            "contact_force": 2,
            "command": 4,
            "q": nq,
        }
        self.arrays = {k: np.zeros((rows, shapes[k])) if k in shapes else np.zeros(rows) for k in _LOG_KEYS}
        self.count = 0

    def record(self, plant: Plant, controller: WholeBodyController, command: Command) -> None:
        truth, state, a, i = plant.truth(), controller.last, self.arrays, self.count
        a["t"][i] = truth.t
        a["cog"][i] = truth.cog
        a["cog_cmd"][i] = state.cog_command
        a["cog_measured"][i] = state.cog_measured
        a["theta_body"][i] = truth.q_body_arm[0]
        a["body_rate"][i] = truth.v_body_arm[0]
        a["q_link"][i] = truth.q_body_arm[1:]
        a["q_motor"][i] = truth.motor_angles
        a["x_wheel"][i] = truth.x_axle[0]
        a["x_wheel_cmd"][i] = state.x_cmd
        a["x_wheel_measured"][i] = state.x_wheel
        a["tau_reac_est"][i] = state.tau_reac
        a["tau_reac_true"][i] = truth.reaction_torque
        a["spring_torque"][i] = truth.spring_torque
        a["contact_force"][i] = truth.contact_force
        a["slip"][i] = truth.slip_velocity
        a["command"][i, :3] = command.arm_currents
        a["command"][i, 3] = command.wheel_current
        a["q"][i] = truth.q
        self.count += 1

    def trimmed(self) -> dict[str, np.ndarray]:
        return {k: v[: self.count].copy() for k, v in self.arrays.items()}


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
    recorder = _Recorder(ticks, plant.robot.model.nq)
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
