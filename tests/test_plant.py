"""The plant: energy of the conservative system, rolling and slip, plates, the arm's resonance, sensors, bad input."""

import copy
import math
import pickle
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm import RobotParams, load_robot
from wbc_twmm.params import ContactParams, PassiveJointParams, WheelMotorParams
from wbc_twmm.plant import Command, Plant, SensorParams
from wbc_twmm.terrain import Terrain, random_rough_floor, rough_floor


def _clamped_robot(joints, params=None):
    """The robot with some joints held: an enormous armature makes their accelerations vanish."""
    robot = load_robot(params)
    for name in joints:
        robot.model.armature[robot.joints[name].idx_v] = 1.0e9
    return robot


RIGID_CART = ("body", "arm1", "arm2", "arm3")


def _conservative_params():
    base = RobotParams()
    return replace(
        base,
        arm=tuple(replace(a, damping=0.0, viscous_friction=0.0) for a in base.arm),
        wheel_motor=WheelMotorParams(viscous_friction=0.0),
        passive_joint=PassiveJointParams(viscous=0.0, coulomb=0.0),
        contact=ContactParams(damping=0.0, friction=0.0),
    )


def _energy_deviation(dt):
    plant = Plant(load_robot(_conservative_params()), dt=dt)
    plant.reset(q_body_arm=np.array([0.05, 0.5, -1.2, 0.0]), v_body_arm=np.array([0.0, 1.0, -1.0, 2.0]))
    plant.apply(Command.zero())  # unforced: the reset's holding currents off
    e0 = sum(plant.energy().values())
    worst = 0.0
    for i in range(int(round(5.0 / dt))):
        plant.step()
        if i % 20 == 0:
            worst = max(worst, abs(sum(plant.energy().values()) - e0))
    # the run is violent: the unbalanced robot falls and its body swings through the (collision-free) floor
    assert abs(plant.q[plant.robot.joints["body"].idx_q]) > 1.0
    return worst / e0


def test_energy_of_unforced_frictionless_plant_is_conserved():
    deviation = _energy_deviation(1.0e-4)
    assert deviation < 0.005
    # semi-implicit Euler is first order: halving the step must shrink the error markedly
    assert _energy_deviation(0.5e-4) < 0.7 * deviation


_FRICTIONLESS_BEARING = RobotParams(
    wheel_motor=WheelMotorParams(viscous_friction=0.0), passive_joint=PassiveJointParams(viscous=0.0, coulomb=0.0)
)


def test_wheel_torque_rolls_without_slip_at_the_rolling_radius():
    robot = _clamped_robot(RIGID_CART, _FRICTIONLESS_BEARING)
    plant = Plant(robot)
    p = robot.params
    torque = 5.0
    command = Command(np.zeros(3), torque / p.wheel_motor.torque_constant)
    worst_ratio = 0.0
    for _ in range(10_000):
        plant.step(command)
        speed = plant.v[robot.joints["base_x"].idx_v]
        if speed > 0.2:
            worst_ratio = max(worst_ratio, abs(plant.contact.slip) / speed)
    assert worst_ratio < 0.01
    # Independent prediction: a rigid cart (mass M, wheel inertia I) rolling on a tyre compressed by its weight,
    # rolling radius r = R - Mg/k: a = (τ/r) / (M + I/r²).
    mass = p.wheel_mass + sum(p.masses)
    r = p.wheel_radius - mass * p.gravity / p.contact.stiffness
    expected = (torque / r) / (mass + p.wheel_rotational_inertia / r**2) * plant.t
    assert plant.v[robot.joints["base_x"].idx_v] == pytest.approx(expected, rel=2e-3)


@pytest.mark.parametrize("height", [0.0, 0.3])
def test_accelerometer_inclinometer_reads_the_apparent_vertical(height):
    # A rigid cart (body and arm clamped upright) pushed by the wheel accelerates at a constant a; an accelerometer
    # on the body reads the specific force (a, g), tilted forward by atan(a/g), so the body looks tilted back by
    # that much. a is taken from the axle's velocity by finite differences, not from the plant's accelerations.
    robot = _clamped_robot(RIGID_CART, _FRICTIONLESS_BEARING)
    plant = Plant(robot, sensors=SensorParams(inclinometer_height=height))
    ix = robot.joints["base_x"].idx_v
    assert plant.measure().body_angle == pytest.approx(0.0, abs=1e-9)  # at rest: the true angle
    command = Command(np.zeros(3), 10.0 / robot.params.wheel_motor.torque_constant)
    for _ in range(2000):
        plant.step(command)
    v0, t0 = plant.v[ix], plant.t
    for _ in range(1000):
        plant.step(command)
    acceleration = (plant.v[ix] - v0) / (plant.t - t0)
    assert acceleration > 0.5
    assert plant.measure().body_angle == pytest.approx(-math.atan(acceleration / robot.params.gravity), rel=2e-3)


@pytest.mark.parametrize("height", [0.0, 0.25])
def test_accelerometer_reads_the_specific_force_of_its_point_in_the_body_axes(height):
    # The free robot (body passive, arm springs) rolling over a plate with the wheel pushed: the accelerometer's
    # point p = axle + h·(sin θ0, cos θ0) is tracked from the plant's configuration, and its acceleration taken by
    # central second differences of p over the physics steps, not from the plant's q̈; the reading is the specific
    # force a_p − g turned into the body's axes. Standing at rest it reads (0, g).
    robot = load_robot()
    plant = Plant(robot, terrain=Terrain([(0.05, 0.3, 0.005)]), sensors=SensorParams(accelerometer_height=height))
    np.testing.assert_allclose(plant.measure().body_acceleration, [0.0, robot.params.gravity], atol=1e-3)
    plant.reset(forward_speed=0.4)
    ix, iz, ib = (robot.joints[n].idx_q for n in ("base_x", "base_z", "body"))

    def point() -> np.ndarray:
        theta = plant.q[ib]
        return np.array([plant.q[ix] + height * math.sin(theta), plant.q[iz] + height * math.cos(theta)])

    command = Command(np.array(plant.measure().arm_currents), 2.0)
    plant.step(command)
    history, errors, scale = [point()], [], []  # p[k−1], p[k]
    plant.step(command)
    history.append(point())
    for _ in range(3000):  # 0.3 s: the wheel meets the plate's near corner
        plant.step(command)  # in semi-implicit Euler this step's q̈ is (p[k+1] − 2·p[k] + p[k−1])/dt²
        history.append(point())
        a_x, a_z = (history[2] - 2.0 * history[1] + history[0]) / plant.dt**2
        del history[0]
        theta, f_x, f_z = plant.q[ib], a_x, a_z + robot.params.gravity
        expected = (math.cos(theta) * f_x - math.sin(theta) * f_z, math.sin(theta) * f_x + math.cos(theta) * f_z)
        errors.append(np.abs(plant.measure().body_acceleration - expected).max())
        scale.append(abs(a_z))
    assert max(scale) > 5.0  # the corner's vertical shock was in the record [m/s²]
    # at the axle p moves with the integrated coordinates and the difference is q̈ to rounding; above it the second
    # difference of a rotating point is q̈'s kinematics to O(dt·jerk)
    assert max(errors) < (1e-6 if height == 0.0 else 5e-3) * max(scale)


def test_accelerometer_noise_has_its_standard_deviation():
    plant = Plant(load_robot(), sensors=SensorParams(acceleration_noise=0.05, seed=4))
    readings = np.array([plant.measure().body_acceleration for _ in range(4000)])
    quiet = Plant(load_robot()).measure().body_acceleration
    np.testing.assert_allclose(readings.mean(0), quiet, atol=4 * 0.05 / math.sqrt(4000))
    np.testing.assert_allclose(readings.std(0), 0.05, rtol=0.05)


def test_wheel_climbs_a_plate_and_comes_down():
    thickness = 0.005
    robot = _clamped_robot(RIGID_CART, _FRICTIONLESS_BEARING)  # coasting: the bearing's friction would stop it
    plant = Plant(robot, terrain=Terrain([(0.3, 0.3, thickness)]))
    plant.reset(forward_speed=0.5)
    ix, iz = robot.joints["base_x"].idx_q, robot.joints["base_z"].idx_q
    xs, zs = [], []
    for _ in range(20_000):
        plant.step()
        xs.append(plant.q[ix])
        zs.append(plant.q[iz])
    xs, zs = np.array(xs), np.array(zs)
    before = zs[xs < 0.05].mean()
    on_top = zs[(xs > 0.35) & (xs < 0.55)]
    after = zs[xs > 0.75]
    assert on_top.size and after.size, "the wheel must cross the plate in 2 s"
    assert abs(on_top.mean() - before - thickness) < 0.5e-3
    assert abs(after.mean() - before) < 0.5e-3
    # the edge is hit as a corner: the climb takes a finite distance (no teleporting)
    rising = xs[(zs - before > 0.1 * thickness) & (zs - before < 0.9 * thickness) & (xs < 0.35)]
    assert rising.size > 0 and rising.min() < 0.3


def test_wheel_leaves_the_ground_when_dropped():
    robot = _clamped_robot(RIGID_CART)
    plant = Plant(robot)
    height = 0.05
    plant.q[robot.joints["base_z"].idx_q] = height  # the tyre 5 cm above the floor
    plant.step()
    assert not plant.truth().in_contact
    while not plant.truth().in_contact and plant.t < 1.0:
        plant.step()
    assert plant.t == pytest.approx(math.sqrt(2 * height / robot.params.gravity), abs=2 * plant.dt)  # free fall


def test_passive_joint_friction_is_internal_in_flight():
    # In flight only gravity acts from outside, and it exerts no torque about the centre of mass: whatever the
    # bearing's friction does between body and wheel, the centroidal angular momentum (Pinocchio's, of the
    # link-side bodies) stays put. A friction torque against the non-turning axle frame would change it by its
    # impulse, about 0.1 N·m·s here.
    plant = Plant(load_robot())
    robot = plant.robot
    j = robot.joints
    plant.apply(Command.zero())
    plant.q[j["base_z"].idx_q] += 3.0  # well clear of the floor for the 0.5 s of the test
    plant.v[j["wheel"].idx_v], plant.v[j["body"].idx_v] = 3.0, -1.0
    data = robot.model.createData()

    def angular_momentum() -> float:
        return float(pin.computeCentroidalMomentum(robot.model, data, plant.q, plant.v).angular[1])

    start, slip = angular_momentum(), 4.0
    for _ in range(5000):
        plant.step()
        assert not plant.truth().in_contact
    slip_after = plant.v[j["wheel"].idx_v] - plant.v[j["body"].idx_v]
    assert abs(slip_after) < 0.8 * slip  # the friction did slow the wheel against the body
    wheel_momentum = robot.params.wheel_mass * robot.params.wheel_radius**2 / 2 * slip
    assert abs(angular_momentum() - start) < 1e-3 * wheel_momentum


def test_plucked_arm_rings_at_the_documented_frequency():
    documented = 15.0  # rad/s, ArmActuatorParams defaults (params.py) and docs/model.md
    base = RobotParams()
    held = replace(base, arm=tuple(replace(a, rotor_inertia=1e9) for a in base.arm))
    robot = _clamped_robot(("base_x", "base_z", "wheel", "body"), held)
    plant = Plant(robot)
    plant.reset(v_body_arm=np.array([0.0, 0.3, 0.0, 0.0]))
    plant.motor_velocity[:] = 0.0  # motors held: only the links are plucked
    samples = []
    for _ in range(30_000):
        plant.step()
        samples.append(plant.q[robot.joints["arm1"].idx_q])
    signal = np.array(samples) - np.mean(samples)
    n = 16 * len(signal)
    spectrum = np.abs(np.fft.rfft(signal * np.hanning(len(signal)), n=n))
    frequencies = 2 * np.pi * np.fft.rfftfreq(n, plant.dt)
    modes = load_robot(base).arm_modes(np.array([0.0, *base.nominal_arm_pose]))  # the linearised arm, motors held
    low = frequencies < 0.5 * (modes[0] + modes[1])  # the lowest mode
    peak = frequencies[low][np.argmax(spectrum[low])]
    assert peak == pytest.approx(modes[0], rel=0.01)  # measured: 14.923 rad/s against 14.966 (0.3%)
    assert peak == pytest.approx(documented, rel=0.05)


def test_reset_is_static_equilibrium_of_springs_and_contact():
    robot = _clamped_robot(("body",))
    plant = Plant(robot, terrain=rough_floor())
    truth = plant.truth()
    weight = sum(robot.model.inertias[i].mass for i in range(1, robot.model.njoints)) * robot.params.gravity
    assert truth.contact_force[1] == pytest.approx(weight, rel=1e-9)
    np.testing.assert_allclose(truth.reaction_torque, 0.0, atol=1e-9)
    # the motors hold the springs' preload, which carries the arm's weight: nothing moves
    torque_constants = np.array([a.torque_constant for a in robot.params.arm])
    hold = Command(truth.spring_torque / torque_constants, 0.0)
    for _ in range(1000):
        plant.step(hold)
    np.testing.assert_allclose(plant.q[robot.v_arm], truth.q[robot.v_arm], atol=1e-6)


def test_measurement_is_quantised_sensor_data_only():
    sensors = SensorParams(motor_encoder_resolution=1e-3, wheel_encoder_resolution=2e-3)
    plant = Plant(load_robot(), sensors=sensors)
    plant.reset(q_body_arm=np.array([0.01, 0.5, -1.2, 0.0]), x=0.3)
    m = plant.measure()
    truth = plant.truth()
    assert set(vars(m)) == {
        "t",
        "motor_angles",
        "wheel_angle",
        "body_angle",
        "body_rate",
        "arm_currents",
        "wheel_current",
        "body_acceleration",  # the inclinometer's accelerometer: a sensor, not the simulator's state
    }
    np.testing.assert_allclose(m.motor_angles / 1e-3, np.round(m.motor_angles / 1e-3), atol=1e-9)
    np.testing.assert_allclose(m.motor_angles, truth.motor_angles, atol=0.5e-3 + 1e-12)
    # the wheel encoder sits in the body: it reads the wheel relative to the body
    assert m.wheel_angle == pytest.approx(truth.wheel_angle - truth.q_body_arm[0], abs=1e-3 + 1e-12)
    assert m.body_angle == pytest.approx(0.01)


def test_sensor_noise_and_bias_are_applied():
    sensors = SensorParams(body_angle_noise=0.01, body_angle_bias=0.02, body_rate_noise=0.1, seed=3)
    plant = Plant(_clamped_robot(RIGID_CART), sensors=sensors)
    angles = np.array([plant.measure().body_angle for _ in range(2000)])
    assert angles.mean() == pytest.approx(0.02, abs=3 * 0.01 / math.sqrt(2000))
    assert angles.std() == pytest.approx(0.01, rel=0.1)


def test_currents_saturate_at_the_limit():
    plant = Plant(_clamped_robot(RIGID_CART))
    plant.step(Command(np.array([100.0, -100.0, 1.0]), 99.0))
    m = plant.measure()
    limit = plant.robot.params.arm[0].current_limit
    np.testing.assert_allclose(m.arm_currents, [limit, -limit, 1.0])
    assert m.wheel_current == plant.robot.params.wheel_motor.current_limit


@pytest.mark.parametrize(
    "command",
    [Command(np.array([np.nan, 0.0, 0.0]), 0.0), Command(np.zeros(3), math.inf), Command(np.zeros(2), 0.0)],
)
def test_bad_command_is_rejected(command):
    plant = Plant(load_robot())
    with pytest.raises(ValueError, match="finite"):
        plant.step(command)


def test_bad_plant_and_terrain_inputs():
    with pytest.raises(ValueError, match="dt"):
        Plant(load_robot(), dt=0.0)
    with pytest.raises(ValueError, match="body_angle_noise"):
        SensorParams(body_angle_noise=-1.0)
    with pytest.raises(ValueError, match="inclinometer_height"):
        SensorParams(inclinometer_height=-0.1)
    with pytest.raises(ValueError, match="accelerometer_height"):
        SensorParams(accelerometer_height=math.nan)
    with pytest.raises(ValueError, match="acceleration_noise"):
        SensorParams(acceleration_noise=-0.01)
    with pytest.raises(ValueError, match="overlap"):
        Terrain([(0.0, 1.0, 0.005), (0.5, 1.0, 0.005)])
    with pytest.raises(ValueError, match="thickness"):
        Terrain([(0.0, 1.0, 0.0)])
    with pytest.raises(ValueError, match="length"):
        Terrain([(0.0, -1.0, 0.005)])
    with pytest.raises(ValueError, match="span"):
        random_rough_floor(0, span=(3.0, 1.0))
    with pytest.raises(ValueError, match="plates"):
        random_rough_floor(0, plates=-1)
    with pytest.raises(ValueError, match="no layout"):
        random_rough_floor(0, plates=20)


def test_random_rough_floor_is_reproducible_and_within_its_ranges():
    floor = random_rough_floor(3)
    assert floor.as_list() == random_rough_floor(3).as_list()
    assert floor.as_list() != random_rough_floor(4).as_list()
    assert len(floor.plates) == 4
    for plate in floor.plates:
        assert 0.3 <= plate.x_start <= 3.4 and 0.2 <= plate.length <= 0.45 and 0.004 <= plate.thickness <= 0.006
    for a, b in zip(floor.plates, floor.plates[1:], strict=False):
        assert b.x_start - a.x_end >= 0.05


def test_truth_rows_record_the_state_they_were_written_at():
    """Rows written during a run give back each moment's state, springs and contact (the log's ground truth)."""
    robot = load_robot()
    plant = Plant(robot, terrain=rough_floor())
    plant.reset(x=0.55, forward_speed=0.3)
    command = Command(np.array([0.5, -0.4, 0.2]), 0.3)
    rows, snapshots = np.zeros((2, plant.truth_row_size)), []
    for k in range(2):
        for _ in range(150):
            plant.step(command)
        plant.write_truth_row(rows[k])
        snapshots.append(
            (
                plant.t,
                plant.q.copy(),
                plant.v.copy(),
                plant.motor_angle.copy(),
                plant.motor_velocity.copy(),
                plant.contact,
            )
        )
    truth = plant.truth_from_rows(rows)
    arm = robot.v_arm
    stiffness = np.array([a.stiffness for a in robot.params.arm])
    damping = np.array([a.damping for a in robot.params.arm])
    for k, (t, q, v, theta_m, rate_m, contact) in enumerate(snapshots):
        assert truth["t"][k] == t
        np.testing.assert_array_equal(truth["q"][k], q)
        np.testing.assert_array_equal(truth["motor_velocities"][k], rate_m)
        spring = stiffness * (theta_m - q[arm]) + damping * (rate_m - v[arm])
        np.testing.assert_allclose(truth["spring_torque"][k], spring, rtol=1e-12)
        bias = pin.rnea(robot.model, robot.model.createData(), q, v, np.zeros(robot.model.nv))[arm]
        np.testing.assert_allclose(truth["reaction_torque"][k], spring - bias, rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(truth["contact_force"][k], [contact.force_x, contact.force_z])
        assert truth["in_contact"][k] == (contact.penetration > 0.0)
    np.testing.assert_allclose(truth["arm_currents"][1], [0.5, -0.4, 0.2])
    data, body = robot.model.createData(), robot.model.getJointId("body")
    pin.centerOfMass(robot.model, data, snapshots[1][1], True)
    cog = data.oMi[body].act(data.com[body]) - data.oMi[body].translation  # body + arm about the axle
    np.testing.assert_allclose(truth["cog"][1], cog[[0, 2]], atol=1e-12)


@pytest.mark.parametrize("how", ["deepcopy", "copy", "pickle"])
def test_a_copied_plant_continues_exactly_as_the_original(how):
    """The plant's arrays are views of the buffer its compiled step writes: a field-by-field deepcopy cut them
    apart, and the copy's state then never moved (it stood still while the original rolled). Now a copy, taken
    mid-run on a rough floor with noisy sensors, steps, measures and draws noise exactly as the original does."""
    sensors = SensorParams(body_angle_noise=1e-3, body_rate_noise=1e-2, current_noise=0.01, seed=3)
    plant = Plant(load_robot(), terrain=rough_floor(), sensors=sensors)
    command = Command(np.array([0.4, -0.3, 0.2]), 1.5)
    plant.advance(command, 500)
    plant.measure()
    twin = {"deepcopy": copy.deepcopy, "copy": copy.copy, "pickle": lambda p: pickle.loads(pickle.dumps(p))}[how](plant)
    for _ in range(200):
        plant.step(command)
        twin.step(command)
    assert twin.t == plant.t and np.abs(plant.q).max() > 0.0
    np.testing.assert_array_equal(twin.state_vector(), plant.state_vector())
    np.testing.assert_array_equal(twin.q, plant.q)  # the views follow the twin's own buffer
    a, b = plant.measure(), twin.measure()
    np.testing.assert_array_equal(a.motor_angles, b.motor_angles)
    assert (a.body_angle, a.body_rate, a.wheel_current) == (b.body_angle, b.body_rate, b.wheel_current)
    twin.step(Command(np.zeros(3), -1.5))  # independent: stepping the twin leaves the original alone
    assert not np.array_equal(twin.state_vector(), plant.state_vector())
