"""Resonance ratio control of a two-mass system (paper Section III, eq 11-20).

The two-mass system of Fig. 4: a motor, acceleration-controlled (its disturbance observer makes θ̈m follow the
reference), drives an arm of inertia Ma [kg·m²] through a spring of stiffness Kf [N·m/rad]. Feeding the reaction
torque τreac = Kf·(θm − θa) back with gain Kr [1/(kg·m²)] (Fig. 5), θ̈m = θ̈ref − Kr·τreac, moves the motor-side
resonance from ωa to ωm (eq 15-17). A PD loop on the motor angle (Fig. 6), θ̈ref = Kpn·(θcmd − θm) − Kvn·θ̇m,
closes the semi-closed loop of eq 18-19 with characteristic polynomial Λ.

Transfer functions are returned as ``(num, den)`` coefficient arrays in descending powers of s (the convention of
``numpy.polyval`` and ``scipy.signal``).

:func:`effective_arm_inertia` gives the Ma of each arm joint at a pose from the nominal Pinocchio model, so that
:func:`design_gains` (eq 20) can be applied per joint and per pose.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import TwmmRobot


def _positive(name: str, value: float | np.ndarray) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.size == 0 or not np.all(np.isfinite(array)) or np.any(array <= 0.0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return array


def _non_negative(name: str, value: float | np.ndarray) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.size == 0 or not np.all(np.isfinite(array)) or np.any(array < 0.0):
        raise ValueError(f"{name} must be non-negative and finite, got {value!r}")
    return array


def _scalar(name: str, value: float, check: Callable[[str, float], np.ndarray]) -> float:
    array = check(name, value)
    if array.ndim != 0:
        raise ValueError(f"{name} must be a scalar for a transfer function, got shape {array.shape}")
    return float(array)


def arm_resonance(arm_inertia: float | np.ndarray, stiffness: float | np.ndarray) -> np.ndarray:
    """ωa = √(Kf / Ma) [rad/s] (eq 15): the arm's resonance, the anti-resonance of the motor side.

    Args:
        arm_inertia: Ma [kg·m²] (scalar or per joint).
        stiffness: Kf [N·m/rad] (scalar or per joint).
    """
    return np.sqrt(_positive("stiffness", stiffness) / _positive("arm_inertia", arm_inertia))


def motor_resonance(
    arm_inertia: float | np.ndarray, stiffness: float | np.ndarray, kr: float | np.ndarray
) -> np.ndarray:
    """ωm = √(Kf/Ma · (1 + Kr·Ma)) [rad/s] (eq 16): the motor-side resonance under reaction torque feedback.

    Args:
        arm_inertia: Ma [kg·m²].
        stiffness: Kf [N·m/rad].
        kr: reaction torque feedback gain Kr [1/(kg·m²)], ≥ 0 (0: no feedback, ωm = ωa).
    """
    ma = _positive("arm_inertia", arm_inertia)
    return arm_resonance(ma, stiffness) * np.sqrt(1.0 + _non_negative("kr", kr) * ma)


def resonance_ratio(arm_inertia: float | np.ndarray, kr: float | np.ndarray) -> np.ndarray:
    """K = ωm / ωa = √(1 + Kr·Ma) (eq 17), dimensionless."""
    return np.sqrt(1.0 + _non_negative("kr", kr) * _positive("arm_inertia", arm_inertia))


def motor_transfer_function(arm_inertia: float, stiffness: float, kr: float) -> tuple[np.ndarray, np.ndarray]:
    """θm / θ̈ref = (s² + ωa²) / ((s² + ωm²)·s²) (eq 11-12) [rad per rad/s²].

    Returns:
        (num, den) in descending powers of s.
    """
    ma = _scalar("arm_inertia", arm_inertia, _positive)
    kf = _scalar("stiffness", stiffness, _positive)
    wa2 = kf / ma
    wm2 = wa2 * (1.0 + _scalar("kr", kr, _non_negative) * ma)
    return np.array([1.0, 0.0, wa2]), np.array([1.0, 0.0, wm2, 0.0, 0.0])


def arm_transfer_function(arm_inertia: float, stiffness: float) -> tuple[np.ndarray, np.ndarray]:
    """θa / θm = Kf / (Ma·s² + Kf) = ωa² / (s² + ωa²) (eq 13-14), dimensionless.

    Returns:
        (num, den) in descending powers of s.
    """
    wa2 = _scalar("stiffness", stiffness, _positive) / _scalar("arm_inertia", arm_inertia, _positive)
    return np.array([wa2]), np.array([1.0, 0.0, wa2])


def characteristic_polynomial(arm_inertia: float, stiffness: float, kr: float, kpn: float, kvn: float) -> np.ndarray:
    """Λ = s⁴ + Kvn·s³ + (Kpn + ωm²)·s² + Kvn·ωa²·s + Kpn·ωa² (below eq 19).

    Args:
        arm_inertia: Ma [kg·m²].
        stiffness: Kf [N·m/rad].
        kr: reaction torque gain Kr [1/(kg·m²)].
        kpn: position gain Kpn [1/s²].
        kvn: velocity gain Kvn [1/s].

    Returns:
        The five coefficients of Λ in descending powers of s.
    """
    ma = _scalar("arm_inertia", arm_inertia, _positive)
    kf = _scalar("stiffness", stiffness, _positive)
    kpn = _scalar("kpn", kpn, _non_negative)
    kvn = _scalar("kvn", kvn, _non_negative)
    wa2 = kf / ma
    wm2 = wa2 * (1.0 + _scalar("kr", kr, _non_negative) * ma)
    return np.array([1.0, kvn, kpn + wm2, kvn * wa2, kpn * wa2])


def closed_loop_motor_transfer_function(
    arm_inertia: float, stiffness: float, kr: float, kpn: float, kvn: float
) -> tuple[np.ndarray, np.ndarray]:
    """θm^res / θcmd = Kpn·(s² + ωa²) / Λ (eq 18), dimensionless."""
    den = characteristic_polynomial(arm_inertia, stiffness, kr, kpn, kvn)
    wa2 = stiffness / arm_inertia
    return kpn * np.array([1.0, 0.0, wa2]), den


def closed_loop_arm_transfer_function(
    arm_inertia: float, stiffness: float, kr: float, kpn: float, kvn: float
) -> tuple[np.ndarray, np.ndarray]:
    """θa^res / θcmd = Kpn·ωa² / Λ (eq 19), dimensionless."""
    den = characteristic_polynomial(arm_inertia, stiffness, kr, kpn, kvn)
    return np.array([kpn * stiffness / arm_inertia]), den


@dataclass(frozen=True)
class RRCGains:
    """Gains of eq 20 (arrays with the shape of the inputs, one entry per joint).

    Attributes:
        kr: reaction torque feedback gain Kr = 4/Ma [1/(kg·m²)].
        kpn: position gain Kpn = ωa² [1/s²].
        kvn: velocity gain Kvn = 4·ωa [1/s].
        omega_a: arm resonance ωa [rad/s] (eq 15).
        omega_m: motor-side resonance with this Kr, ωm = √5·ωa [rad/s] (eq 16).
        resonance_ratio: K = √5 (eq 17).
    """

    kr: np.ndarray
    kpn: np.ndarray
    kvn: np.ndarray
    omega_a: np.ndarray
    omega_m: np.ndarray
    resonance_ratio: np.ndarray


def design_gains(arm_inertia: float | np.ndarray, stiffness: float | np.ndarray) -> RRCGains:
    """Resonance ratio control gains of eq 20: Kr = 4/Ma, Kpn = ωa², Kvn = 4·ωa.

    With them Λ = (s + ωa)⁴: all four closed-loop poles at −ωa, the resonance ratio is K = √5.

    Args:
        arm_inertia: Ma per joint [kg·m²] (e.g. :func:`effective_arm_inertia`).
        stiffness: Kf per joint [N·m/rad].

    Raises:
        ValueError: a non-positive or non-finite inertia or stiffness (the message names it).
    """
    ma = _positive("arm_inertia", arm_inertia)
    kf = _positive("stiffness", stiffness)
    ma, kf = np.broadcast_arrays(ma, kf)
    wa = np.sqrt(kf / ma)
    kr = 4.0 / ma
    return RRCGains(
        kr=kr,
        kpn=wa**2,
        kvn=4.0 * wa,
        omega_a=wa,
        omega_m=motor_resonance(ma, kf, kr),
        resonance_ratio=resonance_ratio(ma, kr),
    )


def effective_arm_inertia(robot: TwmmRobot, pose: np.ndarray | None = None, body_angle: float = 0.0) -> np.ndarray:
    """Ma of each arm joint: the link-side inertia that joint sees with every other joint held [kg·m²].

    This is the diagonal entry M_kk of the rigid nominal model's joint-space inertia matrix (``pin.crba``):
    the torque per unit acceleration of joint k when all other accelerations are zero. It is the inertia of the
    links beyond joint k about joint k's axis and does not depend on the body angle for this planar model.
    Motor rotors are not included (they sit on the motor side of the spring).

    Args:
        robot: the nominal model.
        pose: arm angles (θ1, θ2, θ3) [rad]; ``robot.params.nominal_arm_pose`` by default.
        body_angle: θ0 [rad].

    Returns:
        (Ma1, Ma2, Ma3) [kg·m²].
    """
    pose = np.asarray(robot.params.nominal_arm_pose if pose is None else pose, dtype=float)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"pose must be three finite arm angles (θ1, θ2, θ3), got {pose!r}")
    q = robot.configuration(np.array([body_angle, *pose]))
    inertia = pin.crba(robot.model, robot.data, q)
    return np.array([inertia[i, i] for i in robot.v_arm])
