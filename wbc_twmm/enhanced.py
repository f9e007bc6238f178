"""A controller beyond the paper (issue #17): the balance loop designed from the whole model, RRC per joint.

:class:`EnhancedController` reads only the sensors (encoders, gyro, inclinometer, currents), like
:class:`~wbc_twmm.controller.WholeBodyController`, and offers the same interface (``update``, ``gains``,
``method``, ``rrc``, ``robot``, ``drive``, ``last``, ``state_vector``/``load_state_vector``,
``reset_wheel_command``), so that :func:`~wbc_twmm.simulation.simulate` and
:func:`~wbc_twmm.certificate.closed_loop_eigenvalues` run it as they run the paper's controller. It is built from
the same public pieces (observers, :class:`~wbc_twmm.tasks.CoMTask`, :class:`~wbc_twmm.tasks.ResonanceRatioTask`,
:class:`~wbc_twmm.stack.TaskStack`, :class:`~wbc_twmm.balance.WheelStabiliser`), and has two structural options
that the paper's controller lacks, and an output-feedback loop, all measured (``docs/enhanced.md``):

- ``cog_joints="arm"``: the COG task (eq 33) solved over the arm joints alone. The paper's stack (eq 31) solves it
  over (θ̈0..θ̈3), but θ̈0's row is never realised (the body is passive) and with W = the mass-matrix diagonal most
  of a COG correction lands on θ0. Here θ0 is a measured coordinate: its rate enters the COG's velocity and its
  acceleration, the gyro's pseudo-derivative, is fed forward, J_a·q̈_a = ẍ_ref − J_0·θ̈0
  (``body_acceleration_feedforward``). ``"body+arm"`` (the default) keeps eq 31's stack.
- ``link_side=True``: the link angles estimated as θm − (τint + τ̂reac)/K, τint + τ̂reac being the RTOB's estimate
  of the whole spring torque (eq 24-25), so that the COG task tracks the link-side COG (issue item 1); their rates
  are the motor rates less the deflection's pseudo-derivative at ``deflection_rate_cutoff``. ``False`` (default):
  the static deflection τint/K only, as the paper's controller.
- ``lqg``: an LQG loop on top (:func:`enhanced_loop`, :mod:`wbc_twmm.lqg`): arm currents from the LQ gain on the
  closed loop of the plant and this controller, on a Kalman filter of the plant fed by the sensors and the
  currents applied. Off by default: on the robot it lowers z by 1-3% and arrives a second later
  (``docs/enhanced.md``).

What makes the design better than the paper's is its gains, :func:`enhanced_gains`: the body damped above 8 rad/s
(``Gains.kvd_hf``, chosen on the closed-loop certificate and the linearised plate-edge cost of
:mod:`wbc_twmm.bound`), K_r per joint from eq 20, the COG's z row damped on its own (``Gains.khv_z``) and no
integrals of the drive error; where the robot balances: the :class:`~wbc_twmm.balance_point.BalancePointObserver`
(the momentum balance about the wheel's contact) gives the COG offset a plant the model misjudges has, which the
integrals used to find by storing the drive's lag (``balance_point``); the load the arm carries: eq 20's K_r set
for the payload at the tool that the motors' holding torques at switch-on show (``identify_payload``,
:mod:`wbc_twmm.payload`); and its COG estimate: the static deflection, and the links' rate, count the inertial load
of the base's measured accelerations (``base_acceleration``, issue item 1 in the form that works here); and the
accelerometer's vertical axis (``vertical_acceleration``): the load of the body's vertical acceleration, which no
other sensor sees as it happens, in that estimate and fed forward to the motors, so that the springs carry it before
the links move (the plate edges' shock through the tyre, where most of the z error was left). The numbers, and why
the structural options are off by default (the arm-only task arrives later, the link-side COG rings more), are in
``docs/enhanced.md``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pinocchio as pin

from .balance import (
    DriveProfile,
)
from .balance_point import DEFAULT_BALANCE_POINT_CUTOFF, BalancePointObserver
from .controller import ControllerState, NotCopyable, _sensor_floats, _sensor_vector, build_paper_loops
from .gains import Gains, designed
from .lqg import PlantLoopDesign, PlantLqgLoop, design_plant_loop
from .model import BODY_ARM_JOINTS, TwmmRobot
from .observers import PseudoDifferentiator
from .params import ARM_JOINTS
from .payload import PayloadEstimate, identify_point_payload, point_mass_inertia
from .plant import Command, Measurement
from .stack import TaskStack
from .tasks import ResonanceRatioTask
from .tasks.joints import as_slice

METHODS = ("nullspace", "paper")
"""How the arm's null space takes the RRC reference: projected (eq 29) or added (eq 31)."""

DEFAULT_BODY_ACCELERATION_CUTOFF = 200.0
"""Cutoff of the gyro's pseudo-derivative θ̈0 [rad/s]."""

_STANDING = (0.0, 0.0, 0.0, 0.0)

BODY_DAMPING_HF = 60.0
"""K_vd,hf [1/s] of :func:`enhanced_gains` (``docs/enhanced.md``)."""

BODY_DAMPING_CORNER = 8.0
"""ω_c [rad/s] above which :data:`BODY_DAMPING_HF` acts: at 4 rad/s (the library's default) it slows the longer
robot's drive loop to −0.16 ± 2.01j s⁻¹; at 8 rad/s every plant's slowest mode is about −0.5 s⁻¹."""

BALANCE_POINT_SPEED = 0.01
"""After the drive, the balance-point observer adapts only once the axle is slower than this [m/s]: a plant the
model misjudges has a momentum error ∝ its accelerations, which would enter the estimate while the robot rolls
back from its overshoot (measured: the longer robot then arrives 4.5 s later; ``docs/enhanced.md``, item 12)."""

BASE_ACCELERATION_CUTOFF = 50.0
"""Cutoff [rad/s] of the pseudo-derivatives that give the spring-torque model the axle's and the body's measured
accelerations (``base_acceleration``; ``docs/enhanced.md``)."""

REACTION_GAIN_CAP = 60.0
"""Largest K_r [1/(kg·m²)] of :func:`enhanced_gains`: eq 20 gives 247 on joint 3, near the RRC loop's instability at
the sampling rate (between 250 and 300 in the certificate). At 100 (session 9's cap, about one point more z
reduction) a tool payload of 0.75 kg that the model does not know runs the robot away (measured before
``identify_payload`` scaled K_r for the payload; at 60 it arrives),
and the certificate stays stable with the joint 2-3 rotor inertias from 0.25 to 4 times the model's, the widest
tried (at 100: from 0.45; ``docs/enhanced.md``, items 9 and 12)."""

COG_Z_DAMPING = 200.0
"""K_hv of the COG task's z row [1/s] in :func:`enhanced_gains` (``Gains.khv_z``; x keeps Table VI's 60): the z
command is constant, so an overdamped z row costs no tracking and resists the motor-side z motion that RRC's added
reference and the plate edges cause (``docs/enhanced.md``: z −1 to −3 points against 60)."""

VERTICAL_FEEDFORWARD_CUTOFF = 100.0
"""Cutoff [rad/s] of the two pseudo-derivatives that turn the vertical acceleration's load deflection into the
motors' feedforward acceleration (``vertical_acceleration``): 50-200 all lower z on the floors measured, 100 the
most (``docs/enhanced.md``, item 11)."""

PAYLOAD_FRAME = "tool"
"""Where :class:`EnhancedController` assumes the payload it identifies at switch-on (``identify_payload``)."""

LOAD_RATE_CUTOFF = 10.0
"""Cutoff [rad/s] of the pseudo-derivative of the inertial-load deflection (``base_acceleration``) that enters the
links' rate estimate: at :data:`BASE_ACCELERATION_CUTOFF` it is the measured jerk and the robot falls."""


LQG_WEIGHTS = (0.0, 1.0)
"""Weights (w_x, w_z) of the filtered COG error in the LQG loop's cost (:func:`enhanced_loop`): z only."""

LQG_EFFORT = 1.0e-3
"""Effort weight of the LQG loop's added arm currents, R = effort·diag(1/I_max²) (:func:`enhanced_loop`): with a
filter on the sliding plant alone the least of those tried that the certificate calls stable on all three plants
(``docs/enhanced.md``)."""

LQG_FORCE_NOISE = 1.0e-2
"""Velocity noise [rad/s per tick] the LQG loop's filter assumes besides the edges (:func:`enhanced_loop`)."""


@lru_cache(maxsize=8)
def enhanced_loop(robot: TwmmRobot, gains: Gains | None = None, rrc: bool = True) -> PlantLoopDesign:
    """The LQG loop on the arm currents (:func:`wbc_twmm.lqg.design_plant_loop`), cached per robot and gains.

    The gain designed on the closed loop of the nominal plant (sliding regime) with :class:`EnhancedController`
    without it, weights :data:`LQG_WEIGHTS`, effort :data:`LQG_EFFORT`; the filter on the plant alone with
    :data:`LQG_FORCE_NOISE`.
    """
    return design_plant_loop(
        lambda _: EnhancedController(robot, gains, rrc=rrc, lqg=False),
        robot,
        LQG_WEIGHTS,
        LQG_EFFORT,
        (0, 1, 2),
        LQG_FORCE_NOISE,
    )


def _link_inertia(robot: TwmmRobot) -> np.ndarray:
    """M_a of eq 20 per arm joint: the link-side inertia M_kk at the nominal pose [kg·m²]."""
    return robot.mass_matrix_diagonal(np.array([0.0, *robot.params.nominal_arm_pose]))[1:]


def enhanced_gains(robot: TwmmRobot) -> Gains:
    """The gains of the enhanced design: :func:`~wbc_twmm.gains.designed` with four changes.

    - Body damping above ω_c = :data:`BODY_DAMPING_CORNER`, K_vd + K_vd,hf·s/(s + ω_c) with K_vd,hf =
      :data:`BODY_DAMPING_HF` (eq 40's damping where plate edges shake the body; the slow drive loop keeps its
      design).
    - RRC per joint by eq 20, K_r,k = 4/M_a,k with M_a,k the link-side inertia M_kk at the nominal pose (15.8, 37.8
      and 247 → capped at :data:`REACTION_GAIN_CAP`), instead of Table VI's 10.4 on every joint.
    - The COG task's z row damped at K_hv,z = :data:`COG_Z_DAMPING` (``Gains.khv_z``).
    - No integrals of the drive error (K_ix = K_ia = 0; the paper controller's 4.7 and 0.16): each plate climb
      leaves the robot behind its command, an integral stores that lag and releases it as an overshoot at the end
      of the drive; the static offset they corrected is the balance-point observer's (``balance_point``).
    """
    kr = tuple(float(min(4.0 / m, REACTION_GAIN_CAP)) for m in _link_inertia(robot))
    return replace(
        designed(robot),
        kvd_hf=BODY_DAMPING_HF,
        kvd_hf_corner=BODY_DAMPING_CORNER,
        kr=kr,
        kix=0.0,
        kia=0.0,
        khv_z=COG_Z_DAMPING,
    )


class EnhancedController(NotCopyable):
    """Balancing, COG tracking and RRC from the sensors, with the structural options of the module docstring.

    Args:
        robot: the nominal model.
        gains: gains (:func:`enhanced_gains` by default).
        rrc: feed the reaction torques back (eq 37); ``False`` zeroes K_r.
        method: how the RRC reference enters: ``"paper"`` (eq 31, added; default) or ``"nullspace"`` (eq 29,
            projected).
        drive: the drive profile; ``None`` to stand still.
        link_side: the COG from the link-side angle estimate (module docstring).
        base_acceleration: the static deflection τ/K of the COG estimate counts the inertial load of the axle's
            horizontal acceleration R·θ̈w and the body's θ̈0, measured (the wheel encoder and the gyro,
            pseudo-differentiated at :data:`BASE_ACCELERATION_CUTOFF`; rolling without slip), and the links' rate
            its pseudo-derivative at :data:`LOAD_RATE_CUTOFF`; ``False``: gravity and velocity terms only (eq 24's
            τint, as the paper's controller).
        vertical_acceleration: read the accelerometer (``Measurement.body_acceleration``) for the axle's vertical
            acceleration z̈ (the reading turned to the world's axes with the inclinometer's angle, less g and the
            body's rotation at ``accelerometer_height``), which no other sensor sees: its inertial load M(q)[arm, z]·z̈
            enters the deflection of the COG estimate (with ``base_acceleration``), and each motor is driven ahead of
            its link by that load's deflection, its second derivative (pseudo-differentiated twice at
            :data:`VERTICAL_FEEDFORWARD_CUTOFF`) added to the arm's acceleration reference. The disturbance the
            plate edges put into the arm through the tyre is then fed forward as it happens rather than fed back once
            the springs have deflected (``docs/enhanced.md``, item 11). ``False``: the sensors of session 9's design.
        accelerometer_height: the accelerometer's height above the axle on the body [m] (``SensorParams``).
        body_acceleration_feedforward: with ``cog_joints="arm"``, feed J_0·θ̈0 forward in the COG task.
        body_acceleration_cutoff: cutoff of the gyro's pseudo-derivative [rad/s].
        deflection_rate_cutoff: cutoff of the deflection's pseudo-derivative with ``link_side`` [rad/s].
        balance_point: the :class:`~wbc_twmm.balance_point.BalancePointObserver` (the model's COG offset from the
            momentum balance at the wheel's contact) shifts the COG task's target by the offset, so that the true
            COG is held where the command puts it, and eq 40's body-angle command by the body angle that shift
            needs at the nominal pose, so that the wheel law is at rest there too: the static offset of a plant the
            model misjudges (a payload, other masses or lengths) is corrected without an integral of the drive
            error. It adapts while the robot stands before its drive and once it has come to rest after it (axle
            slower than :data:`BALANCE_POINT_SPEED`); while the robot drives, the estimate is not fed by the state
            but settles on the one reached before the drive (the last stage converging on the held second), and
            between the drive's end and rest it holds (``docs/enhanced.md``, item 12). ``False``: no such
            correction (then give the gains drive integrals, K_ix and K_ia, for it).
        balance_point_cutoff: g [rad/s] of the observer's three low-pass stages.
        cog_joints: ``"body+arm"`` (eq 31's stack over θ0..θ3) or ``"arm"``.
        identify_payload: set K_r by eq 20 for the load the arm carries: at switch-on the motors' holding torques,
            against the model's gravity at the links' pose θm − τ/K, give the point mass at :data:`PAYLOAD_FRAME`
            that the model misses (:func:`~wbc_twmm.payload.identify_point_payload`, kept in :attr:`payload`; a
            negative fit counts as none), and each joint's K_r is the gains' times M_kk/(M_kk + ΔM_kk), M_kk the
            model's link-side inertia at the nominal pose and ΔM_kk the payload's there
            (:func:`~wbc_twmm.payload.point_mass_inertia`): eq 20's K_r = 4/M_a for the inertia the arm really has,
            and never above the gains' (``docs/enhanced.md``, item 13). ``False``: the gains' K_r.
        lqg: the output-feedback loop on top: ``True``: :func:`enhanced_loop` for these gains, ``False`` (default)
            none, or a :class:`~wbc_twmm.lqg.PlantLoopDesign` (``docs/enhanced.md``: measured; on the real
            plant it changes z by −2% to +8%, though the linearised loop predicts −6% to −20%).

    Raises:
        ValueError: an unknown method or ``cog_joints``, bad gains, gains with the body-angle estimator
            (this controller reads the inclinometer as an angle sensor), a bad ``balance_point_cutoff``, or
            ``identify_payload`` on a model without the frame :data:`PAYLOAD_FRAME`.

    Attributes:
        payload: the payload identified at switch-on (``identify_payload``; ``None`` before the first tick or
            without it).
    """

    def __init__(
        self,
        robot: TwmmRobot,
        gains: Gains | None = None,
        *,
        rrc: bool = True,
        method: str = "paper",
        drive: DriveProfile | None = None,
        link_side: bool = False,
        body_acceleration_feedforward: bool = True,
        body_acceleration_cutoff: float = DEFAULT_BODY_ACCELERATION_CUTOFF,
        deflection_rate_cutoff: float = 50.0,
        base_acceleration: bool = True,
        vertical_acceleration: bool = True,
        accelerometer_height: float = 0.0,
        balance_point: bool = True,
        balance_point_cutoff: float = DEFAULT_BALANCE_POINT_CUTOFF,
        cog_joints: str = "body+arm",
        identify_payload: bool = True,
        lqg: PlantLoopDesign | bool = False,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if not isinstance(lqg, bool | PlantLoopDesign):
            raise TypeError(f"lqg must be True, False or a PlantLoopDesign, got {lqg!r}")
        p = robot.params
        gains = enhanced_gains(robot) if gains is None else gains
        if gains.body_angle_crossover > 0.0:
            raise ValueError("Gains.body_angle_crossover: the enhanced controller reads an ideal inclinometer (0)")
        self.gains = gains if rrc else gains.without_rrc()
        self.robot, self.rrc, self.method, self.drive = robot, rrc, method, drive
        self.link_side, self.feedforward = bool(link_side), bool(body_acceleration_feedforward)
        g, ts = self.gains, self.gains.period
        nominal = np.array([0.0, *p.nominal_arm_pose])
        self.arm_posture = nominal[1:]
        self.cog_command = robot.cog(nominal)
        build_paper_loops(self, robot, nominal, None)
        self._deflection_rate = PseudoDifferentiator(deflection_rate_cutoff, ts, size=3)
        self._body_acc = PseudoDifferentiator(body_acceleration_cutoff, ts, size=1)
        self.base_acceleration = bool(base_acceleration)
        self._axle_acc = PseudoDifferentiator(BASE_ACCELERATION_CUTOFF, ts, size=1)  # θ̈w [rad/s²] from θ̇w
        self._body_acc_slow = PseudoDifferentiator(BASE_ACCELERATION_CUTOFF, ts, size=1)  # of θ̇0 [rad/s²]
        self._load_rate = PseudoDifferentiator(LOAD_RATE_CUTOFF, ts, size=3)  # of the load's deflection [rad/s]
        h = accelerometer_height
        if isinstance(h, bool) or not isinstance(h, numbers.Real) or not (math.isfinite(h) and h >= 0.0):
            raise ValueError(f"accelerometer_height must be a number >= 0 [m], got {h!r}")
        self.vertical_acceleration, self.accelerometer_height = bool(vertical_acceleration), float(accelerometer_height)
        self._lead_rate = PseudoDifferentiator(VERTICAL_FEEDFORWARD_CUTOFF, ts, size=3)  # of the vertical load's δ
        self._lead_acceleration = PseudoDifferentiator(VERTICAL_FEEDFORWARD_CUTOFF, ts, size=3)  # its rate's
        model = robot.model
        if cog_joints not in ("arm", "body+arm"):
            raise ValueError(f"cog_joints must be 'arm' or 'body+arm', got {cog_joints!r}")
        self.cog_joints = cog_joints
        with_body = cog_joints == "body+arm"
        self._rrc_task = ResonanceRatioTask(
            model, ARM_JOINTS, kpn=g.kpn, kvn=g.kvn, kr=g.kr, zero_joints=("body",) if with_body else ()
        )
        self._rrc_task.set_target(self.arm_posture)
        self._stack = TaskStack(
            model,
            [self._cog_task, self._rrc_task],
            method=method,
            joints=BODY_ARM_JOINTS if with_body else ARM_JOINTS,
            weights=np.array(g.weights if with_body else g.weights[1:]),
        )
        self._arm_rows = slice(1, 4) if with_body else slice(0, 3)
        self._q = pin.neutral(model)
        self._v = np.zeros(model.nv)
        self._q_cols, self._v_cols = as_slice(robot.q_body_arm), as_slice(robot.v_body_arm)
        self._q_arm, self._v_arm = as_slice(robot.q_body_arm[1:]), as_slice(robot.v_arm)
        self._body_v = int(robot.v_body_arm[0])
        self._nle_data = model.createData()
        self._base_acc = np.zeros(model.nv)
        self._base_x, self._base_z = int(robot.joints["base_x"].idx_v), int(robot.joints["base_z"].idx_v)
        self._vertical = np.zeros(model.nv)
        self._gravity = p.gravity
        self._balance = None
        if balance_point:
            try:
                self._balance = BalancePointObserver(robot, balance_point_cutoff, ts)
            except ValueError as error:
                raise ValueError(f"balance_point_cutoff: {error}") from None
        self._balance_q, self._balance_v = pin.neutral(model), np.zeros(model.nv)
        self._wheel_v = int(robot.joints["wheel"].idx_v)
        self._upper_share = pin.computeTotalMass(model) / robot.upper_mass  # whole-robot COG offset → body + arm's
        self._tilt_per_shift = 1.0 / robot.cog_jacobian(nominal)[0, 0]  # ∂θ0/∂G_x at the nominal pose [rad/m]
        self._cog_shift = 0.0
        self._calibration = np.zeros(3)
        self._started = False
        self.identify_payload = bool(identify_payload)
        if self.identify_payload:
            if not model.existFrame(PAYLOAD_FRAME):
                raise ValueError(f"identify_payload: the model has no frame {PAYLOAD_FRAME!r} to carry the payload")
            self._link_inertia = _link_inertia(robot)
            self._inertia_per_payload_kg = point_mass_inertia(
                model, self._nle_data, robot.configuration(nominal), 1.0, robot.v_arm, PAYLOAD_FRAME
            )  # [kg·m²/kg] on the arm joints' M_kk at the nominal pose
        self.payload: PayloadEstimate | None = None
        self.last: ControllerState | None = None
        if lqg is True:
            lqg = enhanced_loop(robot, gains, rrc)
        self._lqg = PlantLqgLoop(lqg) if isinstance(lqg, PlantLoopDesign) else None

    # -- one tick --------------------------------------------------------------------------------------------
    def update(self, m: Measurement) -> Command:
        """One control tick: the motor currents for the next period.

        Raises:
            SensorFault: a non-finite sensor value (the accelerometer's too, with ``vertical_acceleration``).
        """
        angles, currents = _sensor_floats(m)
        inner = self._inner_state() if self._lqg is not None else None  # before this tick's update
        drive = _STANDING if self.drive is None else self.drive.sample(m.t)
        theta0, rate0 = m.body_angle, m.body_rate
        motor_rate = self._arm_rate.update_floats(angles)
        wheel_motor_rate = self._wheel_rate.update_floats([m.wheel_angle])[0]
        body_acc = self._body_acc.update_floats([rate0])[0]
        wheel_rate, wheel_angle = wheel_motor_rate + rate0, m.wheel_angle + theta0
        g = self.gains
        if g.kpa != 0.0 or g.kia != 0.0:
            drive = self._wheel.demand(wheel_angle, wheel_rate, drive)
        nle = self._rigid_torque(theta0, rate0, angles, motor_rate)
        if not self._started:
            self._start(m, nle)
        tau_int = nle + self._calibration  # eq 24's known torque (after the start-up: calibrated on this tick too)
        tau_dis = self._arm_dob.update_floats(currents, motor_rate)
        tau_reac = np.array(self._rtob.update_floats(currents, motor_rate, tau_int.tolist()))
        spring = tau_int + tau_reac if self.link_side else tau_int
        deflection = spring / self._stiffness
        link_rate = np.asarray(motor_rate) - self._deflection_rate.update_floats(deflection.tolist())
        vertical = lead = None
        if self.vertical_acceleration:
            vertical = self._vertical_load(m, theta0, rate0, body_acc, nle) / self._stiffness
            lead = self._lead_acceleration.update_floats(self._lead_rate.update_floats(vertical.tolist()))
        if self.base_acceleration:
            load = self._inertial_load(wheel_rate, rate0, nle) / self._stiffness
            if vertical is not None:
                load = load + vertical
            deflection = deflection + load
            link_rate = link_rate - self._load_rate.update_floats(load.tolist())
        link = np.asarray(angles) - deflection
        q, v = self._q, self._v
        q[self._q_cols] = (theta0, *link)
        v[self._v_cols] = (rate0, *link_rate)
        self._config.update(q, v)
        if self._balance is not None:
            self._observe_balance_point(m.t, wheel_rate)
        cog_target = self._set_cog_target(drive, body_acc)
        self._rrc_task.set_reaction_torque(tau_reac)
        solution = self._stack.solve(self._config)
        arm_acc = solution.qdd_joints[self._arm_rows].tolist()
        if lead is not None:
            arm_acc = [a + d for a, d in zip(arm_acc, lead, strict=True)]
        tilt = theta0 - self._tilt_per_shift * self._cog_shift  # eq 40's θ0 − θ0cmd, the balance point's part
        wheel_acc = self._wheel.update(tilt, rate0, wheel_angle, wheel_rate, drive, arm_acc)
        wheel_dis = self._wheel_dob.update_floats([m.wheel_current], [wheel_motor_rate])[0]
        arm_current = np.clip((self._arm_inertia * arm_acc + tau_dis) / self._arm_kt, -self._arm_limit, self._arm_limit)
        wheel_current = min(
            max((self._wheel_inertia * wheel_acc + wheel_dis) / self._wheel_kt, -self._wheel_limit), self._wheel_limit
        )
        if self._lqg is not None:
            arm_current = self._add_lqg(m, arm_current, wheel_current, inner)
        self.last = ControllerState(
            cog_measured=self._cog_task.position - (self._cog_shift, 0.0),
            cog_command=cog_target,
            tau_reac=tau_reac,
            qdd_ref=solution.qdd_joints if self._arm_rows.start else np.array([body_acc, *arm_acc]),
            wheel_acc_ref=wheel_acc,
            x_cmd=drive[0],
            x_wheel=self._radius * wheel_angle,
            stack_status=solution.status.value,
        )
        return Command(arm_current, wheel_current)

    def _add_lqg(self, m: Measurement, arm_current: np.ndarray, wheel_current: float, inner: np.ndarray) -> np.ndarray:
        """The LQG loop's arm currents added (within the limits), and its filter advanced on the currents applied."""
        readings = np.array([*m.motor_angles, m.wheel_angle, m.body_angle, m.body_rate])
        latched = np.array([*m.arm_currents, m.wheel_current])
        added = self._lqg.correct(readings, inner, latched)
        total = np.clip(arm_current + added, -self._arm_limit, self._arm_limit)
        self._lqg.advance(np.array([*total, wheel_current]))
        return total

    def _rigid_torque(self, theta0: float, rate0: float, angles: list[float], rate: list[float]) -> np.ndarray:
        """The nominal rigid model's gravity and velocity torques on the arm joints at the motor angles [N·m].

        Eq 24's τint is this plus the start-up calibration (:meth:`_start`).
        """
        q, v = self._q, self._v
        q[self._q_cols] = (theta0, *angles)
        v[self._v_cols] = (rate0, *rate)
        return pin.nonLinearEffects(self.robot.model, self._nle_data, q, v)[self._v_arm].copy()

    def _inertial_load(self, wheel_rate: float, body_rate: float, nle: np.ndarray) -> np.ndarray:
        """The arm joints' share of M·a for the measured base accelerations a = (ẍ = R·θ̈w, θ̈0) [N·m].

        rnea(q, q̇, a) − nle(q, q̇) = M(q)·a at the motor-side pose :meth:`_rigid_torque` left in ``_q``, ``_v``
        (``nle``: its arm rows there): the spring torque the links need on top of τint to follow an accelerating
        base rigidly.
        """
        a = self._base_acc
        a[self._base_x] = self._radius * self._axle_acc.update_floats([wheel_rate])[0]
        a[self._body_v] = self._body_acc_slow.update_floats([body_rate])[0]
        model, data = self.robot.model, self._nle_data
        return pin.rnea(model, data, self._q, self._v, a)[self._v_arm] - nle

    def _vertical_load(
        self, m: Measurement, theta0: float, rate0: float, body_acc: float, nle: np.ndarray
    ) -> np.ndarray:
        """The arm joints' share of M·a for the axle's measured vertical acceleration a = z̈ alone [N·m].

        z̈ from the accelerometer's body-axis specific force (f_x, f_z): turned by θ0 to the world's axes,
        a_z = −sin θ0·f_x + cos θ0·f_z − g, less its point's rotation about the axle at height h,
        −h·(θ̈0·sin θ0 + θ̇0²·cos θ0) (θ̈0 the gyro's pseudo-derivative). rnea(q, q̇, z̈·e_z) − nle at the motor-side
        pose :meth:`_rigid_torque` left in ``_q``, ``_v``, as :meth:`_inertial_load`.

        Raises:
            SensorFault: the accelerometer's reading is not two finite numbers.
        """
        f_x, f_z = _sensor_vector(m, "body_acceleration", 2).tolist()
        sin0, cos0 = math.sin(theta0), math.cos(theta0)
        h = self.accelerometer_height
        a = self._vertical
        a[self._base_z] = -sin0 * f_x + cos0 * f_z - self._gravity + h * (body_acc * sin0 + rate0 * rate0 * cos0)
        return pin.rnea(self.robot.model, self._nle_data, self._q, self._v, a)[self._v_arm] - nle

    def _observe_balance_point(self, t: float, wheel_rate: float) -> None:
        """Advance the balance-point observer at this tick's state estimate; sets the COG target's shift [m].

        The observer sees the model at the estimated link-side pose and rates (``_q``, ``_v``), the axle rolling at
        θ̇w times the loaded radius, and adapts while the robot stands before its drive or, after it, has slowed
        below :data:`BALANCE_POINT_SPEED`; while the robot drives its estimate settles on the start-up one
        (``converge``), after the drive it holds.
        """
        q, v = self._balance_q, self._balance_v
        q[self._q_cols], v[self._v_cols] = self._q[self._q_cols], self._v[self._v_cols]
        v[self._wheel_v] = wheel_rate
        v[self._base_x] = self.robot.rolling_radius * wheel_rate
        drive = self.drive
        standing = drive is None or t < drive.start
        driving = drive is not None and drive.start <= t < drive.end
        settled = drive is not None and t >= drive.end and abs(v[self._base_x]) < BALANCE_POINT_SPEED
        offset = self._balance.update(q, v, adapt=standing or settled, converge=driving)
        self._cog_shift = -offset * self._upper_share  # the model's body + arm COG where the true one is held

    def _set_cog_target(self, drive: tuple[float, float, float, float], body_acc: float) -> np.ndarray:
        """COG command led by the drive's acceleration (as the paper's controller), and −J_0·θ̈0 fed forward.

        Returns the command for the true COG; the COG task's target is that plus the balance point's shift.
        """
        lean = self._lean
        target = np.array((self.cog_command[0] + lean * drive[2], self.cog_command[1]))
        rate = np.array((lean * drive[3], 0.0))
        feedforward = None
        if self.feedforward and self.cog_joints == "arm":
            feedforward = -self._cog_task.jacobian[:, self._body_v] * body_acc  # last tick's J_0 (it varies slowly)
        self._cog_task.set_target(target + (self._cog_shift, 0.0), rate, feedforward)
        return target

    def _start(self, m: Measurement, nle: np.ndarray) -> None:
        """First tick: the holding torques calibrate τint (as the paper's controller does) and start the observers."""
        held = self._arm_kt * m.arm_currents
        self._calibration = held - nle
        if self.identify_payload:
            self._set_reaction_gains_for_the_payload(m, held)
        self._arm_dob.reset(0.0, held)
        self._rtob.reset(0.0, 0.0)
        self._wheel_dob.reset(0.0, self._wheel_kt * m.wheel_current)
        if self._balance is not None:
            self._balance.reset()
        self._cog_shift = 0.0
        self.reset_wheel_command(m)

    def _set_reaction_gains_for_the_payload(self, m: Measurement, held: np.ndarray) -> None:
        """Identify the payload from the holding torques ``held`` [N·m] and scale K_r for it (``identify_payload``)."""
        model, data = self.robot.model, self._nle_data
        q = self._q.copy()  # the motor-side pose :meth:`_rigid_torque` left, the links where the springs hold them
        q[self._q_arm] = np.asarray(m.motor_angles, dtype=float) - held / self._stiffness
        self.payload = identify_point_payload(model, data, q, held, self.robot.v_arm, PAYLOAD_FRAME)
        added = max(self.payload.mass, 0.0) * self._inertia_per_payload_kg
        self._rrc_task.set_reaction_gain(np.asarray(self.gains.kr) * self._link_inertia / (self._link_inertia + added))

    def identified(self) -> dict:
        """What the controller found on the robot at switch-on, JSON-ready (a run log's ``identified`` entry).

        ``payload_mass`` [kg]: the fit of ``identify_payload`` (``None`` without it or before the first tick);
        ``reaction_gains``: the K_r [rad/(s²·N·m)] in use on the arm joints, which the gains' ``kr`` give only when
        no payload was found.
        """
        return {
            "payload_mass": None if self.payload is None else self.payload.mass,
            "reaction_gains": self._rrc_task.kr[: len(self.gains.kr)].tolist(),
        }

    def reset_wheel_command(self, m: Measurement) -> None:
        """Restart the wheel's integrated command (eq 43) at the measured wheel angle, at rest.

        The LQG loop's estimate (if any) restarts at the equilibrium.
        """
        self._wheel.reset(m.wheel_angle + m.body_angle, 0.0)
        if self._lqg is not None:
            self._lqg.load_state_vector(np.zeros_like(self._lqg.state_vector()))
        self._started = True

    # -- state, for the closed-loop certificate ----------------------------------------------------------------
    def _observers(self) -> tuple:
        return (
            self._arm_rate,
            self._deflection_rate,
            self._wheel_rate,
            self._body_acc,
            self._axle_acc,
            self._body_acc_slow,
            self._load_rate,
            self._lead_rate,
            self._lead_acceleration,
            self._arm_dob,
            self._rtob,
            self._wheel_dob,
            *((self._balance,) if self._balance is not None else ()),
        )

    def _inner_state(self) -> np.ndarray:
        return np.concatenate([*(o.state_vector() for o in self._observers()), self._wheel.state_vector()])

    def state_vector(self) -> np.ndarray:
        """Every dynamic state of the controller as one vector (observers, the wheel's integrated command, LQG)."""
        if self._lqg is None:
            return self._inner_state()
        return np.concatenate([self._inner_state(), self._lqg.state_vector()])

    def load_state_vector(self, state: np.ndarray) -> None:
        """Restore a :meth:`state_vector`."""
        start = 0
        for observer in self._observers():
            size = observer.state_vector().size
            observer.load_state_vector(state[start : start + size])
            start += size
        size = self._wheel.state_vector().size
        self._wheel.load_state_vector(state[start : start + size])
        if self._lqg is not None:
            self._lqg.load_state_vector(state[start + size :])
