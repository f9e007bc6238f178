"""QP back-ends by name: the same problem on proxsuite (warm), quadprog, daqp and OSQP gives the same answer."""

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm.stack import Status, TaskStack
from wbc_twmm.tasks import CoMTask, Configuration, Dynamics, JointLimits, PostureTask, load_example_robot
from wbc_twmm.tasks.contacts import PointContact
from wbc_twmm.tasks.solvers import installed_solvers

BACKENDS = [s for s in ("proxqp", "quadprog", "daqp", "osqp") if s in installed_solvers()]
# Tolerances: the active-set solvers are exact; proxsuite's and OSQP's are absolute on the KKT residuals. On the arm
# problem below a 1e-8 change of the primary's residual moves the posture level's answer by ~3e-6 rad/s², so the
# iterative solvers are run tight (OSQP fails its level 2 at 1e-12, and meets 1e-6 at 1e-10).
EPS = {"proxqp": 1e-12, "osqp": 1e-10}


@pytest.fixture(scope="module")
def ur5():
    return load_example_robot("ur5")


@pytest.fixture(scope="module")
def solo():
    return load_example_robot("solo12")


def arm_problem(robot):
    """UR5: COM primary with acceleration and torque bounds that bind, posture secondary."""
    model = robot.model
    q = robot.q0.copy() + np.array([0.3, -0.9, 1.2, -0.4, 0.5, 0.1])
    v = np.linspace(-0.5, 0.5, model.nv)
    com = CoMTask(model, kp=400.0, kd=40.0)
    com.set_target(pin.centerOfMass(model, model.createData(), q) + [0.04, -0.03, 0.02])
    posture = PostureTask(model, robot.actuated_joints, kp=20.0, kd=8.0)
    posture.set_target(robot.q0)
    limits = JointLimits(qdd_max=15.0)
    dyn = Dynamics(actuated=robot.actuated_joints, tau_max=0.5 * model.effortLimit)
    return Configuration(model, q, v), [com, posture], limits, dyn


def test_three_backends_agree_with_bounds_active(ur5):
    assert {"proxqp", "quadprog", "daqp"} <= set(BACKENDS)
    config, levels, limits, dyn = arm_problem(ur5)
    answers = {}
    for solver in BACKENDS:
        eps = EPS.get(solver, 1e-10)
        stack = TaskStack(ur5.model, levels, method="qp", limits=limits, dynamics=dyn, solver=solver, eps_abs=eps)
        sol = stack.solve(config)
        assert sol.status is Status.DEGRADED and "bounds active" in sol.message, (solver, sol.message)
        answers[solver] = sol.qdd
    reference = answers["proxqp"]
    assert np.abs(reference).max() >= 15.0 - 1e-6  # an acceleration bound binds
    for solver, qdd in answers.items():
        np.testing.assert_allclose(qdd, reference, atol=1e-6, err_msg=solver)


def test_backends_agree_with_contacts_or_say_they_failed(solo):
    model = solo.model
    q = solo.q0.copy()
    v = np.random.default_rng(2).normal(0.0, 0.1, model.nv)
    config = Configuration(model, q, v)
    com = CoMTask(model, kp=150.0, kd=20.0)
    com.set_target(pin.centerOfMass(model, model.createData(), q) + [0.03, 0.02, -0.02])
    posture = PostureTask(model, solo.actuated_joints, kp=5.0, kd=2.0)
    posture.set_target(q[7:])
    feet = [PointContact(model, f, mu=0.5, facets=4) for f in ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT")]
    dyn = Dynamics(actuated=solo.actuated_joints, tau_max=2.5, passive=("root_joint",))
    answers = {}
    for solver in BACKENDS:
        stack = TaskStack(model, [com, posture], method="qp", dynamics=dyn, contacts=feet, solver=solver)
        sol = stack.solve(config)
        if solver in ("daqp", "osqp"):  # measured: daqp fails the posture level, OSQP ends 'solved inaccurate'
            # at 1e-10: never a silent wrong answer, the failure is named and the levels above are kept
            assert sol.status is not Status.SOLVED and f"ended with {solver}" in sol.message, (solver, sol.message)
            continue
        assert sol.status is not Status.INFEASIBLE, (solver, sol.message)
        # q̈ and the net contact force are unique; how four feet share it (internal forces) is set only by the
        # 1e-8 force regularisation, within each solver's tolerance, so it is not compared
        net = sum(sol.forces_world.values())
        answers[solver] = np.concatenate([sol.qdd, net])
    for solver, z in answers.items():
        np.testing.assert_allclose(z, answers["proxqp"], atol=1e-6, err_msg=solver)


def test_unknown_solver_lists_the_installed_ones(ur5):
    config, levels, limits, dyn = arm_problem(ur5)
    with pytest.raises(ValueError, match=r"solver must be one of the installed QP solvers \['proxqp'.*'quadprog'"):
        TaskStack(ur5.model, levels, method="qp", solver="gurobi-9000")
