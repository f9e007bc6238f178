"""Joint-space tasks: posture (PD), joint damping (eq 34) and resonance ratio control in the null space (eq 35-37)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from .base import JointSpaceTask, TaskTargetError, actuated_joints
from .checks import finite_vector, gain_vector
from .configuration import Configuration
from .joints import JointSubset, as_subset

Gain = float | Sequence[float] | np.ndarray


class PostureTask(JointSpaceTask):
    """PD on selected joints: q̈_des = q̈_ff + Kp·(q_ref ⊖ q) + Kd·(q̇_ref − q̇) [rad/s²].

    By default the task holds every actuated joint: all joints with a degree of freedom except a free-flyer or
    planar root. Joints whose configuration is not a plain vector (nq ≠ nv: a free flyer, a planar, spherical
    or continuous joint) are allowed: their error is ``pin.difference`` (the tangent vector from q to q_ref, in
    the joint's local frame), so a target is given in the joints' q coordinates (e.g. (cos θ, sin θ) for a
    continuous joint, a unit quaternion for a free flyer).

    Args:
        model: any Pinocchio model.
        joints: the joints to hold; ``None``: the actuated joints (:func:`~wbc_twmm.tasks.base.actuated_joints`).
        kp: [1/s²], scalar or per velocity coordinate.  kd: [1/s].
        weight, movable_joints, name: see :class:`~wbc_twmm.tasks.base.Task`.
    """

    vector_positions_only = False

    def __init__(
        self,
        model: pin.Model,
        joints: JointSubset | Sequence[str] | None = None,
        *,
        kp: Gain = 0.0,
        kd: Gain = 0.0,
        weight: float = 1.0,
        movable_joints: JointSubset | Sequence[str] | None = None,
        name: str = "posture",
    ) -> None:
        joints = actuated_joints(model) if joints is None else joints
        super().__init__(model, joints, name=name, kp=kp, kd=kd, weight=weight, movable_joints=movable_joints)
        self._target: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._lie = any(model.nqs[j] != model.nvs[j] for j in self.joints.joint_ids)

    def set_target(
        self, position: np.ndarray, velocity: np.ndarray | None = None, acceleration: np.ndarray | None = None
    ) -> None:
        """Set q_ref (the joints' nq coordinates), q̇_ref [rad/s] and q̈_ff [rad/s²] (nv each; zero when omitted).

        Raises:
            ValueError: naming the field: a wrong shape, NaN, or a quaternion/complex coordinate not of unit norm.
        """
        zero = np.zeros(self.dim)
        q_ref = finite_vector(f"{self.name}.target position", position, self.joints.nq)
        if self._lie:
            full = pin.neutral(self.model)
            full[self.joints.idx_q] = q_ref
            if not pin.isNormalized(self.model, full, 1e-9):
                raise ValueError(f"{self.name}.target position: its quaternion/(cos, sin) coordinates are not unit")
        self._target = (
            q_ref,
            zero if velocity is None else self._vector("target velocity", velocity),
            zero if acceleration is None else self._vector("target acceleration", acceleration),
        )

    def update(self, configuration: Configuration) -> None:
        """Refresh the error and the desired acceleration."""
        if self._target is None:
            raise TaskTargetError(f"{self.name}: call set_target() before solving")
        q_ref, v_ref, a_ff = self._target
        if self._lie:
            full = configuration.q.copy()
            full[self.joints.idx_q] = q_ref
            self._error = pin.difference(self.model, configuration.q, full)[self._index_v]
        else:
            self._error = q_ref - configuration.q[self._index_q]
        self._error_rate = v_ref - configuration.v[self._index_v]
        self.acceleration = a_ff + self.kp * self._error + self.kd * self._error_rate


class JointDampingTask(JointSpaceTask):
    """Null-space damping (eq 34): q̈_null = K_null·(q̇_cmd − q̇) [rad/s²].

    ``error`` holds the velocity error q̇_cmd − q̇ [rad/s] (``unit`` is ``"rad/s"``); q̇_cmd is zero until
    :meth:`set_target` is called.

    Args:
        model: any Pinocchio model.
        joints: the joints to damp.
        gain: K_null [1/s], scalar or per joint.
        weight, movable_joints, name: see :class:`~wbc_twmm.tasks.base.Task`.
    """

    unit = "rad/s"
    acceleration_unit = "rad/s²"
    vector_positions_only = False  # reads velocities only

    def __init__(
        self,
        model: pin.Model,
        joints: JointSubset | Sequence[str],
        *,
        gain: Gain,
        weight: float = 1.0,
        movable_joints: JointSubset | Sequence[str] | None = None,
        name: str = "damping",
    ) -> None:
        super().__init__(model, joints, name=name, kd=gain, weight=weight, movable_joints=movable_joints)
        self._v_cmd = np.zeros(self.dim)

    def set_target(self, velocity: np.ndarray) -> None:
        """Set q̇_cmd [rad/s] over the task's joints."""
        self._v_cmd = self._vector("target velocity", velocity)

    def update(self, configuration: Configuration) -> None:
        """Refresh the velocity error and the desired acceleration (eq 34)."""
        self._error = self._v_cmd - configuration.v[self._index_v]
        self.acceleration = self.kd * self._error


class ResonanceRatioTask(JointSpaceTask):
    """Resonance ratio control in the null space (eq 35-37), one row per joint.

    On the acting joints: q̈ⁱ = K_pn·(qⁱ_cmd − qⁱ) + K_vn·(q̇ⁱ_cmd − q̇ⁱ) − K_rⁱ·τⁱ_reac (eq 37), with the
    reaction torques τ_reac [N·m] supplied each tick by the caller (e.g. from reaction torque observers). On
    ``zero_joints`` (the paper's passive θ0, eq 36) the row asks q̈ = 0. With the acting and zero joints covering
    all of the stack's joints, the task is the paper's q̈_null (eq 35).

    Args:
        model: any Pinocchio model.
        joints: the joints the resonance ratio control acts on (the arm joints).
        kpn: K_pn [1/s²], scalar or per acting joint.
        kvn: K_vn [1/s].
        kr: K_r [rad/(s²·N·m)]: reaction-torque feedback gain.
        zero_joints: joints whose row is q̈ = 0 (eq 36), appended after ``joints``.
        weight, movable_joints, name: see :class:`~wbc_twmm.tasks.base.Task`.

    Raises:
        ValueError: unknown joints, a joint both acting and zero, bad gains.
    """

    def __init__(
        self,
        model: pin.Model,
        joints: JointSubset | Sequence[str],
        *,
        kpn: Gain,
        kvn: Gain,
        kr: Gain,
        zero_joints: Sequence[str] = (),
        weight: float = 1.0,
        movable_joints: JointSubset | Sequence[str] | None = None,
        name: str = "rrc",
    ) -> None:
        acting = as_subset(model, joints, f"{name}.joints")
        assert acting is not None
        zero_joints = (zero_joints,) if isinstance(zero_joints, str) else tuple(zero_joints)
        both = set(acting.names) & set(zero_joints)
        if both:
            raise ValueError(f"{name}.zero_joints: {sorted(both)} are also acting joints")
        rows = (*acting.names, *zero_joints)
        n_act = acting.nv
        super().__init__(model, rows, name=name, weight=weight, movable_joints=movable_joints)
        self.acting_joints = acting
        self._n_act = n_act
        kpn_v, kvn_v, kr_v = (
            np.concatenate([gain_vector(f"{name}.{f}", g, n_act), np.zeros(self.dim - n_act)])
            for f, g in (("kpn", kpn), ("kvn", kvn), ("kr", kr))
        )
        self.kp, self.kd, self.kr = kpn_v, kvn_v, kr_v
        self._target: tuple[np.ndarray, np.ndarray] | None = None
        self._tau = np.zeros(self.dim)
        self._errors: tuple[np.ndarray, np.ndarray] | None = None  # (q_cmd − q, q̇_cmd − q̇), zero rows unmasked
        self._kernel = None  # tasks._kernels.rrc_law (eq 37), imported at the first update (numba)

    def set_target(self, position: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """Set q_cmd [rad] and q̇_cmd [rad/s] (zero if omitted) over the acting joints."""
        n = self._n_act
        pos = np.zeros(self.dim)
        vel = np.zeros(self.dim)
        pos[:n] = finite_vector(f"{self.name}.target position", position, n)
        if velocity is not None:
            vel[:n] = finite_vector(f"{self.name}.target velocity", velocity, n)
        self._target = (pos, vel)

    def set_reaction_torque(self, tau_reac: np.ndarray) -> None:
        """Set τ_reac [N·m] over the acting joints, for this tick (eq 37)."""
        self._tau[: self._n_act] = finite_vector(f"{self.name}.tau_reac", tau_reac, self._n_act)

    def set_gains(self, kp: Gain, kd: Gain | None = None) -> None:
        """Set K_pn [1/s²] and optionally K_vn [1/s] over the acting joints."""
        n = self._n_act
        self.kp[:n] = gain_vector(f"{self.name}.kpn", kp, n)
        if kd is not None:
            self.kd[:n] = gain_vector(f"{self.name}.kvn", kd, n)

    def set_reaction_gain(self, kr: Gain) -> None:
        """Set K_r [rad/(s²·N·m)] over the acting joints (eq 37), e.g. for the load the arm was found to carry."""
        self.kr[: self._n_act] = gain_vector(f"{self.name}.kr", kr, self._n_act)

    def update(self, configuration: Configuration) -> None:
        """Refresh the desired acceleration (eq 35-37); the errors are formed when read.

        On the zero joints the gains are zero, so their rows come out as exactly 0 without masking.
        """
        if self._target is None:
            raise TaskTargetError(f"{self.name}: call set_target() before solving")
        q_cmd, v_cmd = self._target
        kernel = self._kernel
        if kernel is None:
            from ._kernels import rrc_law as kernel

            self._kernel = kernel
        error, error_rate, self.acceleration = np.empty((3, self.dim))
        q, v = configuration.q[self._index_q], configuration.v[self._index_v]
        kernel(self.kp, self.kd, self.kr, q_cmd, v_cmd, q, v, self._tau, error, error_rate, self.acceleration)
        self._errors = (error, error_rate)

    @property
    def error(self) -> np.ndarray:
        """q_cmd − q [rad] on the acting joints, 0 on the zero joints (as of the last update)."""
        return self._masked(0)

    @property
    def error_rate(self) -> np.ndarray:
        """q̇_cmd − q̇ [rad/s] on the acting joints, 0 on the zero joints (as of the last update)."""
        return self._masked(1)

    def _masked(self, which: int) -> np.ndarray:
        if self._errors is None:
            return np.zeros(self.dim)
        value = self._errors[which].copy()
        value[self._n_act :] = 0.0
        return value
