"""Centre-of-mass task: whole robot or a subtree, optionally relative to a joint's origin (eq 3-4, 32-33)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from .checks import finite_vector
from .configuration import Configuration
from .joints import JointSubset
from .tracking import TrackingTask

_AXES = {"x": 0, "y": 1, "z": 2}


class CoMTask(TrackingTask):
    """Track the centre of mass of the robot or of a subtree, on selected world axes.

    x = c_S(q) − o_r(q): the centre of mass of the subtree S (all bodies carried by joint ``subtree``, or the whole
    robot) minus, optionally, the origin of joint ``relative_to``, in world axes. The paper's COG (eq 3-4) is the
    subtree of the passive body joint relative to the wheel axle, on axes x and z: ``CoMTask(model,
    subtree="body", relative_to="body", axes="xz")``. Its desired acceleration is eq 33:
    ẍ_des = ẍ_cmd + K_hp·(x_cmd − x) + K_hv·(ẋ_cmd − ẋ).

    Args:
        model: any Pinocchio model.
        subtree: name of the subtree's root joint; ``None`` for the whole robot.
        relative_to: name of a joint whose origin is subtracted; ``None`` for the world origin.
        axes: world axes to control, a non-empty subset of ``"xyz"`` in any order (rows follow it).
        kp: K_hp [1/s²], scalar or per axis.
        kd: K_hv [1/s], scalar or per axis.
        weight: weight in a group or a weighted QP.
        movable_joints: joints the task may move (``None``: all of the stack's).
        name: label for status reports.

    Raises:
        ValueError: unknown joint name, bad axes, bad gains.
    """

    unit = "m"

    def __init__(
        self,
        model: pin.Model,
        *,
        subtree: str | None = None,
        relative_to: str | None = None,
        axes: str = "xyz",
        kp: float | Sequence[float] | np.ndarray = 0.0,
        kd: float | Sequence[float] | np.ndarray = 0.0,
        weight: float = 1.0,
        movable_joints: JointSubset | Sequence[str] | None = None,
        name: str = "com",
    ) -> None:
        if not isinstance(axes, str) or not axes or len(set(axes)) != len(axes) or set(axes) - set(_AXES):
            raise ValueError(f"{name}.axes must be distinct letters among 'x', 'y', 'z', got {axes!r}")
        super().__init__(model, len(axes), name=name, kp=kp, kd=kd, weight=weight, movable_joints=movable_joints)
        self.axes = axes
        rows = [_AXES[a] for a in axes]
        steps = {b - a for a, b in zip(rows, rows[1:], strict=False)}
        # Rows as a slice where possible (a view, cheaper than fancy indexing).
        self._rows = slice(rows[0], rows[-1] + 1, steps.pop()) if len(steps) == 1 and min(steps) > 0 else rows
        if len(rows) == 1:
            self._rows = slice(rows[0], rows[0] + 1)
        self.root_id = 0 if subtree is None else self._joint_id(model, "subtree", subtree)
        self.origin_id = None if relative_to is None else self._joint_id(model, "relative_to", relative_to)
        # Computing the subtree Jacobian fills the Jacobians of the joints supporting the subtree root.
        self._origin_in_support = self.origin_id is not None and self.origin_id in model.supports[self.root_id]
        self.position = np.zeros(self.dim)
        self.velocity = np.zeros(self.dim)
        self._target: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._zero = np.zeros(self.dim)
        self._zero.flags.writeable = False  # shared by the targets that omit ẋ_cmd or ẍ_cmd
        self._feedforward = False  # whether the target has an ẍ_cmd to add (zero: the sum is the same without it)
        self._origin_translation: np.ndarray | None = None
        self._row_index = np.array(rows, dtype=np.int64)
        self._no_origin = (np.zeros(3), np.zeros((3, model.nv)))  # o and J_o without ``relative_to``
        self._kernel = None  # tasks._kernels.com_task_update, imported at the first update (numba)

    def _joint_id(self, model: pin.Model, field: str, joint: str) -> int:
        if not isinstance(joint, str) or joint == "universe" or not model.existJointName(joint):
            raise ValueError(f"{self.name}.{field}: the model has no joint named {joint!r}")
        return int(model.getJointId(joint))

    def set_target(
        self, position: np.ndarray, velocity: np.ndarray | None = None, acceleration: np.ndarray | None = None
    ) -> None:
        """Set x_cmd [m], ẋ_cmd [m/s] (zero if omitted) and the feed-forward ẍ_cmd [m/s²] (zero if omitted)."""
        zero = self._zero
        self._target = (
            finite_vector(f"{self.name}.target position", position, self.dim),
            zero if velocity is None else finite_vector(f"{self.name}.target velocity", velocity, self.dim),
            zero if acceleration is None else finite_vector(f"{self.name}.target acceleration", acceleration, self.dim),
        )
        self._feedforward = acceleration is not None

    @property
    def target(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(x_cmd, ẋ_cmd, ẍ_cmd), or ``None`` before :meth:`set_target`."""
        return self._target

    def _bind(self, configuration: Configuration) -> None:
        """Keep a view of the origin's translation (it aliases the configuration's Data, valid for its lifetime)."""
        self._origin_translation = None if self.origin_id is None else configuration.joint_translation(self.origin_id)
        self._bound = configuration

    def update(self, configuration: Configuration) -> None:
        """Refresh position, velocity, Jacobian, error and desired acceleration (eq 28, 33).

        The drift J̇·v is computed when :attr:`drift` is first read, from the same tick's state.
        """
        target = self._require_target()
        root, origin = self.root_id, self.origin_id
        com, jac_com = configuration.com_kinematics(root)
        if configuration is not self._bound:
            self._bind(configuration)
        if origin is None:
            origin_position, jac_origin = self._no_origin
        else:
            origin_position = self._origin_translation
            jac_origin = configuration.joint_jacobian(origin, root if self._origin_in_support else None)
        kernel = self._kernel
        if kernel is None:
            from ._kernels import com_task_update as kernel

            self._kernel = kernel
        dim = self.dim
        self.jacobian = jac = np.empty((dim, self.model.nv))
        self.position, self.velocity, self._error, self._error_rate, self.acceleration = out = np.empty((5, dim))
        kernel(
            self.kp, self.kd, *target, self._feedforward, com, origin_position, jac_com, jac_origin,
            self._row_index, configuration.v, out[0], jac, *out[1:],
        )  # fmt: skip
        self._updated(configuration)

    def _drift_now(self, configuration: Configuration) -> np.ndarray:
        return self.drift_at(configuration)

    def drift_at(self, configuration: Configuration) -> np.ndarray:
        """J̇·v [m/s²] on the task's axes at ``configuration``'s present state (what :attr:`drift` reads)."""
        return configuration.com_drift(self.root_id, self.origin_id)[self._rows]
