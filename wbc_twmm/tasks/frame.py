"""Frame tasks: the pose, position or orientation of a frame, in the world or relative to another frame (eq 28, 32).

Conventions (those of pink for the error; TSID's for the acceleration-level Jacobian):

- a pose task's rows are the frame's **body twist**: linear then angular velocity in the frame's own axes, i.e.
  ``pin.LOCAL``. ``jacobian`` is the frame Jacobian ``pin.getFrameJacobian(..., pin.LOCAL)``, ``drift`` is
  d/dt(J·v) at q̈ = 0, the frame's spatial acceleration in its own axes after a forward-kinematics pass at q̈ = 0
  (``pin.getFrameAcceleration(..., pin.LOCAL)``);
- ``error`` is e = log₆(T_0b⁻¹·T_0t) (b the frame, t the target): the body twist that carries the frame onto the
  target in unit time, in the frame's axes; this is pink's ``FrameTask.compute_error`` (pink writes it log(T_bt)).
  pink's ``compute_jacobian`` is ∂e/∂q = −Jlog₆(T_tb)·J_local; ours is J_local, the Jacobian of the frame's
  motion, which equals −∂e/∂q at the target (Jlog₆(I) = I) and drives e to zero through the PD law
  a_des = a_ff + Kp·e + Kd·(ν_ref − ν) (eq 32, TSID's ``TaskSE3Equality``);
- a position task's rows are the frame origin's **world** position p (axes ``"xyz"`` of the world, like
  :class:`~wbc_twmm.tasks.com.CoMTask`): J is the linear part of ``pin.LOCAL_WORLD_ALIGNED``, the drift is the
  frame's classical acceleration p̈ at q̈ = 0 (``pin.getFrameClassicalAcceleration``), error = p_ref − p;
- a relative task puts frame b in frame a: T_ab = T_0a⁻¹·T_0b, error log₆(T_ab⁻¹·T_ref) (the opposite sign of
  pink's ``RelativeFrameTask`` error log(T_ref⁻¹·T_ab), whose Jacobian is Jlog₆·J_rel), J_rel = J_b − Ad(T_ba)·J_a.

Rows are selected with ``axes``: tokens ``x y z`` (linear) and ``rx ry rz`` (angular), e.g. ``"x y z rz"``; kp and
kd are scalars, one value per selected row, or 6-vectors over all six axes (the selected entries are used).
"""

from __future__ import annotations

import abc
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from .checks import finite_vector, gain_vector
from .configuration import Configuration, frame_id
from .joints import JointSubset
from .tracking import TrackingTask, pd_acceleration

Gain = float | Sequence[float] | np.ndarray

AXES = ("x", "y", "z", "rx", "ry", "rz")
"""Names of the six rows of a pose task: linear then angular, in the frame's axes."""

_ROTATION_TOLERANCE = 1e-6


def _parse_axes(field: str, axes: str | Sequence[str], allowed: Sequence[str]) -> list[int]:
    """Row indices (into the six of :data:`AXES`, sorted) from ``"x y z rz"``, ``"xz"`` or a sequence of names."""
    if isinstance(axes, str):
        text = axes.replace(",", " ")
        tokens = list(text) if " " not in text.strip() and set(text) <= set("xyz") else text.split()
    else:
        tokens = list(axes)
    if not tokens or len(set(tokens)) != len(tokens) or any(t not in allowed for t in tokens):
        raise ValueError(f"{field} must be distinct names among {list(allowed)}, got {axes!r}")
    return sorted(AXES.index(t) for t in tokens)


def _rows_index(rows: list[int]) -> slice | list[int]:
    if rows == list(range(rows[0], rows[-1] + 1)):
        return slice(rows[0], rows[-1] + 1)
    return rows


def _gains(field: str, value: Gain, rows: list[int], dim: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == (6,) and dim != 6:
        arr = arr[rows]
    return gain_vector(field, arr, dim)


def _pose(field: str, value: object) -> pin.SE3:
    if not isinstance(value, pin.SE3):
        raise ValueError(f"{field} must be a pinocchio.SE3, got {type(value).__name__}")
    _rotation(field, value.rotation)
    finite_vector(f"{field} translation", value.translation, 3)
    return value.copy()


def _rotation(field: str, value: object) -> np.ndarray:
    if isinstance(value, pin.SE3):
        value = value.rotation
    elif isinstance(value, pin.Quaternion):
        value = value.matrix()
    rot = np.asarray(value, dtype=float)
    if rot.shape != (3, 3):
        raise ValueError(f"{field} must be a 3x3 rotation matrix (or a pinocchio.SE3/Quaternion), got {rot.shape}")
    finite_vector(field, rot.ravel(), 9)
    if np.abs(rot.T @ rot - np.eye(3)).max() > _ROTATION_TOLERANCE or np.linalg.det(rot) < 0.0:
        raise ValueError(f"{field} must be a rotation matrix (orthonormal, det +1)")
    return rot.copy()


def _twist(field: str, value: object) -> np.ndarray:
    if isinstance(value, pin.Motion):
        value = value.vector
    return finite_vector(field, value, 6)


class _FrameTaskBase(TrackingTask):
    """Rows and gains shared by the frame tasks (the drift on first read: :class:`TrackingTask`)."""

    def __init__(
        self,
        model: pin.Model,
        frame: str,
        rows: list[int],
        *,
        name: str,
        kp: Gain,
        kd: Gain,
        weight: float,
        axis_weights: Gain,
        movable_joints: JointSubset | Sequence[str] | None,
    ) -> None:
        self.frame = frame
        self.frame_id = frame_id(model, frame, f"{name}.frame")
        self._all_rows = rows
        self._rows = _rows_index(rows)
        dim = len(rows)
        super().__init__(
            model,
            dim,
            name=name,
            kp=_gains(f"{name}.kp", kp, rows, dim),
            kd=_gains(f"{name}.kd", kd, rows, dim),
            weight=weight,
            movable_joints=movable_joints,
        )
        self.row_weights = _gains(f"{name}.axis_weights", axis_weights, rows, dim)
        if not (self.row_weights > 0.0).all():
            raise ValueError(f"{name}.axis_weights must be positive, got {self.row_weights}")

    def set_gains(self, kp: Gain, kd: Gain | None = None) -> None:
        """Set Kp [1/s²] and optionally Kd [1/s]: scalars, one value per selected row, or 6-vectors."""
        self.kp = _gains(f"{self.name}.kp", kp, self._all_rows, self.dim)
        if kd is not None:
            self.kd = _gains(f"{self.name}.kd", kd, self._all_rows, self.dim)

    @abc.abstractmethod
    def _full_drift(self, configuration: Configuration) -> np.ndarray:
        """J̇·v on all the task's rows (see the module's conventions) at the state of the last update."""

    def _drift_now(self, configuration: Configuration) -> np.ndarray:
        return self._full_drift(configuration)[self._rows]


class _PoseTaskBase(_FrameTaskBase):
    """The target and the SE(3) error, rate and PD law shared by the pose tasks (absolute and relative)."""

    _target: tuple[pin.SE3, np.ndarray | None, np.ndarray | None] | None

    def set_target(
        self,
        pose: pin.SE3,
        velocity: np.ndarray | pin.Motion | None = None,
        acceleration: np.ndarray | pin.Motion | None = None,
    ) -> None:
        """Set the target pose (T_0t, or T_ref of b in a), its twist and acceleration in its own axes (zero if omitted).

        Raises:
            ValueError: naming the field: not a ``pinocchio.SE3``, NaN, a non-rotation, a twist not of shape (6,).
        """
        self._target = (
            _pose(f"{self.name}.target", pose),
            None if velocity is None else _twist(f"{self.name}.target velocity", velocity),
            None if acceleration is None else _twist(f"{self.name}.target acceleration", acceleration),
        )

    @property
    def target(self) -> pin.SE3 | None:
        """The target pose, or ``None`` before :meth:`set_target`."""
        return None if self._target is None else self._target[0]

    def _track(
        self,
        configuration: Configuration,
        target: tuple[pin.SE3, np.ndarray | None, np.ndarray | None],
        placement: pin.SE3,
        jacobian: np.ndarray,
        twist: np.ndarray,
    ) -> None:
        """Set the rows' Jacobian, error, rate and ẍ_des (eq 32) of a frame at ``placement`` moving at ``twist``.

        Args:
            configuration: the configuration read (recorded for the drift).
            target: (T_ref, ν_ref, a_ref), the reference's twist and acceleration in its own axes or ``None``.
            placement: the controlled pose T (T_0b, or T_ab).
            jacobian: its body Jacobian (6, nv), all rows.
            twist: its body twist ν (6,).
        """
        pose, nu_ref, a_ref = target
        rows = self._rows
        offset = placement.actInv(pose)  # T⁻¹·T_ref
        error = pin.log6(offset).vector[rows]
        rate = (-twist if nu_ref is None else offset.act(pin.Motion(nu_ref)).vector - twist)[rows]
        feedforward = None if a_ref is None else offset.act(pin.Motion(a_ref)).vector[rows]
        self.jacobian = jacobian[rows]
        self._error = error
        self._error_rate = rate
        self.acceleration = pd_acceleration(self.kp, self.kd, error, rate, feedforward)
        self._updated(configuration)


class FrameTask(_PoseTaskBase):
    """Track the pose T_0t of a frame (a link, joint or operational frame), on selected body axes.

    Rows (see the module's conventions): the frame's body twist in its own axes (``pin.LOCAL``), error
    e = log₆(T_0b⁻¹·T_0t) [m, rad], ``error_rate`` = ν_t − ν_b [m/s, rad/s] with the target's twist brought into
    the frame's axes, and ẍ_des = a_t + Kp·e + Kd·(ν_t − ν_b) [m/s², rad/s²] (eq 32).

    Args:
        model: any Pinocchio model.
        frame: the frame's name.
        axes: the rows to control, tokens among ``x y z rx ry rz`` (default all six).
        kp: [1/s²], scalar, per selected row, or a 6-vector. kd: [1/s] likewise.
        weight: the task's weight in a weighted group or QP.
        axis_weights: per-axis factors of ``weight`` (scalar, per selected row, or a 6-vector; > 0), e.g. to trade
            position [m] against orientation [rad] inside a group.
        movable_joints, name: see :class:`~wbc_twmm.tasks.base.Task`.

    Raises:
        ValueError: unknown frame, bad axes or gains.
    """

    unit = "m|rad"

    def __init__(
        self,
        model: pin.Model,
        frame: str,
        *,
        axes: str | Sequence[str] = AXES,
        kp: Gain = 0.0,
        kd: Gain = 0.0,
        weight: float = 1.0,
        axis_weights: Gain = 1.0,
        movable_joints: JointSubset | Sequence[str] | None = None,
        name: str | None = None,
    ) -> None:
        name = name or f"frame:{frame}"
        rows = _parse_axes(f"{name}.axes", axes, AXES)
        super().__init__(
            model,
            frame,
            rows,
            name=name,
            kp=kp,
            kd=kd,
            weight=weight,
            axis_weights=axis_weights,
            movable_joints=movable_joints,
        )
        self._target = None
        self.placement = pin.SE3.Identity()
        self.twist = np.zeros(6)

    def set_target_from_configuration(self, configuration: Configuration) -> None:
        """Take the frame's current pose as the target (at rest)."""
        self.set_target(configuration.frame_placement(self.frame_id))

    def update(self, configuration: Configuration) -> None:
        """Refresh the pose, Jacobian, errors and desired acceleration; the drift is formed when first read."""
        target = self._require_target()
        fid = self.frame_id
        self.placement = placement = configuration.frame_placement(fid)
        jac = configuration.frame_jacobian(fid, pin.LOCAL)
        self.twist = twist = jac.dot(configuration.v)
        self._track(configuration, target, placement, jac, twist)

    def _full_drift(self, configuration: Configuration) -> np.ndarray:
        return configuration.frame_drift(self.frame_id, pin.LOCAL)


class FrameOrientationTask(FrameTask):
    """Track the orientation R_0t of a frame: the angular rows of :class:`FrameTask` (e = log₃(R_0b⁻¹·R_0t)).

    The target may be a 3x3 rotation matrix, a ``pinocchio.Quaternion`` or a ``pinocchio.SE3`` (its rotation).
    ``axes`` are among ``rx ry rz`` (the frame's axes).
    """

    unit = "rad"

    def __init__(
        self, model: pin.Model, frame: str, *, axes: str | Sequence[str] = ("rx", "ry", "rz"), **kwargs
    ) -> None:
        name = kwargs.pop("name", None) or f"orientation:{frame}"
        _parse_axes(f"{name}.axes", axes, AXES[3:])
        super().__init__(model, frame, axes=axes, name=name, **kwargs)

    def set_target(
        self,
        pose: np.ndarray | pin.Quaternion | pin.SE3,
        velocity: np.ndarray | None = None,
        acceleration: np.ndarray | None = None,
    ) -> None:
        """Set R_0t, and the target's angular velocity and acceleration (3,) in its own axes [rad/s, rad/s²]."""
        rotation = _rotation(f"{self.name}.target", pose)

        def angular(field: str, value: np.ndarray | None) -> np.ndarray | None:
            return None if value is None else np.concatenate([np.zeros(3), finite_vector(field, value, 3)])

        self._target = (
            pin.SE3(rotation, np.zeros(3)),
            angular(f"{self.name}.target velocity", velocity),
            angular(f"{self.name}.target acceleration", acceleration),
        )


class FramePositionTask(_FrameTaskBase):
    """Track the world position of a frame's origin, on selected world axes.

    x = p (the origin of the frame in the world) [m], J the linear rows of ``pin.LOCAL_WORLD_ALIGNED``, J̇·v the
    classical acceleration p̈ at q̈ = 0 (``pin.getFrameClassicalAcceleration``), ẍ_des = p̈_ref + Kp·(p_ref − p) +
    Kd·(ṗ_ref − ṗ) (eq 32).

    Args:
        model: any Pinocchio model.
        frame: the frame's name.
        axes: world axes, letters of ``"xyz"`` (default all three).
        kp, kd: gains, scalar or per axis. axis_weights: per-axis factors of ``weight`` (> 0).
        weight, movable_joints, name: see :class:`~wbc_twmm.tasks.base.Task`.
    """

    unit = "m"

    def __init__(
        self,
        model: pin.Model,
        frame: str,
        *,
        axes: str | Sequence[str] = "xyz",
        kp: Gain = 0.0,
        kd: Gain = 0.0,
        weight: float = 1.0,
        axis_weights: Gain = 1.0,
        movable_joints: JointSubset | Sequence[str] | None = None,
        name: str | None = None,
    ) -> None:
        name = name or f"position:{frame}"
        rows = _parse_axes(f"{name}.axes", axes, AXES[:3])
        super().__init__(
            model,
            frame,
            rows,
            name=name,
            kp=kp,
            kd=kd,
            weight=weight,
            axis_weights=axis_weights,
            movable_joints=movable_joints,
        )
        self._target: tuple[np.ndarray, np.ndarray | None, np.ndarray | None] | None = None
        self.position = np.zeros(self.dim)
        self.velocity = np.zeros(self.dim)

    def _point(self, field: str, value: object) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.shape == (3,) and self.dim != 3:
            arr = arr[self._rows]  # a full point: its selected axes
        return finite_vector(field, arr, self.dim)

    def set_target(
        self, position: np.ndarray, velocity: np.ndarray | None = None, acceleration: np.ndarray | None = None
    ) -> None:
        """Set p_ref [m], ṗ_ref [m/s] and p̈_ref [m/s²]: on the selected axes, or full world points (3,)."""
        self._target = (
            self._point(f"{self.name}.target position", position),
            None if velocity is None else self._point(f"{self.name}.target velocity", velocity),
            None if acceleration is None else self._point(f"{self.name}.target acceleration", acceleration),
        )

    def update(self, configuration: Configuration) -> None:
        """Refresh position, velocity, Jacobian, error and desired acceleration; the drift is formed when read."""
        p_ref, v_ref, a_ref = self._require_target()
        rows = self._rows
        fid = self.frame_id
        self.position = configuration.frame_placement(fid).translation[rows]
        self.jacobian = jac = configuration.frame_jacobian(fid, pin.LOCAL_WORLD_ALIGNED)[:3][rows]
        self.velocity = vel = jac.dot(configuration.v)
        self._error = error = p_ref - self.position
        self._error_rate = rate = -vel if v_ref is None else v_ref - vel
        self.acceleration = pd_acceleration(self.kp, self.kd, error, rate, a_ref)
        self._updated(configuration)

    def _full_drift(self, configuration: Configuration) -> np.ndarray:
        return configuration.frame_drift(self.frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]


class RelativeFrameTask(_PoseTaskBase):
    """Track the pose T_ab of frame b (``frame``) in frame a (``root``), e.g. a hand relative to the other hand.

    T_ab = T_0a⁻¹·T_0b; rows are the relative body twist in b's axes, ν_rel = ν_b − Ad(T_ba)·ν_a, so that
    J = J_b − Ad(T_ba)·J_a (both ``pin.LOCAL``) and J̇·v = a_b − Ad(T_ba)·a_a + ν_rel × (Ad(T_ba)·ν_a) (the last
    term from d/dt Ad(T_ba) = −ad(ν_rel)·Ad(T_ba)), with a_a, a_b the frames' spatial accelerations at q̈ = 0.
    error = log₆(T_ab⁻¹·T_ref) [m, rad], ẍ_des = Kp·e + Kd·(ν_ref − ν_rel) + a_ref (eq 32).

    Args:
        model: any Pinocchio model.
        frame: b, the frame whose pose is controlled.
        root: a, the frame it is measured in.
        axes, kp, kd, weight, axis_weights, movable_joints, name: as for :class:`FrameTask`.
    """

    unit = "m|rad"

    def __init__(
        self,
        model: pin.Model,
        frame: str,
        root: str,
        *,
        axes: str | Sequence[str] = AXES,
        kp: Gain = 0.0,
        kd: Gain = 0.0,
        weight: float = 1.0,
        axis_weights: Gain = 1.0,
        movable_joints: JointSubset | Sequence[str] | None = None,
        name: str | None = None,
    ) -> None:
        name = name or f"relative:{frame}@{root}"
        rows = _parse_axes(f"{name}.axes", axes, AXES)
        self.root = root
        self.root_id = frame_id(model, root, f"{name}.root")
        if self.root_id == frame_id(model, frame, f"{name}.frame"):
            raise ValueError(f"{name}.root: a frame cannot be measured in itself ({frame!r})")
        super().__init__(
            model,
            frame,
            rows,
            name=name,
            kp=kp,
            kd=kd,
            weight=weight,
            axis_weights=axis_weights,
            movable_joints=movable_joints,
        )
        self._target = None
        self.placement = pin.SE3.Identity()
        self._nu_a = np.zeros(6)
        self._action = np.eye(6)
        self._twist = np.zeros(6)

    def update(self, configuration: Configuration) -> None:
        """Refresh the relative pose, Jacobian, errors and desired acceleration; the drift is formed when read."""
        target = self._require_target()
        T_0a = configuration.frame_placement(self.root_id)
        T_0b = configuration.frame_placement(self.frame_id)
        self.placement = T_ab = T_0a.actInv(T_0b)
        self._action = action = T_ab.actionInverse  # Ad(T_ba)
        jac_a = configuration.frame_jacobian(self.root_id, pin.LOCAL)
        jac = configuration.frame_jacobian(self.frame_id, pin.LOCAL) - action @ jac_a
        v = configuration.v
        self._nu_a = jac_a.dot(v)
        self._twist = twist = jac.dot(v)
        self._track(configuration, target, T_ab, jac, twist)

    def _full_drift(self, configuration: Configuration) -> np.ndarray:
        a_a = configuration.frame_drift(self.root_id, pin.LOCAL)
        a_b = configuration.frame_drift(self.frame_id, pin.LOCAL)
        carried = self._action @ self._nu_a
        return a_b - self._action @ a_a + pin.Motion(self._twist).cross(pin.Motion(carried)).vector
