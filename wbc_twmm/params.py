"""Physical parameters of the two-wheel mobile manipulator (paper Tables I, VI, VII).

All values are SI (kg, m, s, rad, N·m, A). A value of the wrong type (``None``, a string, ``True``: a bool is not a
number) raises TypeError, one out of range ValueError, both naming the field. The default :class:`RobotParams` is
the robot of the paper's Table VII; :func:`heavier` and :func:`longer` are the Section VI variants (lines 2 and 3
of Figs 11-12).

The paper gives masses and lengths only. What it leaves open (motor inertias, joint stiffness, friction, torque
constants, contact) is chosen here and justified in each field's comment; ``docs/model.md`` collects it.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields, replace

ARM_JOINTS = ("arm1", "arm2", "arm3")
"""Names of the three actuated, flexible arm joints."""


def _require_number(owner: str, name: str, value: object) -> None:
    """A real number (``bool`` is not one), else TypeError naming the field."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{owner}.{name} must be a number, got {type(value).__name__} {value!r}")


def _require_positive(owner: str, name: str, value: float) -> None:
    _require_number(owner, name, value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{owner}.{name} must be a positive finite number, got {value!r}")


def _require_non_negative(owner: str, name: str, value: float) -> None:
    _require_number(owner, name, value)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{owner}.{name} must be a non-negative finite number, got {value!r}")


def _require_entries(owner: str, name: str, value: object, count: int) -> tuple:
    """``value`` as a tuple of ``count`` entries: TypeError if it is not a sequence, ValueError if too short/long."""
    if isinstance(value, (str, bytes, dict)) or not (hasattr(value, "__len__") and hasattr(value, "__iter__")):
        raise TypeError(f"{owner}.{name} must be a sequence of {count} entries, got {type(value).__name__} {value!r}")
    if len(value) != count:
        raise ValueError(f"{owner}.{name} must have {count} entries, got {len(value)}")
    return tuple(value)


def _require_type(owner: str, name: str, value: object, kind: type) -> None:
    if not isinstance(value, kind):
        raise TypeError(f"{owner}.{name} must be {kind.__name__}, got {type(value).__name__} {value!r}")


@dataclass(frozen=True)
class ArmActuatorParams:
    """One flexible arm joint: motor rotor (reflected through the gear) - spring/damper - link.

    Attributes:
        rotor_inertia: reflected motor inertia at the joint side, N²·J_rotor [kg·m²].
        stiffness: joint (gear + link) torsional stiffness K_f [N·m/rad].
        damping: structural damping of the spring [N·m·s/rad].
        viscous_friction: motor-side viscous friction D [N·m·s/rad] (eq 21's D·θ̇).
        torque_constant: joint-side torque constant N·K_t [N·m/A].
        current_limit: amplifier current limit [A]; the current saturates at ±this value.
    """

    rotor_inertia: float
    stiffness: float
    damping: float
    viscous_friction: float = 0.01
    torque_constant: float = 3.0
    current_limit: float = 10.0

    def __post_init__(self) -> None:
        for name in ("rotor_inertia", "stiffness", "torque_constant", "current_limit"):
            _require_positive("ArmActuatorParams", name, getattr(self, name))
        for name in ("damping", "viscous_friction"):
            _require_non_negative("ArmActuatorParams", name, getattr(self, name))


@dataclass(frozen=True)
class WheelMotorParams:
    """The wheel motor, mounted in the body: its torque acts on the wheel and, reversed, on the body.

    The rotor's reflected inertia is lumped into the wheel inertia (:attr:`RobotParams.wheel_inertia`).

    Attributes:
        torque_constant: wheel-side torque constant [N·m/A].
        current_limit: amplifier current limit [A].
        viscous_friction: viscous friction on the wheel-body relative rate [N·m·s/rad].
    """

    torque_constant: float = 2.0
    current_limit: float = 15.0
    viscous_friction: float = 0.02

    def __post_init__(self) -> None:
        for name in ("torque_constant", "current_limit"):
            _require_positive("WheelMotorParams", name, getattr(self, name))
        _require_non_negative("WheelMotorParams", "viscous_friction", self.viscous_friction)


@dataclass(frozen=True)
class PassiveJointParams:
    """Friction of the passive body joint (the paper, Section VIII, calls it large and hard to model).

    The passive joint is the body's bearing on the axle; its friction acts between the wheel and the body:
    τf = viscous·(θ̇w − θ̇0) + coulomb·tanh((θ̇w − θ̇0)/velocity_scale), −τf on the wheel and +τf on the body
    (:mod:`wbc_twmm.plant`).
    """

    viscous: float = 0.2
    coulomb: float = 0.2
    velocity_scale: float = 0.01

    def __post_init__(self) -> None:
        _require_non_negative("PassiveJointParams", "viscous", self.viscous)
        _require_non_negative("PassiveJointParams", "coulomb", self.coulomb)
        _require_positive("PassiveJointParams", "velocity_scale", self.velocity_scale)


@dataclass(frozen=True)
class ContactParams:
    """Compliant wheel-terrain contact.

    Normal force F_n = max(0, k·δ + c·δ̇) for penetration δ > 0; tangential force
    F_t = -μ·F_n·tanh(v_slip / v_s) (regularised Coulomb friction).

    The stiffness gives ~1.2 mm static deflection under the 23.9 kg robot (a hard rubber tyre); v_s = 1 cm/s
    keeps the slip needed for the traction force below 1% of the speed (``tests/test_plant.py``); the plant
    bounds the friction within a step so that it cannot overshoot zero slip at any load (:mod:`wbc_twmm.plant`).
    """

    stiffness: float = 2.0e5
    damping: float = 1.3e3
    friction: float = 0.8
    slip_velocity_scale: float = 0.01

    def __post_init__(self) -> None:
        _require_positive("ContactParams", "stiffness", self.stiffness)
        _require_non_negative("ContactParams", "damping", self.damping)
        _require_non_negative("ContactParams", "friction", self.friction)
        _require_positive("ContactParams", "slip_velocity_scale", self.slip_velocity_scale)


def _default_arm_actuators() -> tuple[ArmActuatorParams, ArmActuatorParams, ArmActuatorParams]:
    # Stiffness: with the motors held and the body clamped, the lowest mode of the link-side arm at the nominal
    # pose is 15.0 rad/s, the paper's ωa (Kpn = ωa² = 225, Table VI); TwmmRobot.arm_modes computes it (gravity
    # stiffness included) and tests/test_plant.py rings the arm on the plant to check it. Joint k's stiffness is
    # proportional to the link-side inertia M_kk it carries (0.254, 0.106, 0.016 kg·m² at the nominal pose), all
    # scaled together to put the lowest mode at 15 rad/s, then rounded. Damping: 2% of critical per joint,
    # c_k = 0.04·sqrt(K_k·M_kk). Rotor inertia: a ~1e-5 kg·m² dc motor rotor behind a 1:50..1:70 gear, which
    # puts each motor-side resonance sqrt(K/J_m) at 22-57 rad/s.
    return (
        ArmActuatorParams(rotor_inertia=0.05, stiffness=160.0, damping=0.255),
        ArmActuatorParams(rotor_inertia=0.03, stiffness=66.0, damping=0.106),
        ArmActuatorParams(rotor_inertia=0.02, stiffness=10.0, damping=0.016),
    )


@dataclass(frozen=True)
class RobotParams:
    """The robot: wheel, passive body and 3-link arm with point masses at the link tips (Table VII default).

    Attributes:
        wheel_mass: m_w, both wheels together [kg].
        wheel_radius: R [m].
        wheel_inertia: wheel (+ reflected wheel-motor rotor) inertia about the axle [kg·m²]; ``None`` means a
            uniform disc, m_w·R²/2.
        masses: (m0, m1, m2, m3), point masses at the tips of body and links 1-3 [kg].
        lengths: (l0, l1, l2, l3), body (axle to body mass) and link lengths [m].
        nominal_arm_pose: (θ1, θ2, θ3) the arm holds in the paper's studies [rad]: folded, so that the COG
            Jacobian over the arm is well conditioned (condition number 3.5), with the COG above the axle
            (G_x = 0 at θ0 = 0, to 0.1 mm) so that the robot can stand still upright.
        arm: the three flexible arm actuators.
        wheel_motor: the wheel motor.
        passive_joint: friction of the body joint.
        contact: the wheel-terrain contact.
        gravity: g [m/s²], acting along -z.
    """

    wheel_mass: float = 8.5
    wheel_radius: float = 0.2
    wheel_inertia: float | None = None
    masses: tuple[float, float, float, float] = (13.0, 1.06, 0.84, 0.5)
    lengths: tuple[float, float, float, float] = (0.125, 0.2, 0.2, 0.18)
    nominal_arm_pose: tuple[float, float, float] = (0.5, -1.2, 0.0073)
    arm: tuple[ArmActuatorParams, ArmActuatorParams, ArmActuatorParams] = field(default_factory=_default_arm_actuators)
    wheel_motor: WheelMotorParams = field(default_factory=WheelMotorParams)
    passive_joint: PassiveJointParams = field(default_factory=PassiveJointParams)
    contact: ContactParams = field(default_factory=ContactParams)
    gravity: float = 9.81

    def __post_init__(self) -> None:
        _require_positive("RobotParams", "wheel_mass", self.wheel_mass)
        _require_positive("RobotParams", "wheel_radius", self.wheel_radius)
        if self.wheel_inertia is not None:
            _require_positive("RobotParams", "wheel_inertia", self.wheel_inertia)
        _require_positive("RobotParams", "gravity", self.gravity)
        for name, count in (("masses", 4), ("lengths", 4), ("nominal_arm_pose", 3), ("arm", 3)):
            object.__setattr__(self, name, _require_entries("RobotParams", name, getattr(self, name), count))
        for i, m in enumerate(self.masses):
            _require_positive("RobotParams", f"masses[{i}]", m)
        for i, length in enumerate(self.lengths):
            _require_positive("RobotParams", f"lengths[{i}]", length)
        for i, angle in enumerate(self.nominal_arm_pose):
            _require_number("RobotParams", f"nominal_arm_pose[{i}]", angle)
            if not math.isfinite(angle):
                raise ValueError(f"RobotParams.nominal_arm_pose[{i}] must be finite, got {angle!r}")
        for i, actuator in enumerate(self.arm):
            _require_type("RobotParams", f"arm[{i}]", actuator, ArmActuatorParams)
        _require_type("RobotParams", "wheel_motor", self.wheel_motor, WheelMotorParams)
        _require_type("RobotParams", "passive_joint", self.passive_joint, PassiveJointParams)
        _require_type("RobotParams", "contact", self.contact, ContactParams)

    @property
    def wheel_rotational_inertia(self) -> float:
        """Wheel inertia about the axle [kg·m²] (the uniform-disc value when not given)."""
        if self.wheel_inertia is not None:
            return self.wheel_inertia
        return 0.5 * self.wheel_mass * self.wheel_radius**2

    @property
    def arm_mass(self) -> float:
        """M1 = m1 + m2 + m3, the mass of the virtual second pendulum [kg] (Section II-B)."""
        return sum(self.masses[1:])

    @property
    def upper_mass(self) -> float:
        """m0 + M1, the mass carried by the passive joint [kg]."""
        return sum(self.masses)

    def with_tool_payload(self, mass: float) -> RobotParams:
        """These parameters with ``mass`` [kg] more at the last link's tip (the tool frame): a carried payload.

        Raises:
            TypeError: ``mass`` is not a number.
            ValueError: ``mass`` is not finite, or leaves the last link's mass not positive (``masses[3]``).
        """
        _require_number("RobotParams.with_tool_payload", "mass", mass)
        if not math.isfinite(mass):
            raise ValueError(f"RobotParams.with_tool_payload.mass must be finite, got {mass!r}")
        return replace(self, masses=(*self.masses[:3], self.masses[3] + mass))

    def as_dict(self) -> dict:
        """Plain nested dict (JSON-ready) of every field."""

        def convert(value: object) -> object:
            if hasattr(value, "__dataclass_fields__"):
                return {f.name: convert(getattr(value, f.name)) for f in fields(value)}
            if isinstance(value, tuple):
                return [convert(v) for v in value]
            return value

        return convert(self)


def nominal() -> RobotParams:
    """The robot of Table VII (and line 1 of Figs 11-12)."""
    return RobotParams()


def heavier() -> RobotParams:
    """Section VI, line 2: masses {14.0, 1.16, 0.94, 0.6} kg, nominal lengths."""
    return RobotParams(masses=(14.0, 1.16, 0.94, 0.6))


def longer() -> RobotParams:
    """Section VI, line 3: lengths {0.225, 0.3, 0.3, 0.28} m, nominal masses."""
    return RobotParams(lengths=(0.225, 0.3, 0.3, 0.28))


PRESETS = {"nominal": nominal, "heavier": heavier, "longer": longer}
"""Named robot presets of the paper (Section VI lines 1-3)."""
