"""A payload the model does not know, from the joints' holding torques at rest, and the inertia it adds.

At rest the joint torques carry gravity alone, τ = g(q). Against the model's own g_model(q) at the same pose they
leave the residual r = τ − g_model(q), the gravity torque of whatever the model misses. A point mass m at a frame
p (a tool, a gripped part) adds m·g₀·J_z(q)ᵀ to g, J_z the frame's vertical row of its world-aligned translational
Jacobian and g₀ the model's gravity, so over the joints chosen

    m̂ = aᵀr / aᵀa,    a = g₀·J_zᵀ,

the least-squares mass: exact for a payload at the frame; any other error of the model (its link masses, lengths)
projects onto a, and what does not is left in the fit's ``misfit``. Without a flexible joint q is the measured
pose; with one (the series elastic arm of this robot), the links hang at θm − τ/K, and so does the pose the
caller gives (:class:`~wbc_twmm.enhanced.EnhancedController` does this with the motors' holding torques at
switch-on).

The same point mass adds m·JᵀJ to the joint-space inertia, m·|J_k|² on the diagonal of joint k (J_k the frame's
translational Jacobian column), :func:`point_mass_inertia`: what eq 20's K_r = 4/M_a needs to be set for the load
the arm carries rather than the model's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class PayloadEstimate:
    """Result of :func:`identify_point_payload`.

    Attributes:
        mass: m̂ [kg], the least-squares point mass at the frame (negative: the model is heavier there).
        misfit: r − m̂·a [N·m] per joint, the part of the residual no point mass at the frame explains.
    """

    mass: float
    misfit: np.ndarray


def _frame_id(model: pin.Model, frame: str) -> int:
    if not (isinstance(frame, str) and model.existFrame(frame)):
        raise ValueError(f"the model has no frame {frame!r}")
    return model.getFrameId(frame)


def _translation_jacobian(model: pin.Model, data: pin.Data, q: np.ndarray, frame: str) -> np.ndarray:
    """The frame's world-aligned translational Jacobian at ``q`` (3 × nv)."""
    frame_id = _frame_id(model, frame)
    q = np.asarray(q, dtype=float)
    if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
        raise ValueError(f"q must be {model.nq} finite numbers, got {q!r}")
    return pin.computeFrameJacobian(model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]


def identify_point_payload(
    model: pin.Model, data: pin.Data, q: np.ndarray, torque: np.ndarray, joints_v: np.ndarray, frame: str
) -> PayloadEstimate:
    """The point mass at ``frame`` that best explains the holding ``torque`` at rest (module docstring).

    Args:
        model: the model (its gravity included).
        data: a data of it.
        q: the configuration at rest (link side).
        torque: the torques holding it [N·m], one per entry of ``joints_v``.
        joints_v: the velocity indices of the joints whose torques are known.
        frame: where the payload is assumed (e.g. the tool frame).

    Raises:
        ValueError: no such frame, a ``q`` or ``torque`` of the wrong size or not finite, or joints that do not move
            the frame vertically (then no mass there can be seen).
    """
    jacobian = _translation_jacobian(model, data, q, frame)
    joints_v = np.asarray(joints_v, dtype=int)
    torque = np.asarray(torque, dtype=float)
    if torque.shape != joints_v.shape or not np.all(np.isfinite(torque)):
        raise ValueError(f"torque must be {joints_v.size} finite numbers, got {torque!r}")
    residual = torque - pin.computeGeneralizedGravity(model, data, np.asarray(q, dtype=float))[joints_v]
    lever = -model.gravity.linear[2] * jacobian[2, joints_v]  # a = g₀·J_zᵀ [N·m/kg]
    norm = float(lever @ lever)
    if norm <= 1e-12 * max(1.0, float(residual @ residual)):
        raise ValueError(f"the joints {joints_v.tolist()} do not move frame {frame!r} vertically at this pose")
    mass = float(lever @ residual) / norm
    return PayloadEstimate(mass, residual - mass * lever)


def point_mass_inertia(
    model: pin.Model, data: pin.Data, q: np.ndarray, mass: float, joints_v: np.ndarray, frame: str
) -> np.ndarray:
    """m·|J_k|² [kg·m²]: what a point ``mass`` at ``frame`` adds to the inertia's diagonal at ``joints_v``.

    Args:
        model: the model.
        data: a data of it.
        q: the configuration.
        mass: the point mass [kg].
        joints_v: the velocity indices of the joints k.
        frame: where the mass is.

    Raises:
        ValueError: no such frame, a bad ``q``.
    """
    jacobian = _translation_jacobian(model, data, q, frame)[:, np.asarray(joints_v, dtype=int)]
    return float(mass) * np.einsum("ij,ij->j", jacobian, jacobian)
