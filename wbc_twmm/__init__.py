"""wbc_twmm: whole-body control of a two-wheel mobile manipulator on Pinocchio."""

from .balance import DriveProfile
from .controller import SensorFault, WholeBodyController
from .gains import Gains
from .logs import RunLog
from .model import RobotModelError, TwmmRobot, load_robot
from .params import (
    ArmActuatorParams,
    ContactParams,
    PassiveJointParams,
    RobotParams,
    WheelMotorParams,
)
from .plant import Command, Measurement, Plant, SensorParams
from .stack import TaskStack
from .terrain import Terrain

__all__ = [
    "ArmActuatorParams",
    "Command",
    "ContactParams",
    "DriveProfile",
    "Gains",
    "Measurement",
    "PassiveJointParams",
    "Plant",
    "RobotModelError",
    "RobotParams",
    "RunLog",
    "SensorFault",
    "SensorParams",
    "TaskStack",
    "Terrain",
    "TwmmRobot",
    "WheelMotorParams",
    "WholeBodyController",
    "load_robot",
]
