"""The task interface: error, Jacobian, drift J̇·v and a desired task acceleration (eq 28, 32-33)."""

from __future__ import annotations

import abc
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from .checks import finite_vector, gain_vector, positive
from .configuration import Configuration
from .joints import JointSubset, as_subset


class TaskTargetError(ValueError):
    """A task was evaluated before its target was set."""


class Task(abc.ABC):
    """A task x = f(q) with a PD law on its error (eq 32-33), read by a stack as J·q̈ = ẍ_des − J̇·v (eq 28).

    After :meth:`update` (which the stack calls once per tick), the task exposes:

    - ``error``: x_ref − x [unit], shape (dim,);
    - ``error_rate``: ẋ_ref − ẋ [unit/s];
    - ``jacobian``: J = ∂x/∂q over the model's velocity coordinates, shape (dim, nv) [unit/rad];
    - ``drift``: J̇·v [unit/s²] (a task may compute it on first read; it stays that of the last update);
    - ``acceleration``: the desired task acceleration ẍ_des = ẍ_ff + Kp·error + Kd·error_rate [unit/s²] (eq 32).

    Attributes:
        name: label used in status reports.
        dim: number of rows.
        unit: unit of x, e.g. ``"m"`` or ``"rad"``.
        weight: relative weight inside a weighted group or a weighted QP (dimensionless, > 0).
        row_weights: per-row factors of ``weight`` (dimensionless, > 0, shape (dim,); ones unless a task takes
            weights per axis): a stack scales row i by √(weight·row_weights[i]).
        movable_joints: the joints this task may move (``None``: every joint of the stack). A stack leaves the
            accelerations of the other joints as the higher-priority levels set them; this is how a passive
            joint is kept out of a task.
    """

    unit: str = ""
    acceleration_unit: str = ""

    def __init__(
        self,
        model: pin.Model,
        dim: int,
        *,
        name: str,
        kp: float | Sequence[float] | np.ndarray = 0.0,
        kd: float | Sequence[float] | np.ndarray = 0.0,
        weight: float = 1.0,
        movable_joints: JointSubset | Sequence[str] | None = None,
    ) -> None:
        self.model = model
        self.name = str(name)
        self.dim = dim
        self.kp = gain_vector(f"{self.name}.kp", kp, dim)
        self.kd = gain_vector(f"{self.name}.kd", kd, dim)
        self.weight = positive(f"{self.name}.weight", weight)
        self.row_weights = np.ones(dim)
        self.movable_joints = as_subset(model, movable_joints, f"{self.name}.movable_joints")
        self.acceleration_unit = self.acceleration_unit or f"{self.unit}/s²"
        self._error = np.zeros(dim)
        self._error_rate = np.zeros(dim)
        self.jacobian = np.zeros((dim, model.nv))
        self.acceleration = np.zeros(dim)
        self._zero_drift = np.zeros(dim)
        self._zero_drift.flags.writeable = False

    def set_gains(
        self, kp: float | Sequence[float] | np.ndarray, kd: float | Sequence[float] | np.ndarray | None = None
    ) -> None:
        """Set Kp [1/s²] and optionally Kd [1/s] (eq 32): scalars or one value per row."""
        self.kp = gain_vector(f"{self.name}.kp", kp, self.dim)
        if kd is not None:
            self.kd = gain_vector(f"{self.name}.kd", kd, self.dim)

    def set_weight(self, weight: float) -> None:
        """Set the relative weight used in weighted groups and in the weighted QP."""
        self.weight = positive(f"{self.name}.weight", weight)

    @property
    def error(self) -> np.ndarray:
        """x_ref − x [unit] at the last :meth:`update`."""
        return self._error

    @property
    def error_rate(self) -> np.ndarray:
        """ẋ_ref − ẋ [unit/s] at the last :meth:`update`."""
        return self._error_rate

    @property
    def drift(self) -> np.ndarray:
        """J̇·v [unit/s²] at the state of the last :meth:`update`; zero unless a task's Jacobian varies."""
        return self._zero_drift

    @abc.abstractmethod
    def update(self, configuration: Configuration) -> None:
        """Refresh ``error``, ``error_rate``, ``jacobian``, ``drift`` and ``acceleration`` from the state.

        Raises:
            TaskTargetError: the target was never set.
        """

    def constraint(self) -> tuple[np.ndarray, np.ndarray]:
        """The task as an acceleration constraint (A, b): J·q̈ = ẍ_des − J̇·v (eq 28 solved for q̈)."""
        return self.jacobian, self.acceleration - self.drift

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, dim={self.dim})"


class JointSpaceTask(Task):
    """A task whose rows are joint coordinates: J selects them and J̇·v = 0.

    Stacks measure its residual in the joint weighting W (eq 30), so that a reference q̈_null on all the stack's
    joints enters the null-space solution exactly as (I − J⁺J)·q̈_null (eq 29).

    Attributes:
        joints: the joints the rows refer to (the task's rows, in order).
        idx_v: their velocity indices.
    """

    unit = "rad"
    vector_positions_only = True
    """Whether the task reads joint positions as plain vectors (then every joint must have nq == nv)."""

    def __init__(self, model: pin.Model, joints: JointSubset | Sequence[str], *, name: str, **kwargs) -> None:
        subset = as_subset(model, joints, f"{name}.joints")
        assert subset is not None
        if self.vector_positions_only:
            for jid, jname in zip(subset.joint_ids, subset.names, strict=True):
                if model.nqs[jid] != model.nvs[jid]:
                    raise ValueError(
                        f"{name}.joints: joint {jname!r} has nq != nv (a free flyer, planar, spherical or continuous"
                        f" joint); {type(self).__name__} needs nq == nv (PostureTask accepts such joints)"
                    )
        super().__init__(model, subset.nv, name=name, **kwargs)
        self.joints = subset
        self.idx_v = subset.idx_v
        self._index_q, self._index_v = subset.index_q, subset.index_v  # slices where contiguous (views)
        self.jacobian[np.arange(subset.nv), subset.idx_v] = 1.0

    def _vector(self, field: str, value: object) -> np.ndarray:
        return finite_vector(f"{self.name}.{field}", value, self.dim)


def actuated_joints(model: pin.Model) -> JointSubset:
    """The joints with a degree of freedom, except a free-flyer or planar root (the floating base)."""
    names = []
    for jid in range(1, model.njoints):
        floating_root = model.parents[jid] == 0 and model.joints[jid].shortname() in _FLOATING_ROOTS
        if model.nvs[jid] > 0 and not floating_root:
            names.append(model.names[jid])
    if not names:
        raise ValueError("joints: the model has no actuated joint (every degree of freedom is the floating base)")
    return JointSubset(model, names)


_FLOATING_ROOTS = ("JointModelFreeFlyer", "JointModelPlanar")
