"""The paper's two studies as runnable scenarios, and the metrics they are judged by.

- :func:`paper_simulation`: Section VI, Figs 11-12. Lines 1-4: the nominal robot, the heavier one, the longer
  one (the plant changed, the controller keeping the nominal model) and the nominal robot without RRC.
- :func:`rough_floor`: Section VII, Figs 13-18: the Table VII robot driving 3.8 m over iron plates.

Both return a :class:`~wbc_twmm.logs.RunLog`; :func:`metrics` summarises one.
"""

from __future__ import annotations

import numpy as np

from .balance import DriveProfile
from .certificate import closed_loop_eigenvalues, warn_if_unstable
from .controller import WholeBodyController
from .enhanced import EnhancedController, enhanced_gains
from .gains import Gains
from .logs import RunLog
from .model import load_robot
from .params import RobotParams, heavier, longer, nominal
from .plant import Plant, SensorParams
from .simulation import simulate
from .terrain import Terrain
from .terrain import rough_floor as default_rough_floor

PAPER_LINES = {
    1: ("nominal", nominal, True),
    2: ("heavier", heavier, True),
    3: ("longer", longer, True),
    4: ("nominal, no RRC", nominal, False),
}
"""Line number of Figs 11-12 -> (label, plant parameters, rrc)."""

DESIGNS = ("paper", "enhanced")
"""Controllers :func:`rough_floor` runs: the paper's, and the one of ``docs/enhanced.md``."""

ROUGH_FLOOR_DURATION = 16.0
"""Simulated time of the rough-floor run [s]: 1 s standing, the 8 s drive, 7 s to arrive and settle."""


def rough_floor(
    rrc: bool = True,
    plates: Terrain | list | None = None,
    plant_params: RobotParams | None = None,
    method: str = "paper",
    duration: float = ROUGH_FLOOR_DURATION,
    gains: Gains | None = None,
    sensors: SensorParams | None = None,
    drive: DriveProfile | None = None,
    nominal_params: RobotParams | None = None,
    progress: bool | str = False,
    on_tick=None,
    design: str = "paper",
) -> RunLog:
    """The rough-floor experiment (Section VII): drive 3.8 m over iron plates while balancing.

    Gains other than the default are first checked with the closed-loop certificate; a set it calls unstable
    gives an :class:`~wbc_twmm.certificate.UnstableGainsWarning` (the run still happens).

    Args:
        rrc: with resonance ratio control (``False``: the paper's baseline).
        plates: the terrain, or a list of (x_start, length, thickness) plates; the default rough floor if ``None``.
        plant_params: the "true" robot; the Table VII robot by default. The controller always uses the nominal one.
        method: stack method, ``"paper"``, ``"nullspace"`` or ``"qp"``.
        duration: simulated time [s].
        gains: controller gains (the designed set by default).
        nominal_params: the controller's nominal robot (Table VII by default), e.g. with other current limits.
        sensors: the plant's sensor model.
        drive: the drive profile (3.8 m in 8 s from t = 1 s by default).
        progress: show a progress bar (a string is its label).
        on_tick: callback per control tick, e.g. a live viewer.
        design: ``"paper"`` (the paper's controller, :class:`~wbc_twmm.controller.WholeBodyController`) or
            ``"enhanced"`` (:class:`~wbc_twmm.enhanced.EnhancedController` with
            :func:`~wbc_twmm.enhanced.enhanced_gains` unless ``gains`` are given, told the accelerometer's
            ``sensors.accelerometer_height``; ``method`` is then ignored; ``docs/enhanced.md``).

    Raises:
        ValueError: an unknown design.
    """
    if design not in DESIGNS:
        raise ValueError(f"design must be one of {DESIGNS}, got {design!r}")
    terrain = plates if isinstance(plates, Terrain) else (default_rough_floor() if plates is None else Terrain(plates))
    plant = Plant(load_robot(plant_params), terrain=terrain, sensors=sensors)
    nominal_robot = load_robot(nominal_params)
    profile = DriveProfile() if drive is None else drive
    if design == "enhanced":

        def make(drive_profile: DriveProfile | None) -> EnhancedController:
            chosen = enhanced_gains(nominal_robot) if gains is None else gains
            height = plant.sensors.accelerometer_height  # where the robot's accelerometer is mounted: known
            return EnhancedController(nominal_robot, chosen, rrc=rrc, drive=drive_profile, accelerometer_height=height)
    else:

        def make(drive_profile: DriveProfile | None) -> WholeBodyController:
            return WholeBodyController(nominal_robot, gains, rrc=rrc, method=method, drive=drive_profile)

    if gains is not None:
        warn_if_unstable(closed_loop_eigenvalues(lambda _: make(None), load_robot(plant_params)), "rough_floor gains")
    controller = make(profile)
    return simulate(
        plant,
        controller,
        duration,
        progress=progress,
        on_tick=on_tick,
        metadata={"scenario": "rough_floor", "design": design},
    )


def paper_simulation(
    line: int, duration: float = ROUGH_FLOOR_DURATION, method: str = "paper", progress: bool | str = False
) -> RunLog:
    """Section VI's simulation, line 1-4 of Figs 11-12, on the default rough floor.

    Raises:
        ValueError: a line other than 1-4.
    """
    if line not in PAPER_LINES:
        raise ValueError(f"line must be one of {sorted(PAPER_LINES)}, got {line!r}")
    label, params, rrc = PAPER_LINES[line]
    log = rough_floor(rrc=rrc, plant_params=params(), method=method, duration=duration, progress=progress)
    log.metadata.update({"scenario": "paper_simulation", "line": line, "label": label})
    return log


def high_pass(signal: np.ndarray, rate: float, cutoff: float = 1.0) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth high-pass at ``cutoff`` [Hz] along axis 0 (the vibration filter)."""
    from scipy.signal import butter, sosfiltfilt  # imported here: scipy.signal costs ~1 s, only metrics need it

    sos = butter(2, cutoff, "highpass", fs=rate, output="sos")
    return sosfiltfilt(sos, signal, axis=0)


def metrics(log: RunLog) -> dict[str, float | str]:
    """Summary numbers of a run (SI units; see ``docs/results.md``).

    - ``cog_x_rms``, ``cog_z_rms``, ``cog_x_peak``, ``cog_z_peak``: true COG error (cog − cog_cmd) [m];
    - ``vibration_x``, ``vibration_z``: RMS of that error high-pass filtered at 1 Hz (zero-phase, 2nd order) [m];
    - ``wheel_rms``: RMS of x_wheel − x_wheel_cmd [m]; ``distance``: final axle position [m];
    - ``arrival_time``: first time the axle is within 2 cm of its final command, and stays [s] (NaN if never);
    - ``max_tilt``: largest |θ0| [rad]; ``rtob_error``: RMS of τ̂reac − τreac over its range, worst joint;
    - ``arm_vibration_x``, ``arm_vibration_z``: the arm-vibration part of the COG error, the COG (eq 3-4, the
      plant's model from ``plant_params``) of the link-side angles (θ0, q_link) minus that of the motor-side angles
      (θ0, q_motor), high-pass filtered at 1 Hz like ``vibration_*``, RMS [m];
    - ``status``.
    """
    a = log.arrays
    t = a["t"]
    error = a["cog"] - a["cog_cmd"]
    rate = 1.0 / float(np.median(np.diff(t))) if t.size > 1 else 1.0
    vibration = high_pass(error, rate) if t.size > 12 else error
    wheel_error = a["x_wheel"] - a["x_wheel_cmd"]
    final = a["x_wheel_cmd"][-1] if t.size else np.nan
    far = np.nonzero(np.abs(a["x_wheel"] - final) > 0.02)[0]
    if t.size and (far.size == 0 or far[-1] + 1 < t.size):
        arrival = float(t[far[-1] + 1]) if far.size else float(t[0])
    else:
        arrival = float("nan")
    reaction, estimate = a["tau_reac_true"], a["tau_reac_est"]
    span = np.maximum(reaction.max(0) - reaction.min(0), 1e-12) if t.size else np.ones(3)
    rtob = np.sqrt(((estimate - reaction) ** 2).mean(0)) / span if t.size else np.full(3, np.nan)
    p = log.metadata.get("plant_params") or {}
    geometry = ("wheel_mass", "wheel_radius", "wheel_inertia", "masses", "lengths", "nominal_arm_pose", "gravity")
    shape = {k: tuple(v) if isinstance(v, list) else v for k, v in p.items() if k in geometry}
    robot = load_robot(RobotParams(**shape))
    body = a["theta_body"].reshape(-1, 1)
    deflection = robot.cogs(np.hstack([body, a["q_link"]])) - robot.cogs(np.hstack([body, a["q_motor"]]))
    arm_vibration = high_pass(deflection, rate) if t.size > 12 else deflection
    return {
        "status": log.status,
        "cog_x_rms": float(np.sqrt(np.mean(error[:, 0] ** 2))),
        "cog_z_rms": float(np.sqrt(np.mean(error[:, 1] ** 2))),
        "cog_x_peak": float(np.max(np.abs(error[:, 0]))),
        "cog_z_peak": float(np.max(np.abs(error[:, 1]))),
        "vibration_x": float(np.sqrt(np.mean(vibration[:, 0] ** 2))),
        "vibration_z": float(np.sqrt(np.mean(vibration[:, 1] ** 2))),
        "wheel_rms": float(np.sqrt(np.mean(wheel_error**2))),
        "distance": float(a["x_wheel"][-1]),
        "arrival_time": arrival,
        "max_tilt": float(np.max(np.abs(a["theta_body"]))),
        "rtob_error": float(np.max(rtob)),
        "arm_vibration_x": float(np.sqrt(np.mean(arm_vibration[:, 0] ** 2))),
        "arm_vibration_z": float(np.sqrt(np.mean(arm_vibration[:, 1] ** 2))),
    }
