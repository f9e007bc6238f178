"""The compiled kernels: one specialisation each, whatever array layout the callers pass (numba compile time, #13).

Each specialisation of a kernel costs its whole compilation again on first use, so the entry kernels carry their
signature: a strided or read-only reading, or the terrain's read-only plates, use the same machine code.
"""

from __future__ import annotations

import numpy as np

from wbc_twmm import Plant, WholeBodyController, load_robot
from wbc_twmm.plant import Measurement
from wbc_twmm.terrain import rough_floor


def _as(layout: str, values: np.ndarray) -> np.ndarray:
    """``values`` (3,) as a contiguous copy, a strided column, or a read-only copy."""
    if layout == "strided":
        table = np.zeros((values.size, 2))
        table[:, 0] = values
        return table[:, 0]
    copy = values.copy()
    copy.flags.writeable = layout != "read-only"
    return copy


def test_a_strided_or_read_only_reading_gives_the_same_commands_with_one_specialisation():
    from wbc_twmm import _controller_kernels as k

    robot = load_robot()
    plant = Plant(robot, terrain=rough_floor())
    closed_loop = WholeBodyController(robot, method="nullspace")
    readings, commands = [], {}
    for _ in range(200):  # a closed loop (its readings replayed below)
        readings.append(plant.measure())
        plant.advance(closed_loop.update(readings[-1]), 10)
    for layout in ("contiguous", "strided", "read-only"):
        controller = WholeBodyController(robot, method="nullspace")
        ticks = []
        for m in readings:
            m = Measurement(
                m.t, _as(layout, m.motor_angles), m.wheel_angle, m.body_angle, m.body_rate,
                _as(layout, m.arm_currents), m.wheel_current,
            )  # fmt: skip
            command = controller.update(m)
            ticks.append([*command.arm_currents, command.wheel_current])
        commands[layout] = np.array(ticks)
    assert np.abs(commands["contiguous"]).max() > 0.0
    assert np.array_equal(commands["strided"], commands["contiguous"])
    assert np.array_equal(commands["read-only"], commands["contiguous"])
    for kernel in (k.front, k.links, k.back, k.tail):
        assert len(kernel.signatures) == 1, kernel


def test_the_terrain_and_the_plant_share_one_contact_search():
    from wbc_twmm._plant_kernels import physics, terrain_features

    plant = Plant(load_robot(), terrain=rough_floor())
    plant.reset(x=0.6)
    plant.step()
    plant.step(dt=5e-5)
    plant.advance(None, 3)
    x, z = plant.q[plant.robot.joints["base_x"].idx_q], plant.q[plant.robot.joints["base_z"].idx_q]
    radius = plant.robot.params.wheel_radius
    features = plant.terrain.contacts(x, radius + z, radius)
    assert len(features) >= 1  # the wheel stands on the floor (or a plate): the search found its contact
    assert len(terrain_features.signatures) == 1
    assert len(physics.signatures) == 1


def test_the_com_task_and_the_two_row_solve_compile_once_for_every_caller():
    """CoMTask (read-only or writable targets, with or without an origin), TaskStack's fast path and the controller's
    fused tick share one compilation of com_task_update and of prioritised_solve (each was compiled twice before).
    """
    from wbc_twmm.stack import TaskStack
    from wbc_twmm.tasks import CoMTask, Configuration, ResonanceRatioTask
    from wbc_twmm.tasks._kernels import com_task_update, prioritised_solve

    robot = load_robot()
    model = robot.model
    config = Configuration(model, robot.configuration(np.array([0.0, 0.6, -0.9, 0.4])))
    cog = CoMTask(model, subtree="body", relative_to="body", axes="xz", kp=4.0, kd=2.0)
    cog.set_target(np.array([0.01, 0.3]))  # ẋ_cmd, ẍ_cmd: the shared read-only zero
    rrc = ResonanceRatioTask(model, ("arm1", "arm2", "arm3"), kpn=1.0, kvn=1.0, kr=1.0, zero_joints=("body",))
    rrc.set_target(np.zeros(3))
    qdd = {}
    for method in ("paper", "nullspace"):
        stack = TaskStack(model, [cog, rrc], method=method, joints=("body", "arm1", "arm2", "arm3"))
        qdd[method] = stack.solve(config).qdd.copy()
    assert np.abs(qdd["paper"]).max() > 0.0 and not np.array_equal(qdd["paper"], qdd["nullspace"])
    fed = CoMTask(model, kp=4.0, kd=2.0)  # no origin; writable ẋ_cmd and ẍ_cmd
    fed.set_target(np.array([0.0, 0.0, 0.3]), np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    fed.update(config)
    assert fed.acceleration[2] != 0.0
    plant = Plant(robot, terrain=rough_floor())
    WholeBodyController(robot, method="paper").update(plant.measure())
    assert len(com_task_update.signatures) == 1
    assert len(prioritised_solve.signatures) == 1
