"""The robot state seen by the tasks: q and v, with the kinematics run on demand, at most once per tick."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from .checks import finite_vector
from .joints import JointSubset


class StaleStateError(RuntimeError):
    """A quantity of an earlier tick was requested after the configuration moved on."""


def frame_id(model: pin.Model, name: str, field: str = "frame") -> int:
    """The id of the frame ``name`` (a link, joint or operational frame); ValueError naming ``field`` if unknown."""
    if not isinstance(name, str) or not model.existFrame(name):
        raise ValueError(f"{field}: the model has no frame named {name!r}")
    return int(model.getFrameId(name))


def subtree_com_drift(
    model: pin.Model, data: pin.Data, root_joint_id: int, origin_joint_id: int | None = None
) -> Callable[[], np.ndarray]:
    """A reader of J̇·v of a subtree's centre of mass, optionally relative to a joint's origin, world axes [m/s²].

    The reader returns a new (3,) array read from ``data`` after a q̈ = 0 pass ``pin.centerOfMass(model, data, q,
    v, 0, True)`` (subtree quantities computed): the subtree's COM acceleration c̈_S (eq 28's J̇·v; Pinocchio 4
    keeps ``data.acom[i]`` of a subtree i > 0 in the frame of joint i, rotated here into the world) less, with
    ``origin_joint_id``, the classical acceleration of that joint's origin. This is the one implementation:
    :meth:`Configuration.com_drift` (hence ``CoMTask``) and the whole-body controller's null-space tick both read
    it. A closure over views of ``data`` (valid for its lifetime), as cheap as the inline code it replaces.

    Args:
        model: the Pinocchio model.
        data: the ``Data`` the pass writes.
        root_joint_id: the subtree's root joint (0: the whole robot, whose ``acom`` is in world axes).
        origin_joint_id: the joint whose origin's drift is subtracted, or ``None``.
    """
    acom = data.acom[root_joint_id]  # views, rewritten by each pass
    rotation = data.oMi[root_joint_id].rotation
    get_classical, lwa = pin.getClassicalAcceleration, pin.LOCAL_WORLD_ALIGNED

    def drift() -> np.ndarray:
        acc = acom.copy() if root_joint_id == 0 else rotation.dot(acom)
        if origin_joint_id is not None:
            acc -= get_classical(model, data, origin_joint_id, lwa).linear
        return acc

    return drift


class Configuration:
    """Joint positions and velocities of a Pinocchio model, and the kinematics the tasks read from it.

    :meth:`update` only stores the state. The kinematics run the first time a task asks for them in a tick, and
    only as far as asked (Pinocchio's ``Data`` objects are kept, never rebuilt):

    - :meth:`com_kinematics` runs ``pin.jacobianSubtreeCenterOfMass`` (or ``pin.jacobianCenterOfMass`` for the
      whole robot): joint placements, the subtree's centre of mass and its Jacobian, and the Jacobians of the
      joints supporting the subtree root;
    - :meth:`frame_placement`, :meth:`frame_jacobian` and :meth:`frame_velocity` run ``pin.computeJointJacobians``
      once (unless a COM pass already placed the joints and filled their Jacobians), then place each frame asked
      for (``pin.updateFramePlacement``, that frame only) and read its Jacobian (``pin.getFrameJacobian``), each
      at most once per tick;
    - :meth:`com_drift`, :meth:`joint_drift` and :meth:`frame_drift` run one second-order ``pin.forwardKinematics``
      pass at q̈ = 0 (with the centres of mass when a COM drift is asked), so that every acceleration read is a
      drift term J̇·v.

    On a floating base q and v live on different spaces (a free flyer has 7 coordinates and 6 velocities): step
    with :meth:`integrate` or :meth:`step`, which use ``pin.integrate``, never ``q + dt·v``.

    The state can come from a full Pinocchio q (:meth:`update`) or from measured values of some joints only
    (:meth:`update_joints`, e.g. encoder angles and velocities); the other coordinates keep their last values
    (initially the model's neutral configuration and zero velocity).

    Attributes:
        model: the Pinocchio model.
        q: configuration [rad or m], shape (model.nq,). A copy: edit it through :meth:`update`.
        v: velocity [rad/s or m/s], shape (model.nv,).
        generation: incremented by every update; tasks use it to tell that their cached quantities are stale.
    """

    def __init__(self, model: pin.Model, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        self.model = model
        self._data_jac = model.createData()  # placements, Jacobians, subtree COMs (position level)
        self._data_drift = model.createData()  # accelerations at q̈ = 0 (drift terms)
        self.q = pin.neutral(model)
        self.v = np.zeros(model.nv)
        self._zero = np.zeros(model.nv)
        self._com: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # this tick's (position, Jacobian) per root
        self._translation_views: dict[int, np.ndarray] = {}
        self._com_drifts: dict[tuple[int, int | None], Callable[[], np.ndarray]] = {}
        self._frames: dict[int, pin.SE3] = {}  # this tick's frame placements (world)
        self._frame_jacobians: dict[tuple[int, int], np.ndarray] = {}  # this tick's (frame, reference) Jacobians
        self._frame_drifts: dict[tuple[int, int, bool], np.ndarray] = {}
        self._frame_ids: dict[str, int] = {}
        self._kinematics_drift_ready = False
        self.generation = 0
        self._joint_jac_ready = False
        self._last_root: int | None = None
        self._drift_ready = False
        self.update(self.q if q is None else q, v)

    def update(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Set the whole state.

        Args:
            q: configuration, shape (nq,).
            v: velocity, shape (nv,); zero when omitted.

        Raises:
            ValueError: wrong shape or non-finite entries.
        """
        q = np.asarray(q, dtype=float)
        if q.shape != self.q.shape or not math.isfinite(q.dot(q)):
            finite_vector("q", q, self.model.nq)  # raises the error that names the field
        self.q[:] = q
        if v is None:
            self.v[:] = 0.0
        else:
            v = np.asarray(v, dtype=float)
            if v.shape != self.v.shape or not math.isfinite(v.dot(v)):
                finite_vector("v", v, self.model.nv)
            self.v[:] = v
        self._invalidate()

    def update_joints(self, joints: JointSubset, q: np.ndarray, v: np.ndarray) -> None:
        """Set the positions and velocities of some joints (e.g. measured ones).

        Args:
            joints: which joints ``q`` and ``v`` describe, in this order.
            q: their coordinates, shape (joints.nq,).
            v: their velocities, shape (joints.nv,).

        Raises:
            ValueError: wrong shape, non-finite entries, or a subset of another model.
        """
        if not joints.belongs_to(self.model):
            raise ValueError("joints: the joint subset was built on a different model")
        self.q[joints.idx_q] = finite_vector("q", q, joints.nq)
        self.v[joints.idx_v] = finite_vector("v", v, joints.nv)
        self._invalidate()

    def integrate(self, v: np.ndarray, dt: float = 1.0) -> np.ndarray:
        """The configuration reached from :attr:`q` at constant velocity ``v`` for ``dt`` [s]: ``pin.integrate``.

        Correct on any joint (a free flyer's quaternion stays unit, a continuous joint's (cos, sin) on its circle).
        The state is not changed.
        """
        return pin.integrate(self.model, self.q, np.asarray(v, dtype=float) * dt)

    def step(self, qdd: np.ndarray, dt: float) -> None:
        """Advance the state by ``dt`` [s] under the accelerations ``qdd`` (nv,): semi-implicit Euler on the group.

        v ← v + dt·q̈, then q ← q ⊕ dt·v (``pin.integrate``), then :meth:`update`.

        Raises:
            ValueError: wrong shape or non-finite ``qdd`` or ``dt``.
        """
        qdd = finite_vector("qdd", qdd, self.model.nv)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive finite time step [s], got {dt!r}")
        v = self.v + dt * qdd
        self.update(pin.integrate(self.model, self.q, dt * v), v)

    def _invalidate(self) -> None:
        self.generation += 1
        if self._com:
            self._com.clear()
        if self._frames:
            self._frames.clear()
        if self._frame_jacobians:
            self._frame_jacobians.clear()
        if self._frame_drifts:
            self._frame_drifts.clear()
        self._joint_jac_ready = False
        self._last_root = None
        self._drift_ready = False
        self._kinematics_drift_ready = False

    # -- position level (one Jacobian pass) ----------------------------------------------------------------------
    def com_kinematics(self, root_joint_id: int) -> tuple[np.ndarray, np.ndarray]:
        """Subtree centre of mass and its Jacobian in the world frame, computed at most once per tick.

        Args:
            root_joint_id: the subtree's root joint (0: the whole robot).

        Returns:
            (position [m], shape (3,); Jacobian [m/rad or m/m], shape (3, nv)): this tick's arrays, shared by
            every caller (read them, do not modify them).
        """
        cached = self._com.get(root_joint_id)
        if cached is None:
            m, d = self.model, self._data_jac
            if root_joint_id == 0:
                jac = pin.jacobianCenterOfMass(m, d, self.q, False)
            else:
                jac = pin.jacobianSubtreeCenterOfMass(m, d, self.q, root_joint_id)
            # Both leave the subtree's centre of mass in data.com[root], in the world frame; copied, since another
            # root's pass overwrites the entries of its own subtree.
            cached = self._com[root_joint_id] = (d.com[root_joint_id].copy(), jac)
            self._last_root = root_joint_id
        return cached

    def joint_translation(self, joint_id: int) -> np.ndarray:
        """Origin of a joint's frame in the world frame [m], shape (3,): a view, valid until the next update.

        Valid after :meth:`com_kinematics` or :meth:`joint_jacobian` of this tick (each places every joint); the
        joints are placed here otherwise.
        """
        if self._last_root is None and not self._joint_jac_ready:
            self._joint_jacobians()
        view = self._translation_views.get(joint_id)
        if view is None:
            view = self._translation_views[joint_id] = self._data_jac.oMi[joint_id].translation
        return view

    def joint_jacobian(self, joint_id: int, supported_root: int | None = None) -> np.ndarray:
        """Jacobian of a joint frame, world-aligned axes at the joint origin, shape (6, nv): linear rows first.

        Args:
            joint_id: the joint.
            supported_root: a subtree root that ``joint_id`` supports; if the last :meth:`com_kinematics` computed
                was that subtree's, the joint's Jacobian is already there and is not recomputed.
        """
        if not (self._joint_jac_ready or (supported_root is not None and supported_root == self._last_root)):
            self._joint_jacobians()
        return pin.getJointJacobian(self.model, self._data_jac, joint_id, pin.LOCAL_WORLD_ALIGNED)

    def _joint_jacobians(self) -> None:
        pin.computeJointJacobians(self.model, self._data_jac, self.q)
        self._joint_jac_ready = True

    # -- acceleration level (one pass at q̈ = 0) ------------------------------------------------------------------
    def com_drift(self, root_joint_id: int, origin_joint_id: int | None = None) -> np.ndarray:
        """Drift acceleration J̇·v of a subtree centre of mass in the world frame [m/s²], shape (3,) (a new array).

        Args:
            root_joint_id: the subtree's root joint (0: the whole robot).
            origin_joint_id: a joint whose origin's drift (:meth:`joint_drift`) is subtracted, or ``None``.
        """
        d = self._drift_data()
        key = (root_joint_id, origin_joint_id)
        reader = self._com_drifts.get(key)
        if reader is None:
            reader = self._com_drifts[key] = subtree_com_drift(self.model, d, root_joint_id, origin_joint_id)
        return reader()

    def joint_drift(self, joint_id: int) -> np.ndarray:
        """Classical drift acceleration of a joint's origin at q̈ = 0, world axes [m/s²], shape (3,)."""
        d = self._drift_data()
        return pin.getClassicalAcceleration(self.model, d, joint_id, pin.LOCAL_WORLD_ALIGNED).linear

    def frame_drift(
        self, frame_id: int, reference: pin.ReferenceFrame = pin.LOCAL, classical: bool | None = None
    ) -> np.ndarray:
        """A frame's acceleration at q̈ = 0, shape (6,), linear rows first [m/s², rad/s²]; once per tick and kind.

        By default it is J̇·v of the Jacobian in ``reference``, i.e. d/dt(J·v) at q̈ = 0: for ``pin.LOCAL`` the
        frame's spatial acceleration in its own axes (``pin.getFrameAcceleration``, d/dt of the body twist), for
        ``pin.LOCAL_WORLD_ALIGNED`` its classical acceleration (``pin.getFrameClassicalAcceleration``: the second
        derivative of the origin's world position, and the angular acceleration in world axes). ``classical``
        forces one kind (they differ by ω × v in the linear rows; e.g. a contact point's material acceleration is
        the classical one in any axes).

        Raises:
            ValueError: a reference other than ``pin.LOCAL`` or ``pin.LOCAL_WORLD_ALIGNED``.
        """
        if reference != pin.LOCAL and reference != pin.LOCAL_WORLD_ALIGNED:
            raise ValueError(f"reference must be pin.LOCAL or pin.LOCAL_WORLD_ALIGNED, got {reference!r}")
        if classical is None:
            classical = reference == pin.LOCAL_WORLD_ALIGNED
        key = (frame_id, int(reference), bool(classical))
        cached = self._frame_drifts.get(key)
        if cached is None:
            d = self._kinematics_drift()
            get = pin.getFrameClassicalAcceleration if classical else pin.getFrameAcceleration
            cached = self._frame_drifts[key] = get(self.model, d, frame_id, reference).vector
        return cached

    def _kinematics_drift(self) -> pin.Data:
        """The joints' accelerations at q̈ = 0 (one second-order forward-kinematics pass per tick)."""
        if not self._kinematics_drift_ready:
            pin.forwardKinematics(self.model, self._data_drift, self.q, self.v, self._zero)
            self._kinematics_drift_ready = True
        return self._data_drift

    def _drift_data(self) -> pin.Data:
        if not self._drift_ready:
            if self._kinematics_drift_ready:  # the joints' accelerations are there: only the COM pass remains
                pin.centerOfMass(self.model, self._data_drift, pin.ACCELERATION, True)
            else:
                pin.centerOfMass(self.model, self._data_drift, self.q, self.v, self._zero, True)
                self._kinematics_drift_ready = True
            self._drift_ready = True
        return self._data_drift

    # -- frames ---------------------------------------------------------------------------------------------------
    def frame_id(self, name: str, field: str = "frame") -> int:
        """The id of a frame (a link, joint or operational frame of the URDF).

        Raises:
            ValueError: naming ``field``, for an unknown name.
        """
        fid = self._frame_ids.get(name) if isinstance(name, str) else None
        if fid is None:
            fid = self._frame_ids[name] = frame_id(self.model, name, field)
        return fid

    def frame_placement(self, frame_id: int) -> pin.SE3:
        """Placement of a frame in the world, T_0f (this tick's object, shared: do not modify it)."""
        placement = self._frames.get(frame_id)
        if placement is None:
            self._ensure_joint_jacobians()
            placement = self._frames[frame_id] = pin.updateFramePlacement(self.model, self._data_jac, frame_id)
        return placement

    def frame_jacobian(self, frame_id: int, reference: pin.ReferenceFrame = pin.LOCAL) -> np.ndarray:
        """Jacobian of a frame, shape (6, nv), linear rows first, in ``reference`` (``pin.LOCAL``: the frame's axes).

        This tick's array, shared by every caller (read it, do not modify it).
        """
        key = (frame_id, int(reference))
        jac = self._frame_jacobians.get(key)
        if jac is None:
            self._ensure_joint_jacobians()
            jac = self._frame_jacobians[key] = pin.getFrameJacobian(self.model, self._data_jac, frame_id, reference)
        return jac

    def frame_velocity(self, frame_id: int, reference: pin.ReferenceFrame = pin.LOCAL) -> np.ndarray:
        """Twist of a frame J·v, shape (6,), linear first [m/s, rad/s], in ``reference``."""
        return self.frame_jacobian(frame_id, reference).dot(self.v)

    def _ensure_joint_jacobians(self) -> None:
        """Joint placements and Jacobians of this tick (a whole-robot COM pass has computed them already)."""
        if not (self._joint_jac_ready or self._last_root == 0):
            self._joint_jacobians()
