"""Contacts in the dynamic stack, checked with Pinocchio on robots the example does not use (romeo, solo12).

Every physical claim is recomputed independently of the stack's buffers: contact accelerations with
``pin.forwardKinematics(q, v, q̈)`` + ``pin.getFrameClassicalAcceleration``, the equation of motion with
``pin.rnea``, the COM acceleration with ``pin.centerOfMass(q, v, q̈)``, the cones from the returned corner forces.
"""

import math

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm.stack import Status, TaskStack
from wbc_twmm.tasks import CoMTask, Configuration, Dynamics, PostureTask, load_example_robot
from wbc_twmm.tasks.contacts import PlaneContact, PointContact

ROMEO_SOLES = ("LFsrCenter_frame", "RFsrCenter_frame")  # romeo's sole centres, z up at half_sitting
SOLO_FEET = ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT")


@pytest.fixture(scope="module")
def romeo():
    return load_example_robot("romeo")


@pytest.fixture(scope="module")
def solo():
    return load_example_robot("solo12")


def humanoid_problem(robot, seed=0, com_offset=(0.0, 0.02, -0.01), kp_contact=0.0, kd_contact=0.0):
    model = robot.model
    rng = np.random.default_rng(seed)
    q = robot.q0.copy()
    v = rng.normal(0.0, 0.05, model.nv)
    com = CoMTask(model, kp=50.0, kd=10.0)
    com.set_target(pin.centerOfMass(model, model.createData(), q) + np.asarray(com_offset))
    posture = PostureTask(model, robot.actuated_joints, kp=10.0, kd=5.0)
    posture.set_target(q[7:] + rng.normal(0.0, 0.1, model.nq - 7))
    soles = [
        PlaneContact(model, f, length=0.18, width=0.09, mu=0.6, facets=6, kp=kp_contact, kd=kd_contact)
        for f in ROMEO_SOLES
    ]
    dyn = Dynamics(actuated=robot.actuated_joints, tau_max=model.effortLimit[6:], passive=("root_joint",))
    return Configuration(model, q, v), com, posture, soles, dyn


def contact_acceleration(model, q, v, qdd, contact):
    """Classical acceleration of the contact frame with the solved q̈ (in the contact's own axes)."""
    data = model.createData()
    pin.forwardKinematics(model, data, q, v, qdd)
    pin.updateFramePlacements(model, data)
    ref = pin.LOCAL if isinstance(contact, PlaneContact) else pin.LOCAL_WORLD_ALIGNED
    acc = pin.getFrameClassicalAcceleration(model, data, contact.frame_id, ref).vector
    return acc if isinstance(contact, PlaneContact) else acc[:3]


def dynamics_gap(model, q, v, sol, contacts):
    """M q̈ + h − Sᵀτ − Σ Jcᵀ f over all nv, from pin.rnea and the frame Jacobians (forces in world for points)."""
    data = model.createData()
    lhs = pin.rnea(model, data, q, v, sol.qdd).copy()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    for c in contacts:
        if isinstance(c, PlaneContact):
            lhs -= pin.getFrameJacobian(model, data, c.frame_id, pin.LOCAL).T @ sol.forces[c.name]
        else:
            jac = pin.getFrameJacobian(model, data, c.frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
            lhs -= jac.T @ sol.forces_world[c.name]
    lhs[6:] -= sol.tau
    return lhs


def cone_violation(contact, variables):
    """Largest violation [N] of the friction pyramids and of the unilateral normal force, from the raw forces."""
    per = variables.reshape(-1, 3)
    angles = 2 * np.pi * np.arange(contact.facets) / contact.facets
    inner = contact.mu * math.cos(math.pi / contact.facets)
    faces = per[:, :2] @ np.array([np.cos(angles), np.sin(angles)]) - inner * per[:, 2:3]
    return max(float(faces.max()), float(-per[:, 2].min()))


def com_residual(model, q, v, qdd, com):
    """‖c̈ − ẍ_des‖ with c̈ from pin.centerOfMass(q, v, q̈)."""
    data = model.createData()
    pin.centerOfMass(model, data, q, v, qdd)
    return float(np.linalg.norm(data.acom[0] - com.acceleration))


@pytest.mark.parametrize("method", ["qp", "nullspace", "qp-weighted"])
def test_soles_hold_and_forces_balance_the_floating_base(romeo, method):
    model = romeo.model
    config, com, posture, soles, dyn = humanoid_problem(romeo)
    stack = TaskStack(model, [com, posture], method=method, dynamics=dyn, contacts=soles)
    sol = stack.solve(config)
    q, v = config.q, config.v
    for c in soles:
        np.testing.assert_allclose(contact_acceleration(model, q, v, sol.qdd, c), 0.0, atol=1e-6)
    gap = dynamics_gap(model, q, v, sol, soles)
    assert np.abs(gap).max() < 1e-6  # N or N·m: the base's acceleration comes from the contact forces
    if method != "qp-weighted":  # the weighted QP trades the COM against the posture: no priority claimed
        assert com_residual(model, q, v, sol.qdd, com) < 1e-8  # strict priority: the primary is met
    if method == "qp":
        assert sol.status is Status.SOLVED, sol.message
    if method == "qp-weighted":  # it trades the COM (its primary) against the posture: degraded, and says so
        assert com_residual(model, q, v, sol.qdd, com) > 1e-3
        assert sol.status is Status.DEGRADED and "traded off by the weights" in sol.message, sol.message
        assert "damped" not in sol.message and "bounds active" not in sol.message  # neither happens here
    if method in ("qp", "qp-weighted"):
        weight = pin.computeTotalMass(model) * 9.81
        for c in soles:
            assert cone_violation(c, sol.contact_variables[c.name]) < 1e-9  # N (the polish: exact face optimum)
            wrench = sol.forces[c.name]
            np.testing.assert_allclose(wrench, c.generator @ sol.contact_variables[c.name], atol=1e-12)
            if wrench[2] > 1e-6 * weight:
                cop = c.centre_of_pressure(wrench)
                assert abs(cop[0]) <= 0.09 + 1e-9 and abs(cop[1]) <= 0.045 + 1e-9
        assert np.all(np.abs(sol.tau) <= model.effortLimit[6:] + 1e-9)
        total = sum(sol.forces_world[c.name][2] for c in soles)
        assert total > 0.5 * weight  # the floor carries the robot (it would fall at −9.81 m/s² otherwise)
    else:  # nullspace ignores the cones and says so when it breaks one
        broken = any(cone_violation(c, sol.contact_variables[c.name]) > 1e-9 for c in soles)
        assert broken == ("friction" in sol.message)


@pytest.mark.parametrize("method", ["qp", "nullspace"])
def test_strict_priority_with_contacts_the_secondary_never_moves_the_primary(romeo, method):
    model = romeo.model
    config, com, posture, soles, dyn = humanoid_problem(romeo, seed=3, com_offset=(0.01, -0.01, -0.02))
    q, v = config.q, config.v
    alone = TaskStack(model, [com], method=method, dynamics=dyn, contacts=soles).solve(config)
    assert com_residual(model, q, v, alone.qdd, com) < 1e-8
    for wild in (0.0, 3.0):
        posture.set_target(q[7:] + wild * np.sin(np.arange(model.nq - 7)))
        sol = TaskStack(model, [com, posture], method=method, dynamics=dyn, contacts=soles).solve(config)
        assert com_residual(model, q, v, sol.qdd, com) < 1e-8
        for c in soles:  # the contacts stay above both
            np.testing.assert_allclose(contact_acceleration(model, q, v, sol.qdd, c), 0.0, atol=1e-6)
        if wild:
            assert np.abs(sol.qdd - alone.qdd).max() > 1e-2  # the secondary really acted


def test_baumgarte_term_pulls_a_drifted_sole_back(romeo):
    model = romeo.model
    config, com, posture, soles, dyn = humanoid_problem(romeo, kp_contact=100.0, kd_contact=20.0)
    left = soles[0]
    config.update(config.q.copy(), 0.3 * config.v)  # slower, so the position term shows in the sign below
    data = model.createData()
    pin.framesForwardKinematics(model, data, config.q)
    reference = pin.SE3(data.oMf[left.frame_id])
    reference.translation += np.array([0.0, 0.0, 0.002])  # the sole sank 2 mm below its reference
    left.set_reference(reference)
    sol = TaskStack(model, [com, posture], method="qp", dynamics=dyn, contacts=soles).solve(config)
    acc = contact_acceleration(model, config.q, config.v, sol.qdd, left)
    # Expected: −Kd·(J v) − Kp·log6(M_ref⁻¹ M), recomputed with Pinocchio.
    pin.computeJointJacobians(model, data, config.q)
    pin.updateFramePlacements(model, data)
    velocity = pin.getFrameJacobian(model, data, left.frame_id, pin.LOCAL) @ config.v
    error = pin.log6(reference.actInv(data.oMf[left.frame_id])).vector
    np.testing.assert_allclose(acc, -20.0 * velocity - 100.0 * error, atol=1e-6)
    assert acc[2] + 20.0 * velocity[2] > 0.1  # the position term points up, back toward the reference


def test_a_foot_lifts_and_lands_without_rebuilding_the_stack(romeo):
    model = romeo.model
    config, com, posture, soles, dyn = humanoid_problem(romeo)
    stack = TaskStack(model, [com, posture], method="qp", dynamics=dyn, contacts=soles)
    stack.solve(config)
    qps = stack._qps
    soles[1].deactivate()
    lifted = stack.solve(config)
    assert stack._qps is qps  # the same solver objects
    np.testing.assert_array_equal(lifted.forces[soles[1].name], 0.0)
    q, v = config.q, config.v
    np.testing.assert_allclose(contact_acceleration(model, q, v, lifted.qdd, soles[0]), 0.0, atol=1e-6)
    assert np.abs(contact_acceleration(model, q, v, lifted.qdd, soles[1])).max() > 1e-3  # free to move
    assert np.abs(dynamics_gap(model, q, v, lifted, soles)).max() < 1e-6
    soles[1].activate()
    landed = stack.solve(config)
    np.testing.assert_allclose(contact_acceleration(model, q, v, landed.qdd, soles[1]), 0.0, atol=1e-6)
    assert landed.forces[soles[1].name][2] > 1.0


def test_quadruped_point_contacts_with_an_eight_facet_cone(solo):
    model = solo.model
    q = solo.q0.copy()
    v = np.random.default_rng(1).normal(0.0, 0.1, model.nv)
    config = Configuration(model, q, v)
    com = CoMTask(model, kp=80.0, kd=15.0)
    com.set_target(pin.centerOfMass(model, model.createData(), q) + [0.02, -0.01, -0.015])
    posture = PostureTask(model, solo.actuated_joints, kp=5.0, kd=2.0)
    posture.set_target(q[7:])
    feet = [PointContact(model, f, mu=0.4, facets=8, f_min=1.0, f_max=30.0) for f in SOLO_FEET]
    dyn = Dynamics(actuated=solo.actuated_joints, tau_max=2.5, passive=("root_joint",))
    sol = TaskStack(model, [com, posture], method="qp", dynamics=dyn, contacts=feet).solve(config)
    assert sol.status is not Status.INFEASIBLE, sol.message
    for c in feet:
        np.testing.assert_allclose(contact_acceleration(model, q, v, sol.qdd, c), 0.0, atol=1e-6)
        f = sol.forces[c.name]
        assert cone_violation(c, f) < 1e-9  # N
        assert 1.0 - 1e-9 <= f[2] <= 30.0 + 1e-9
        world = sol.forces_world[c.name]  # normal +z: the same vertical part and the same length
        assert world[2] == pytest.approx(f[2], abs=1e-12) and np.linalg.norm(world) == pytest.approx(np.linalg.norm(f))
    assert np.abs(dynamics_gap(model, q, v, sol, feet)).max() < 1e-6
    assert np.all(np.abs(sol.tau) <= 2.5 + 1e-9)
    assert com_residual(model, q, v, sol.qdd, com) < 1e-8


def test_humanoid_on_both_soles_moves_its_com_with_the_feet_fixed(romeo):
    """5 cm sideways and 3 cm down in 1.2 s (a smooth ramp), both feet held: the base moves by the contact forces."""
    model = romeo.model
    config, com, posture, soles, dyn = humanoid_problem(romeo, kp_contact=100.0, kd_contact=20.0)
    q, v = romeo.q0.copy(), np.zeros(model.nv)
    config.update(q, v)
    posture.set_target(q[7:])
    data = model.createData()
    start = pin.centerOfMass(model, data, q).copy()
    goal = start + [0.0, 0.05, -0.03]
    pin.framesForwardKinematics(model, data, q)
    feet0 = [data.oMf[c.frame_id].translation.copy() for c in soles]
    stack = TaskStack(model, [com, posture], method="qp", dynamics=dyn, contacts=soles)
    dt, T = 6e-3, 1.2
    worst_acc = 0.0
    for k in range(int(1.5 / dt)):
        s = min(k * dt / T, 1.0)
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum-jerk ramp
        com.set_target(start + blend * (goal - start))
        sol = stack.solve(config)
        assert sol.status is not Status.INFEASIBLE, sol.message
        if k % 20 == 0:
            worst_acc = max(worst_acc, *(np.abs(contact_acceleration(model, q, v, sol.qdd, c)).max() for c in soles))
        v = v + dt * sol.qdd
        q = pin.integrate(model, q, dt * v)
        config.update(q, v)
    assert np.linalg.norm(pin.centerOfMass(model, data, q) - goal) < 2e-3
    pin.framesForwardKinematics(model, data, q)
    for c, p0 in zip(soles, feet0, strict=True):
        assert np.linalg.norm(data.oMf[c.frame_id].translation - p0) < 1e-4
    assert worst_acc < 1e-3  # Baumgarte targets only (the soles stay within 0.1 mm of their references)


def test_bad_contact_inputs_raise_clear_errors(romeo):
    model = romeo.model
    config, com, posture, soles, dyn = humanoid_problem(romeo)
    with pytest.raises(ValueError, match="contacts need dynamics"):
        TaskStack(model, [com], method="qp", contacts=soles)
    with pytest.raises(ValueError, match="takes none"):
        TaskStack(model, [com], method="paper", dynamics=dyn, contacts=soles)
    with pytest.raises(ValueError, match="no frame named 'heel'"):
        PlaneContact(model, "heel", length=0.1, width=0.1)
    with pytest.raises(ValueError, match="facets"):
        PointContact(model, ROMEO_SOLES[0], facets=2)
    with pytest.raises(ValueError, match="mu"):
        PointContact(model, ROMEO_SOLES[0], mu=0.0)
    with pytest.raises(ValueError, match="f_min"):
        PointContact(model, ROMEO_SOLES[0], f_min=5.0, f_max=1.0)
    with pytest.raises(ValueError, match="length"):
        PlaneContact(model, ROMEO_SOLES[0], length=-0.1, width=0.1)
    with pytest.raises(ValueError, match="distinct"):
        TaskStack(model, [com], method="qp", dynamics=dyn, contacts=[soles[0], soles[0]])


def test_humanoid_balance_example_short_run():
    """examples/humanoid_balance.py on Talos, its first 0.4 s (the sway), figures recomputed by the example."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "humanoid_balance.py"
    spec = importlib.util.spec_from_file_location("humanoid_balance", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    result = example.run(dt=4e-3, out=None, until=0.4)
    sway = result["stats"]["sway"]
    assert sway["com"] < 1e-3  # m
    assert sway["drift"] < 1e-5  # m, the left sole
    assert sway["acc"] < 1e-6  # |a − a*| of the soles [m/s², rad/s²] from pin.getFrameClassicalAcceleration
    assert sway["fmin"] > 50.0 and sway["cop"] > 0.0  # N, m: both soles loaded, CoP inside
    assert sway["tau"] <= 1.0 + 1e-9
    assert set(result["statuses"]["sway"]) <= {"solved", "degraded"}
