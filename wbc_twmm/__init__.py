"""wbc_twmm: whole-body control of a two-wheel mobile manipulator on Pinocchio.

The names below are imported on first use (PEP 562), so that ``import wbc_twmm`` and ``import wbc_twmm.tasks``
load neither the two-wheel controller nor its dependencies until they are asked for.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_MODULES = {
    "ArmActuatorParams": "params",
    "Command": "plant",
    "ContactParams": "params",
    "DriveProfile": "balance",
    "Gains": "gains",
    "Measurement": "plant",
    "PassiveJointParams": "params",
    "Plant": "plant",
    "RobotModelError": "model",
    "RobotParams": "params",
    "RunLog": "logs",
    "SensorFault": "controller",
    "SensorParams": "plant",
    "TaskStack": "stack",
    "Terrain": "terrain",
    "TwmmRobot": "model",
    "WheelMotorParams": "params",
    "WholeBodyController": "controller",
    "load_robot": "model",
}
"""Public name -> the submodule that defines it."""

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

if TYPE_CHECKING:
    from .balance import DriveProfile
    from .controller import SensorFault, WholeBodyController
    from .gains import Gains
    from .logs import RunLog
    from .model import RobotModelError, TwmmRobot, load_robot
    from .params import ArmActuatorParams, ContactParams, PassiveJointParams, RobotParams, WheelMotorParams
    from .plant import Command, Measurement, Plant, SensorParams
    from .stack import TaskStack
    from .terrain import Terrain


def __getattr__(name: str) -> Any:
    """Import the submodule that defines ``name`` on first access and cache the name in this package."""
    module = _MODULES.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, the lazy ones included."""
    return sorted(set(globals()) | set(__all__))
