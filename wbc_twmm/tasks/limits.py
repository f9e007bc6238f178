"""Bounds for the QP: joint accelerations, positions and velocities (as acceleration bounds), and joint torques.

Position and velocity limits become acceleration bounds over a horizon h [s] (one control period or a few):
q + q̇·h + ½·q̈·h² ∈ [q_min, q_max] and q̇ + q̈·h ∈ [−q̇_max, q̇_max]. Torque limits go through the equation of
motion M(q)·q̈ + h(q, q̇) = Sᵀ·τ: actuated rows bound τ, passive rows (joints without a motor) must give τ = 0,
which makes the system underactuated.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .checks import positive
from .joints import JointSubset, as_subset

ArrayLike = float | Sequence[float] | np.ndarray


def _broadcast(field: str, value: ArrayLike | None, size: int, default: float) -> np.ndarray:
    if value is None:
        return np.full(size, default)
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ValueError(f"{field} must be a scalar or have shape ({size},), got shape {arr.shape}")
    if np.isnan(arr).any():
        raise ValueError(f"{field} must not contain NaN, got {arr}")
    return arr


@dataclass
class JointLimits:
    """Limits on the stack's joints (the joints the stack solves for, in its order); ``None`` means none.

    Attributes:
        qdd_min: lower acceleration bound [rad/s²], scalar or per joint; default −qdd_max.
        qdd_max: upper acceleration bound [rad/s²].
        q_min: lower position limit [rad]. q_max: upper position limit [rad].
        v_max: velocity limit |q̇| ≤ v_max [rad/s].
        horizon: h [s] over which position and velocity limits are anticipated.
    """

    qdd_max: ArrayLike | None = None
    qdd_min: ArrayLike | None = None
    q_min: ArrayLike | None = None
    q_max: ArrayLike | None = None
    v_max: ArrayLike | None = None
    horizon: float = 0.01

    @classmethod
    def from_model(
        cls, model: pin.Model, joints: JointSubset | Sequence[str], qdd_max: ArrayLike, horizon: float = 0.01
    ) -> JointLimits:
        """Position and velocity limits read from the model (URDF ``<limit>``) plus acceleration limits."""
        subset = as_subset(model, joints, "joints")
        assert subset is not None
        return cls(
            qdd_max=qdd_max,
            q_min=model.lowerPositionLimit[subset.idx_q],
            q_max=model.upperPositionLimit[subset.idx_q],
            v_max=model.velocityLimit[subset.idx_v],
            horizon=horizon,
        )

    def compile(self, n: int) -> _CompiledLimits:
        """Validated arrays for ``n`` joints.

        Raises:
            ValueError: naming the field, for a wrong size, NaN, an empty interval or a non-positive horizon.
        """
        hi = _broadcast("limits.qdd_max", self.qdd_max, n, np.inf)
        lo = _broadcast("limits.qdd_min", self.qdd_min, n, -np.inf) if self.qdd_min is not None else -hi
        q_lo = _broadcast("limits.q_min", self.q_min, n, -np.inf)
        q_hi = _broadcast("limits.q_max", self.q_max, n, np.inf)
        v_max = _broadcast("limits.v_max", self.v_max, n, np.inf)
        for field, low, high in (("qdd", lo, hi), ("q", q_lo, q_hi)):
            if (low > high).any():
                raise ValueError(f"limits.{field}_min must not exceed limits.{field}_max")
        if (v_max < 0).any():
            raise ValueError("limits.v_max must be non-negative")
        return _CompiledLimits(lo, hi, q_lo, q_hi, v_max, positive("limits.horizon", self.horizon))


@dataclass
class _CompiledLimits:
    qdd_lo: np.ndarray
    qdd_hi: np.ndarray
    q_lo: np.ndarray
    q_hi: np.ndarray
    v_max: np.ndarray
    horizon: float

    def __post_init__(self) -> None:
        # Without position and velocity limits the bounds are the acceleration bounds themselves (ordered, so
        # never relaxed): returned without arithmetic on infinities.
        self._acceleration_only = bool(
            np.all(self.q_lo == -np.inf) and np.all(self.q_hi == np.inf) and np.all(self.v_max == np.inf)
        )
        self._never_relaxed = np.zeros(len(self.qdd_lo), dtype=bool)

    def acceleration_bounds(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lb, ub, relaxed): bounds on q̈ [rad/s²] at state (q, v) (read-only arrays: do not modify them).

        ``relaxed`` marks joints whose position/velocity bound could not be met within the acceleration bounds;
        there only the acceleration bounds are kept.
        """
        if self._acceleration_only:
            return self.qdd_lo, self.qdd_hi, self._never_relaxed
        h = self.horizon
        with np.errstate(invalid="ignore"):
            drift = q + v * h
            lb = np.maximum.reduce([self.qdd_lo, 2.0 * (self.q_lo - drift) / (h * h), (-self.v_max - v) / h])
            ub = np.minimum.reduce([self.qdd_hi, 2.0 * (self.q_hi - drift) / (h * h), (self.v_max - v) / h])
        relaxed = lb > ub
        if relaxed.any():
            lb = np.where(relaxed, self.qdd_lo, lb)
            ub = np.where(relaxed, self.qdd_hi, ub)
        return lb, ub, relaxed


@dataclass
class Dynamics:
    """Equation of motion M(q)·q̈ + h(q, q̇) = Sᵀ·τ used by the QP, and torque limits.

    Rows of joints that are neither actuated nor passive are not constrained (e.g. joints held by contacts the
    model does not include). The accelerations of joints outside the stack are taken as given (zero by default,
    see :meth:`wbc_twmm.stack.TaskStack.solve`).

    Attributes:
        actuated: joints with a motor; τ is returned over them.
        tau_max: upper torque bound [N·m or N], scalar or per actuated coordinate (``inf`` for none).
        tau_min: lower torque bound; default −tau_max.
        passive: joints without a motor: their rows must give τ = 0 (underactuation).
    """

    actuated: Sequence[str] | JointSubset
    tau_max: ArrayLike = np.inf
    tau_min: ArrayLike | None = None
    passive: Sequence[str] | JointSubset = ()

    def compile(self, model: pin.Model) -> _CompiledDynamics:
        """Validated index arrays and bounds.

        Raises:
            ValueError: unknown joints, a joint both actuated and passive, bad torque bounds.
        """
        act = as_subset(model, self.actuated, "dynamics.actuated")
        assert act is not None
        passive = as_subset(model, self.passive, "dynamics.passive") if len(self.passive) else None
        if passive is not None and set(passive.names) & set(act.names):
            raise ValueError("dynamics.passive: a joint cannot be both actuated and passive")
        hi = _broadcast("dynamics.tau_max", self.tau_max, act.nv, np.inf)
        lo = _broadcast("dynamics.tau_min", self.tau_min, act.nv, -np.inf) if self.tau_min is not None else -hi
        if (lo > hi).any():
            raise ValueError("dynamics.tau_min must not exceed dynamics.tau_max")
        return _CompiledDynamics(act, passive, lo, hi)


@dataclass
class _CompiledDynamics:
    actuated: JointSubset
    passive: JointSubset | None
    tau_lo: np.ndarray
    tau_hi: np.ndarray
