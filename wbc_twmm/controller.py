"""The whole-body controller of the paper (Section V, eq 31-47), reading sensors only.

One tick, every control period Ts (1 ms by default), from a :class:`~wbc_twmm.plant.Measurement`:

1. velocities from pseudo-differentiators: arm motor rates from the encoders, the wheel's rate relative to the
   body from its encoder; the body angle and rate come from the inclinometer and the gyro (optionally fused by
   :class:`~wbc_twmm.observers.BodyAngleEstimator`, ``Gains.body_angle_crossover``, for an inclinometer that
   feels the robot's acceleration), and the absolute wheel angle and rate are the encoder's plus the body's (the
   wheel motor sits in the body);
2. a DOB per motor (eq 21-23) for acceleration control, and an RTOB per arm joint (eq 24-25) whose known torque
   τint is the nominal rigid model's gravity + Coriolis/centrifugal torque at the measured angles;
3. the task stack over q = (θ0, θ1, θ2, θ3) with the measured (motor-side) angles less each joint's static
   deflection τint/K (the paper uses the motor angles as they are): primary
   the COG (G_x, G_z) by eq 33 with the weighted pseudo-inverse of eq 30, null space eq 35-37
   (q̈null⁰ = 0, PD on the arm joints minus K_r·τ̂reac); the method is ``"paper"`` (eq 31), ``"nullspace"``
   (eq 29's projection) or ``"qp"`` (eq 31 as a QP hierarchy, the stack's ``"qp-paper"``, with the motor
   current limits as acceleration bounds: with no bound active it is eq 31's solution). The passive joint's
   row of the solution is not realised: its acceleration is what the wheel makes of it;
4. the wheel stabiliser (eq 38-47, :mod:`wbc_twmm.balance`) gives the wheel's acceleration reference (the drive
   error, fed into the commanded acceleration, also leads the COG command of step 3); its
   odometry is x = r·θw with the loaded rolling radius r = R − M·g/k of the nominal model (with R, the 0.6%
   odometry error leaves the robot 2.2 cm short of a 3.8 m drive, see ``docs/controller.md``);
5. acceleration control: current = (Mn·q̈ref + τ̂dis)/Ktn per motor, saturated at the current limit.

``rrc=False`` is the paper's baseline: the same controller with K_r = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .balance import (
    DriveProfile,
    WheelStabiliser,
    cog_lean_per_acceleration,
    interaction_coefficients,
    wheel_motor_inertia,
)
from .gains import Gains, designed
from .model import BODY_ARM_JOINTS, TwmmRobot
from .observers import BodyAngleEstimator, DisturbanceObserver, PseudoDifferentiator, ReactionTorqueObserver
from .params import ARM_JOINTS
from .plant import Command, Measurement
from .stack import Status, TaskStack
from .tasks import CoMTask, Configuration, JointLimits, ResonanceRatioTask
from .tasks.joints import as_slice

METHODS = ("paper", "nullspace", "qp")
"""Stack methods the controller offers."""

QP_TOLERANCE = 1e-7
"""proxsuite's absolute KKT tolerance for ``method="qp"`` [rad/s²]: far below the accelerations' noise."""
QP_MAX_ITER = 100
"""Iteration limit per QP and tick. With bounds active, a 1e-10 tolerance made single solves run for seconds."""


_STANDING = (0.0, 0.0, 0.0, 0.0)
"""The drive command (x, ẋ, ẍ, x⃛) without a drive profile."""


_STATUS_TEXT = {status: status.value for status in Status}
"""The stack's status words (a dict lookup is cheaper than ``Status.value``)."""


class SensorFault(ValueError):
    """A measurement the controller cannot use (a non-finite value); the message names the channel."""


@dataclass(frozen=True)
class ControllerState:
    """What the controller computed in its last tick (for logs and plots).

    Attributes:
        cog_measured: COG (G_x, G_z) from the measured angles [m].
        cog_command: COG command [m].
        tau_reac: RTOB estimates τ̂reac per arm joint [N·m].
        qdd_ref: acceleration references (θ̈0..θ̈3) from the stack [rad/s²] (θ̈0 is not realised).
        wheel_acc_ref: wheel acceleration reference [rad/s²].
        x_cmd: drive position command [m].
        x_wheel: measured wheel position R·θw [m].
        stack_status: the stack's status word.
    """

    cog_measured: np.ndarray
    cog_command: np.ndarray
    tau_reac: np.ndarray
    qdd_ref: np.ndarray
    wheel_acc_ref: float
    x_cmd: float
    x_wheel: float
    stack_status: str


class WholeBodyController:
    """Balancing, COG tracking and RRC vibration suppression of the two-wheel mobile manipulator.

    Args:
        robot: the nominal model (the controller never sees the plant's true parameters).
        gains: gains; :func:`wbc_twmm.gains.designed` for ``robot`` by default.
        rrc: feed the reaction torques back (eq 37); ``False`` zeroes K_r (the paper's baseline).
        method: ``"paper"`` (eq 31), ``"nullspace"`` (eq 29) or ``"qp"``.
        drive: the forward drive profile; ``None`` to stand still.
        cog_command: constant COG command (G_x, G_z) [m]; the nominal pose's COG by default.
        arm_posture: null-space posture command (θ1, θ2, θ3) [rad]; the nominal arm pose by default.
        wheel_inertia: nominal inertia of the wheel's acceleration loop [kg·m²];
            :func:`wbc_twmm.balance.wheel_motor_inertia` at the nominal pose by default.

    Raises:
        ValueError: an unknown method or bad gains.
    """

    def __init__(
        self,
        robot: TwmmRobot,
        gains: Gains | None = None,
        *,
        rrc: bool = True,
        method: str = "paper",
        drive: DriveProfile | None = None,
        cog_command: np.ndarray | None = None,
        arm_posture: np.ndarray | None = None,
        wheel_inertia: float | None = None,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        p = robot.params
        gains = designed(robot) if gains is None else gains
        self.gains = gains if rrc else gains.without_rrc()
        self.robot, self.rrc, self.method, self.drive = robot, rrc, method, drive
        g, ts = self.gains, self.gains.period
        nominal = np.array([0.0, *p.nominal_arm_pose])
        self.arm_posture = nominal[1:] if arm_posture is None else np.asarray(arm_posture, dtype=float)
        self.cog_command = robot.cog(nominal) if cog_command is None else np.asarray(cog_command, dtype=float)
        self._arm_inertia = np.array([a.rotor_inertia for a in p.arm])
        self._arm_kt = np.array([a.torque_constant for a in p.arm])
        self._stiffness = np.array([a.stiffness for a in p.arm])
        self._arm_limit = np.array([a.current_limit for a in p.arm])
        self._wheel_inertia = wheel_motor_inertia(robot, nominal) if wheel_inertia is None else wheel_inertia
        self._wheel_kt = p.wheel_motor.torque_constant
        self._wheel_limit = p.wheel_motor.current_limit
        self._radius = robot.rolling_radius  # odometry x = r·θw at the loaded rolling radius (model.py)
        self._arm_rate = PseudoDifferentiator(g.differentiator_cutoff, ts, size=3)
        self._wheel_rate = PseudoDifferentiator(g.differentiator_cutoff, ts, size=1)  # the motor's own encoder
        self._arm_dob = DisturbanceObserver.for_arm(p, g.dob_cutoff, ts)
        self._rtob = ReactionTorqueObserver.for_arm(p, g.rtob_cutoff, ts)
        self._wheel_dob = DisturbanceObserver(self._wheel_inertia, self._wheel_kt, g.dob_cutoff, ts)
        self._attitude = (
            BodyAngleEstimator(g.body_angle_crossover, ts, gravity=p.gravity) if g.body_angle_crossover > 0.0 else None
        )
        self._lean = cog_lean_per_acceleration(robot, nominal)
        self._wheel = WheelStabiliser(
            g, self._radius, interaction_coefficients(robot, nominal), self._lean / self.cog_command[1]
        )
        model = robot.model
        self._config = Configuration(model)
        self._cog_task = CoMTask(model, subtree="body", relative_to="body", axes="xz", kp=g.khp, kd=g.khv)
        self._cog_task.set_target(self.cog_command)
        self._rrc_task = ResonanceRatioTask(model, ARM_JOINTS, kpn=g.kpn, kvn=g.kvn, kr=g.kr, zero_joints=("body",))
        self._rrc_task.set_target(self.arm_posture)
        self._limits = JointLimits(qdd_max=np.full(4, np.inf)) if method == "qp" else None
        self._reach = self._arm_kt * self._arm_limit / self._arm_inertia  # largest |q̈| the current allows
        self._bounds = (np.full(4, -np.inf), np.full(4, np.inf))
        self._stack = TaskStack(
            model,
            [self._cog_task, self._rrc_task],
            method="qp-paper" if method == "qp" else method,  # the controller's QP is eq 31 under the bounds
            joints=BODY_ARM_JOINTS,
            weights=np.array(g.weights),
            limits=self._limits,
            eps_abs=QP_TOLERANCE,
            max_iter=QP_MAX_ITER,
        )
        self._q = pin.neutral(model)
        self._v = np.zeros(model.nv)
        self._q_cols, self._v_cols = as_slice(robot.q_body_arm), as_slice(robot.v_body_arm)
        self._q_arm, self._v_arm = as_slice(robot.q_body_arm[1:]), as_slice(robot.v_arm)
        self._model, self._nle_data = model, model.createData()
        # Per-tick constants as Python floats: the tick's arithmetic on 1-4 numbers runs faster on floats.
        self._arm_floats = tuple((a.rotor_inertia, a.torque_constant, a.current_limit) for a in p.arm)
        self._stiffness_floats = self._stiffness.tolist()
        self._cog_x, self._cog_z = self.cog_command.tolist()
        self._cog_target = self.cog_command
        self._cog_drive_terms: tuple[float, float] | None = None  # (ẍ, x⃛) of the COG task's target
        self._demands_acceleration = g.kpa != 0.0 or g.kia != 0.0
        self._tau_int_calibration = [0.0, 0.0, 0.0]  # static τint error found at the first tick (see _start)
        self._started = False
        self.last: ControllerState | None = None

    # -- one tick --------------------------------------------------------------------------------------------
    def update(self, m: Measurement) -> Command:
        """One control tick: the motor currents for the next period.

        Raises:
            SensorFault: a non-finite sensor value (the robot should be stopped; see ``docs/controller.md``).
        """
        angles, currents = _sensor_floats(m)
        drive = _STANDING if self.drive is None else self.drive.sample(m.t)
        theta0, rate0 = m.body_angle, m.body_rate
        if self._attitude is not None:
            theta0, rate0 = self._estimate_body_angle(theta0, rate0, drive[2])
        motor_rate = self._arm_rate.update_floats(angles)
        wheel_motor_rate = self._wheel_rate.update_floats([m.wheel_angle])[0]
        wheel_rate = wheel_motor_rate + rate0
        wheel_angle = m.wheel_angle + theta0
        if self._demands_acceleration:
            drive = self._wheel.demand(wheel_angle, wheel_rate, drive)
        cog_target = self._set_cog_target(drive)
        tau_int = self._link_state(theta0, rate0, angles, motor_rate)
        self._config.update(self._q, self._v)
        if not self._started:
            self._start(m, tau_int)
        tau_dis = self._arm_dob.update_floats(currents, motor_rate)
        tau_reac = np.array(self._rtob.update_floats(currents, motor_rate, tau_int))
        self._rrc_task.set_reaction_torque(tau_reac)
        if self._limits is not None:
            self._set_current_bounds(tau_dis)
        solution = self._stack.solve(self._config)
        qdd = solution.qdd_joints
        arm_acc = qdd.tolist()[1:]
        wheel_acc = self._wheel.update(theta0, rate0, wheel_angle, wheel_rate, drive, arm_acc)
        wheel_dis = self._wheel_dob.update_floats([m.wheel_current], [wheel_motor_rate])[0]
        arm_current = [
            min(max((inertia * acc + dis) / kt, -limit), limit)
            for (inertia, kt, limit), acc, dis in zip(self._arm_floats, arm_acc, tau_dis, strict=True)
        ]
        wheel_current = (self._wheel_inertia * wheel_acc + wheel_dis) / self._wheel_kt
        wheel_current = min(max(wheel_current, -self._wheel_limit), self._wheel_limit)
        self.last = ControllerState(
            cog_measured=self._cog_task.position,  # a new array every tick (as are the others): a snapshot
            cog_command=cog_target,
            tau_reac=tau_reac,
            qdd_ref=qdd,
            wheel_acc_ref=wheel_acc,
            x_cmd=drive[0],
            x_wheel=self._radius * wheel_angle,
            stack_status=_STATUS_TEXT[solution.status],
        )
        return Command(np.array(arm_current), wheel_current)

    def _estimate_body_angle(self, inclination: float, gyro_rate: float, acceleration: float) -> tuple[float, float]:
        """(θ0, θ̇0) from :class:`~wbc_twmm.observers.BodyAngleEstimator`, started at the first tick at rest."""
        if not self._started:
            self._attitude.reset(inclination, gyro_rate)
            return inclination, gyro_rate
        felt = acceleration if self.gains.inclinometer_apparent_vertical else 0.0
        return self._attitude.update(inclination, gyro_rate, felt)

    def _set_cog_target(self, drive: tuple[float, float, float, float]) -> np.ndarray:
        """The COG command of this tick, led by the drive's acceleration (x_cmd, ẋ_cmd of eq 33) [m, m/s].

        ``drive`` is the profile's command or, with ``Gains.kpa``/``kia``, its demand
        (:meth:`~wbc_twmm.balance.WheelStabiliser.demand`). The task's target is replaced only when the
        acceleration or jerk changed (standing or cruising without the demand's feedback).
        The returned array is never modified afterwards (a snapshot for :class:`ControllerState`).
        """
        terms = (drive[2], drive[3])
        if terms != self._cog_drive_terms:
            lean = self._lean
            self._cog_target = np.array((self._cog_x + lean * terms[0], self._cog_z))
            self._cog_task.set_target(self._cog_target, np.array((lean * terms[1], 0.0)))
            self._cog_drive_terms = terms
        return self._cog_target

    def _link_state(self, theta0: float, rate0: float, angles: list[float], motor_rate: list[float]) -> list[float]:
        """Fill q, v of the stack's state from the sensors; returns τint [N·m] at the measured (motor) angles.

        τint is the rigid nominal model's gravity + Coriolis/centrifugal torque (the RTOB's known torque, eq 24).
        The links sag behind the motors by the spring's static load: their angles are estimated as θm − τint/K
        with the nominal stiffness (the paper uses the motor angles as they are, which puts the COG off by ~1 mm).
        """
        q, v = self._q, self._v
        q[self._q_cols] = (theta0, *angles)
        v[self._v_cols] = (rate0, *motor_rate)
        nle = pin.nonLinearEffects(self._model, self._nle_data, q, v)[self._v_arm].tolist()
        tau_int = [t + c for t, c in zip(nle, self._tau_int_calibration, strict=True)]
        q[self._q_arm] = [a - t / k for a, t, k in zip(angles, tau_int, self._stiffness_floats, strict=True)]
        return tau_int

    def _start(self, m: Measurement, tau_int: list[float]) -> None:
        """First tick: calibrate τint's static error and start the observers at rest with the measured currents.

        The robot is switched on at rest, so the motors' holding torques Ktn·I are the links' true static load
        there, and the true reaction torque (eq 24) is zero. Their difference from the nominal model's τint (a
        mass or length error, or the deflection estimate's) is kept as a constant correction of τint from now on:
        the RTOB reads zero at rest, and the links' deflection estimate carries the true static load.
        """
        held = self._arm_kt * m.arm_currents
        self._tau_int_calibration = (held - tau_int).tolist()
        self._arm_dob.reset(0.0, held)
        self._rtob.reset(0.0, 0.0)
        self._wheel_dob.reset(0.0, self._wheel_kt * m.wheel_current)
        self.reset_wheel_command(m)

    def reset_wheel_command(self, m: Measurement) -> None:
        """Restart the wheel's integrated command (eq 43) at the measured wheel angle, at rest."""
        self._wheel.reset(m.wheel_angle + m.body_angle, 0.0)
        self._started = True

    def _set_current_bounds(self, tau_dis: list[float]) -> None:
        """Acceleration bounds that keep the arm currents within their limits: |Mn·q̈ + τ̂dis| ≤ Ktn·I_max."""
        lo, hi = self._bounds
        shift = tau_dis / self._arm_inertia
        np.subtract(-self._reach, shift, out=lo[1:])
        np.subtract(self._reach, shift, out=hi[1:])
        self._stack.set_acceleration_bounds(lo, hi)

    # -- state, for the closed-loop certificate ----------------------------------------------------------------
    def state_vector(self) -> np.ndarray:
        """Every dynamic state of the controller as one vector (observers and the wheel's integrated command)."""
        return np.concatenate([*(o.state_vector() for o in self._observers()), self._wheel.state_vector()])

    def load_state_vector(self, state: np.ndarray) -> None:
        """Restore a :meth:`state_vector`."""
        start = 0
        for observer in self._observers():
            size = observer.state_vector().size
            observer.load_state_vector(state[start : start + size])
            start += size
        self._wheel.load_state_vector(state[start:])

    def _observers(self) -> tuple:
        observers = (self._arm_rate, self._wheel_rate, self._arm_dob, self._rtob, self._wheel_dob)
        return observers if self._attitude is None else (*observers, self._attitude)


def _sensor_floats(m: Measurement) -> tuple[list[float], list[float]]:
    """(motor angles [rad], arm currents [A]) as Python floats, after checking that every sensor value is finite.

    Raises:
        SensorFault: naming the first channel that is not finite (or not 3 numbers).
    """
    motors, currents = m.motor_angles, m.arm_currents
    if type(motors) is np.ndarray and type(currents) is np.ndarray and motors.shape == currents.shape == (3,):
        angles, amps = motors.tolist(), currents.tolist()
        # One test for the common case (inf − inf and NaN give NaN); the loops below name the faulty channel.
        if math.isfinite(m.t + m.wheel_angle + m.body_angle + m.body_rate + m.wheel_current + sum(angles) + sum(amps)):
            return angles, amps
    for name in ("t", "wheel_angle", "body_angle", "body_rate", "wheel_current"):
        if not math.isfinite(getattr(m, name)):
            raise SensorFault(f"sensor value {name} is not finite: {getattr(m, name)!r}")
    for name in ("motor_angles", "arm_currents"):
        values = np.asarray(getattr(m, name), dtype=float)
        if values.shape != (3,) or not np.all(np.isfinite(values)):
            raise SensorFault(f"sensor values {name} must be 3 finite numbers, got {values!r}")
    return np.asarray(motors, dtype=float).tolist(), np.asarray(currents, dtype=float).tolist()
