"""The controller's fused tick: the same solution as the library's task stack, snapshots, state and import hygiene."""

from __future__ import annotations

import copy
import math
import pickle
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from wbc_twmm import DriveProfile, Plant, WholeBodyController, load_robot
from wbc_twmm.enhanced import EnhancedController
from wbc_twmm.gains import designed
from wbc_twmm.simulation import simulate
from wbc_twmm.terrain import rough_floor


@pytest.mark.parametrize("module", ["wbc_twmm.tasks", "wbc_twmm.stack", "wbc_twmm"])
def test_importing_the_tasks_or_the_stack_does_not_import_numba(module):
    code = f"import sys, {module}; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _stack_at_the_last_tick(c: WholeBodyController):
    """The controller's own TaskStack solved on the fused tick's last state and targets (the library's path)."""
    state = c.last
    c._config.update(c._q, c._v)
    c._cog_task.set_target(state.cog_command, c._buffer[c._k.block("COG_V_CMD")].copy())
    c._rrc_task.set_reaction_torque(state.tau_reac)
    return c._stack.solve(c._config)


@pytest.mark.parametrize("method, khv_z", [("paper", 0.0), ("nullspace", 0.0), ("paper", 200.0)])
def test_the_fused_tick_solves_what_the_task_stack_solves(method, khv_z):
    """Each tick, the controller's own TaskStack (Configuration, CoMTask, ResonanceRatioTask, TaskStack.solve) is
    given the fused tick's state and targets: it returns the same accelerations and the same measured COG. Also
    with the COG's z row damped on its own (``Gains.khv_z``, the enhanced design's)."""
    gains = replace(designed(load_robot()), khv_z=khv_z)
    controller = WholeBodyController(load_robot(), gains, method=method, drive=DriveProfile())
    np.testing.assert_array_equal(controller._cog_task.kd, [gains.khv, khv_z or gains.khv])
    plant = Plant(load_robot(), terrain=rough_floor())
    worst = {"qdd": 0.0, "cog": 0.0}

    def compare(_, c: WholeBodyController) -> None:
        state = c.last
        solution = _stack_at_the_last_tick(c)
        worst["qdd"] = max(worst["qdd"], float(np.abs(solution.qdd_joints - state.qdd_ref).max()))
        worst["cog"] = max(worst["cog"], float(np.abs(c._cog_task.position - state.cog_measured).max()))

    log = simulate(plant, controller, 2.5, on_tick=compare)
    assert log.status == "completed"
    assert worst["qdd"] < 1e-9  # rad/s² (accelerations of order 1-10)
    assert worst["cog"] < 1e-14  # m


@pytest.mark.parametrize("method", ["paper", "nullspace"])
def test_a_request_beyond_the_threshold_is_damped_as_the_task_stack_damps_it(method):
    """TaskStack scales ε with the request, ε_k = max(ε, ‖b‖/q̈_max): a COG command 0.7 m above the COG asks for
    |b| ≈ 630 m/s², so ε_k² ≈ 4e-3 exceeds the gram's smallest eigenvalue at the nominal pose (2.7e-3) and the stack
    damps. The fused tick must hand that tick to the stack rather than invert it undamped (with a fixed ε² it did)."""
    robot = load_robot()
    controller = WholeBodyController(robot, method=method)
    controller._buffer[controller._k.block("COG")][1] += 0.7
    measurement = Plant(robot).measure()
    controller.update(measurement)
    c, state = controller, controller.last
    stack = _stack_at_the_last_tick(c)
    b = c._cog_task.acceleration - (c._cog_task.drift if method == "nullspace" else 0.0)
    jac = c._cog_task.jacobian[:, c._stack._cols]
    gram = jac @ np.diag(c._stack._w_inv) @ jac.T
    assert np.linalg.norm(b) / c._stack.max_step > math.sqrt(np.linalg.eigvalsh(gram)[0]) > c._stack.threshold
    assert stack.status == "degraded" and "damped" in stack.message
    phi = c._stack.levels[1].reference()
    target = b - jac @ phi if method == "nullspace" else b
    undamped = c._stack._w_inv * (jac.T @ np.linalg.solve(gram, target)) + phi  # what a fixed ε² let through
    assert np.abs(undamped - stack.qdd_joints).max() > 1.0  # rad/s²: damping changes the answer
    assert np.abs(stack.qdd_joints - state.qdd_ref).max() < 1e-9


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


@pytest.mark.parametrize("copier", [copy.copy, copy.deepcopy, pickle.dumps])
def test_a_controller_is_not_copied_silently(copier):
    """Its observers and loops keep views of one buffer: a copy would run on cut-apart arrays. It says so."""
    for controller in (WholeBodyController(load_robot()), EnhancedController(load_robot())):
        with pytest.raises(TypeError, match="load_state_vector"):
            copier(controller)


@pytest.mark.parametrize("make", [WholeBodyController, EnhancedController], ids=["paper", "enhanced"])
def test_the_controllers_start_without_a_transient(make):
    """Switched on standing on a flat floor, the first tick calibrates τint from the holding currents and must use
    it at once: with the first tick's RTOB input and link estimate uncalibrated, the COG kicked by 106 µm
    (enhanced) and 6 µm (paper) within 0.25 s. Calibrated, it stays within 2 µm (measured 0.04 and 1.1 µm)."""
    robot = load_robot()
    log = simulate(Plant(robot), make(robot), 0.3)
    error = log.arrays["cog"] - log.arrays["cog_cmd"]
    assert log.status == "completed" and np.abs(error).max() < 2e-6
