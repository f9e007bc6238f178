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

from .checks import one_line, positive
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
        raise ValueError(f"{field} must not contain NaN, got {one_line(arr)}")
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
        cls,
        model: pin.Model,
        joints: JointSubset | Sequence[str] | None = None,
        qdd_max: ArrayLike = np.inf,
        horizon: float = 0.01,
    ) -> JointLimits:
        """Position and velocity limits read from the model (URDF ``<limit>``) plus acceleration limits.

        Sized by the model: velocity and acceleration limits on every velocity coordinate of ``joints`` (default:
        every joint), position limits on the configuration of the joints with nq = nv. A free-flyer or
        spherical root (nq ≠ nv) and continuous joints get no position limit; Pinocchio's "no limit" value
        (±DBL_MAX) becomes ±inf.
        """
        subset = as_subset(model, joints, "joints") or JointSubset.all(model)
        return cls(
            qdd_max=qdd_max,
            q_min=_unlimited(model.lowerPositionLimit[subset.idx_q]),
            q_max=_unlimited(model.upperPositionLimit[subset.idx_q]),
            v_max=_unlimited(model.velocityLimit[subset.idx_v]),
            horizon=horizon,
        )

    def compile(self, n: int, joints: JointSubset | None = None, model: pin.Model | None = None) -> _CompiledLimits:
        """Validated arrays for the ``n`` velocity coordinates of ``joints``.

        ``q_min`` and ``q_max`` may have one entry per velocity coordinate (shape (n,)) or per configuration
        coordinate of ``joints`` (shape (joints.nq,)); either way only joints with nq = nv get position limits
        (a free flyer's quaternion or a continuous joint's (cos, sin) have none).

        Raises:
            ValueError: naming the field, for a wrong size, NaN, an empty interval or a non-positive horizon.
        """
        hi = _broadcast("limits.qdd_max", self.qdd_max, n, np.inf)
        lo = _broadcast("limits.qdd_min", self.qdd_min, n, -np.inf) if self.qdd_min is not None else -hi
        v_max = _broadcast("limits.v_max", self.v_max, n, np.inf)
        pos_v, pos_q = _position_coordinates(n, joints, model)
        nq = n if joints is None else joints.nq
        q_lo = _position_limit("limits.q_min", self.q_min, n, nq, pos_v, pos_q, -np.inf)
        q_hi = _position_limit("limits.q_max", self.q_max, n, nq, pos_v, pos_q, np.inf)
        for field, low, high in (("qdd", lo, hi), ("q", q_lo, q_hi)):
            if (low > high).any():
                raise ValueError(f"limits.{field}_min must not exceed limits.{field}_max")
        if (v_max < 0).any():
            raise ValueError("limits.v_max must be non-negative")
        return _CompiledLimits(lo, hi, q_lo, q_hi, v_max, positive("limits.horizon", self.horizon), pos_v, pos_q)


def _unlimited(values: np.ndarray) -> np.ndarray:
    """Pinocchio's ±DBL_MAX ("no limit") as ±inf."""
    out = np.array(values, dtype=float)
    out[np.abs(out) >= 1e300] = np.inf * np.sign(out[np.abs(out) >= 1e300])
    return out


def _position_coordinates(n: int, joints: JointSubset | None, model: pin.Model | None) -> tuple[np.ndarray, np.ndarray]:
    """(positions in v, positions in the joints' q) of the coordinates of joints with nq = nv (others: no limit)."""
    if joints is None or model is None:
        idx = np.arange(n)
        return idx, idx
    pos_v, pos_q = [], []
    off_v = off_q = 0
    for jid in joints.joint_ids:
        nq, nv = int(model.nqs[jid]), int(model.nvs[jid])
        if nq == nv:
            pos_v.extend(range(off_v, off_v + nv))
            pos_q.extend(range(off_q, off_q + nq))
        off_v += nv
        off_q += nq
    return np.array(pos_v, dtype=np.intp), np.array(pos_q, dtype=np.intp)


def _position_limit(
    field: str, value: ArrayLike | None, n: int, nq: int, pos_v: np.ndarray, pos_q: np.ndarray, default: float
) -> np.ndarray:
    """A position limit per velocity coordinate (``default`` where the joint has nq ≠ nv)."""
    out = np.full(n, default)
    if value is None:
        return out
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        out[pos_v] = float(arr)
        return out
    if arr.shape == (n,):
        arr = _broadcast(field, arr, n, default)
        out[pos_v] = arr[pos_v]
        return out
    if arr.shape == (nq,):
        arr = _broadcast(field, arr, nq, default)
        out[pos_v] = arr[pos_q]
        return out
    sizes = f"({n},) per velocity coordinate" + (f" or ({nq},) per configuration coordinate" if nq != n else "")
    raise ValueError(f"{field} must be a scalar or have shape {sizes}, got shape {arr.shape}")


@dataclass
class _CompiledLimits:
    qdd_lo: np.ndarray
    qdd_hi: np.ndarray
    q_lo: np.ndarray
    q_hi: np.ndarray
    v_max: np.ndarray
    horizon: float
    pos_v: np.ndarray  # the velocity coordinates of joints with nq = nv (the only ones with position limits)
    pos_q: np.ndarray  # their coordinates in the joints' q

    def __post_init__(self) -> None:
        # Without position and velocity limits the bounds are the acceleration bounds themselves (ordered, so
        # never relaxed): returned without arithmetic on infinities.
        self._acceleration_only = bool(
            np.all(self.q_lo == -np.inf) and np.all(self.q_hi == np.inf) and np.all(self.v_max == np.inf)
        )
        self._never_relaxed = np.zeros(len(self.qdd_lo), dtype=bool)
        n = len(self.qdd_lo)
        self._identity = len(self.pos_q) == n and bool(np.all(self.pos_q == np.arange(n)))
        self._angle = np.zeros(n)  # q in v order; zero where nq ≠ nv (no position limit there)

    def acceleration_bounds(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lb, ub, relaxed): bounds on q̈ [rad/s²] at state (q, v) (read-only arrays: do not modify them).

        Args:
            q: configuration of the stack's joints, shape (joints.nq,) (a free flyer's 7 coordinates included).
            v: their velocities, shape (n,).

        ``relaxed`` marks joints whose position/velocity bound could not be met within the acceleration bounds;
        there only the acceleration bounds are kept.
        """
        if self._acceleration_only:
            return self.qdd_lo, self.qdd_hi, self._never_relaxed
        h = self.horizon
        if self._identity:
            angle = q
        else:
            angle = self._angle
            angle[self.pos_v] = q[self.pos_q]
        with np.errstate(invalid="ignore"):
            drift = angle + v * h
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
