"""Parameters and the Pinocchio model: Table VII defaults, validation, COG (eq 3-7) against written-out formulas."""

import math
from pathlib import Path

import numpy as np
import pytest

from wbc_twmm import ArmActuatorParams, RobotModelError, RobotParams, load_robot
from wbc_twmm.model import DEFAULT_URDF_PATH, urdf_text
from wbc_twmm.params import heavier, longer

RNG = np.random.default_rng(1)


def test_defaults_are_table_vii():
    p = RobotParams()
    assert p.wheel_mass == 8.5 and p.wheel_radius == 0.2
    assert p.masses == (13.0, 1.06, 0.84, 0.5)
    assert p.lengths == (0.125, 0.2, 0.2, 0.18)
    assert heavier().masses == (14.0, 1.16, 0.94, 0.6) and heavier().lengths == p.lengths
    assert longer().lengths == (0.225, 0.3, 0.3, 0.28) and longer().masses == p.masses


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: RobotParams(masses=(13.0, -1.0, 0.84, 0.5)), "masses[1]"),
        (lambda: RobotParams(masses=(0.0, 1.0, 0.84, 0.5)), "masses[0]"),
        (lambda: RobotParams(lengths=(0.125, 0.2, 0.0, 0.18)), "lengths[2]"),
        (lambda: RobotParams(wheel_mass=-8.5), "wheel_mass"),
        (lambda: RobotParams(wheel_radius=0.0), "wheel_radius"),
        (lambda: ArmActuatorParams(rotor_inertia=0.05, stiffness=0.0, damping=0.1), "stiffness"),
        (lambda: ArmActuatorParams(rotor_inertia=0.05, stiffness=-3.0, damping=0.1), "stiffness"),
        (lambda: ArmActuatorParams(rotor_inertia=math.nan, stiffness=3.0, damping=0.1), "rotor_inertia"),
        (lambda: RobotParams().with_tool_payload(math.inf), "with_tool_payload.mass"),
        (lambda: RobotParams().with_tool_payload(-0.5), "masses[3]"),
    ],
)
def test_bad_parameters_name_the_field(make, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        make()


def test_a_tool_payload_is_added_to_the_last_link_only():
    params = heavier().with_tool_payload(0.25)
    assert params.masses == (14.0, 1.16, 0.94, 0.85) and params.lengths == heavier().lengths
    with pytest.raises(TypeError, match="with_tool_payload.mass"):
        RobotParams().with_tool_payload(True)


def test_repository_urdf_is_generated_from_defaults():
    assert Path(DEFAULT_URDF_PATH).read_text() == urdf_text(RobotParams())
    robot = load_robot(urdf_path=DEFAULT_URDF_PATH)
    assert robot.model.nq == robot.model.nv == 7


def _eq3_4_written_out(p: RobotParams, q: np.ndarray) -> np.ndarray:
    # Eq 3-4 with each point mass where the serial chain puts it: mass k sits at the tip of link k, i.e. at
    # sum_{j<=k} l_j (sin, cos)(θ0+...+θj). (The paper prints m_k l_k S_0..k, the tip of a single rod of length
    # l_k from the axle; that is a typo for a serial chain, see docs/errata.md.)
    absolute = np.cumsum(q)
    x = np.cumsum(np.array(p.lengths) * np.sin(absolute))
    z = np.cumsum(np.array(p.lengths) * np.cos(absolute))
    m = np.array(p.masses)
    return np.array([m @ x, m @ z]) / m.sum()


@pytest.mark.parametrize("params", [RobotParams(), heavier(), longer()])
def test_cog_matches_eq_3_4(params):
    robot = load_robot(params)
    for _ in range(20):
        q = RNG.uniform(-1.5, 1.5, 4)
        np.testing.assert_allclose(robot.cog(q), _eq3_4_written_out(params, q), atol=1e-12)
    rows = RNG.uniform(-1.5, 1.5, (20, 4))  # the batch form, row by row against the same written-out eq 3-4
    expected = np.array([_eq3_4_written_out(params, q) for q in rows])
    np.testing.assert_allclose(robot.cogs(rows), expected, atol=1e-12)


def test_cog_jacobian_and_drift_match_finite_differences():
    robot = load_robot()
    eps = 1e-6
    for _ in range(10):
        q, dq = RNG.uniform(-1.5, 1.5, 4), RNG.uniform(-2.0, 2.0, 4)
        fd = np.array([(robot.cog(q + eps * e) - robot.cog(q - eps * e)) / (2 * eps) for e in np.eye(4)]).T
        np.testing.assert_allclose(robot.cog_jacobian(q), fd, atol=1e-8)
        # J̇·q̇ = d/dt (J q̇) at constant q̇ = second directional derivative of the COG along q̇
        second = (robot.cog(q + eps * 1e2 * dq) - 2 * robot.cog(q) + robot.cog(q - eps * 1e2 * dq)) / (eps * 1e2) ** 2
        np.testing.assert_allclose(robot.cog_drift(q, dq), second, atol=1e-5)


def test_virtual_pendulum_matches_eq_6_7_and_recomposes_the_cog():
    p = RobotParams()
    robot = load_robot(p)
    m0, M1 = p.masses[0], p.arm_mass
    l0 = p.lengths[0]
    for _ in range(20):
        q = RNG.uniform(-1.2, 1.2, 4)
        l_d, theta_d = robot.virtual_pendulum(q)
        # eq 6-7 written out, with the arm's COG (masses m1..m3) as the second pendulum's mass point
        absolute = np.cumsum(q)
        x = np.cumsum(np.array(p.lengths) * np.sin(absolute))
        z = np.cumsum(np.array(p.lengths) * np.cos(absolute))
        arm = np.array([np.dot(p.masses[1:], x[1:]), np.dot(p.masses[1:], z[1:])]) / M1
        gx, gz = arm[0] - l0 * math.sin(q[0]), arm[1] - l0 * math.cos(q[0])
        assert l_d == pytest.approx(math.hypot(gx, gz), abs=1e-12)
        assert math.sin(theta_d) == pytest.approx(gx / l_d, abs=1e-12)  # eq 7
        # identity: the double pendulum (m0 at l0, M1 at l_d beyond it) has the robot's COG
        tip = l0 * np.array([math.sin(q[0]), math.cos(q[0])])
        recomposed = (m0 * tip + M1 * (tip + l_d * np.array([math.sin(theta_d), math.cos(theta_d)]))) / (m0 + M1)
        np.testing.assert_allclose(recomposed, robot.cog(q), atol=1e-12)


def test_arm_modes_nominal_pose_is_near_omega_a():
    robot = load_robot()
    modes = robot.arm_modes(np.array([0.0, *robot.params.nominal_arm_pose]))
    assert modes[0] == pytest.approx(15.0, rel=0.01)
    assert robot.cog(np.array([0.0, *robot.params.nominal_arm_pose]))[0] == pytest.approx(0.0, abs=1e-4)


def test_bad_inputs_to_cog_helpers():
    robot = load_robot()
    with pytest.raises(ValueError, match="shape"):
        robot.cog(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        robot.cog(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        robot.cogs(np.zeros(4))
    with pytest.raises(ValueError, match="finite"):
        robot.cogs(np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, np.inf, 0.0]]))


def _write(tmp_path, text):
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return path


def test_urdf_missing_joint_is_named(tmp_path):
    text = urdf_text().replace('joint name="arm2"', 'joint name="elbow"')
    with pytest.raises(RobotModelError, match="arm2"):
        load_robot(urdf_path=_write(tmp_path, text))


def test_urdf_wrong_joint_type_is_named(tmp_path):
    start = urdf_text().index('<joint name="body"')
    text = urdf_text()
    end = text.index("</joint>", start)
    text = text[:start] + text[start:end].replace('axis xyz="0 1 0"', 'axis xyz="1 0 0"') + text[end:]
    with pytest.raises(RobotModelError, match="'body'.*JointModelRY"):
        load_robot(urdf_path=_write(tmp_path, text))


def test_malformed_and_unreadable_urdf(tmp_path):
    with pytest.raises(RobotModelError, match="malformed"):
        load_robot(urdf_path=_write(tmp_path, "<robot name='x'><link name='a'>"))
    with pytest.raises(RobotModelError, match="cannot read"):
        load_robot(urdf_path=tmp_path / "missing.urdf")


def test_urdf_negative_mass_is_rejected(tmp_path):
    text = urdf_text().replace('<mass value="0.84"/>', '<mass value="-0.84"/>')
    with pytest.raises(RobotModelError, match="negative mass"):
        load_robot(urdf_path=_write(tmp_path, text))
