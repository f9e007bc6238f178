"""Stabilisation of the passive joint through the wheel (paper Section V-B, eq 38-47), and the drive profile.

Driving: the robot accelerates by leaning its COG ahead of the axle. For the drive profile's acceleration ẍ_cmd the
controller shifts the COG command by :func:`cog_lean_per_acceleration`·ẍ_cmd and the body-angle command of eq 40
by the same lean over the COG height, and the wheel gets ẍ_cmd/R as feed-forward: along the profile every loop
agrees. Feedback on the position error (with an integral) makes the robot arrive, by two paths: into the
acceleration itself (:meth:`WheelStabiliser.demand`, ``Gains.kpa``, ``Gains.kia``: the loops then agree on the
corrected acceleration ẍ_dem, the COG leaning into it), and into the wheel alone (``Gains.kpx``, ``kvx``, ``kix``,
which must first tilt the body). (The paper does not say how its robot was driven over the 3.8 m.)

One tick of :class:`WheelStabiliser`:

1. eq 40 with the gravity sign of eq 38 corrected (see ``docs/errata.md``), the drive feed-forward and feedback:
   θ̈w* = K_pd·(θ0 − θ0cmd) + K_vd·(θ̇0 − θ̇0cmd) + ẍ_cmd/R + (drive feedback) + θ̈w,int, where θ̈w,int cancels
   the arm's reaction on the body (eq 40's last term, see :func:`interaction_coefficients`). Optionally
   (``Gains.kvd_hf`` > 0, not in the paper) K_vd acts as K_vd + K_vd,hf·s/(s + ω_c) on θ̇0 − θ̇0cmd: the body is
   damped harder above ω_c, where plate edges shake it, while the slow drive loop keeps the damping it was
   designed with (a larger K_vd alone slows and undamps the drive loop; ``docs/controller.md``);
2. eq 43-44: θ̇w_cmd and θw_cmd integrate θ̈w*;
3. eq 45-47 in wheel angles: θ̈w_ref = θ̈w* + K_p·(θw_cmd − θw) + K_v·(θ̇w_cmd − θ̇w). The feed-forward θ̈w* is
   not printed in eq 47; without it the wheel lags its own command by the PD's time constant.

θw is the absolute wheel angle (x = R·θw): the encoder (wheel relative to the body) plus the body angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .gains import Gains
from .model import TwmmRobot


def _rolling_rows(robot: TwmmRobot, q_body_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, rolling, body): the rigid mass matrix at the pose, the velocity of θ̇w = 1 with x = R·θw, e_body."""
    model = robot.model
    mass = pin.crba(model, robot.data, robot.configuration(np.asarray(q_body_arm, dtype=float)))
    mass = np.triu(mass) + np.triu(mass, 1).T
    j = robot.joints
    rolling = np.zeros(model.nv)
    rolling[j["base_x"].idx_v] = robot.params.wheel_radius
    rolling[j["wheel"].idx_v] = 1.0
    body = np.zeros(model.nv)
    body[j["body"].idx_v] = 1.0
    return mass, rolling, body


def wheel_motor_inertia(robot: TwmmRobot, q_body_arm: np.ndarray) -> float:
    """Inertia the wheel motor drives, in its own (wheel-relative-to-body) angle, at high frequency [kg·m²].

    The motor's torque acts +τ on the wheel and −τ on the body. Under the rolling constraint the reduced inertia
    of (θw, θ0, θ1, θ2, θ3) is M_r; with u = e_w − e_0, the motor's angle θw − θ0 accelerates by uᵀ·M_r⁻¹·u·τ.
    The arm joints are left free: above the arm's resonances (15-70 rad/s) the flexible joints pass no torque, so
    this is the smallest inertia the motor meets, the safe nominal inertia of its DOB (a larger one makes the
    acceleration loop over-correct: ``docs/controller.md``, the closed-loop certificate).
    """
    mass, rolling, body = _rolling_rows(robot, q_body_arm)
    basis = np.column_stack([rolling, body, *(np.eye(robot.model.nv)[i] for i in robot.v_arm)])
    reduced_inverse = np.linalg.inv(basis.T @ mass @ basis)
    u = np.zeros(basis.shape[1])
    u[0], u[1] = 1.0, -1.0
    return float(1.0 / (u @ reduced_inverse @ u))


def cog_lean_per_acceleration(robot: TwmmRobot, q_body_arm: np.ndarray) -> float:
    """G_x offset that lets the robot accelerate at ẍ with every upper-body angle steady [m per m/s²].

    The τ-free sum of the wheel and body rows (see :func:`interaction_coefficients`) at rest with θ̈0 = q̈a = 0
    reads c_w·ẍ/R + g_0 = 0, and the body row's gravity term is g_0 = −M·g·G_x (M: body + arm mass). Hence
    G_x = c_w·ẍ/(R·M·g): the COG must lead the axle, as a cyclist leans into an acceleration.
    """
    mass, rolling, body = _rolling_rows(robot, q_body_arm)
    c_w = (rolling + body) @ mass @ rolling
    upper = robot.upper_mass
    return float(c_w / (robot.params.wheel_radius * upper * robot.params.gravity))


def interaction_coefficients(robot: TwmmRobot, q_body_arm: np.ndarray) -> np.ndarray:
    """Wheel acceleration per unit arm acceleration that leaves the body's acceleration unchanged [rad/rad].

    Under the rolling constraint, the sum of the wheel and body rows of the dynamics is free of the wheel
    motor's torque (it acts +τ on the wheel, −τ on the body): c_w·θ̈w + c_0·θ̈0 + c_a·q̈a + h = 0. A wheel
    acceleration −(c_a/c_w)·q̈a therefore cancels the arm's effect on θ̈0. This is the model-based form of
    eq 40's interactive term −M1·l_d·θ̈d/((m0 + M1)·R), which is its point-mass, small-angle approximation.

    Args:
        robot: the nominal model.
        q_body_arm: the pose (θ0..θ3) [rad] at which the rows are evaluated.

    Returns:
        −c_a/c_w, shape (3,).
    """
    mass, rolling, body = _rolling_rows(robot, q_body_arm)
    summed_row = (rolling + body) @ mass  # wheel row (projected on the rolling) + body row
    return -summed_row[robot.v_arm] / (summed_row @ rolling)


@dataclass(frozen=True)
class DriveProfile:
    """A minimum-jerk forward drive: from 0 to ``distance`` [m] over ``duration`` [s], starting at ``start`` [s]."""

    distance: float = 3.8
    duration: float = 8.0
    start: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.distance) and math.isfinite(self.start)):
            raise ValueError("DriveProfile.distance and start must be finite")
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(f"DriveProfile.duration must be positive, got {self.duration!r}")

    def sample(self, t: float) -> tuple[float, float, float, float]:
        """(x [m], ẋ [m/s], ẍ [m/s²], x⃛ [m/s³]) of the command at time ``t``.

        The quintic x = d·(10s³ − 15s⁴ + 6s⁵), s = (t − start)/duration clipped to [0, 1], and its derivatives,
        computed by :func:`wbc_twmm._observer_kernels.drive_sample`.
        """
        return _kernels().drive_sample(self.distance, self.duration, self.start, float(t))

    @property
    def end(self) -> float:
        """When the command arrives [s]."""
        return self.start + self.duration


class WheelStabiliser:
    """The wheel's acceleration reference from the body angle and the drive command (module docstring).

    The arithmetic of each tick is :mod:`wbc_twmm._observer_kernels`' ``wheel_update``, ``wheel_demand`` and
    ``drive_feedback`` (the controller's fused tick calls the same kernels on this object's arrays).

    Args:
        gains: K_pd, K_vd, K_px, K_vx, K_ix, K_p, K_v and the period.
        wheel_radius: the radius the wheel rolls at [m]: x = radius·θw (the controller gives the loaded rolling
            radius, :attr:`~wbc_twmm.model.TwmmRobot.rolling_radius`).
        interaction: −c_a/c_w of :func:`interaction_coefficients` (zeros disable the interactive term).
        lean_angle: body angle per unit forward acceleration [rad per m/s²]: θ0cmd = lean_angle·ẍ_cmd. The paper
            commands θ0cmd = 0 (standing still, it is 0 here too); driving, the body leans the COG where the
            acceleration needs it (:func:`cog_lean_per_acceleration` divided by the COG height).
    """

    def __init__(self, gains: Gains, wheel_radius: float, interaction: np.ndarray, lean_angle: float = 0.0) -> None:
        k = _kernels()
        self.gains = gains
        self.interaction = np.asarray(interaction, dtype=float)
        params = np.zeros(k.WHEEL_PARAMS)
        params[[k.KPD, k.KVD, k.KP, k.KV, k.PERIOD]] = gains.kpd, gains.kvd, gains.kp, gains.kv, gains.period
        params[[k.KPX, k.KVX, k.KIX, k.KPA, k.KIA]] = gains.kpx, gains.kvx, gains.kix, gains.kpa, gains.kia
        params[k.KVD_HF] = gains.kvd_hf
        params[k.CORNER_STEP] = -math.expm1(-gains.kvd_hf_corner * gains.period)  # exact for a held input
        self._params, self._index = params, k
        self.radius = wheel_radius
        self.lean_angle = lean_angle
        self._state = np.zeros(4)  # θw_cmd, θ̇w_cmd, ∫(x − x_cmd)dt, body-rate low-pass (see state_vector)
        self._update, self._demand, self._feedback = k.wheel_update, k.wheel_demand, k.drive_feedback

    @property
    def radius(self) -> float:
        """The rolling radius of the odometry x = radius·θw [m]."""
        return float(self._params[self._index.RADIUS])

    @radius.setter
    def radius(self, value: float) -> None:
        self._params[self._index.RADIUS] = value

    @property
    def lean_angle(self) -> float:
        """θ0cmd per unit forward acceleration [rad per m/s²]."""
        return float(self._params[self._index.LEAN])

    @lean_angle.setter
    def lean_angle(self, value: float) -> None:
        self._params[self._index.LEAN] = value

    def _state_field(index: int, doc: str):  # noqa: N805
        def get(self) -> float:
            return float(self._state[index])

        def put(self, value: float) -> None:
            self._state[index] = value

        return property(get, put, doc=doc)

    angle_command = _state_field(0, "θw_cmd of eq 44 [rad].")
    rate_command = _state_field(1, "θ̇w_cmd of eq 43 [rad/s].")
    position_error_integral = _state_field(2, "∫(x − x_cmd)dt [m·s].")
    body_rate_lowpass = _state_field(3, "Low-pass of θ̇0 − θ̇0cmd at ω_c [rad/s]; the high-pass is its complement.")
    del _state_field

    def reset(self, wheel_angle: float, wheel_rate: float = 0.0) -> None:
        """Start the integrated command (eq 43) at the wheel's present state, with the body at rest."""
        self._state[:] = (wheel_angle, wheel_rate, 0.0, 0.0)

    def state_vector(self) -> np.ndarray:
        """θw_cmd [rad], θ̇w_cmd [rad/s] (eq 43), ∫(x − x_cmd)dt [m·s] and the body-rate low-pass [rad/s]."""
        return self._state.copy()

    def load_state_vector(self, state: np.ndarray) -> None:
        """Restore a :meth:`state_vector`."""
        self._state[:] = np.asarray(state, dtype=float)[:4]

    def _adopt(self, buffer: np.ndarray) -> None:
        """Keep the state in ``buffer`` (a view of the controller's array), starting from now."""
        buffer[:] = self._state
        self._state = buffer

    def demand(
        self, wheel_angle: float, wheel_rate: float, drive: tuple[float, float, float, float]
    ) -> tuple[float, float, float, float]:
        """The drive command with its acceleration corrected by the drive error: (x_cmd, ẋ_cmd, ẍ_dem, x⃛_dem).

        ẍ_dem = ẍ_cmd − K_pa·e − K_ia·∫e dt with e = x − x_cmd, and x⃛_dem = x⃛_cmd − K_pa·ė − K_ia·e its time
        derivative (the controller leads the COG and body-angle commands with it). The integral is the one
        :meth:`drive_feedback` advances; this call only reads it.

        Args:
            wheel_angle: absolute θw [rad].
            wheel_rate: absolute θ̇w [rad/s].
            drive: (x_cmd [m], ẋ_cmd [m/s], ẍ_cmd [m/s²], x⃛_cmd [m/s³]) of the drive profile.
        """
        return self._demand(self._params, self._state, float(wheel_angle), float(wheel_rate), *map(float, drive))

    def drive_feedback(self, wheel_angle: float, wheel_rate: float, drive: tuple[float, float, float, float]) -> float:
        """Wheel acceleration feedback on the drive error [rad/s²], x = R·θw; advances the error's integral.

        K_px·(x − x_cmd) + K_vx·(ẋ − ẋ_cmd) + K_ix·∫(x − x_cmd)dt.

        The signs are those of an inverted pendulum on a cart (non-minimum phase): a robot behind its command first
        backs its wheel to tilt the body forward, so K_px and K_vx are positive.

        Args:
            wheel_angle: absolute θw [rad].
            wheel_rate: absolute θ̇w [rad/s].
            drive: (x_cmd [m], ẋ_cmd [m/s], ẍ_cmd [m/s²], x⃛_cmd [m/s³]) of the drive profile.
        """
        x_cmd, v_cmd = float(drive[0]), float(drive[1])
        return self._feedback(self._params, self._state, float(wheel_angle), float(wheel_rate), x_cmd, v_cmd)

    def update(
        self,
        body_angle: float,
        body_rate: float,
        wheel_angle: float,
        wheel_rate: float,
        drive: tuple[float, float, float, float],
        arm_acceleration: np.ndarray | list[float],
    ) -> float:
        """One control tick: the wheel acceleration reference θ̈w_ref [rad/s²].

        Args:
            body_angle: θ0 [rad] (inclinometer).
            body_rate: θ̇0 [rad/s] (gyro).
            wheel_angle: absolute θw [rad].
            wheel_rate: absolute θ̇w [rad/s].
            drive: (x_cmd [m], ẋ_cmd [m/s], ẍ [m/s²], x⃛ [m/s³]): the drive profile's command, or its
                :meth:`demand`.
            arm_acceleration: the arm's acceleration references (θ̈1..θ̈3) [rad/s²] of this tick.
        """
        arm = np.asarray(arm_acceleration, dtype=float)
        if arm.shape != self.interaction.shape:
            raise ValueError(f"arm_acceleration must have shape {self.interaction.shape}, got {arm.shape}")
        return self._update(
            self._params, self.interaction, self._state, float(body_angle), float(body_rate), float(wheel_angle),
            float(wheel_rate), *map(float, drive), arm,
        )  # fmt: skip


def _kernels():
    """The compiled kernels of the drive profile and the wheel stabiliser (imports numba on first use)."""
    from . import _observer_kernels

    return _observer_kernels
