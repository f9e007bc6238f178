"""QP back-ends by name: the same problem on proxsuite (warm), quadprog, daqp and OSQP gives the same answer.

Every back-end gets the level with its equalities eliminated (x = x₀ + Z·y) and its answer polished onto the exact
optimum of its active face (``wbc_twmm.tasks.qp``), so they agree to rounding where they solve; where one does not,
the status says so (degraded, naming it) instead of returning a wrong answer.
"""

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm.stack import Status, TaskStack
from wbc_twmm.tasks import CoMTask, Configuration, Dynamics, JointLimits, PostureTask, load_example_robot
from wbc_twmm.tasks.contacts import PlaneContact, PointContact
from wbc_twmm.tasks.qp import WarmQP, polish, reduce_problem
from wbc_twmm.tasks.solvers import installed_solvers, make_qp

BACKENDS = [s for s in ("proxqp", "quadprog", "daqp", "osqp") if s in installed_solvers()]
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::PendingDeprecationWarning")  # OSQP's


@pytest.fixture(scope="module")
def ur5():
    return load_example_robot("ur5")


@pytest.fixture(scope="module")
def solo():
    return load_example_robot("solo12")


@pytest.fixture(scope="module")
def talos():
    return load_example_robot("talos")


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


def test_four_backends_agree_with_bounds_active(ur5):
    """All at the stack's default tolerance: measured spread 2e-12 rad/s² (it was 3.7e-6 for proxqp before the polish,
    which needed eps_abs = 1e-12 to meet 1e-6)."""
    assert {"proxqp", "quadprog", "daqp"} <= set(BACKENDS)
    config, levels, limits, dyn = arm_problem(ur5)
    answers = {}
    for solver in BACKENDS:
        stack = TaskStack(ur5.model, levels, method="qp", limits=limits, dynamics=dyn, solver=solver)
        sol = stack.solve(config)
        assert sol.status is Status.DEGRADED and "bounds active" in sol.message, (solver, sol.message)
        answers[solver] = sol.qdd
    reference = answers["proxqp"]
    assert np.abs(reference).max() >= 15.0 - 1e-6  # an acceleration bound binds
    for solver, qdd in answers.items():
        np.testing.assert_allclose(qdd, reference, atol=1e-6, err_msg=solver)


def test_backends_agree_with_point_contacts(solo):
    """solo12 on four point contacts: q̈ and the net contact force agree; how the four feet share it (internal forces)
    is set only by the 1e-8 force regularisation, so it is not compared. Before the reduction daqp failed the
    posture level and OSQP ended 'solved inaccurate'; a back-end that fails must say so."""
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
        if "ended with" in sol.message:
            assert sol.status is not Status.SOLVED and solver in sol.message, (solver, sol.message)
            continue
        answers[solver] = np.concatenate([sol.qdd, sum(sol.forces_world.values())])
    assert {"proxqp", "quadprog", "daqp"} <= set(answers)
    for solver, z in answers.items():
        np.testing.assert_allclose(z, answers["proxqp"], atol=1e-6, err_msg=solver)


def talos_standing(robot, solver, with_posture):
    """talos on both soles, a random velocity, posture 0.3 rad away, torques capped at 30 %: cones and torques bind."""
    model = robot.model
    rng = np.random.default_rng(0)
    q, v = robot.q0.copy(), 0.1 * rng.standard_normal(model.nv)
    com = CoMTask(model, kp=100.0, kd=20.0)
    com.set_target(pin.centerOfMass(model, model.createData(), q) + [0.0, 0.05, -0.03])
    posture = PostureTask(model, kp=10.0, kd=6.0)
    posture.set_target(q[7:] + 0.3)
    soles = [PlaneContact(model, f, length=0.2, width=0.1, mu=0.3) for f in ("left_sole_link", "right_sole_link")]
    tau_max = 0.3 * model.effortLimit[6:]
    dyn = Dynamics(actuated=robot.actuated_joints, tau_max=tau_max, passive=("root_joint",))
    levels = [com, posture] if with_posture else [com]
    stack = TaskStack(
        model, levels, method="qp", dynamics=dyn, contacts=soles, limits=JointLimits.from_model(model), solver=solver
    )
    return Configuration(model, q, v), stack, com, soles, tau_max


def test_humanoid_on_two_soles_with_bounds_binding_backends_agree_and_priority_holds(talos):
    """The frozen levels of this problem are near-dependent (quadprog and daqp failed the posture level on icub's).

    Recomputed with Pinocchio: the COM acceleration (pin.centerOfMass(q, v, q̈)) is the same with and without the
    posture below it, to 1e-8 m/s², on every back-end (strict priority while bounds bind: the COM loses to them); the
    soles do not accelerate; the torques hold their bounds. proxqp, quadprog and daqp agree on q̈ to 1e-6 (measured:
    bit for bit, the polish lands each on the same certified face; quadprog and daqp failed the posture level
    before the reduction, 4.4 rad/s² apart); a back-end that fails says so. OSQP is left out: it reaches its
    iteration limit (50 000) at level 1 here, 4-8 s, and says so.
    """
    model, data = talos.model, talos.model.createData()
    alone = {}
    for solver in ("proxqp", "quadprog"):
        config, stack, com, _, _ = talos_standing(talos, solver, with_posture=False)
        pin.centerOfMass(model, data, config.q, config.v, stack.solve(config).qdd)
        alone[solver] = data.acom[0].copy()
    np.testing.assert_allclose(alone["quadprog"], alone["proxqp"], atol=1e-8)
    answers = {}
    for solver in [s for s in BACKENDS if s != "osqp"]:
        config, stack, com, soles, tau_max = talos_standing(talos, solver, with_posture=True)
        sol = stack.solve(config)
        if solver in ("proxqp", "quadprog"):
            assert sol.status is Status.DEGRADED and "bounds active" in sol.message, (solver, sol.message)
        elif "ended with" in sol.message:
            assert sol.status is not Status.SOLVED and solver in sol.message, (solver, sol.message)
            continue
        q, v = config.q, config.v
        pin.centerOfMass(model, data, q, v, sol.qdd)
        np.testing.assert_allclose(data.acom[0], alone["proxqp"], atol=1e-8, err_msg=solver)
        assert np.linalg.norm(data.acom[0] - com.acceleration) > 0.1  # the bounds do bind on the primary
        pin.forwardKinematics(model, data, q, v, sol.qdd)
        pin.updateFramePlacements(model, data)
        for c in soles:
            acc = pin.getFrameClassicalAcceleration(model, data, c.frame_id, pin.LOCAL).vector
            assert np.abs(acc - c.acceleration).max() < 1e-6, solver
        assert np.all(np.abs(sol.tau) <= tau_max + 1e-6), solver
        answers[solver] = sol.qdd
    assert {"proxqp", "quadprog"} <= set(answers)
    for solver, qdd in answers.items():
        np.testing.assert_allclose(qdd, answers["proxqp"], atol=1e-6, err_msg=solver)


def test_quadruped_with_torques_and_cones_binding_backends_agree_and_priority_holds():
    """anymal (not used while developing the reduction) on four point feet, a random velocity, torques capped at 25 %:
    a knee torque and the cones bind. proxqp, quadprog and daqp agree on q̈ to 1e-6 (measured: bit for bit), and the
    COM acceleration recomputed with pin.centerOfMass is the same with and without the posture below it, to 1e-8
    (measured 7e-16 m/s²), though the bounds keep it 14 m/s² from its request.

    The COM level alone fixes the COM acceleration, not q̈: its q̈ is chosen by the 1e-8 tie-break only, and which
    bounds bind there depends on the point the polish certifies within the tie-break's tolerance (proxqp's iterate
    after its short budget varies at rounding level from one process to the next: seen once in CI, the knee's torque
    bound at 91% of its limit instead of at it, the same COM acceleration). So the back-ends are compared on q̈ with
    the posture (unique) and on the COM acceleration without it."""
    robot = load_example_robot("anymal")
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(5)
    q, v = robot.q0.copy(), 0.2 * rng.standard_normal(model.nv)
    answers, alone = {}, {}
    for solver in [s for s in BACKENDS if s != "osqp"]:
        for with_posture in (False, True):
            com = CoMTask(model, kp=150.0, kd=20.0)
            com.set_target(pin.centerOfMass(model, data, q) + [0.06, 0.04, -0.05])
            posture = PostureTask(model, kp=10.0, kd=5.0)
            posture.set_target(q[7:] + 0.4)
            feet = [PointContact(model, f, mu=0.4, facets=4) for f in ("LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT")]
            tau_max = 0.25 * model.effortLimit[6:]
            dyn = Dynamics(actuated=robot.actuated_joints, tau_max=tau_max, passive=("root_joint",))
            levels = [com, posture] if with_posture else [com]
            limits = JointLimits.from_model(model)
            stack = TaskStack(model, levels, method="qp", dynamics=dyn, contacts=feet, limits=limits, solver=solver)
            sol = stack.solve(Configuration(model, q, v))
            assert sol.status is Status.DEGRADED and "bounds active" in sol.message, (solver, sol.message)
            assert np.all(np.abs(sol.tau) <= tau_max + 1e-9), solver
            pin.centerOfMass(model, data, q, v, sol.qdd)
            if with_posture:
                assert "torque bounds" in sol.message, (solver, sol.message)
                answers[solver] = sol.qdd
                np.testing.assert_allclose(data.acom[0], alone[solver], atol=1e-8, err_msg=solver)
            else:
                alone[solver] = data.acom[0].copy()
                assert np.linalg.norm(data.acom[0] - com.acceleration) > 1.0  # the bounds bind on the primary
    assert {"proxqp", "quadprog", "daqp"} <= set(answers)
    for solver, qdd in answers.items():
        np.testing.assert_allclose(qdd, answers["proxqp"], atol=1e-6, err_msg=solver)
        np.testing.assert_allclose(alone[solver], alone["proxqp"], atol=1e-8, err_msg=solver)


def test_polish_lands_an_inexact_answer_on_the_exact_face_optimum():
    """A loose proxqp answer (eps_abs 1e-4) is polished to the closed-form optimum of a QP with one binding row.

    min ½|x − c|² s.t. x₀ + x₁ + x₂ = 1, x₀ ≤ 0.1: the optimum (found by hand from the KKT conditions) is
    x = (0.1, ½(1 − 0.1) + ½(c₁ − c₂), ½(1 − 0.1) − ½(c₁ − c₂)) when the bound binds.
    """
    c = np.array([0.8, 0.3, -0.2])
    H, g = np.eye(3), -c
    A, b = np.ones((1, 3)), np.array([1.0])
    C, lo, hi = np.array([[1.0, 0.0, 0.0]]), np.array([-np.inf]), np.array([0.1])
    rest = 0.5 * (1.0 - 0.1)
    exact = np.array([0.1, rest + 0.5 * (c[1] - c[2]), rest - 0.5 * (c[1] - c[2])])
    red = reduce_problem(H, g, A, b, C, lo, hi, None, None)
    loose = WarmQP(1e-4, 1000)
    y, ok, _ = loose._core(red, np.zeros(len(red.q)))
    assert ok and np.abs(red.x0 + red.Z @ y - exact).max() > 1e-9  # the core alone is only near the optimum
    y, certified = polish(red, y, 1e-2)
    assert certified
    x = red.x0 + red.Z @ y
    np.testing.assert_allclose(x, exact, atol=1e-13)
    x, ok, _ = WarmQP(1e-4, 1000).solve(H, g, A, b, C, lo, hi, None, None)
    assert ok and np.abs(x - exact).max() < 1e-13


@pytest.mark.skipif("quadprog" not in installed_solvers(), reason="quadprog not installed")
def test_reduced_and_polished_answers_are_quadprogs_on_the_full_problem():
    """Random strictly convex QPs with equalities (some dependent), two-sided rows and bounds, some binding: every
    back-end's answer (reduced, polished) is the one quadprog's own solve_qp gives on the full problem (the
    equalities as its first rows), to 1e-9."""
    import quadprog

    rng = np.random.default_rng(7)
    binding = 0
    for _ in range(20):
        n = 8
        M = rng.normal(size=(n, n))
        H, g = M @ M.T + 0.1 * np.eye(n), rng.normal(size=n)
        feasible = rng.uniform(-0.1, 0.1, n)  # a point inside every row
        A = rng.normal(size=(2, n))
        A = np.vstack([A, A[0] + A[1]])  # a dependent row, consistent right-hand side
        b = A @ feasible
        C = rng.normal(size=(5, n))
        lo, hi = C @ feasible - rng.uniform(0.0, 0.3, 5), C @ feasible + rng.uniform(0.0, 0.3, 5)
        lb, ub = -np.full(n, 0.4), np.full(n, 0.4)
        G = np.vstack([A[:2], C, -C, np.eye(n), -np.eye(n)])  # quadprog: Gᵀx ≥ h, the first meq rows equal
        h = np.concatenate([b[:2], lo, -hi, lb, -ub])
        expected = quadprog.solve_qp(H, -g, G.T, h, 2)[0]
        binding += bool(np.any(np.abs(G[2:] @ expected - h[2:]) < 1e-9))
        for solver in BACKENDS:
            if solver == "osqp":
                continue  # ADMM at this size is not the point here
            x, ok, name = make_qp(solver, 1e-10, 1000).solve(H, g, A, b, C, lo, hi, lb, ub)
            assert ok, name
            np.testing.assert_allclose(x, expected, atol=1e-9, err_msg=solver)
    assert binding >= 10  # most of the problems have a row or a bound at zero slack


def test_unknown_solver_lists_the_installed_ones(ur5):
    config, levels, limits, dyn = arm_problem(ur5)
    with pytest.raises(ValueError, match=r"solver must be one of the installed QP solvers \['proxqp'.*'quadprog'"):
        TaskStack(ur5.model, levels, method="qp", solver="gurobi-9000")
