"""example-robot-data robots by name: models, free-flyer roots, reference postures, geometry."""

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm.tasks import example_robots, load_example_robot, load_panda
from wbc_twmm.tasks.robots import example_robot_data_share

# name: (free flyer, nv, SRDF posture)
EXPECTED = {
    "ur5": (False, 6, None),
    "panda": (False, 9, "default"),
    "solo12": (True, 18, "standing"),
    "talos": (True, 38, "half_sitting"),
    "romeo": (True, 61, "half_sitting"),
}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_known_robots_load_with_their_root_and_posture(name):
    free_flyer, nv, posture = EXPECTED[name]
    robot = load_example_robot(name)
    model = robot.model
    assert robot.free_flyer is free_flyer and model.nv == nv and robot.posture == posture
    assert robot.q0.shape == (model.nq,) and np.isfinite(robot.q0).all()
    if free_flyer:
        assert model.names[1] == "root_joint" and model.joints[1].shortname() == "JointModelFreeFlyer"
        assert abs(np.linalg.norm(robot.q0[3:7]) - 1.0) < 1e-12
        assert len(robot.actuated_joints) == model.njoints - 2
    else:
        assert len(robot.actuated_joints) == model.njoints - 1
    if posture is not None:  # the SRDF state, as Pinocchio reads it
        assert np.array_equal(robot.q0, model.referenceConfigurations[posture])
    else:
        assert np.array_equal(robot.q0, pin.neutral(model))


def test_humanoid_half_sitting_stands_on_its_soles():
    """talos's SRDF posture puts both soles on the floor z = 0 (a check of the root height and the joint order)."""
    robot = load_example_robot("talos")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q0)
    for sole in ("left_sole_link", "right_sole_link"):
        assert abs(data.oMf[robot.model.getFrameId(sole)].translation[2]) < 2e-3


def test_free_flyer_can_be_forced_either_way():
    arm = load_example_robot("ur5", free_flyer=True)
    assert arm.model.nq == 13 and arm.model.nv == 12 and arm.free_flyer
    fixed = load_example_robot("solo12", free_flyer=False)
    assert fixed.model.nv == 12 and not fixed.free_flyer and fixed.q0.shape == (12,)
    with pytest.raises(ValueError, match="free_flyer"):
        load_example_robot("ur5", free_flyer="yes")


def test_every_listed_robot_loads_and_files_are_named_after_the_folder():
    names = example_robots()
    robots = example_robot_data_share() / "example-robot-data" / "robots"
    urdfs = {p.stem for p in robots.glob("*/*/*.urdf")}
    assert urdfs <= set(names) and {"talos", "solo12", "ur5", "panda", "anymal", "go2"} <= set(names)
    for name in names:
        robot = load_example_robot(name)
        assert robot.q0.shape == (robot.model.nq,)


def test_file_names_take_the_root_of_their_robot():
    """A URDF known by its file name gets the root of the named robots of its folder (or of its SRDF)."""
    assert load_example_robot("romeo_small").free_flyer and load_example_robot("talos_reduced_box").free_flyer
    assert not load_example_robot("ur10_robot").free_flyer and not load_example_robot("talos_left_arm").free_flyer


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"name: unknown robot 'hal9000'; example-robot-data has: .*talos") as err:
        load_example_robot("hal9000")
    assert "\n" not in str(err.value)


def test_visual_geometry_and_load_panda():
    robot = load_example_robot("ur5")
    assert robot.visual_model.ngeoms >= 6  # meshes resolved through package:// from the share folder
    assert load_panda().nv == robot.model.nv + 3
