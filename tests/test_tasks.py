import math

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm.tasks import (
    CoMTask,
    Configuration,
    JointDampingTask,
    JointSubset,
    PostureTask,
    ResonanceRatioTask,
    StaleStateError,
    TaskTargetError,
)

ARM = ("arm1", "arm2", "arm3")
PANDA_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.0, 0.0])


def paper_cog(params, th):
    """Eq 3-4 written out: point masses at the link tips, absolute angles θ0+…+θk from the vertical."""
    x = z = 0.0
    gx = gz = 0.0
    angle = 0.0
    for m, length, t in zip(params.masses, params.lengths, th, strict=True):
        angle += t
        x += length * math.sin(angle)
        z += length * math.cos(angle)
        gx += m * x
        gz += m * z
    total = sum(params.masses)
    return np.array([gx / total, gz / total])


def cog_task(robot):
    task = CoMTask(robot.model, subtree="body", relative_to="body", axes="xz", kp=100.0, kd=20.0, name="cog")
    task.set_target([0.0, 0.3])
    return task


def twmm_state(robot, th, dth, base=(0.3, 0.0, 0.7), dbase=(0.4, 0.0, 1.5)):
    q = robot.configuration(np.asarray(th), x=base[0], z=base[1], wheel=base[2])
    v = np.zeros(robot.model.nv)
    v[robot.v_body_arm] = dth
    for name, rate in zip(("base_x", "base_z", "wheel"), dbase, strict=True):
        v[robot.joints[name].idx_v] = rate
    return q, v


def test_cog_task_matches_eq_3_4_and_its_derivatives(robot):
    """The COG task's x, J and J̇·v against eq 3-4 written out and differentiated numerically."""
    th = np.array([0.1, 0.5, -0.7, 0.3])
    dth = np.array([0.4, -0.8, 1.1, 0.6])
    q, v = twmm_state(robot, th, dth)
    config = Configuration(robot.model, q, v)
    task = cog_task(robot)
    task.update(config)
    np.testing.assert_allclose(task.position, paper_cog(robot.params, th), atol=1e-12)
    h = 1e-6
    jac_fd = np.column_stack(
        [(paper_cog(robot.params, th + h * e) - paper_cog(robot.params, th - h * e)) / (2 * h) for e in np.eye(4)]
    )
    np.testing.assert_allclose(task.jacobian[:, robot.v_body_arm], jac_fd, atol=1e-8)
    # The COG is relative to the axle: base and wheel motion do not move it.
    others = np.setdiff1d(np.arange(robot.model.nv), robot.v_body_arm)
    np.testing.assert_allclose(task.jacobian[:, others], 0.0, atol=1e-12)
    hh = 1e-4
    drift_fd = (
        paper_cog(robot.params, th + hh * dth)
        - 2 * paper_cog(robot.params, th)
        + paper_cog(robot.params, th - hh * dth)
    ) / hh**2
    np.testing.assert_allclose(task.drift, drift_fd, atol=1e-6)
    np.testing.assert_allclose(task.velocity, jac_fd @ dth, atol=1e-8)


def test_whole_body_com_task_on_panda_against_finite_differences(panda):
    rng = np.random.default_rng(1)
    q = PANDA_HOME + 0.2 * rng.standard_normal(panda.nq)
    v = rng.standard_normal(panda.nv)
    config = Configuration(panda, q, v)
    kp, kd = 4.0, 3.0
    task = CoMTask(panda, axes="zx", kp=kp, kd=kd)  # reordered axes
    task.set_target([0.3, 0.1])
    task.update(config)
    data = panda.createData()

    def com(qq):
        return pin.centerOfMass(panda, data, qq)[[2, 0]]

    h = 1e-6
    jac_fd = np.column_stack([(com(q + h * e) - com(q - h * e)) / (2 * h) for e in np.eye(panda.nv)])
    np.testing.assert_allclose(task.jacobian, jac_fd, atol=1e-8)
    hh = 1e-4
    np.testing.assert_allclose(task.drift, (com(q + hh * v) - 2 * com(q) + com(q - hh * v)) / hh**2, atol=1e-5)
    np.testing.assert_allclose(task.error, np.array([0.3, 0.1]) - com(q), atol=1e-12)
    # The PD law with a still target: kp·e − kd·J·v, e and J·v from the finite differences, not from the task.
    expected = kp * (np.array([0.3, 0.1]) - com(q)) - kd * (jac_fd @ v)
    assert np.abs(kd * (jac_fd @ v)).max() > 0.1  # the damping term is not negligible
    np.testing.assert_allclose(task.acceleration, expected, atol=1e-7)


def test_com_relative_to_another_joint_against_finite_differences(panda):
    """COM of the subtree of joint 4 relative to the origin of joint 2, on all axes."""
    rng = np.random.default_rng(2)
    q = PANDA_HOME + 0.2 * rng.standard_normal(panda.nq)
    v = rng.standard_normal(panda.nv)
    task = CoMTask(panda, subtree="panda_joint4", relative_to="panda_joint2")
    task.set_target(np.zeros(3))
    task.update(Configuration(panda, q, v))
    data = panda.createData()
    j4, j2 = panda.getJointId("panda_joint4"), panda.getJointId("panda_joint2")

    def rel(qq):
        pin.centerOfMass(panda, data, qq, True)
        return data.oMi[j4].act(data.com[j4]) - data.oMi[j2].translation

    np.testing.assert_allclose(task.position, rel(q), atol=1e-12)
    h = 1e-6
    jac_fd = np.column_stack([(rel(q + h * e) - rel(q - h * e)) / (2 * h) for e in np.eye(panda.nv)])
    np.testing.assert_allclose(task.jacobian, jac_fd, atol=1e-8)
    hh = 1e-4
    np.testing.assert_allclose(task.drift, (rel(q + hh * v) - 2 * rel(q) + rel(q - hh * v)) / hh**2, atol=1e-5)
    # The subtree alone, in the world frame, on two axes.
    alone = CoMTask(panda, subtree="panda_joint4", axes="yz")
    alone.set_target(np.zeros(2))
    alone.update(Configuration(panda, q, v))
    pin.centerOfMass(panda, data, q, True)
    np.testing.assert_allclose(alone.position, data.oMi[j4].act(data.com[j4])[1:], atol=1e-12)


def test_com_tasks_on_overlapping_subtrees_in_any_order(panda):
    """Tasks on nested subtrees share one Configuration; each Pinocchio pass overwrites its own subtree's entries."""
    rng = np.random.default_rng(4)
    q = np.clip(rng.standard_normal(panda.nq), panda.lowerPositionLimit, panda.upperPositionLimit)
    data = panda.createData()
    pin.centerOfMass(panda, data, q, True)
    expected = {None: data.com[0].copy()}
    for name in ("panda_joint2", "panda_joint5"):
        jid = panda.getJointId(name)
        expected[name] = data.oMi[jid].act(data.com[jid])
    config = Configuration(panda, q, rng.standard_normal(panda.nv))
    for subtree in ("panda_joint5", "panda_joint2", None, "panda_joint2", "panda_joint5", None):
        task = CoMTask(panda, subtree=subtree)
        task.set_target(np.zeros(3))
        task.update(config)
        np.testing.assert_allclose(task.position, expected[subtree], atol=1e-12)


def test_drift_is_that_of_the_tasks_state_or_refused(robot):
    """The COG drift is formed on first read; after the configuration moved on it is refused, not mixed up."""
    q, v = twmm_state(robot, [0.1, 0.5, -0.7, 0.3], [0.4, -0.8, 1.1, 0.6])
    config = Configuration(robot.model, q, v)
    task = cog_task(robot)
    task.update(config)
    config.update(q, 2.0 * v)
    with pytest.raises(StaleStateError, match="changed"):
        _ = task.drift
    task.update(config)
    again = cog_task(robot)
    again.update(Configuration(robot.model, q, v))
    np.testing.assert_allclose(task.drift, 4.0 * again.drift, atol=1e-12)  # J̇·v is quadratic in v


def test_update_joints_from_measurements_equals_full_update(robot):
    th, dth = np.array([0.05, 0.4, -0.3, 0.2]), np.array([0.1, 0.2, -0.3, 0.4])
    q, v = twmm_state(robot, th, dth, base=(0, 0, 0), dbase=(0, 0, 0))
    full = Configuration(robot.model, q, v)
    measured = Configuration(robot.model)
    measured.update_joints(JointSubset(robot.model, ("body", *ARM)), th, dth)
    a, b = cog_task(robot), cog_task(robot)
    a.update(full)
    b.update(measured)
    np.testing.assert_allclose(b.position, a.position, atol=1e-14)
    np.testing.assert_allclose(b.drift, a.drift, atol=1e-14)


def test_joint_space_tasks(robot):
    model = robot.model
    q, v = twmm_state(robot, [0.1, 0.2, 0.3, 0.4], [1.0, -1.0, 2.0, -2.0])
    config = Configuration(model, q, v)
    posture = PostureTask(model, ["arm3", "arm1"], kp=[4.0, 9.0], kd=2.0)
    posture.set_target([0.5, 0.0], acceleration=[1.0, 0.0])
    posture.update(config)
    # q̈ = a_ff + Kp (q_ref − q) + Kd (v_ref − v) on (arm3, arm1) = (0.4, 0.2) rad, (−2, −1) rad/s.
    np.testing.assert_allclose(posture.acceleration, [1.0 + 4 * 0.1 + 2 * 2.0, 9 * -0.2 + 2 * 1.0])
    assert posture.jacobian[0, robot.joints["arm3"].idx_v] == 1.0 and posture.jacobian.sum() == 2.0
    damping = JointDampingTask(model, ARM, gain=5.0)
    damping.update(config)
    np.testing.assert_allclose(damping.acceleration, [5.0, -10.0, 10.0])  # eq 34 with q̇_cmd = 0
    rrc = ResonanceRatioTask(model, ARM, kpn=225.0, kvn=[30.0, 20.0, 10.0], kr=0.5, zero_joints=("body",))
    rrc.set_target([0.2, 0.3, 0.4])
    rrc.set_reaction_torque([2.0, -4.0, 0.0])
    rrc.update(config)
    # eq 37 on the arm (errors: position 0, velocity (1, −2, 2)), eq 36 on θ0.
    np.testing.assert_allclose(rrc.acceleration, [30.0 - 1.0, -40.0 + 2.0, 20.0, 0.0])
    np.testing.assert_allclose(rrc.error, 0.0, atol=1e-15)
    np.testing.assert_allclose(rrc.error_rate, [1.0, -2.0, 2.0, 0.0])  # θ0's row is q̈ = 0: no error reported
    assert rrc.dim == 4 and rrc.jacobian[3, robot.joints["body"].idx_v] == 1.0
    np.testing.assert_allclose(rrc.drift, 0.0)
    rrc.set_reaction_gain([0.25, 1.0, 2.0])  # eq 37's −K_r·τ_reac with the new gains, the rest as before
    rrc.update(config)
    np.testing.assert_allclose(rrc.acceleration, [30.0 - 0.5, -40.0 + 4.0, 20.0, 0.0])


def test_bad_inputs_raise_clear_errors(robot, panda):
    model = robot.model
    with pytest.raises(ValueError, match="no joint named 'elbow'"):
        PostureTask(model, ["arm1", "elbow"])
    with pytest.raises(ValueError, match="subtree"):
        CoMTask(model, subtree="torso")
    with pytest.raises(ValueError, match="axes"):
        CoMTask(model, axes="xw")
    with pytest.raises(ValueError, match="kp"):
        CoMTask(model, axes="xz", kp=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="kp"):
        CoMTask(model, kp=-1.0)
    task = cog_task(robot)
    with pytest.raises(ValueError, match="target position must be finite"):
        task.set_target([np.nan, 0.3])
    with pytest.raises(ValueError, match=r"target position must have shape \(2,\)"):
        task.set_target([0.0, 0.3, 1.0])
    config = Configuration(model)
    with pytest.raises(ValueError, match="q must be finite"):
        config.update(np.full(model.nq, np.nan))
    with pytest.raises(ValueError, match=r"v must have shape"):
        config.update(np.zeros(model.nq), np.zeros(3))
    with pytest.raises(ValueError, match="different model"):
        config.update_joints(JointSubset(panda, ["panda_joint1"]), [0.0], [0.0])
    rrc = ResonanceRatioTask(model, ARM, kpn=1.0, kvn=1.0, kr=1.0)
    with pytest.raises(ValueError, match="tau_reac must be finite"):
        rrc.set_reaction_torque([0.0, np.inf, 0.0])
    with pytest.raises(ValueError, match="rrc.kr must be non-negative"):
        rrc.set_reaction_gain([1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="also acting"):
        ResonanceRatioTask(model, ARM, kpn=1.0, kvn=1.0, kr=1.0, zero_joints=("arm1",))
    with pytest.raises(TaskTargetError, match="set_target"):
        rrc.update(config)
    with pytest.raises(ValueError, match="duplicate"):
        JointSubset(model, ["arm1", "arm1"])
