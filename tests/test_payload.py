"""The payload fit from holding torques, checked against models built with the payload (ours and a UR5's)."""

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm import load_robot
from wbc_twmm.params import RobotParams
from wbc_twmm.payload import identify_point_payload, point_mass_inertia
from wbc_twmm.tasks.robots import load_example_robot

NOMINAL = load_robot()
ARM_V = NOMINAL.v_arm


def _with_tool_payload(mass: float):
    """Our robot with ``mass`` [kg] more at the last link's tip (the tool frame), built from its URDF."""
    return load_robot(NOMINAL.params.with_tool_payload(mass))


def _pose(angles) -> np.ndarray:
    return NOMINAL.configuration(np.asarray(angles, dtype=float))


POSES = [(0.0, 0.5, -1.2, 0.0073), (0.1, 0.9, -0.4, 0.6), (-0.2, 0.2, -1.8, -0.5)]


@pytest.mark.parametrize("angles", POSES)
@pytest.mark.parametrize("mass", [0.3, 1.0])
def test_a_tool_payload_is_found_from_the_gravity_torques_of_a_model_that_has_it(angles, mass):
    """The torques holding the heavier robot (its own model's gravity) against the nominal model's: m̂ = m."""
    q = _pose(angles)
    truth = _with_tool_payload(mass)
    torque = pin.computeGeneralizedGravity(truth.model, truth.model.createData(), q)[ARM_V]
    estimate = identify_point_payload(NOMINAL.model, NOMINAL.model.createData(), q, torque, ARM_V, "tool")
    assert estimate.mass == pytest.approx(mass, rel=1e-9)
    np.testing.assert_allclose(estimate.misfit, 0.0, atol=1e-9)


@pytest.mark.parametrize("angles", POSES)
def test_the_added_inertia_is_the_difference_of_the_two_models_mass_matrices(angles):
    q = _pose(angles)
    truth = _with_tool_payload(0.7)
    diagonal = [np.diag(pin.crba(r.model, r.model.createData(), q))[ARM_V] for r in (truth, NOMINAL)]
    added = point_mass_inertia(NOMINAL.model, NOMINAL.model.createData(), q, 0.7, ARM_V, "tool")
    np.testing.assert_allclose(added, diagonal[0] - diagonal[1], rtol=1e-9)


def test_a_mass_elsewhere_than_the_frame_leaves_a_misfit_orthogonal_to_the_tool_lever():
    """0.4 kg more at link 2's tip is not a tool payload: the fit explains part of it and says what it leaves."""
    masses = NOMINAL.params.masses
    truth = load_robot(RobotParams(masses=(masses[0], masses[1], masses[2] + 0.4, masses[3])))
    q = _pose(POSES[1])
    data = NOMINAL.model.createData()
    torque = pin.computeGeneralizedGravity(truth.model, truth.model.createData(), q)[ARM_V]
    estimate = identify_point_payload(NOMINAL.model, data, q, torque, ARM_V, "tool")
    lever = pin.computeFrameJacobian(NOMINAL.model, data, q, NOMINAL.model.getFrameId("tool"), pin.LOCAL_WORLD_ALIGNED)
    assert 0.0 < estimate.mass < 0.4
    assert np.max(np.abs(estimate.misfit)) > 0.05  # N·m: joint 3 carries none of link 2's mass
    assert abs(estimate.misfit @ lever[2, ARM_V]) < 1e-9


def test_a_ur5_payload_at_its_flange_is_found():
    """Another robot: a UR5 with 1.5 kg appended at ``tool0`` (Pinocchio's appendBodyToJoint) against the UR5."""
    ur5 = load_example_robot("ur5").model
    frame = ur5.frames[ur5.getFrameId("tool0")]
    heavier = pin.Model(ur5)
    heavier.appendBodyToJoint(frame.parentJoint, pin.Inertia(1.5, np.zeros(3), np.zeros((3, 3))), frame.placement)
    q = np.array([0.3, -1.1, 1.4, -0.6, 1.2, 0.4])
    joints = np.arange(ur5.nv)
    torque = pin.computeGeneralizedGravity(heavier, heavier.createData(), q)
    estimate = identify_point_payload(ur5, ur5.createData(), q, torque, joints, "tool0")
    assert estimate.mass == pytest.approx(1.5, rel=1e-9)
    diagonal = [np.diag(pin.crba(m, m.createData(), q)) for m in (heavier, ur5)]
    added = point_mass_inertia(ur5, ur5.createData(), q, 1.5, joints, "tool0")
    np.testing.assert_allclose(added, diagonal[0] - diagonal[1], rtol=1e-9, atol=1e-12)


def test_bad_input_is_refused():
    model, data, q = NOMINAL.model, NOMINAL.model.createData(), _pose(POSES[0])
    torque = np.zeros(3)
    with pytest.raises(ValueError, match="frame 'gripper'"):
        identify_point_payload(model, data, q, torque, ARM_V, "gripper")
    with pytest.raises(ValueError, match="torque"):
        identify_point_payload(model, data, q, [0.0, np.nan, 0.0], ARM_V, "tool")
    with pytest.raises(ValueError, match="torque"):
        identify_point_payload(model, data, q, np.zeros(2), ARM_V, "tool")
    with pytest.raises(ValueError, match="q must be"):
        point_mass_inertia(model, data, q[:-1], 1.0, ARM_V, "tool")
    wheel = np.array([NOMINAL.joints["wheel"].idx_v])
    with pytest.raises(ValueError, match="vertically"):
        identify_point_payload(model, data, q, np.zeros(1), wheel, "tool")
