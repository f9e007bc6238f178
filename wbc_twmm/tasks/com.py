"""Centre-of-mass task: whole robot or a subtree, optionally relative to a joint's origin (eq 3-4, 32-33)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from .base import Task, TaskTargetError
from .checks import finite_vector
from .configuration import Configuration
from .joints import JointSubset

_AXES = {"x": 0, "y": 1, "z": 2}


class CoMTask(Task):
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
        self._rows = np.array([_AXES[a] for a in axes], dtype=np.intp)
        self.root_id = 0 if subtree is None else self._joint_id(model, "subtree", subtree)
        self.origin_id = None if relative_to is None else self._joint_id(model, "relative_to", relative_to)
        self.position = np.zeros(self.dim)
        self.velocity = np.zeros(self.dim)
        self._target: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _joint_id(self, model: pin.Model, field: str, joint: str) -> int:
        if not isinstance(joint, str) or joint == "universe" or not model.existJointName(joint):
            raise ValueError(f"{self.name}.{field}: the model has no joint named {joint!r}")
        return int(model.getJointId(joint))

    def set_target(
        self, position: np.ndarray, velocity: np.ndarray | None = None, acceleration: np.ndarray | None = None
    ) -> None:
        """Set x_cmd [m], ẋ_cmd [m/s] (zero if omitted) and the feed-forward ẍ_cmd [m/s²] (zero if omitted)."""
        zero = np.zeros(self.dim)
        self._target = (
            finite_vector(f"{self.name}.target position", position, self.dim),
            zero if velocity is None else finite_vector(f"{self.name}.target velocity", velocity, self.dim),
            zero if acceleration is None else finite_vector(f"{self.name}.target acceleration", acceleration, self.dim),
        )

    @property
    def target(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(x_cmd, ẋ_cmd, ẍ_cmd), or ``None`` before :meth:`set_target`."""
        return self._target

    def measure(self, configuration: Configuration) -> tuple[np.ndarray, np.ndarray]:
        """(x [m], ẋ [m/s]) of the task at the configuration's state, on the task's axes."""
        pos, vel, _ = self._state(configuration)
        return pos[self._rows], vel[self._rows]

    def _state(self, configuration: Configuration) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pos, vel, acc = configuration.com_state(self.root_id)
        if self.origin_id is not None:
            o_pos, o_vel, o_acc = configuration.joint_origin_state(self.origin_id)
            pos, vel, acc = pos - o_pos, vel - o_vel, acc - o_acc
        return pos, vel, acc

    def update(self, configuration: Configuration) -> None:
        """Refresh error, Jacobian, drift and desired acceleration (eq 28, 33)."""
        if self._target is None:
            raise TaskTargetError(f"{self.name}: call set_target() before solving")
        pos, vel, acc = self._state(configuration)
        rows = self._rows
        jac = configuration.com_jacobian(self.root_id)
        if self.origin_id is not None:
            jac = jac - configuration.joint_jacobian(self.origin_id)[:3]
        self.jacobian = jac[rows]
        self.position = pos[rows]
        self.velocity = vel[rows]
        self.drift = acc[rows]
        x_cmd, v_cmd, a_cmd = self._target
        self.error = x_cmd - self.position
        self.error_rate = v_cmd - self.velocity
        self.acceleration = a_cmd + self.kp * self.error + self.kd * self.error_rate
