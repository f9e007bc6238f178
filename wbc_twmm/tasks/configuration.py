"""The robot state seen by the tasks: q and v, with the kinematics run once per tick."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .checks import finite_vector
from .joints import JointSubset


class Configuration:
    """Joint positions and velocities of a Pinocchio model, and the kinematics every task reads from.

    :meth:`update` runs ``pin.centerOfMass(model, data, q, v, 0)`` once: it fills the joint placements, the joint
    velocities, the joint accelerations at q̈ = 0 (so every acceleration read here is a drift term J̇·v) and the
    centres of mass of all subtrees. Jacobians are computed on first request in each tick, on a second ``Data``, and
    cached until the next update.

    The state can come from a full Pinocchio q (:meth:`update`) or from measured values of some joints only
    (:meth:`update_joints`, e.g. encoder angles and velocities); the other coordinates keep their last values
    (initially the model's neutral configuration and zero velocity).

    Attributes:
        model: the Pinocchio model.
        data: kinematics of the current state (read-only for the tasks).
        q: configuration [rad or m], shape (model.nq,). A copy: edit it through :meth:`update`.
        v: velocity [rad/s or m/s], shape (model.nv,).
    """

    def __init__(self, model: pin.Model, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        self.model = model
        self.data = model.createData()
        self._data_jac = model.createData()
        self.q = pin.neutral(model)
        self.v = np.zeros(model.nv)
        self._zero = np.zeros(model.nv)
        self._com_jac: dict[int, np.ndarray] = {}
        self._joint_jac_ready = False
        self.update(self.q if q is None else q, v)

    def update(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Set the whole state and run the kinematics.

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
        self._refresh()

    def update_joints(self, joints: JointSubset, q: np.ndarray, v: np.ndarray) -> None:
        """Set the positions and velocities of some joints (e.g. measured ones) and run the kinematics.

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
        self._refresh()

    def _refresh(self) -> None:
        pin.centerOfMass(self.model, self.data, self.q, self.v, self._zero, True)
        self._com_jac.clear()
        self._joint_jac_ready = False
        self._last_root: int | None = None

    # -- quantities read by the tasks -------------------------------------------------------------------------
    def com_state(self, root_joint_id: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centre of mass of the subtree rooted at a joint (0: the whole robot), in the world frame.

        Returns:
            (position [m], velocity [m/s], drift acceleration J̇·v [m/s²]), each of shape (3,).
        """
        d = self.data
        if root_joint_id == 0:
            return d.com[0].copy(), d.vcom[0].copy(), d.acom[0].copy()
        # Pinocchio 4 keeps the subtree quantities (i > 0) in the frame of joint i.
        placement = d.oMi[root_joint_id]
        rot = placement.rotation
        return placement.act(d.com[root_joint_id]), rot @ d.vcom[root_joint_id], rot @ d.acom[root_joint_id]

    def com_jacobian(self, root_joint_id: int) -> np.ndarray:
        """Jacobian of the subtree centre of mass in the world frame, shape (3, nv) [m/rad or m/m]."""
        jac = self._com_jac.get(root_joint_id)
        if jac is None:
            jac = pin.jacobianSubtreeCenterOfMass(self.model, self._data_jac, self.q, root_joint_id)
            self._com_jac[root_joint_id] = jac
            self._last_root = root_joint_id
        return jac

    def joint_origin_state(self, joint_id: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Origin of a joint's frame in the world frame.

        Returns:
            (position [m], velocity [m/s], classical drift acceleration [m/s²] at q̈ = 0), each of shape (3,).
        """
        m, d, frame = self.model, self.data, pin.LOCAL_WORLD_ALIGNED
        return (
            d.oMi[joint_id].translation.copy(),
            pin.getVelocity(m, d, joint_id, frame).linear,
            pin.getClassicalAcceleration(m, d, joint_id, frame).linear,
        )

    def joint_jacobian(self, joint_id: int, supported_root: int | None = None) -> np.ndarray:
        """Jacobian of a joint frame, world-aligned axes at the joint origin, shape (6, nv): linear rows first.

        Args:
            joint_id: the joint.
            supported_root: a subtree root that ``joint_id`` supports; if the last :meth:`com_jacobian` computed
                was that subtree's, the joint's Jacobian is already there and is not recomputed.
        """
        if not (self._joint_jac_ready or (supported_root is not None and supported_root == self._last_root)):
            pin.computeJointJacobians(self.model, self._data_jac, self.q)
            self._joint_jac_ready = True
        return pin.getJointJacobian(self.model, self._data_jac, joint_id, pin.LOCAL_WORLD_ALIGNED)
