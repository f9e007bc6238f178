"""The controller's fused tick: the same solution as the library's task stack, snapshots, state and import hygiene."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from wbc_twmm import DriveProfile, Plant, WholeBodyController, load_robot
from wbc_twmm.simulation import simulate
from wbc_twmm.terrain import rough_floor


@pytest.mark.parametrize("module", ["wbc_twmm.tasks", "wbc_twmm.stack", "wbc_twmm"])
def test_importing_the_tasks_or_the_stack_does_not_import_numba(module):
    code = f"import sys, {module}; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("method", ["paper", "nullspace"])
def test_the_fused_tick_solves_what_the_task_stack_solves(method):
    """Each tick, the controller's own TaskStack (Configuration, CoMTask, ResonanceRatioTask, TaskStack.solve) is
    given the fused tick's state and targets: it returns the same accelerations and the same measured COG."""
    controller = WholeBodyController(load_robot(), method=method, drive=DriveProfile())
    plant = Plant(load_robot(), terrain=rough_floor())
    worst = {"qdd": 0.0, "cog": 0.0}

    def compare(_, c: WholeBodyController) -> None:
        state = c.last
        c._config.update(c._q, c._v)
        c._cog_task.set_target(state.cog_command, c._buffer[c._k.block("COG_V_CMD")].copy())
        c._rrc_task.set_reaction_torque(state.tau_reac)
        solution = c._stack.solve(c._config)
        worst["qdd"] = max(worst["qdd"], float(np.abs(solution.qdd_joints - state.qdd_ref).max()))
        worst["cog"] = max(worst["cog"], float(np.abs(c._cog_task.position - state.cog_measured).max()))

    log = simulate(plant, controller, 2.5, on_tick=compare)
    assert log.status == "completed"
    assert worst["qdd"] < 1e-9  # rad/s² (accelerations of order 1-10)
    assert worst["cog"] < 1e-14  # m


def test_last_is_a_snapshot_and_the_state_vector_is_the_fused_ticks():
    robot = load_robot()
    plant = Plant(robot, terrain=rough_floor())
    controller = WholeBodyController(robot, drive=DriveProfile())
    command = controller.update(plant.measure())
    plant.advance(command, 10)
    first = controller.last
    kept = (first.cog_measured.copy(), first.qdd_ref.copy(), first.wheel_acc_ref)
    state = controller.state_vector()
    m = plant.measure()
    expected = controller.update(m)
    assert controller.last is not first
    np.testing.assert_array_equal(first.cog_measured, kept[0])  # the old snapshot did not change
    np.testing.assert_array_equal(first.qdd_ref, kept[1])
    assert first.wheel_acc_ref == kept[2]
    assert not np.array_equal(controller.state_vector(), state)  # the observers' views moved with the tick
    controller.load_state_vector(state)  # back to the state before the tick: the same command again
    again = controller.update(m)
    np.testing.assert_array_equal(again.arm_currents, expected.arm_currents)
    assert again.wheel_current == expected.wheel_current
