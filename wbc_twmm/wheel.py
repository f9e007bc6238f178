"""Stabilisation of the passive body joint through the wheel: analysis of the loop of eq 38-42 (Section V-B).

The wheel is acceleration-controlled: its angular acceleration θ̈w (absolute wheel angle, x = R·θw on flat
ground) is the loop's input, realised by the wheel motor, whose torque τ acts +τ on the wheel and −τ on the body
(the motor sits in the body). The wheel rolls without slipping on a flat floor (x = R·θw, base_z fixed) and the
arm joints are held at the pose. Reducing Pinocchio's model to the coordinates p = (θw, θ0) with
v = S·ṗ, S = [R·e_x + e_wheel, e_body], gives M_r·p̈ + h_r = (τ, −τ); adding the two rows removes τ:

    (1, 1)·(M_r·p̈ + h_r) = 0   ⇒   θ̈0 = a·(θ0 − θ0*) + b·θ̈w    (linearised at rest about the equilibrium θ0*)

with M_r = SᵀMS from ``pin.crba`` and the gravity stiffness Sᵀ(∂τ/∂q)S from ``pin.computeRNEADerivatives``
(the velocity terms vanish at rest). θ0* puts the COG of body + arm above the axle.

The paper's eq 38 (second row of eq 8, body-joint torque zero, no motor reaction) reads
θ̈0 = −(1/l0)·(R·θ̈w + g·θ0): a = −g/l0 < 0, the sign of a hanging pendulum. The linearisation gives a > 0, as an
inverted body must. With eq 40, θ̈w = Kpd·(θ0 − θ0cmd) + Kvd·(θ̇0 − θ̇0cmd), the closed loop is

    s² − b·Kvd·s − (a + b·Kpd) = 0,

stable iff b·Kvd < 0 and a + b·Kpd < 0 (b < 0: pushing the wheel forward tips the body back).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import TwmmRobot


def _finite(name: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _positive(name: str, value: float) -> float:
    if _finite(name, value) <= 0.0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return float(value)


# -- the paper's loop, as printed (eq 41-42) -----------------------------------------------------------------
def paper_transfer_function(
    kpd: float, kvd: float, wheel_radius: float, body_length: float, gravity: float = 9.81
) -> tuple[np.ndarray, np.ndarray]:
    """G(s) = θ0^res/θ0^cmd of eq 41 as printed: (R/l0)(Kpd + Kvd·s) / (s² + (R/l0)·Kvd·s + (R·Kpd + g)/l0).

    The denominator carries the paper's hanging-pendulum sign of g (see the module docstring).

    Args:
        kpd: Kpd [1/s²].
        kvd: Kvd [1/s].
        wheel_radius: R [m].
        body_length: l0 [m].
        gravity: g [m/s²].

    Returns:
        (num, den) in descending powers of s.
    """
    kpd, kvd = _finite("kpd", kpd), _finite("kvd", kvd)
    r, l0 = _positive("wheel_radius", wheel_radius), _positive("body_length", body_length)
    g = _positive("gravity", gravity)
    return np.array([r / l0 * kvd, r / l0 * kpd]), np.array([1.0, r / l0 * kvd, (r * kpd + g) / l0])


def natural_frequency_and_damping(
    kpd: float, kvd: float, wheel_radius: float, body_length: float, gravity: float = 9.81
) -> tuple[float, float]:
    """(ωn [rad/s], ζ) of eq 42 as printed: ωn = √((R·Kpd + g)/l0), ζ = Kvd·R / (2·l0·ωn).

    Raises:
        ValueError: R·Kpd + g ≤ 0 (no real natural frequency), or a bad argument.
    """
    _, den = paper_transfer_function(kpd, kvd, wheel_radius, body_length, gravity)
    if den[2] <= 0.0:
        raise ValueError(f"(R·Kpd + g)/l0 = {den[2]:.6g} ≤ 0: eq 42 has no real natural frequency")
    wn = math.sqrt(den[2])
    return wn, den[1] / (2.0 * wn)


# -- the loop of the Pinocchio model -------------------------------------------------------------------------
@dataclass(frozen=True)
class PassiveJointLinearisation:
    """θ̈0 = a·(θ0 − θ0*) + b·θ̈w about the upright equilibrium, arm held at ``pose``.

    Attributes:
        pose: arm angles (θ1, θ2, θ3) [rad].
        body_angle: θ0*, the equilibrium body angle (COG above the axle) [rad].
        a: ∂θ̈0/∂θ0 [1/s²]; > 0 for the inverted body.
        b: ∂θ̈0/∂θ̈w, dimensionless; the paper's eq 38 has −R/l0.
        gravity: g [m/s²].
        wheel_radius: R [m].
    """

    pose: np.ndarray
    body_angle: float
    a: float
    b: float
    gravity: float
    wheel_radius: float

    @property
    def equivalent_length(self) -> float:
        """g/a [m]: the simple inverted pendulum with the same open-loop pole √a (the paper's l0 in eq 38)."""
        return self.gravity / self.a

    @property
    def open_loop_poles(self) -> np.ndarray:
        """±√a [1/s] with the wheel acceleration held at zero."""
        root = np.sqrt(complex(self.a))
        return np.array([root, -root])

    def characteristic_polynomial(self, kpd: float, kvd: float) -> np.ndarray:
        """Coefficients of s² − b·Kvd·s − (a + b·Kpd) with eq 40's θ̈w = Kpd·(θ0 − θ0*) + Kvd·θ̇0."""
        return np.array([1.0, -self.b * _finite("kvd", kvd), -(self.a + self.b * _finite("kpd", kpd))])


def equilibrium_body_angle(robot: TwmmRobot, pose: np.ndarray, tol: float = 1e-12) -> float:
    """θ0* [rad] at which the COG of body + arm (eq 3) lies above the axle, G_x = 0, found by Newton's method."""
    theta0 = 0.0
    for _ in range(50):
        q = np.array([theta0, *pose])
        gx = robot.cog(q)[0]
        if abs(gx) < tol:
            return theta0
        theta0 -= gx / robot.cog_jacobian(q)[0, 0]
    raise ValueError(f"no upright equilibrium found for the arm pose {pose!r} (G_x = {gx:.3g} m)")


def _pose(robot: TwmmRobot, pose: np.ndarray | None) -> np.ndarray:
    pose = np.asarray(robot.params.nominal_arm_pose if pose is None else pose, dtype=float)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"pose must be three finite arm angles (θ1, θ2, θ3), got {pose!r}")
    return pose


def linearise_passive_joint(
    robot: TwmmRobot, pose: np.ndarray | None = None, reaction_torque: bool = True
) -> PassiveJointLinearisation:
    """Linearise the body's dynamics under wheel acceleration control (module docstring).

    Args:
        robot: the rigid nominal model (``base_x``, ``base_z``, ``wheel``, ``body``, ``arm1..3``).
        pose: arm angles held (θ1, θ2, θ3) [rad]; ``robot.params.nominal_arm_pose`` by default.
        reaction_torque: include the wheel motor's reaction −τ on the body (the real robot). ``False`` gives the
            paper's eq 8 assumption (no torque at the body joint), for comparison.
    """
    pose = _pose(robot, pose)
    model, data = robot.model, robot.data
    theta0 = equilibrium_body_angle(robot, pose)
    q = robot.configuration(np.array([theta0, *pose]))
    zero = np.zeros(model.nv)
    dtau_dq = pin.computeRNEADerivatives(model, data, q, zero, zero)[0].copy()
    mass = pin.crba(model, data, q).copy()
    mass = np.triu(mass) + np.triu(mass, 1).T
    radius = robot.params.wheel_radius
    select = np.zeros((model.nv, 2))
    select[robot.joints["base_x"].idx_v, 0] = radius
    select[robot.joints["wheel"].idx_v, 0] = 1.0
    select[robot.joints["body"].idx_v, 1] = 1.0
    # Rows of the reduced dynamics: τ on the wheel row, −τ on the body row; their sum is free of τ.
    rows = np.array([1.0, 1.0]) if reaction_torque else np.array([0.0, 1.0])
    inertia = rows @ select.T @ mass @ select
    stiffness = rows @ select.T @ dtau_dq @ select
    return PassiveJointLinearisation(
        pose=pose,
        body_angle=float(theta0),
        a=float(-stiffness[1] / inertia[1]),
        b=float(-inertia[0] / inertia[1]),
        gravity=robot.params.gravity,
        wheel_radius=radius,
    )


def closed_loop_eigenvalues(robot: TwmmRobot, kpd: float, kvd: float, pose: np.ndarray | None = None) -> np.ndarray:
    """Eigenvalues [1/s] of the passive-joint loop with eq 40's gains on the linearised rigid nominal robot.

    Args:
        robot: the nominal model.
        kpd: Kpd [1/s²] (Table VI: 80, Table VII: 10.5).
        kvd: Kvd [1/s] (Table VI: 22.6, Table VII: 27.2).
        pose: arm angles held (θ1, θ2, θ3) [rad]; the nominal pose by default.

    Returns:
        The two roots of s² − b·Kvd·s − (a + b·Kpd) (complex array, shape (2,)); stable iff both have
        negative real parts. (The wheel angle and rate add two poles at 0, outside this loop.)
    """
    return np.roots(linearise_passive_joint(robot, pose).characteristic_polynomial(kpd, kvd)).astype(complex)


def design_wheel_gains(
    robot: TwmmRobot, poles: tuple[complex, complex], pose: np.ndarray | None = None
) -> tuple[float, float]:
    """(Kpd [1/s²], Kvd [1/s]) that place the passive-joint loop's two poles at ``poles``.

    Matching s² − b·Kvd·s − (a + b·Kpd) = s² − (p1 + p2)·s + p1·p2 gives Kvd = (p1 + p2)/b and
    Kpd = −(p1·p2 + a)/b.

    Args:
        robot: the nominal model.
        poles: two stable poles [1/s]: both real, or a complex-conjugate pair.
        pose: arm angles held (θ1, θ2, θ3) [rad]; the nominal pose by default.

    Raises:
        ValueError: poles that are not two, not finite, not conjugate, or not in the open left half-plane.
    """
    p = np.asarray(poles, dtype=complex)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"poles must be two finite numbers, got {poles!r}")
    if np.any(p.real >= 0.0):
        raise ValueError(f"poles must have negative real parts (stabilising gains), got {poles!r}")
    total, product = p[0] + p[1], p[0] * p[1]
    scale = max(1.0, abs(product))
    if abs(total.imag) > 1e-9 * scale or abs(product.imag) > 1e-9 * scale:
        raise ValueError(f"poles must be real or a complex-conjugate pair, got {poles!r}")
    lin = linearise_passive_joint(robot, pose)
    return float(-(product.real + lin.a) / lin.b), float(total.real / lin.b)
