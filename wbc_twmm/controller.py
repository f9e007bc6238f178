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

The tick runs as three compiled kernels around Pinocchio's three calls (``pin.nonLinearEffects``,
``pin.jacobianSubtreeCenterOfMass``, ``pin.getJointJacobian``, on Data objects kept for the controller's life):
:mod:`wbc_twmm._controller_kernels`. It does not go through ``TaskStack.solve`` (its task objects, checks and
status cost more than the arithmetic), but it calls the very kernels the tasks and the stack call: the COG task's
eq 33 (``tasks._kernels.com_task_update``, which :class:`~wbc_twmm.tasks.CoMTask` calls), the RRC reference eq 37
(``rrc_law``, which :class:`~wbc_twmm.tasks.ResonanceRatioTask` calls), the stack's eq 30/31/29 solve
(``prioritised_solve``, which ``TaskStack._solve_fast`` calls), and the observers' and the wheel stabiliser's
kernels on their own state arrays (the controller lends each a view of its buffer). When the primary task needs
the damped inverse or a QP bound is active, that tick is solved by the controller's
:class:`~wbc_twmm.stack.TaskStack` on the same tasks. A stale-sensor watchdog (:mod:`wbc_twmm.watchdog`) checks
every measurement first. :attr:`WholeBodyController.last` is built from the buffer only when read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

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
from .plant import Command, Measurement, SensorParams
from .stack import Status, TaskStack
from .tasks import CoMTask, Configuration, JointLimits, ResonanceRatioTask
from .tasks.configuration import subtree_com_drift
from .watchdog import SensorFault, StaleSensorWatchdog, WatchdogSettings

__all__ = ["METHODS", "ControllerState", "SensorFault", "WholeBodyController"]

METHODS = ("paper", "nullspace", "qp")
"""Stack methods the controller offers."""

QP_TOLERANCE = 1e-7
"""proxsuite's absolute KKT tolerance for ``method="qp"`` [rad/s²]: far below the accelerations' noise."""
QP_MAX_ITER = 100
"""Iteration limit per QP and tick. With bounds active, a 1e-10 tolerance made single solves run for seconds."""


_STATUS_TEXT = {status: status.value for status in Status}
"""The stack's status words (a dict lookup is cheaper than ``Status.value``)."""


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


LOG_ROW = (("cog_command", 2), ("cog_measured", 2), ("x_cmd", 1), ("x_wheel", 1), ("tau_reac", 3))
"""The :class:`ControllerState` fields a log row keeps, in the order (and widths) of
:meth:`WholeBodyController.write_log_row`."""


class NotCopyable:
    """A controller is not copied or pickled: its observers and loops keep views of one buffer and compiled kernels.

    To start a second controller where one is, build a new one and :meth:`load_state_vector` the first's
    :meth:`state_vector` (what the certificate does).
    """

    def __reduce__(self) -> tuple:
        raise TypeError(
            f"a {type(self).__name__} cannot be copied or pickled: build a new one and load_state_vector() the "
            "state_vector() of this one"
        )


class WholeBodyController(NotCopyable):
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
        sensors: the sensor model the stale-sensor watchdog's thresholds come from (encoder steps, noise);
            :class:`~wbc_twmm.plant.SensorParams` ``()`` by default.
        watchdog: the watchdog's margins (:class:`~wbc_twmm.watchdog.WatchdogSettings`); set
            ``controller.watchdog.enabled = False`` to switch it off.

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
        sensors: SensorParams | None = None,
        watchdog: WatchdogSettings | None = None,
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
        build_paper_loops(self, robot, nominal, wheel_inertia)
        self._attitude = (
            BodyAngleEstimator(g.body_angle_crossover, ts, gravity=p.gravity) if g.body_angle_crossover > 0.0 else None
        )
        model = robot.model
        self._rrc_task = ResonanceRatioTask(model, ARM_JOINTS, kpn=g.kpn, kvn=g.kvn, kr=g.kr, zero_joints=("body",))
        self._rrc_task.set_target(self.arm_posture)
        self._limits = JointLimits(qdd_max=np.full(4, np.inf)) if method == "qp" else None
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
        self.watchdog = StaleSensorWatchdog(
            robot, self._wheel_inertia, sensors, ts, g.differentiator_cutoff, g.dob_cutoff, watchdog
        )
        self._q = pin.neutral(model)
        self._v = np.zeros(model.nv)
        self._model, self._nle_data, self._jac_data = model, model.createData(), model.createData()
        self._body = model.getJointId("body")
        self._com, self._origin = self._jac_data.com[self._body], self._jac_data.oMi[self._body].translation  # views
        self._no_drift = np.zeros(2)
        task = self._cog_task
        if not (task.root_id == task.origin_id == self._body and task.dim == 2):
            raise ValueError("the COG task must be the body subtree's COM relative to the body, on two axes")
        self._drift_data, self._zero_acceleration, self._cog_rows = model.createData(), np.zeros(model.nv), task._rows
        self._cog_drift_reader = subtree_com_drift(model, self._drift_data, self._body, self._body)
        self._buffer, self._indices = self._build_buffer(robot, model)
        self._ticks = 0
        self._status = Status.SOLVED.value
        self._last: tuple[int, ControllerState | None] = (0, None)
        k = self._k
        self._state_slices = (  # ControllerState's fields in the buffer
            *(k.block(name) for name in ("COG_POS", "COG_X_CMD")),
            slice(k.TAU_REAC, k.TAU_REAC + 3),
            k.block("QDD"),
            np.array([k.WHEEL_ACC, k.X_CMD, k.X_WHEEL]),
        )
        at = np.arange(k.SIZE)
        cog, command, tau, _, scalars = self._state_slices
        self._log_index = np.concatenate([at[command], at[cog], scalars[1:], at[tau]])  # LOG_ROW's order

    def _build_buffer(self, robot: TwmmRobot, model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
        """The fused tick's parameter/state/work buffer and index array (layout: :mod:`._controller_kernels`)."""
        from . import _controller_kernels as k

        self._k = k
        B = np.zeros(k.SIZE)

        def put(name: str, value) -> None:
            B[k.block(name)] = value

        g = self.gains
        put("ARM_ALPHA", self._arm_rate._alpha)
        put("ARM_BETA", self._arm_rate._beta)
        put("WHEEL_ALPHA", self._wheel_rate._alpha)
        put("WHEEL_BETA", self._wheel_rate._beta)
        for prefix, dob in (("DOB", self._arm_dob), ("RTOB", self._rtob), ("WDOB", self._wheel_dob)):
            for name, value in zip(("DECAY", "GAIN", "KT", "MR"), dob._constants, strict=True):
                put(f"{prefix}_{name}", value)
        put("RTOB_VISCOUS", self._rtob.viscous_friction)
        if self._attitude is not None:
            put("ATT", (self._attitude.period, *self._attitude._gains, self._attitude.gravity))
        put("WHEEL", self._wheel._params)
        put("INTERACTION", self._wheel.interaction)
        if self.drive is not None:
            put("DRIVE", (self.drive.distance, self.drive.duration, self.drive.start))
        put("COG", (*self.cog_command, self._lean))
        put("COG_KP", self._cog_task.kp)
        put("COG_KD", self._cog_task.kd)
        rrc = self._rrc_task
        put("RRC_KP", rrc.kp)
        put("RRC_KD", rrc.kd)
        put("RRC_KR", rrc.kr)
        put("RRC_QCMD", rrc._target[0])
        put("RRC_VCMD", rrc._target[1])
        put("W_INV", 1.0 / np.array(g.weights))
        put("THRESHOLD", self._stack.threshold)
        put("MAX_STEP", self._stack.max_step)
        put("STIFFNESS", self._stiffness)
        put("ARM_INERTIA", self._arm_inertia)
        put("ARM_KT", self._arm_kt)
        put("ARM_LIMIT", self._arm_limit)
        put("REACH", self._arm_kt * self._arm_limit / self._arm_inertia)  # the largest |q̈| the current allows
        put("WHEEL_INERTIA", self._wheel_inertia)
        put("WHEEL_KT", self._wheel_kt)
        put("WHEEL_LIMIT", self._wheel_limit)
        put("ODOMETRY_RADIUS", self._radius)
        put("HAS_DRIVE", self.drive is not None)
        put("HAS_ATTITUDE", self._attitude is not None)
        put("APPARENT_VERTICAL", g.inclinometer_apparent_vertical)
        put("DEMAND", g.kpa != 0.0 or g.kia != 0.0)
        put("METHOD", {"paper": k.METHOD_PAPER, "nullspace": k.METHOD_NULLSPACE, "qp": k.METHOD_QP}[self.method])
        for name, observer in self._owned_states():
            observer._adopt(B[k.block(name)])
        ix = np.zeros(k.I_SIZE, dtype=np.int64)
        ix[k.I_Q_COLS : k.I_Q_COLS + 4] = robot.q_body_arm
        ix[k.I_V_COLS : k.I_V_COLS + 4] = robot.v_body_arm
        ix[k.I_Q_ARM : k.I_Q_ARM + 3] = robot.q_body_arm[1:]
        ix[k.I_V_ARM : k.I_V_ARM + 3] = robot.v_arm
        ix[k.I_RRC_Q : k.I_RRC_Q + 4] = np.arange(model.nq)[rrc._index_q]
        ix[k.I_RRC_V : k.I_RRC_V + 4] = np.arange(model.nv)[rrc._index_v]
        ix[k.I_TO_STACK : k.I_TO_STACK + 4] = self._stack.levels[1].to_stack_order
        ix[k.I_COG_ROWS : k.I_COG_ROWS + 2] = self._cog_task._row_index
        if not np.array_equal(self._stack.joints.idx_v, robot.v_body_arm):
            raise ValueError("the stack's joints must be (body, arm1, arm2, arm3)")  # BODY_ARM_JOINTS, by design
        return B, ix

    def _owned_states(self) -> list[tuple[str, object]]:
        """(buffer block, object) of every state array the fused tick advances."""
        owned = [
            ("S_ARM_PD", self._arm_rate),
            ("S_WHEEL_PD", self._wheel_rate),
            ("S_DOB", self._arm_dob),
            ("S_RTOB", self._rtob),
            ("S_WDOB", self._wheel_dob),
            ("S_WHEEL", self._wheel),
        ]
        return owned if self._attitude is None else [*owned, ("S_ATT", self._attitude)]

    # -- one tick --------------------------------------------------------------------------------------------
    def update(self, m: Measurement) -> Command:
        """One control tick: the motor currents for the next period.

        Raises:
            SensorFault: a non-finite or stale sensor value, naming the channel (the robot should be stopped; see
                ``docs/controller.md``).
        """
        k, B, ix, q, v = self._k, self._buffer, self._indices, self._q, self._v
        motors, currents = m.motor_angles, m.arm_currents
        if not (
            type(motors) is np.ndarray
            and type(currents) is np.ndarray
            and motors.shape == currents.shape == (3,)
            and motors.dtype == currents.dtype == np.float64
        ):
            motors, currents = _sensor_arrays(m)
        dog = self.watchdog
        code = k.front(
            float(m.t), motors, float(m.wheel_angle), float(m.body_angle), float(m.body_rate), currents,
            float(m.wheel_current), B, ix, q, v, dog.state, dog.limits,
        )  # fmt: skip
        if code:
            _sensor_arrays(m)  # raises, naming the channel, for a non-finite value
            raise dog.fault(code, m)
        model = self._model
        nle = pin.nonLinearEffects(model, self._nle_data, q, v)
        if B[k.S_STARTED] == 0.0:
            self._start(m, nle)
        k.links(nle, B, ix, q)  # after the start-up: this tick's τint and link estimate are calibrated too
        data = self._jac_data
        jac = pin.jacobianSubtreeCenterOfMass(model, data, q, self._body)
        origin_jac = pin.getJointJacobian(model, data, self._body, pin.LOCAL_WORLD_ALIGNED)
        if self._limits is not None:
            B[k.QP_SHORTCUT] = self._stack._qp_shortcut  # the stack's own option: solve every tick when it is off
        drift = self._no_drift
        if self.method == "nullspace":  # eq 28's J̇·v (the paper's eq 31 leaves it out)
            drift = self._cog_drift(q, v)
        outcome = k.back(self._com, self._origin, jac, origin_jac, drift, B, ix, q, v)
        if outcome == k.FAST:
            self._status = "solved"
        else:
            self._solve_with_stack()
        self._ticks += 1
        out = B[k.OUT : k.OUT + 4]
        return Command(out[:3].copy(), float(out[3]))

    def _cog_drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """J̇·v of the COG task (eq 28) on its axes [m/s²], from one ``pin.centerOfMass`` pass at q̈ = 0.

        The body subtree's COM acceleration less the body origin's, read by the same :func:`subtree_com_drift` as
        :meth:`CoMTask.drift_at` through a :class:`Configuration`, here without that object's state update and
        checks (q, v come from the tick).
        """
        pin.centerOfMass(self._model, self._drift_data, q, v, self._zero_acceleration, True)
        return self._cog_drift_reader()[self._cog_rows]

    def _solve_with_stack(self) -> None:
        """Solve this tick's stack on the general path (damping or an active bound), then the wheel and currents."""
        k, B = self._k, self._buffer
        self._config.update(self._q, self._v)
        self._cog_task.set_target(B[k.block("COG_X_CMD")].copy(), B[k.block("COG_V_CMD")].copy())
        self._rrc_task.set_reaction_torque(B[k.TAU_REAC : k.TAU_REAC + 3])
        if self._limits is not None:
            self._stack.set_acceleration_bounds(B[k.block("LO")], B[k.block("HI")])
        solution = self._stack.solve(self._config)
        B[k.block("QDD")] = solution.qdd_joints
        B[k.block("COG_POS")] = self._cog_task.position
        self._status = _STATUS_TEXT[solution.status]
        k.tail(B)

    @property
    def last(self) -> ControllerState | None:
        """What the last tick computed (``None`` before the first); built when read, a snapshot."""
        tick, state = self._last
        if tick != self._ticks:
            B = self._buffer
            cog, command, tau, qdd, scalars = self._state_slices
            wheel_acc, x_cmd, x_wheel = B[scalars].tolist()
            state = ControllerState(
                B[cog].copy(), B[command].copy(), B[tau].copy(), B[qdd].copy(), wheel_acc, x_cmd, x_wheel, self._status
            )
            self._last = (self._ticks, state)
        return state

    def write_log_row(self, row: np.ndarray) -> None:
        """Write the last tick's :data:`LOG_ROW` fields into ``row`` (9 floats), straight from the tick's buffer.

        The values are :attr:`last`'s, without building a :class:`ControllerState` (the closed loop's log).
        """
        np.take(self._buffer, self._log_index, out=row)

    def _start(self, m: Measurement, nle: np.ndarray) -> None:
        """First tick: calibrate τint's static error and start the observers at rest with the measured currents.

        The robot is switched on at rest, so the motors' holding torques Ktn·I are the links' true static load
        there, and the true reaction torque (eq 24) is zero. Their difference from the nominal model's τint (a
        mass or length error, or the deflection estimate's) is kept as a constant correction of τint from now on:
        the RTOB reads zero at rest, and the links' deflection estimate carries the true static load.
        """
        k, B = self._k, self._buffer
        held = self._arm_kt * np.asarray(m.arm_currents, dtype=float)
        B[k.block("S_CALIBRATION")] = held - nle[self.robot.v_arm]  # nle: the rigid model's torques, all joints
        self._arm_dob.reset(0.0, held)
        self._rtob.reset(0.0, 0.0)
        B[k.S_RTOB_PRIMED] = 0.0
        self._wheel_dob.reset(0.0, self._wheel_kt * float(m.wheel_current))
        self._arm_rate._primed = self._wheel_rate._primed = True  # the first tick primed them
        self.reset_wheel_command(m)

    def reset_wheel_command(self, m: Measurement) -> None:
        """Restart the wheel's integrated command (eq 43) at the measured wheel angle, at rest."""
        self._wheel.reset(m.wheel_angle + m.body_angle, 0.0)
        self._buffer[self._k.S_STARTED] = 1.0

    # -- state, for the closed-loop certificate ----------------------------------------------------------------
    def state_vector(self) -> np.ndarray:
        """Every dynamic state of the controller as one vector (observers and the wheel's integrated command)."""
        return np.concatenate([*(o.state_vector() for o in self._observers()), self._wheel.state_vector()])

    def load_state_vector(self, state: np.ndarray) -> None:
        """Restore a :meth:`state_vector`; the watchdog forgets its history (a reload is no sensor's fault)."""
        start = 0
        for observer in self._observers():
            size = observer.state_vector().size
            observer.load_state_vector(state[start : start + size])
            start += size
        self._wheel.load_state_vector(state[start:])
        self.watchdog.disarm()

    def _observers(self) -> tuple:
        observers = (self._arm_rate, self._wheel_rate, self._arm_dob, self._rtob, self._wheel_dob)
        return observers if self._attitude is None else (*observers, self._attitude)


def _sensor_arrays(m: Measurement) -> tuple[np.ndarray, np.ndarray]:
    """(motor angles [rad], arm currents [A]) as float arrays, after checking that every sensor value is finite.

    Raises:
        SensorFault: naming the first channel that is not finite (or not 3 numbers).
    """
    for name in ("t", "wheel_angle", "body_angle", "body_rate", "wheel_current"):
        value = getattr(m, name)
        try:
            finite = math.isfinite(value)
        except TypeError:
            finite = False
        if not finite:
            raise SensorFault(f"sensor value {name} is not finite: {value!r}")
    return _sensor_vector(m, "motor_angles", 3), _sensor_vector(m, "arm_currents", 3)


def _sensor_vector(m: Measurement, name: str, size: int) -> np.ndarray:
    """The channel ``name`` of ``m`` as a contiguous float array of ``size`` finite values.

    Raises:
        SensorFault: naming the channel, if it is not ``size`` finite numbers.
    """
    try:
        values = np.asarray(getattr(m, name), dtype=float)
    except (TypeError, ValueError):
        values = np.full(1, np.nan)
    if values.shape != (size,) or not np.isfinite(values).all():
        raise SensorFault(f"sensor values {name} must be {size} finite numbers, got {values!r}")
    return np.ascontiguousarray(values)


def _sensor_floats(m: Measurement) -> tuple[list[float], list[float]]:
    """:func:`_sensor_arrays` as lists of Python floats (for controllers that tick on floats)."""
    motors, currents = _sensor_arrays(m)
    return motors.tolist(), currents.tolist()


def build_paper_loops(controller: Any, robot: TwmmRobot, nominal: np.ndarray, wheel_inertia: float | None) -> None:
    """Give ``controller`` the paper's loops on the nominal model, the part every controller here shares.

    Sets the motors' nominal constants (rotor inertias, torque constants, stiffnesses, current limits of the arm;
    the wheel motor's inertia, torque constant and limit; the loaded rolling radius), the pseudo-differentiators of
    the arm and wheel encoders, the DOBs (eq 13) and RTOBs (eq 15-16), the wheel stabiliser (eq 38-40) and the COG
    task (eq 32) with its target ``controller.cog_command``.

    Args:
        controller: the controller being built; its ``gains`` and ``cog_command`` are read.
        robot: the nominal model.
        nominal: the nominal configuration (θ0 = 0, the nominal arm pose) [rad].
        wheel_inertia: the wheel loop's nominal inertia [kg·m²]; :func:`wbc_twmm.balance.wheel_motor_inertia` at
            ``nominal`` if ``None``.
    """
    p, g = robot.params, controller.gains
    ts = g.period
    c = controller
    c._arm_inertia = np.array([a.rotor_inertia for a in p.arm])
    c._arm_kt = np.array([a.torque_constant for a in p.arm])
    c._stiffness = np.array([a.stiffness for a in p.arm])
    c._arm_limit = np.array([a.current_limit for a in p.arm])
    c._wheel_inertia = wheel_motor_inertia(robot, nominal) if wheel_inertia is None else wheel_inertia
    c._wheel_kt = p.wheel_motor.torque_constant
    c._wheel_limit = p.wheel_motor.current_limit
    c._radius = robot.rolling_radius  # odometry x = r·θw at the loaded rolling radius (model.py)
    c._arm_rate = PseudoDifferentiator(g.differentiator_cutoff, ts, size=3)
    c._wheel_rate = PseudoDifferentiator(g.differentiator_cutoff, ts, size=1)  # the motor's own encoder
    c._arm_dob = DisturbanceObserver.for_arm(p, g.dob_cutoff, ts)
    c._rtob = ReactionTorqueObserver.for_arm(p, g.rtob_cutoff, ts)
    c._wheel_dob = DisturbanceObserver(c._wheel_inertia, c._wheel_kt, g.dob_cutoff, ts)
    c._lean = cog_lean_per_acceleration(robot, nominal)
    c._wheel = WheelStabiliser(g, c._radius, interaction_coefficients(robot, nominal), c._lean / c.cog_command[1])
    c._config = Configuration(robot.model)
    c._cog_task = CoMTask(robot.model, subtree="body", relative_to="body", axes="xz", kp=g.khp, kd=g.cog_damping)
    c._cog_task.set_target(c.cog_command)
