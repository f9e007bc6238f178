"""The simulated robot ("plant"): flexible arm joints, wheel-terrain contact, friction, sensors.

The link side is Pinocchio's rigid multibody (joints ``base_x``, ``base_z``, ``wheel``, ``body``, ``arm1..3``);
each arm motor is a separate rotor state. The generalised forces on the link side are

- arm joint k: the spring/damper torque τs,k = K_k·(θm,k − q_k) + c_k·(θ̇m,k − q̇_k);
- wheel: τw − τf, with τw = K_t,w·i_w from the wheel motor in the body and τf the friction between wheel and
  body, τf = (D_w + D_0)·(θ̇w − θ̇0) + F_c·tanh((θ̇w − θ̇0)/v_0) (the motor's viscous friction D_w and the passive
  joint's viscous D_0 and regularised Coulomb F_c); body: the reaction, −τw + τf. The passive joint is the
  body's bearing on the axle, so its friction is an internal torque between body and wheel: in flight it leaves
  the centroidal angular momentum unchanged (``tests/test_plant.py``). The axle frame (joints ``base_x``,
  ``base_z``) does not turn and takes no torque;
- the wheel-terrain contact force at every penetrating feature (:mod:`wbc_twmm.terrain`), passed to ``pin.aba``
  as an external force on the wheel joint: normal F_n = max(0, k·δ + c·δ̇), tangential −μ·F_n·tanh(v_slip/v_s)
  (bounded within a step, below).

Each arm motor obeys J_m·θ̈m = K_t·sat(i) − τs − D·θ̇m (the flexible-joint model of Spong: the rotor's gyroscopic
coupling with the link is neglected, as is usual for geared motors).

Time stepping is semi-implicit (symplectic) Euler at ``dt`` (0.1 ms by default): velocities from the
accelerations, then positions from the new velocities. ``tests/test_plant.py`` shows its energy behaviour. One
step is one compiled kernel call (the forces, :func:`wbc_twmm._plant_kernels.physics`), ``pin.aba`` and a second
call of it (the update); :meth:`Plant.advance` runs a control period's substeps with one call between two ``aba``.

**Friction bounded so that it cannot overshoot zero slip.** Both tanh frictions are explicit: the step's
friction impulse h·F changes the slip s (the contact point's tangential velocity) by −h·W·F, with W = J·M⁻¹·Jᵀ
the inverse effective mass of the contact point along the tangent. Near zero slip F ≈ −(μ·F_n/v_s)·s, so the
slip is multiplied each step by 1 − h·μ·F_n·W/v_s: past h·μ·F_n·W/v_s = 1 it changes sign every step, past 2
it grows (the explicit limit 2·v_s/(μ·h·W), 708 N here; a 6e6 N/m tyre at a plate edge goes far beyond). A
lower bound of the effective mass needs no extra dynamics: the kinetic energy of the robot moving the rim point
at unit tangential speed is at least the wheel's own, ½·m_w·|v_c|² + ½·I_w·ω² with t·(v_c + ω ŷ × r) = 1,
whose least value over v_c, ω is ½·m_rim with

    1/m_rim = 1/m_w + |r|²/I_w <= 1/m_w + R²/I_w,   so   W <= 1/m_rim   (every pose),

the wheel's centre of mass on its axle (2.83 kg for the default wheel; upright, the body and arm on their free
pivots add nothing to a horizontal push, so it is the true value there). The friction of each of the N contacts
that push is therefore capped at the impulse that brings a rim of mass m_rim to zero slip within the step,

    F = −sign(s)·min(μ·F_n·|tanh(s/v_s)|, m_rim·|s|/(N·h)).

Written F_j = −β_j·s_j with 0 <= β_j <= m_rim/(N·h), the slips' explicit update is s' = (I − h·W·B)·s with
eigenvalues of h·W·B (those of h·B^½·W·B^½ >= 0) at most h·Σ_j β_j·W_jj <= 1: the friction alone never flips
the slip (of a single contact; of no mode of several), whatever the tyre's stiffness, the load or the step
(``tests/test_plant_fast.py``: a 6e6 N/m tyre over a plate edge). Where μ·F_n·N·h/(v_s·m_rim) < 1 (F_n below
354 N on one contact, the default tyre's static load is 234 N) the cap never acts and the friction is the
regularised Coulomb law above; the default tyre exceeds it briefly at plate edges (422-731 N), exactly where
the explicit friction overshot. The bearing's Coulomb term is capped the same way, |F_c·tanh(Δω/v_0)| <=
I_rel·|Δω|/h with 1/I_rel = 1/I_w + 1/I_b and I_b = I_b,c + |c_b|²·m_w·m_b/(m_w + m_b) the least inertia the body
(mass m_b, centre c_b from the axle, inertia I_b,c about it) shows about a free axle; at the defaults
h·F_c/(v_0·I_rel) = 0.04, so the cap is far from acting. The viscous terms stay explicit (their h·D·W is small).

The controller sees only :meth:`Plant.measure` (encoders, inclinometer/gyro, currents). :meth:`Plant.truth`
exposes the simulator's internal state for logging and tests only.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from . import _plant_kernels as _kernels
from .model import TwmmRobot
from .terrain import Terrain

_new = object.__new__


@dataclass(frozen=True)
class Command:
    """What the controller sends to the amplifiers each control period.

    Attributes:
        arm_currents: current references of the arm motors 1-3 [A].
        wheel_current: current reference of the wheel motor [A].
    """

    arm_currents: np.ndarray
    wheel_current: float

    @staticmethod
    def zero() -> Command:
        """All currents zero."""
        return Command(np.zeros(3), 0.0)


@dataclass(frozen=True)
class Measurement:
    """What the robot's sensors report at time ``t``.

    Attributes:
        t: time [s].
        motor_angles: arm motor encoders, joint side (after the gear) [rad], quantised.
        wheel_angle: wheel encoder: the wheel's angle relative to the body (the motor sits in the body) [rad].
        body_angle: inclinometer: the body's angle θ0 from the vertical [rad].
        body_rate: gyro: θ̇0 [rad/s].
        arm_currents: measured arm motor currents [A] (what the amplifiers deliver, after saturation).
        wheel_current: measured wheel motor current [A].
        body_acceleration: accelerometer on the body (the inclinometer's MEMS sensor, or an IMU beside the gyro):
            the specific force a − g of its point along the body's x and z axes [m/s²]; (0, g) upright at rest.
            NaN where a reading does not come from a plant (e.g. a hand-made measurement): a controller that
            reads it then raises :class:`~wbc_twmm.controller.SensorFault`.
    """

    t: float
    motor_angles: np.ndarray
    wheel_angle: float
    body_angle: float
    body_rate: float
    arm_currents: np.ndarray
    wheel_current: float
    body_acceleration: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))


@dataclass(frozen=True)
class SensorParams:
    """Sensor model. Noise and bias are off by default; noise is Gaussian, drawn from ``seed``.

    Attributes:
        motor_encoder_resolution: arm encoder step at the joint side [rad] (2000-line quadrature behind 1:100).
        wheel_encoder_resolution: wheel encoder step [rad].
        body_angle_noise: standard deviation of the inclinometer [rad].
        body_angle_bias: constant inclinometer offset [rad].
        body_rate_noise: standard deviation of the gyro [rad/s].
        body_rate_bias: constant gyro offset [rad/s].
        current_noise: standard deviation of the current sensors [A].
        seed: random seed of the noise.
        inclinometer_height: ``None`` (default): the inclinometer reads the body angle itself, an ideal angle
            sensor. A height h ≥ 0 [m]: it is an accelerometer on the body, h above the axle, and reads the
            apparent vertical, θ0 − atan2(a_x, a_z + g) with (a_x, a_z) the sensor point's acceleration, as a MEMS
            inclinometer does (taken from the last physics step; bias and noise add on top). Driving at 0.3 m/s²
            tilts the reading by 0.03 rad; the controller then needs
            :class:`~wbc_twmm.observers.BodyAngleEstimator` (``Gains.body_angle_crossover``).
        accelerometer_height: where the accelerometer of ``Measurement.body_acceleration`` sits on the body, above
            the axle [m] (0: at the axle); it reads the specific force of that point from the last physics step.
        acceleration_noise: standard deviation of each accelerometer axis [m/s²] (a MEMS part at 1 kHz: about
            0.02-0.07).
    """

    motor_encoder_resolution: float = 2.0 * math.pi / 800_000
    wheel_encoder_resolution: float = 2.0 * math.pi / 80_000
    body_angle_noise: float = 0.0
    body_angle_bias: float = 0.0
    body_rate_noise: float = 0.0
    body_rate_bias: float = 0.0
    current_noise: float = 0.0
    seed: int = 0
    inclinometer_height: float | None = None
    accelerometer_height: float = 0.0
    acceleration_noise: float = 0.0

    def __post_init__(self) -> None:
        for name in ("motor_encoder_resolution", "wheel_encoder_resolution"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"SensorParams.{name} must be >= 0 (0: no quantisation), got {value!r}")
        for name in ("body_angle_noise", "body_rate_noise", "current_noise", "acceleration_noise"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"SensorParams.{name} must be a non-negative standard deviation, got {value!r}")
        for name in ("body_angle_bias", "body_rate_bias"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"SensorParams.{name} must be finite")
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral):
            raise TypeError(f"SensorParams.seed must be a whole number >= 0, got {self.seed!r}")
        if self.seed < 0:
            raise ValueError(f"SensorParams.seed must be a whole number >= 0, got {self.seed!r}")
        h = self.inclinometer_height
        if h is not None and not (math.isfinite(h) and h >= 0.0):
            raise ValueError(f"SensorParams.inclinometer_height must be None or >= 0 [m], got {h!r}")
        h = self.accelerometer_height
        if isinstance(h, bool) or not isinstance(h, numbers.Real) or not (math.isfinite(h) and h >= 0.0):
            raise ValueError(f"SensorParams.accelerometer_height must be >= 0 [m], got {h!r}")


@dataclass(frozen=True)
class GroundTruth:
    """The simulator's internal state (for logs and tests; a controller must not read it).

    Attributes:
        t: time [s].
        q: Pinocchio configuration (link side).
        v: Pinocchio velocity (link side).
        q_body_arm: (θ0, θ1, θ2, θ3), true link-side angles [rad].
        v_body_arm: their rates [rad/s].
        motor_angles: arm motor angles [rad].
        motor_velocities: arm motor rates [rad/s].
        wheel_angle: absolute wheel angle θw [rad].
        x_axle: axle position (x, z) [m].
        cog: (G_x, G_z) of body + arm relative to the axle, from the true link angles [m].
        spring_torque: τs per arm joint, the torque the motor feels through the flexible joint [N·m].
        reaction_torque: τs − (gravity + Coriolis/centrifugal) of the rigid link-side model per arm joint: the
            inertial part of the spring torque [N·m].
        contact_force: total terrain force on the wheel (F_x, F_z) in the world frame [N].
        slip_velocity: contact-point tangential velocity of the wheel, force-weighted over contacts [m/s].
        in_contact: whether any terrain feature touches the wheel.
        arm_currents: currents the arm amplifiers deliver [A].
        wheel_current: current the wheel amplifier delivers [A].
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    q_body_arm: np.ndarray
    v_body_arm: np.ndarray
    motor_angles: np.ndarray
    motor_velocities: np.ndarray
    wheel_angle: float
    x_axle: np.ndarray
    cog: np.ndarray
    spring_torque: np.ndarray
    reaction_torque: np.ndarray
    contact_force: np.ndarray
    slip_velocity: float
    in_contact: bool
    arm_currents: np.ndarray
    wheel_current: float


class _ContactState(NamedTuple):
    """The contact's state after the last step: total force (F_x, F_z) [N], slip [m/s], deepest penetration [m]."""

    force_x: float
    force_z: float
    slip: float
    penetration: float


class Plant:
    """The two-wheel mobile manipulator as a physical system.

    Args:
        robot: the model (its ``params`` give the actuators, friction and contact; the plant may use other,
            "true", parameters than a controller's nominal ones).
        terrain: the floor (flat by default).
        sensors: the sensor model.
        dt: physics step [s].

    The state starts at :meth:`reset`'s defaults: upright, at rest, in static equilibrium on the floor.
    """

    def __init__(
        self,
        robot: TwmmRobot,
        terrain: Terrain | None = None,
        sensors: SensorParams | None = None,
        dt: float = 1.0e-4,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.robot = robot
        self.terrain = terrain or Terrain()
        self.sensors = sensors or SensorParams()
        self.dt = dt
        self._model = robot.model
        self._data = robot.model.createData()
        self._truth_data = robot.model.createData()  # for ground truth, apart from the dynamics' workspace
        self._fext = pin.StdVec_Force()
        for _ in range(robot.model.njoints):
            self._fext.append(pin.Force.Zero())
        self._wheel_force = self._fext[robot.joints["wheel"].joint_id].vector  # aliases the Force: written in place
        j = robot.joints
        self._ix, self._iz = j["base_x"].idx_v, j["base_z"].idx_v
        self._iw, self._ib = j["wheel"].idx_v, j["body"].idx_v
        self._qw, self._qb = j["wheel"].idx_q, j["body"].idx_q
        self._arm = robot.v_arm
        nv = robot.model.nv
        self._nv = nv
        # One buffer holds the state, parameters, workspace and plates of the compiled step (_plant_kernels):
        # S = [q (nv), θm (3), v (nv), θ̇m (3)], with q, v and the motor states views of it.
        n, k = nv + 3, len(self.terrain.plates)
        state, params, index, work, plates, size = _kernels.layout(nv, k)
        self._buffer = np.zeros(size)
        self._buffer[:2] = nv, k
        self._state = self._buffer[state:params]
        self.q, self.motor_angle = self._state[:nv], self._state[nv:n]
        self.v, self.motor_velocity = self._state[n : n + nv], self._state[n + nv :]
        self._params = self._buffer[params:index]
        self._params[:] = _kernel_params(robot)
        self._buffer[index:work] = self._ix, self._iz, self._iw, self._ib, *self._arm
        self._tau = self._buffer[work : work + nv]  # the link-side generalised forces handed to aba
        self._link_acc = self._buffer[work + n : work + n + nv]  # the last step's q̈
        self._contact = self._buffer[work + 2 * nv + 3 : work + 2 * nv + 3 + _kernels.W_CONTACT]
        self._buffer[plates:] = self.terrain.plate_array.ravel()
        self._currents = self._params[_kernels.P_CURRENTS : _kernels.P_CURRENTS + 4]  # arm 1-3, wheel [A]
        self._arm_current = self._currents[:3]
        self._truth_index = np.concatenate(  # write_truth_row's entries of the buffer: state, currents, contact
            [np.arange(state, params), params + _kernels.P_CURRENTS + np.arange(4), work + 2 * nv + 3 + np.arange(4)]
        )
        h, acc = float(dt), np.zeros(nv)
        self._physics = _kernels.entry_point(_kernels.physics, self._buffer, acc, self._wheel_force, h, True, True)
        p = robot.params
        self._radius = p.wheel_radius
        self._wheel_limit = p.wheel_motor.current_limit
        self._k_contact = p.contact.stiffness
        self._stiffness = np.array([a.stiffness for a in p.arm])
        self._rotor_inertia = np.array([a.rotor_inertia for a in p.arm])
        self._arm_kt = np.array([a.torque_constant for a in p.arm])
        self._arm_limits = tuple(float(a.current_limit) for a in p.arm)
        self._rng = np.random.default_rng(self.sensors.seed)
        self._set_sensor_model(self.sensors)
        self._last_command: Command | None = None
        self.reset()

    def __reduce__(self) -> tuple:
        """Pickling and ``copy.deepcopy``/``copy.copy`` rebuild the plant and load its whole state.

        Its arrays (``q``, ``v``, the motor states, the currents) are views of one buffer that the compiled step
        writes; a field-by-field copy would cut them from it, and the copy's visible state would never move. The
        rebuilt plant continues exactly as the original would (state, latched currents, time, noise generator).
        """
        state = (self._buffer.copy(), self.t, self._rng.bit_generator.state, self._last_command)
        return (_rebuilt_plant, (self.robot, self.terrain, self.sensors, self.dt, state))

    # -- state -----------------------------------------------------------------------------------------------
    def reset(
        self,
        q_body_arm: np.ndarray | None = None,
        x: float = 0.0,
        v_body_arm: np.ndarray | None = None,
        forward_speed: float = 0.0,
    ) -> None:
        """Put the robot at rest-like initial conditions.

        The wheel is set on the terrain at x with the static contact deflection, each motor is wound up so that
        its spring holds the link against gravity, and the arm amplifiers start out delivering the currents that
        hold that preload (motors energised, as a robot is switched on before it is let go): the robot starts
        in equilibrium apart from the (unstable) balance of the body.

        Args:
            q_body_arm: (θ0, θ1, θ2, θ3) [rad]; upright body and the nominal arm pose by default.
            x: axle position along the floor [m].
            v_body_arm: initial (θ̇0..θ̇3) [rad/s], zero by default.
            forward_speed: initial rolling speed ẋ [m/s]; the wheel turns at ẋ over the loaded rolling radius
                (:attr:`~wbc_twmm.model.TwmmRobot.rolling_radius`, the contact point's depth below the axle), so
                it starts without slip.

        Raises:
            ValueError: an argument that is not finite or has the wrong shape (the message names it).
        """
        robot, p = self.robot, self.robot.params
        if q_body_arm is None:
            q_body_arm = np.array([0.0, *p.nominal_arm_pose])
        q_body_arm = _finite_vector("q_body_arm", q_body_arm, 4)
        if v_body_arm is not None:
            v_body_arm = _finite_vector("v_body_arm", v_body_arm, 4)
        for name, value in (("x", x), ("forward_speed", forward_speed)):
            if not (isinstance(value, numbers.Real) and math.isfinite(value)):
                raise ValueError(f"Plant.reset: {name} must be a finite number, got {value!r}")
        sag = robot.static_sag
        self._state[:] = 0.0
        self.q[:] = robot.configuration(q_body_arm, x=x, z=self.terrain.height(x) - sag)
        self.q[robot.joints["wheel"].idx_q] = x / p.wheel_radius
        if v_body_arm is not None:
            self.v[robot.v_body_arm] = v_body_arm
        self.v[self._ix] = forward_speed
        self.v[self._iw] = forward_speed / robot.rolling_radius
        gravity = pin.computeGeneralizedGravity(self._model, self._data, self.q)
        self.motor_angle[:] = self.q[robot.q_body_arm[1:]] + gravity[self._arm] / self._stiffness
        self.motor_velocity[:] = self.v[self._arm]
        self.t = 0.0
        self._last_command = None
        self.apply(Command(gravity[self._arm] / self._arm_kt, 0.0))
        self._update_forces(self.dt)

    # -- dynamics --------------------------------------------------------------------------------------------
    def apply(self, command: Command) -> None:
        """Latch a command (zero-order hold): the amplifiers deliver the saturated currents until the next one.

        Raises:
            ValueError: a current that is not finite (the amplifier would be asked for nonsense).
        """
        arm = np.asarray(command.arm_currents, dtype=float)
        if arm.shape != (3,):
            raise ValueError(f"command currents must be finite, arm shape (3,): got {command!r}")
        a1, a2, a3 = arm.tolist()
        isfinite = math.isfinite
        if not (isfinite(a1) and isfinite(a2) and isfinite(a3) and isfinite(command.wheel_current)):
            raise ValueError(f"command currents must be finite, arm shape (3,): got {command!r}")
        (l1, l2, l3), currents = self._arm_limits, self._currents  # saturation: clip to ±limit
        currents[0], currents[1], currents[2] = min(max(a1, -l1), l1), min(max(a2, -l2), l2), min(max(a3, -l3), l3)
        currents[3] = min(max(float(command.wheel_current), -self._wheel_limit), self._wheel_limit)
        self._last_command = command

    def step(self, command: Command | None = None, dt: float | None = None) -> None:
        """Advance one physics step of ``dt`` (the plant's own step by default), holding ``command``.

        Passing the same command object again (zero-order hold) skips re-validating it.

        Raises:
            ValueError: a ``dt`` that is not a positive number of seconds.
        """
        if command is not None and command is not self._last_command:
            self.apply(command)
        if dt is None:
            h = self.dt
        elif isinstance(dt, numbers.Real) and math.isfinite(dt) and dt > 0.0:
            h = float(dt)
        else:
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        buffer, wheel_force, physics = self._buffer, self._wheel_force, self._physics
        physics(buffer, self._link_acc, wheel_force, h, False, True)
        acc = pin.aba(self._model, self._data, self.q, self.v, self._tau, self._fext)
        physics(buffer, acc, wheel_force, h, True, False)
        self.t += h

    def advance(self, command: Command | None, steps: int) -> None:
        """``steps`` physics steps of the plant's ``dt``, holding ``command``, with less overhead per step.

        The same arithmetic and the same time as calling :meth:`step` ``steps`` times (e.g. a control period's
        substeps).
        """
        if isinstance(steps, bool) or not isinstance(steps, numbers.Integral) or steps < 0:
            raise ValueError(f"steps must be a non-negative whole number, got {steps!r}")
        if command is not None and command is not self._last_command:
            self.apply(command)
        if steps == 0:
            return
        h, t, buffer, wheel_force = self.dt, self.t, self._buffer, self._wheel_force
        model, data, q, v, tau, fext = self._model, self._data, self.q, self.v, self._tau, self._fext
        aba, physics = pin.aba, self._physics
        physics(buffer, self._link_acc, wheel_force, h, False, True)
        for _ in range(steps - 1):
            physics(buffer, aba(model, data, q, v, tau, fext), wheel_force, h, True, True)
            t += h
        physics(buffer, aba(model, data, q, v, tau, fext), wheel_force, h, True, False)
        self.t = t + h

    def _update_forces(self, h: float) -> None:
        """Recompute the forces, the contact summary and q̈ of the current state (after the state was set).

        q̈ is what the accelerometer (and an accelerometer inclinometer) read until the next step: with it the
        reading after :meth:`reset` or :meth:`load_state_vector` is a function of that state, as the closed-loop
        certificate's linearisation needs (after a step it is the step's own q̈, one physics step older).
        """
        self._physics(self._buffer, self._link_acc, self._wheel_force, h, False, True)
        self._link_acc[:] = pin.aba(self._model, self._data, self.q, self.v, self._tau, self._fext)

    @property
    def contact(self) -> _ContactState:
        """The contact at the start of the last step (or at the last reset/load): force, slip, penetration."""
        return _ContactState(*self._contact.tolist())

    def state_vector(self) -> np.ndarray:
        """The plant's dynamic state: [q, θm, v, θ̇m, latched arm currents, latched wheel current] (a copy)."""
        return np.concatenate([self._state, self._currents])

    def load_state_vector(self, state: np.ndarray) -> None:
        """Restore a :meth:`state_vector` (the latched currents are re-applied, so they saturate as usual)."""
        n = self._state.size
        self._state[:] = state[:n]
        self._last_command = None
        self.apply(Command(np.array(state[n : n + 3]), float(state[n + 3])))
        self._update_forces(self.dt)

    # -- sensors ---------------------------------------------------------------------------------------------
    def measure(self) -> Measurement:
        """What the sensors give now: encoders, inclinometer, gyro, currents (nothing else).

        The reading is :func:`wbc_twmm._plant_kernels.measure` (quantised encoders, biases, the apparent vertical);
        Gaussian noise is drawn only for the channels whose standard deviation is non-zero, in the order
        inclinometer, gyro, arm currents, wheel current, accelerometer.
        """
        s, k = self.sensors, _kernels
        if s is not self._sensor_model:
            self._set_sensor_model(s)
        out = np.empty(k.M_SIZE)
        self._measure(self._buffer, self._sensor_params, out)
        arm_currents = out[k.M_CURRENTS : k.M_CURRENTS + 3]
        if self._noisy:
            rng = self._rng
            if s.body_angle_noise:
                out[k.M_BODY] += s.body_angle_noise * rng.standard_normal()
            if s.body_rate_noise:
                out[k.M_RATE] += s.body_rate_noise * rng.standard_normal()
            if s.current_noise:
                arm_currents += s.current_noise * rng.standard_normal(3)
                out[k.M_WHEEL_CURRENT] += s.current_noise * rng.standard_normal()
            if s.acceleration_noise:
                out[k.M_ACCELERATION : k.M_ACCELERATION + 2] += s.acceleration_noise * rng.standard_normal(2)
        wheel_angle, body_angle, body_rate, wheel_current = out[k.M_WHEEL : k.M_ACCELERATION].tolist()
        m = _new(Measurement)  # the frozen dataclass's fields set without its per-field object.__setattr__
        m.__dict__.update(
            t=self.t,
            motor_angles=out[k.M_MOTORS : k.M_MOTORS + 3],
            wheel_angle=wheel_angle,
            body_angle=body_angle,
            body_rate=body_rate,
            arm_currents=arm_currents,
            wheel_current=wheel_current,
            body_acceleration=out[k.M_ACCELERATION : k.M_ACCELERATION + 2],
        )
        return m

    def _set_sensor_model(self, s: SensorParams) -> None:
        """The sensor model ``s`` in the layout of :func:`wbc_twmm._plant_kernels.measure`."""
        k, params = _kernels, np.zeros(_kernels.S_SIZE)
        params[k.S_MOTOR_RESOLUTION] = s.motor_encoder_resolution
        params[k.S_WHEEL_RESOLUTION] = s.wheel_encoder_resolution
        params[k.S_ANGLE_BIAS], params[k.S_RATE_BIAS] = s.body_angle_bias, s.body_rate_bias
        params[k.S_HEIGHT] = math.nan if s.inclinometer_height is None else s.inclinometer_height
        params[k.S_GRAVITY] = self.robot.params.gravity
        params[k.S_Q_BODY], params[k.S_Q_WHEEL] = self._qb, self._qw
        params[k.S_ACCELEROMETER_HEIGHT] = s.accelerometer_height
        self._sensor_model, self._sensor_params = s, params
        self._noisy = bool(s.body_angle_noise or s.body_rate_noise or s.current_noise or s.acceleration_noise)
        self._measure = _kernels.entry_point(_kernels.measure, self._buffer, params, np.empty(k.M_SIZE))

    # -- ground truth ----------------------------------------------------------------------------------------
    @property
    def truth_row_size(self) -> int:
        """Length of a :meth:`write_truth_row` row."""
        return self._state.size + 9  # the state, then the 4 currents, 4 contact entries and t

    def state_is_finite(self) -> bool:
        """Whether every state entry (q, θm, v, θ̇m) is finite (an overflowing square sum counts as not)."""
        return math.isfinite(self._state @ self._state)

    def write_truth_row(self, out: np.ndarray) -> None:
        """Copy the simulator's raw state into ``out`` (shape (truth_row_size,)), cheaply, e.g. once per tick.

        Layout: [q, θm, v, θ̇m, arm currents (3), wheel current, F_x, F_z, slip, penetration, t]. Turn rows into
        ground-truth quantities with :meth:`truth_from_rows`.
        """
        np.take(self._buffer, self._truth_index, out=out[:-1])
        out[-1] = self.t

    def truth_from_rows(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Ground truth of :meth:`write_truth_row` rows, each field of :class:`GroundTruth` as an array over rows.

        Args:
            rows: shape (N, truth_row_size).

        Returns:
            ``{field: array}`` with a leading dimension N (scalar fields as shape (N,)).
        """
        rows = np.atleast_2d(rows)
        robot, nv = self.robot, self._nv
        n = nv + 3
        q, motor_angles = rows[:, :nv], rows[:, nv:n]
        v, motor_velocities = rows[:, n : n + nv], rows[:, n + nv : 2 * n]
        extra = rows[:, 2 * n :]
        q_body_arm, arm = q[:, robot.q_body_arm], self._arm
        spring = np.empty((len(rows), 3))
        _kernels.spring_torques(np.ascontiguousarray(rows[:, : 2 * n]), self._buffer, spring)
        model, data, body = self._model, self._truth_data, robot.body_id
        rotation, subtree_com = data.oMi[body].rotation, data.com[body]  # views into data, refreshed by each call
        cog, bias = np.empty((len(rows), 3)), np.empty((len(rows), 3))
        for k, (qk, vk) in enumerate(zip(q, v, strict=True)):
            pin.centerOfMass(model, data, qk, True)
            cog[k] = rotation.dot(subtree_com)  # body + arm about the axle (the body joint's origin), world axes
            bias[k] = pin.nonLinearEffects(model, data, qk, vk)[arm]
        return {
            "t": extra[:, 8].copy(),
            "q": q.copy(),
            "v": v.copy(),
            "q_body_arm": q_body_arm,
            "v_body_arm": v[:, robot.v_body_arm],
            "motor_angles": motor_angles.copy(),
            "motor_velocities": motor_velocities.copy(),
            "wheel_angle": q[:, self._qw].copy(),
            "x_axle": np.column_stack([q[:, self._ix], self._radius + q[:, self._iz]]),
            "cog": cog[:, ::2].copy(),
            "spring_torque": spring,
            "reaction_torque": spring - bias,
            "contact_force": extra[:, 4:6].copy(),
            "slip_velocity": extra[:, 6].copy(),
            "in_contact": extra[:, 7] > 0.0,
            "arm_currents": extra[:, :3].copy(),
            "wheel_current": extra[:, 3].copy(),
        }

    def truth(self) -> GroundTruth:
        """The simulator's state (logging and tests only)."""
        row = np.empty(self.truth_row_size)
        self.write_truth_row(row)
        fields = {k: v[0] for k, v in self.truth_from_rows(row).items()}
        for name in ("t", "wheel_angle", "slip_velocity", "wheel_current"):
            fields[name] = float(fields[name])
        fields["in_contact"] = bool(fields["in_contact"])
        return GroundTruth(**fields)

    def energy(self) -> dict[str, float]:
        """Mechanical energy by part [J]: link kinetic, motor kinetic, gravity, joint springs, contact springs."""
        model, data = self._model, self._data
        link_kinetic = pin.computeKineticEnergy(model, data, self.q, self.v)
        gravity = pin.computePotentialEnergy(model, data, self.q)
        stretch = self.motor_angle - self.q[self._arm]
        cx, cz = self.q[self._ix], self._radius + self.q[self._iz]
        contact = sum(0.5 * self._k_contact * c.depth**2 for c in self.terrain.contacts(cx, cz, self._radius))
        return {
            "link_kinetic": float(link_kinetic),
            "motor_kinetic": float(0.5 * np.sum(self._rotor_inertia * self.motor_velocity**2)),
            "gravity": float(gravity),
            "joint_springs": float(0.5 * np.sum(self._stiffness * stretch**2)),
            "contact": float(contact),
        }


def _rebuilt_plant(robot: TwmmRobot, terrain: Terrain, sensors: SensorParams, dt: float, state: tuple) -> Plant:
    """The plant of :meth:`Plant.__reduce__`: a new one, then the original's buffer, time, noise and last command."""
    plant = Plant(robot, terrain, sensors, dt)
    buffer, t, rng_state, last_command = state
    plant._buffer[:] = buffer
    plant.t = t
    plant._rng.bit_generator.state = rng_state
    plant._last_command = last_command
    return plant


def _finite_vector(name: str, values: object, size: int) -> np.ndarray:
    """``values`` as a float array of ``size`` finite entries, or a one-line ValueError naming ``name``."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"Plant.reset: {name} must be {size} finite numbers, got {values!r}") from None
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        raise ValueError(f"Plant.reset: {name} must be {size} finite numbers, got {values!r}")
    return array


def _kernel_params(robot: TwmmRobot) -> np.ndarray:
    """The plant's parameters in the layout of :mod:`wbc_twmm._plant_kernels` (latched currents zero).

    The friction bounds come from Pinocchio's inertias of the wheel and body links (module docstring): the rim's
    effective mass m_rim = 1/(1/m_w + R²/I_w) and the bearing's relative inertia I_rel = 1/(1/I_w + 1/I_b), with
    I_b = I_b,c + |c_b|²·m_w·m_b/(m_w + m_b) the least inertia the body can show about the axle.
    """
    p, model, k = robot.params, robot.model, _kernels
    wheel, body = (model.inertias[robot.joints[name].joint_id] for name in ("wheel", "body"))
    wheel_mass = wheel.mass
    wheel_inertia = wheel.inertia[1, 1] + wheel_mass * (wheel.lever[0] ** 2 + wheel.lever[2] ** 2)  # about the axle
    lever = body.lever[0] ** 2 + body.lever[2] ** 2
    body_inertia = body.inertia[1, 1] + lever * wheel_mass * body.mass / (wheel_mass + body.mass)
    params = np.zeros(k.P_SIZE)
    c, b = p.contact, p.passive_joint
    params[k.P_RADIUS] = p.wheel_radius
    params[k.P_STIFFNESS], params[k.P_DAMPING] = c.stiffness, c.damping
    params[k.P_FRICTION], params[k.P_SLIP_SCALE] = c.friction, c.slip_velocity_scale
    params[k.P_RIM_MASS] = 1.0 / (1.0 / wheel_mass + p.wheel_radius**2 / wheel_inertia)
    params[k.P_BEARING_COULOMB], params[k.P_BEARING_SCALE] = b.coulomb, b.velocity_scale
    params[k.P_BEARING_VISCOUS] = p.wheel_motor.viscous_friction + b.viscous
    params[k.P_BEARING_INERTIA] = 1.0 / (1.0 / wheel_inertia + 1.0 / body_inertia) if body_inertia > 0.0 else 0.0
    params[k.P_WHEEL_KT] = p.wheel_motor.torque_constant
    for offset, values in (
        (k.P_ARM_STIFFNESS, [a.stiffness for a in p.arm]),
        (k.P_ARM_DAMPING, [a.damping for a in p.arm]),
        (k.P_ROTOR_INERTIA, [a.rotor_inertia for a in p.arm]),
        (k.P_MOTOR_VISCOUS, [a.viscous_friction for a in p.arm]),
        (k.P_ARM_KT, [a.torque_constant for a in p.arm]),
    ):
        params[offset : offset + 3] = values
    return params
