"""The COG task's drift J̇·v (eq 28): the controller's null-space tick and CoMTask read one implementation.

The reference is independent of both: a central finite difference of J(q)·v along q(t) = q + t·v (q̈ = 0, so that
d/dt(J·v) = J̇·v), with J built from Pinocchio's position-level Jacobians only (the subtree's COM Jacobian less
the origin joint's). On the two-wheel robot the body joint's origin (the axle) only translates, so its drift is zero;
the Panda's wrist subtree relative to its elbow checks the subtracted origin term as well.
"""

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm import load_robot
from wbc_twmm.controller import WholeBodyController
from wbc_twmm.tasks import CoMTask, Configuration, load_panda

ROBOT = load_robot()
MODEL = ROBOT.model
BODY = MODEL.getJointId("body")
ROWS = [0, 2]  # x, z


def relative_com_jacobian(model: pin.Model, root: int, origin: int, q: np.ndarray) -> np.ndarray:
    """J of the subtree COM of joint ``root`` relative to joint ``origin``'s origin, world axes (3, nv), at q."""
    data = model.createData()
    jac_com = pin.jacobianSubtreeCenterOfMass(model, data, q, root)
    pin.computeJointJacobians(model, data, q)
    return jac_com - pin.getJointJacobian(model, data, origin, pin.LOCAL_WORLD_ALIGNED)[:3]


def derivative_of_j_times_v(model: pin.Model, root: int, origin: int, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """d/dt(J·v) along q + t·v at t = 0, central difference (truncation O(h²) ≈ 1e-12, rounding ≈ 1e-10 of J·v)."""
    h = 1e-6  # [s]
    forward = relative_com_jacobian(model, root, origin, pin.integrate(model, q, h * v)) @ v
    backward = relative_com_jacobian(model, root, origin, pin.integrate(model, q, -h * v)) @ v
    return (forward - backward) / (2.0 * h)


def states(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = pin.neutral(MODEL)
        for name, spread in (("base_x", 1.0), ("base_z", 0.01), ("wheel", 3.0), ("body", 0.4)):
            q[ROBOT.joints[name].idx_q] = rng.uniform(-spread, spread)
        for name in ("arm1", "arm2", "arm3"):
            q[ROBOT.joints[name].idx_q] = rng.uniform(-1.5, 1.5)
        yield q, rng.normal(0.0, 2.0, MODEL.nv)  # rad/s, m/s


@pytest.fixture(scope="module")
def controller():
    return WholeBodyController(ROBOT, method="nullspace")


def test_the_controller_and_the_task_read_the_same_drift(controller):
    task = CoMTask(MODEL, subtree="body", relative_to="body", axes="xz")
    config = Configuration(MODEL)
    for q, v in states(50):
        config.update(q, v)
        np.testing.assert_array_equal(controller._cog_drift(q, v), task.drift_at(config))  # bit for bit


def test_the_drift_is_the_time_derivative_of_j_times_v(controller):
    largest = 0.0
    for q, v in states(30, seed=1):
        reference = derivative_of_j_times_v(MODEL, BODY, BODY, q, v)[ROWS]
        drift = controller._cog_drift(q, v)
        largest = max(largest, float(np.abs(reference).max()))
        np.testing.assert_allclose(drift, reference, rtol=0.0, atol=1e-7 * (1.0 + np.abs(reference).max()))
    assert largest > 0.1  # the states move the arm fast enough for the drift to matter [m/s²]


def test_a_subtree_drift_relative_to_a_moving_joint_is_the_time_derivative_of_j_times_v():
    model = load_panda()
    root, origin = model.getJointId("panda_joint6"), model.getJointId("panda_joint4")
    task = CoMTask(model, subtree="panda_joint6", relative_to="panda_joint4")
    config = Configuration(model)
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)  # seeded (pin's own draw is not)
        v = rng.normal(0.0, 2.0, model.nv)
        config.update(q, v)
        reference = derivative_of_j_times_v(model, root, origin, q, v)
        origin_drift = config.joint_drift(origin)
        assert np.abs(origin_drift).max() > 0.1  # the subtracted term is not zero here [m/s²]
        drift = task.drift_at(config)
        np.testing.assert_allclose(drift, reference, rtol=0.0, atol=1e-7 * (1.0 + np.abs(reference).max()))
        np.testing.assert_array_equal(config.com_drift(root) - origin_drift, drift)
