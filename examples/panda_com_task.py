"""The generic tasks on another robot: the Panda of example-robot-data.

COM task (primary, 3 axes) + posture and joint damping (secondary, one weighted group), solved with the strict
null-space method and with the QP (acceleration bounds), in a 2 s closed loop that integrates q̈.
Prints the COM tracking error and the posture error over time.

Run: ``python examples/panda_com_task.py``
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc_twmm.stack import Group, TaskStack
from wbc_twmm.tasks import CoMTask, Configuration, JointDampingTask, JointLimits, PostureTask, load_panda

ARM = tuple(f"panda_joint{i}" for i in range(1, 8))
HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.0, 0.0])


def run(method: str, duration: float = 2.0, dt: float = 1e-3) -> None:
    model = load_panda()
    data = model.createData()
    q = HOME.copy()
    target = pin.centerOfMass(model, data, q) + np.array([0.05, 0.0, 0.0])  # 5 cm forward

    com = CoMTask(model, kp=100.0, kd=20.0)
    com.set_target(target)
    posture = PostureTask(model, ARM, kp=25.0, kd=10.0)
    posture.set_target(HOME[:7])
    damping = JointDampingTask(model, ARM, gain=2.0)
    limits = JointLimits.from_model(model, ARM, qdd_max=20.0, horizon=0.05) if method == "qp" else None
    stack = TaskStack(model, [com, Group([posture, damping])], method=method, joints=ARM, limits=limits)

    config = Configuration(model, q)
    print(f"--- method {method!r}")
    print(f"{'t [s]':>6} {'|COM error| [mm]':>17} {'|posture error| [rad]':>22} {'max|q̈| [rad/s²]':>17}  status")
    steps = int(round(duration / dt))
    for k in range(steps + 1):
        sol = stack.solve(config)
        if k % 250 == 0:
            err = np.linalg.norm(pin.centerOfMass(model, data, q) - target) * 1e3
            print(
                f"{k * dt:6.2f} {err:17.4f} {np.linalg.norm(posture.error):22.4f} "
                f"{np.abs(sol.qdd_joints).max():17.2f}  {sol.status.value}"
            )
        config.step(sol.qdd, dt)  # semi-implicit Euler with pin.integrate (right on any joint, free flyers too)
        q = config.q
    print(stack.dump_status())


if __name__ == "__main__":
    for name in ("nullspace", "qp"):
        run(name)
