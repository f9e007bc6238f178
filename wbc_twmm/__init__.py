"""wbc_twmm: whole-body control of a two-wheel mobile manipulator on Pinocchio."""

from .model import RobotModelError, TwmmRobot, load_robot
from .params import (
    ArmActuatorParams,
    ContactParams,
    PassiveJointParams,
    RobotParams,
    WheelMotorParams,
)

__all__ = [
    "ArmActuatorParams",
    "ContactParams",
    "PassiveJointParams",
    "RobotModelError",
    "RobotParams",
    "TwmmRobot",
    "WheelMotorParams",
    "load_robot",
]
