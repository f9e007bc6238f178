"""Tasks over any Pinocchio model: centre of mass, frames, posture, joint damping, resonance ratio control (eq 32-37).

Typical use::

    config = Configuration(model)
    com = CoMTask(model, axes="xz", kp=100.0, kd=20.0)
    com.set_target([0.1, 0.4])
    config.update(q, v)
    com.update(config)          # a TaskStack does this for its tasks
    A, b = com.constraint()     # J·q̈ = ẍ_des − J̇·v
"""

from .base import JointSpaceTask, Task, TaskTargetError
from .com import CoMTask
from .configuration import Configuration, StaleStateError
from .contacts import PlaneContact, PointContact
from .frame import FrameOrientationTask, FramePositionTask, FrameTask, RelativeFrameTask
from .joint_tasks import JointDampingTask, PostureTask, ResonanceRatioTask
from .joints import JointSubset
from .limits import Dynamics, JointLimits
from .robots import ExampleRobot, example_robot_data_share, example_robots, load_example_robot, load_panda
from .solvers import installed_solvers

__all__ = [
    "CoMTask",
    "Configuration",
    "Dynamics",
    "FrameOrientationTask",
    "FramePositionTask",
    "FrameTask",
    "JointDampingTask",
    "JointLimits",
    "JointSpaceTask",
    "JointSubset",
    "PlaneContact",
    "PointContact",
    "PostureTask",
    "RelativeFrameTask",
    "ResonanceRatioTask",
    "StaleStateError",
    "Task",
    "TaskTargetError",
    "ExampleRobot",
    "example_robot_data_share",
    "example_robots",
    "load_example_robot",
    "installed_solvers",
    "load_panda",
]
