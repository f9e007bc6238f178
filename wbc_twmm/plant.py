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
  as an external force on the wheel joint: normal F_n = max(0, k·δ + c·δ̇), tangential −μ·F_n·tanh(v_slip/v_s).

Each arm motor obeys J_m·θ̈m = K_t·sat(i) − τs − D·θ̇m (the flexible-joint model of Spong: the rotor's gyroscopic
coupling with the link is neglected, as is usual for geared motors).

Time stepping is semi-implicit (symplectic) Euler at ``dt`` (0.1 ms by default): velocities from the
accelerations, then positions from the new velocities. ``tests/test_plant.py`` shows its energy behaviour.

The controller sees only :meth:`Plant.measure` (encoders, inclinometer/gyro, currents). :meth:`Plant.truth`
exposes the simulator's internal state for logging and tests only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .model import TwmmRobot
from .terrain import Terrain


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
    """

    t: float
    motor_angles: np.ndarray
    wheel_angle: float
    body_angle: float
    body_rate: float
    arm_currents: np.ndarray
    wheel_current: float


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

    def __post_init__(self) -> None:
        for name in ("motor_encoder_resolution", "wheel_encoder_resolution"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"SensorParams.{name} must be >= 0 (0: no quantisation), got {value!r}")
        for name in ("body_angle_noise", "body_rate_noise", "current_noise"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"SensorParams.{name} must be a non-negative standard deviation, got {value!r}")
        for name in ("body_angle_bias", "body_rate_bias"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"SensorParams.{name} must be finite")
        h = self.inclinometer_height
        if h is not None and not (math.isfinite(h) and h >= 0.0):
            raise ValueError(f"SensorParams.inclinometer_height must be None or >= 0 [m], got {h!r}")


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
        p = robot.params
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
        # One contiguous state S = [q (nv), θm (3), v (nv), θ̇m (3), 1]; q, v and the motor states are views of it.
        # The trailing 1 lets one matrix product add the terms fixed by the latched command.
        n = nv + 3
        self._state = np.zeros(2 * n + 1)
        self.q, self.motor_angle = self._state[:nv], self._state[nv:n]
        self.v, self.motor_velocity = self._state[n : n + nv], self._state[n + nv : 2 * n]
        self._positions, self._velocities = self._state[:n], self._state[n : 2 * n]
        self._forces = np.zeros(n)  # link-side generalised forces, then motor accelerations
        self._acc = np.zeros(n)
        self._link_forces, self._motor_forces = self._forces[:nv], self._forces[nv:]
        self._link_acc, self._motor_acc = self._acc[:nv], self._acc[nv:]
        self._scratch = np.zeros(n)
        self._radius = p.wheel_radius
        self._wheel_kt = p.wheel_motor.torque_constant
        self._wheel_limit = p.wheel_motor.current_limit
        self._bearing_coulomb = p.passive_joint.coulomb
        self._bearing_vscale = p.passive_joint.velocity_scale
        c = p.contact
        self._k_contact, self._c_contact = c.stiffness, c.damping
        self._mu, self._vslip = c.friction, c.slip_velocity_scale
        self._rng = np.random.default_rng(self.sensors.seed)
        self._build_linear_forces()
        self._last_command: Command | None = None
        self._arm_current = np.zeros(3)
        self._wheel_current = 0.0
        self.contact = _ContactState(0.0, 0.0, 0.0, 0.0)
        self.reset()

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
            forward_speed: initial rolling speed ẋ = R·θ̇w [m/s].
        """
        robot, p = self.robot, self.robot.params
        if q_body_arm is None:
            q_body_arm = np.array([0.0, *p.nominal_arm_pose])
        sag = robot.static_sag
        self._state[:] = 0.0
        self._state[-1] = 1.0
        self.q[:] = robot.configuration(np.asarray(q_body_arm, dtype=float), x=x, z=self.terrain.height(x) - sag)
        self.q[robot.joints["wheel"].idx_q] = x / p.wheel_radius
        if v_body_arm is not None:
            self.v[robot.v_body_arm] = v_body_arm
        self.v[self._ix] = forward_speed
        self.v[self._iw] = forward_speed / p.wheel_radius
        gravity = pin.computeGeneralizedGravity(self._model, self._data, self.q)
        self.motor_angle[:] = self.q[robot.q_body_arm[1:]] + gravity[self._arm] / self._stiffness
        self.motor_velocity[:] = self.v[self._arm]
        self.t = 0.0
        self._last_command = None
        self.apply(Command(gravity[self._arm] / self._arm_kt, 0.0))
        self._contact_force(self.q.tolist(), self.v.tolist())

    # -- dynamics --------------------------------------------------------------------------------------------
    def apply(self, command: Command) -> None:
        """Latch a command (zero-order hold): the amplifiers deliver the saturated currents until the next one.

        Raises:
            ValueError: a current that is not finite (the amplifier would be asked for nonsense).
        """
        arm = np.asarray(command.arm_currents, dtype=float)
        if arm.shape != (3,) or not np.all(np.isfinite(arm)) or not math.isfinite(command.wheel_current):
            raise ValueError(f"command currents must be finite, arm shape (3,): got {command!r}")
        np.clip(arm, -self._arm_limit, self._arm_limit, out=self._arm_current)
        self._wheel_current = min(max(float(command.wheel_current), -self._wheel_limit), self._wheel_limit)
        wheel_torque = self._wheel_kt * self._wheel_current
        constant = self._linear[:, -1]  # the column that multiplies the state's trailing 1
        constant[self._nv :] = self._arm_kt * self._arm_current / self._rotor_inertia
        constant[self._iw] = wheel_torque
        constant[self._ib] = -wheel_torque
        self._last_command = command

    def step(self, command: Command | None = None, dt: float | None = None) -> None:
        """Advance one physics step of ``dt`` (the plant's own step by default), holding ``command``.

        Passing the same command object again (zero-order hold) skips re-validating it.
        """
        if command is not None and command is not self._last_command:
            self.apply(command)
        h = self.dt if dt is None else dt
        forces = self._forces
        np.dot(self._linear, self._state, out=forces)
        state = self._state.tolist()
        q, v = state, state[self._nv + 3 :]
        coulomb = self._bearing_coulomb * math.tanh((v[self._iw] - v[self._ib]) / self._bearing_vscale)
        forces[self._iw] -= coulomb  # the bearing's Coulomb friction: on the wheel, and its reaction on the body
        forces[self._ib] += coulomb
        self._contact_force(q, v)
        np.copyto(self._link_acc, pin.aba(self._model, self._data, self.q, self.v, self._link_forces, self._fext))
        np.copyto(self._motor_acc, self._motor_forces)
        np.multiply(self._acc, h, out=self._scratch)
        self._velocities += self._scratch
        np.multiply(self._velocities, h, out=self._scratch)
        self._positions += self._scratch
        self.t += h

    def _build_linear_forces(self) -> None:
        """The generalised forces that are affine in the state, as one matrix: forces = A·[S, 1].

        Rows 0..nv-1 are link-side generalised forces (arm springs and dampers, the viscous friction between wheel
        and body: the wheel motor's and the passive joint's); rows nv..nv+2 are the arm motor accelerations
        (J_m·θ̈m = K_t·i − τs − D·θ̇m).
        """
        p, nv = self.robot.params, self._nv
        n = nv + 3
        A = np.zeros((n, 2 * n + 1))  # the last column holds the command's terms, written by apply()
        for k, (idx, act) in enumerate(zip(self._arm, p.arm, strict=True)):
            m = nv + k
            for row, sign, scale in ((idx, 1.0, 1.0), (m, -1.0, 1.0 / act.rotor_inertia)):
                # row's share of the spring torque τs = K·(θm − q) + c·(θ̇m − q̇)
                A[row, m] += sign * scale * act.stiffness
                A[row, idx] -= sign * scale * act.stiffness
                A[row, n + m] += sign * scale * act.damping
                A[row, n + idx] -= sign * scale * act.damping
            A[m, n + m] -= act.viscous_friction / act.rotor_inertia
        bw, iw, ib = p.wheel_motor.viscous_friction + p.passive_joint.viscous, self._iw, self._ib
        A[iw, n + iw] -= bw
        A[iw, n + ib] += bw
        A[ib, n + iw] += bw
        A[ib, n + ib] -= bw
        self._linear = A
        self._stiffness = np.array([a.stiffness for a in p.arm])
        self._damping = np.array([a.damping for a in p.arm])
        self._rotor_inertia = np.array([a.rotor_inertia for a in p.arm])
        self._arm_kt = np.array([a.torque_constant for a in p.arm])
        self._arm_limit = np.array([a.current_limit for a in p.arm])

    def _contact_force(self, q: list[float], v: list[float]) -> None:
        """Terrain force on the wheel, written into the wheel joint's external force (local frame)."""
        radius, k, c_n, mu, v_s = self._radius, self._k_contact, self._c_contact, self._mu, self._vslip
        cx, cz = q[self._ix], radius + q[self._iz]
        vx, vz, omega = v[self._ix], v[self._iz], v[self._iw]
        fx = fz = moment = slip_weighted = depth_max = 0.0
        for px, pz, nx, nz, depth in self.terrain.contacts(cx, cz, radius):
            rx, rz = px - cx, pz - cz  # from the wheel centre to the contact point
            # velocity of the wheel's material point at the contact: v_centre + ω ŷ × r
            ux, uz = vx + omega * rz, vz - omega * rx
            normal = k * depth - c_n * (ux * nx + uz * nz)
            if normal <= 0.0:
                continue
            slip = ux * nz - uz * nx  # along the tangent (n_z, −n_x), +x on a flat floor
            friction = -mu * normal * math.tanh(slip / v_s)
            gx, gz = normal * nx + friction * nz, normal * nz - friction * nx
            fx += gx
            fz += gz
            moment += rz * gx - rx * gz  # y component of r × F
            slip_weighted += slip * normal
            depth_max = max(depth_max, depth)
        # The force acts at the wheel joint's origin (the axle), expressed in the wheel's rotating frame.
        angle = q[self._iw]
        cos, sin = math.cos(angle), math.sin(angle)
        force = self._wheel_force
        force[0] = cos * fx - sin * fz
        force[2] = sin * fx + cos * fz
        force[4] = moment
        self.contact = _ContactState(fx, fz, slip_weighted / fz if fz > 0.0 else 0.0, depth_max)

    def state_vector(self) -> np.ndarray:
        """The plant's dynamic state: [q, θm, v, θ̇m, latched arm currents, latched wheel current] (a copy)."""
        return np.concatenate([self._state[:-1], self._arm_current, [self._wheel_current]])

    def load_state_vector(self, state: np.ndarray) -> None:
        """Restore a :meth:`state_vector` (the latched currents are re-applied, so they saturate as usual)."""
        n = self._state.size - 1
        self._state[:n] = state[:n]
        self._last_command = None
        self.apply(Command(np.array(state[n : n + 3]), float(state[n + 3])))
        self._contact_force(self.q.tolist(), self.v.tolist())

    # -- sensors ---------------------------------------------------------------------------------------------
    def measure(self) -> Measurement:
        """What the sensors give now: encoders, inclinometer, gyro, currents (nothing else)."""
        s, rng = self.sensors, self._rng
        theta0, rate0 = float(self.q[self._qb]), float(self.v[self._ib])
        wheel_rel = float(self.q[self._qw]) - theta0
        body_angle = theta0 + s.body_angle_bias
        if s.inclinometer_height is not None:
            body_angle -= self._apparent_vertical(theta0, rate0, s.inclinometer_height)
        body_rate = rate0 + s.body_rate_bias
        arm_currents = self._arm_current.copy()
        wheel_current = self._wheel_current
        if s.body_angle_noise:
            body_angle += s.body_angle_noise * rng.standard_normal()
        if s.body_rate_noise:
            body_rate += s.body_rate_noise * rng.standard_normal()
        if s.current_noise:
            arm_currents += s.current_noise * rng.standard_normal(3)
            wheel_current += s.current_noise * rng.standard_normal()
        return Measurement(
            t=self.t,
            motor_angles=_quantise(self.motor_angle, s.motor_encoder_resolution),
            wheel_angle=float(_quantise(wheel_rel, s.wheel_encoder_resolution)),
            body_angle=float(body_angle),
            body_rate=float(body_rate),
            arm_currents=arm_currents,
            wheel_current=float(wheel_current),
        )

    def _apparent_vertical(self, theta0: float, rate0: float, height: float) -> float:
        """Tilt of the specific force at a point ``height`` above the axle on the body [rad] (last step's acc.)."""
        acc = self._link_acc
        body_acc = float(acc[self._ib])
        sin0, cos0 = math.sin(theta0), math.cos(theta0)
        a_x = float(acc[self._ix]) + height * (body_acc * cos0 - rate0 * rate0 * sin0)
        a_z = float(acc[self._iz]) - height * (body_acc * sin0 + rate0 * rate0 * cos0)
        return math.atan2(a_x, a_z + self.robot.params.gravity)

    # -- ground truth ----------------------------------------------------------------------------------------
    @property
    def truth_row_size(self) -> int:
        """Length of a :meth:`write_truth_row` row."""
        return self._state.size + 8  # the state without its trailing 1, then 3 + 6 entries

    def write_truth_row(self, out: np.ndarray) -> None:
        """Copy the simulator's raw state into ``out`` (shape (truth_row_size,)), cheaply, e.g. once per tick.

        Layout: [q, θm, v, θ̇m, arm currents (3), wheel current, F_x, F_z, slip, penetration, t]. Turn rows into
        ground-truth quantities with :meth:`truth_from_rows`.
        """
        n = self._state.size - 1
        out[:n] = self._state[:n]
        out[n : n + 3] = self._arm_current
        c = self.contact
        out[n + 3 :] = (self._wheel_current, c.force_x, c.force_z, c.slip, c.penetration, self.t)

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
        spring = self._stiffness * (motor_angles - q[:, arm]) + self._damping * (motor_velocities - v[:, arm])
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


def _quantise(values: np.ndarray | float, resolution: float) -> np.ndarray:
    """The encoder reading of ``values``: the nearest step of ``resolution`` (0: unquantised), as a new array."""
    if resolution == 0.0:
        return np.array(values, dtype=float)
    return np.round(values / resolution) * resolution
