"""The compiled plant: the friction bound against Pinocchio, no step-to-step slip flips, the terrain search, bad input.

tests/test_plant.py checks the physics (energy, rolling, plates, resonance, sensors); these tests check what the
compiled step added or fixed: the friction bound's effective masses (against Pinocchio's inverse inertia), a stiff
tyre over a plate edge without the explicit friction's sign flipping, the friction law unchanged where the bound
does not act, the terrain search (against a brute-force distance to the surface polyline), ``advance`` and the
state vector, the rolling radius in ``reset`` and one-line errors for bad input.
"""

import math

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm import RobotParams, load_robot
from wbc_twmm import _plant_kernels as kernels
from wbc_twmm.params import ContactParams, PassiveJointParams, WheelMotorParams
from wbc_twmm.plant import Command, Plant, SensorParams
from wbc_twmm.scenarios import rough_floor as rough_floor_run
from wbc_twmm.terrain import Terrain, rough_floor

RIGID_CART = ("body", "arm1", "arm2", "arm3")
_FREE_BEARING = dict(
    wheel_motor=WheelMotorParams(viscous_friction=0.0), passive_joint=PassiveJointParams(viscous=0.0, coulomb=0.0)
)


def _clamped_robot(joints, params=None):
    robot = load_robot(params)
    for name in joints:
        robot.model.armature[robot.joints[name].idx_v] = 1.0e9
    return robot


def _inverse_inertia(robot, q):
    minv = pin.computeMinverse(robot.model, robot.model.createData(), q)
    return np.triu(minv) + np.triu(minv, 1).T


@pytest.mark.parametrize("seed", range(6))
def test_friction_bounds_are_lower_bounds_of_pinocchios_effective_inertias(seed):
    # The bound's masses (plant.py) must not exceed the true effective mass J·M⁻¹·Jᵀ of the contact point along
    # any tangent, nor the bearing's relative inertia, in any pose: checked with Pinocchio's M⁻¹.
    robot = load_robot()
    plant = Plant(robot)
    rng = np.random.default_rng(seed)
    q = robot.configuration(rng.uniform(-1.5, 1.5, 4))
    minv = _inverse_inertia(robot, q)
    j = robot.joints
    ix, iz, iw, ib = (j[name].idx_v for name in ("base_x", "base_z", "wheel", "body"))
    rim_mass = plant._params[kernels.P_RIM_MASS]
    for angle in rng.uniform(-math.pi, math.pi, 8):  # contact point at R along angle, tangent ⟂ to it
        r = robot.params.wheel_radius * np.array([math.sin(angle), -math.cos(angle)])
        tangent = np.array([-r[1], r[0]]) / np.linalg.norm(r)
        jac = np.zeros(robot.model.nv)  # tangential velocity of the rim point: t·(v_c + ω ŷ × r)
        jac[ix], jac[iz] = tangent
        jac[iw] = tangent[0] * r[1] - tangent[1] * r[0]
        assert 1.0 / (jac @ minv @ jac) >= rim_mass * (1 - 1e-12)
    g = np.zeros(robot.model.nv)
    g[iw], g[ib] = 1.0, -1.0
    assert 1.0 / (g @ minv @ g) >= plant._params[kernels.P_BEARING_INERTIA] * (1 - 1e-12)


def test_rim_mass_is_tight_upright():
    # Upright with the folded arm the body and arm add no mass to a horizontal push (point masses on free pivots):
    # the bound is the wheel's own 1/(1/m_w + R²/I_w), exactly the true effective mass.
    robot = load_robot()
    plant = Plant(robot)
    minv = _inverse_inertia(robot, plant.q)
    jac = np.zeros(robot.model.nv)
    jac[robot.joints["base_x"].idx_v], jac[robot.joints["wheel"].idx_v] = 1.0, -robot.params.wheel_radius
    assert 1.0 / (jac @ minv @ jac) == pytest.approx(plant._params[kernels.P_RIM_MASS], rel=1e-9)


def _slips_over_an_edge(stiffness):
    params = RobotParams(contact=ContactParams(stiffness=stiffness), **_FREE_BEARING)
    plant = Plant(_clamped_robot(RIGID_CART, params), terrain=Terrain([(0.1, 0.2, 0.005)]))
    plant.reset(forward_speed=0.5)
    slips, normal = [], []
    for _ in range(8000):  # 0.8 s: up the plate's edge at 0.1 m and down at 0.3 m
        plant.step()
        slips.append(plant.contact.slip)
        normal.append(plant.contact.force_z)
    assert plant.q[plant.robot.joints["base_x"].idx_q] > 0.3
    return np.array(slips), np.array(normal)


def _flips(slips, floor=1e-4):
    """Sign changes from one step to the next with |slip| above ``floor`` [m/s] on both sides."""
    large = np.minimum(np.abs(slips[1:]), np.abs(slips[:-1])) > floor
    return int(np.count_nonzero((slips[1:] * slips[:-1] < 0.0) & large))


def test_stiff_tyre_over_a_plate_edge_has_no_sign_flipping_slip():
    # 6e6 N/m: the edge's normal force peaks far above the explicit friction's limit 2·m_rim·v_s/(μ·h) ≈ 708 N,
    # where explicitly integrated friction flips the slip's sign every step (32 flips above 0.1 mm/s, 34
    # steps alternating, with the earlier plant); the bounded friction cannot carry the slip through zero.
    slips, normal = _slips_over_an_edge(6.0e6)
    assert normal.max() > 900.0
    assert np.abs(slips).max() > 0.01  # the edge does make the wheel slip
    assert _flips(slips) == 0


def test_sharp_bearing_friction_stops_the_relative_rate_without_flipping_it():
    # A bearing with a 100x sharper Coulomb term: h·F_c/(v_0·I_rel) ≈ 37, where explicit friction would flip the
    # wheel-body rate each step and grow; bounded, the rate falls monotonically to zero (in flight, no contact).
    params = RobotParams(passive_joint=PassiveJointParams(viscous=0.0, coulomb=2.0, velocity_scale=1e-4))
    plant = Plant(_clamped_robot(("arm1", "arm2", "arm3"), params))  # the arm's swing would drive the bearing
    j = plant.robot.joints
    plant.apply(Command.zero())
    plant.q[j["base_z"].idx_q] += 3.0  # clear of the floor
    plant.v[j["wheel"].idx_v], plant.v[j["body"].idx_v] = 3.0, -1.0
    rates = []
    for _ in range(3000):
        plant.step()
        rates.append(plant.v[j["wheel"].idx_v] - plant.v[j["body"].idx_v])
    rates = np.array(rates)
    assert rates[-1] == pytest.approx(0.0, abs=1e-6)
    assert np.all(rates >= -1e-9) and np.all(np.diff(rates) <= 1e-9)


def test_friction_law_is_unchanged_where_the_bound_does_not_act():
    # Driven on a flat floor (one contact, normal force ≈ weight, well below the bound's onset): the tangential
    # force is exactly −μ·F_n·tanh(v_slip/v_s) of the reported contact.
    robot = _clamped_robot(RIGID_CART, RobotParams(**_FREE_BEARING))
    plant = Plant(robot)
    c = robot.params.contact
    command = Command(np.zeros(3), 5.0 / robot.params.wheel_motor.torque_constant)
    for _ in range(500):
        plant.step(command)
        contact = plant.contact
        expected = -c.friction * contact.force_z * math.tanh(contact.slip / c.slip_velocity_scale)
        assert contact.force_x == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert plant.contact.force_x > 1.0  # traction


def _polyline_distance(terrain, cx, cz):
    """Distance from (cx, cz) to the surface polyline (floor and each plate's faces and top), by brute force."""
    points = [(-10.0, 0.0)]
    for p in terrain.plates:
        points += [(p.x_start, 0.0), (p.x_start, p.thickness), (p.x_end, p.thickness), (p.x_end, 0.0)]
    points.append((10.0, 0.0))
    best = math.inf
    for (ax, az), (bx, bz) in zip(points, points[1:], strict=False):
        dx, dz = bx - ax, bz - az
        t = min(max(((cx - ax) * dx + (cz - az) * dz) / (dx * dx + dz * dz), 0.0), 1.0)
        best = min(best, math.hypot(cx - ax - t * dx, cz - az - t * dz))
    return best


def test_terrain_search_finds_the_deepest_penetration_of_the_surface():
    terrain = Terrain([(0.3, 0.3, 0.005), (0.7, 0.05, 0.004)])
    radius = 0.2
    rng = np.random.default_rng(1)
    for cx, gap in zip(rng.uniform(0.0, 1.0, 400), rng.uniform(-0.004, 0.003, 400), strict=True):
        cz = radius + terrain.height(cx) + gap
        found = terrain.contacts(cx, cz, radius)
        depth = radius - _polyline_distance(terrain, cx, cz)
        if depth > 1e-9:
            assert found and max(c.depth for c in found) == pytest.approx(depth, abs=1e-12)
            for c in found:  # each feature: on the surface, normal pointing at the centre, depth its distance
                assert math.hypot(c.normal_x, c.normal_z) == pytest.approx(1.0)
                dist = math.hypot(cx - c.x, cz - c.z)
                assert dist == pytest.approx(radius - c.depth, abs=1e-12)
                assert (cx - c.x) * c.normal_x + (cz - c.z) * c.normal_z == pytest.approx(dist, abs=1e-12)
        elif depth < -1e-9:
            assert not found


def test_advance_is_step_repeated():
    a, b = (Plant(load_robot(), terrain=rough_floor()) for _ in range(2))
    for plant in (a, b):
        plant.reset(x=0.55, forward_speed=0.3)
    command = Command(np.array([0.5, -0.4, 0.2]), 0.3)
    for _ in range(30):
        for _ in range(10):
            a.step(command)
        b.advance(command, 10)
        np.testing.assert_array_equal(a.state_vector(), b.state_vector())
        assert a.t == b.t
        assert a.contact == b.contact
    b.advance(None, 0)
    np.testing.assert_array_equal(a.state_vector(), b.state_vector())


def test_loaded_state_steps_as_the_original():
    plant = Plant(load_robot(), terrain=rough_floor())
    plant.reset(x=0.58, forward_speed=0.4)
    command = Command(np.array([0.5, -0.4, 0.2]), 0.3)
    for _ in range(50):
        plant.step(command)
    saved = plant.state_vector()
    copy = Plant(load_robot(), terrain=rough_floor())
    copy.load_state_vector(saved)
    np.testing.assert_array_equal(copy.state_vector(), saved)
    for _ in range(20):
        plant.step(command)
        copy.step(command)
    np.testing.assert_array_equal(copy.state_vector(), plant.state_vector())


def test_reset_rolls_at_the_loaded_rolling_radius():
    robot = _clamped_robot(RIGID_CART, RobotParams(**_FREE_BEARING))
    plant = Plant(robot)
    speed = 0.5
    plant.reset(forward_speed=speed)
    assert plant.v[robot.joints["wheel"].idx_v] == pytest.approx(speed / robot.rolling_radius)
    # v/R would leave a slip of speed·sag/R (0.59% of the speed, 3 mm/s); at the rolling radius it is nil
    assert speed * robot.static_sag / robot.params.wheel_radius > 2e-3
    assert abs(plant.contact.slip) < 1e-9
    for _ in range(100):
        plant.step()
        assert abs(plant.contact.slip) < 1e-6


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"q_body_arm": [math.nan, 0.5, -1.2, 0.0]}, "q_body_arm"),
        ({"q_body_arm": [0.0, 0.5]}, "q_body_arm"),
        ({"q_body_arm": "upright"}, "q_body_arm"),
        ({"v_body_arm": [0.0, math.inf, 0.0, 0.0]}, "v_body_arm"),
        ({"x": math.nan}, "x"),
        ({"forward_speed": "fast"}, "forward_speed"),
    ],
)
def test_bad_reset_arguments_name_the_argument(kwargs, field):
    plant = Plant(load_robot())
    with pytest.raises(ValueError, match=rf"\b{field}\b") as err:
        plant.reset(**kwargs)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_bad_sensor_seed_fails_at_construction(seed):
    with pytest.raises((TypeError, ValueError), match="SensorParams.seed") as err:
        SensorParams(seed=seed)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    "plates", [5, [("a", 0.3, 0.004)], "garbage", [(0.1, 0.2)], [None], [(0.1, 0.2, math.nan)], [(0.1, True, 0.004)]]
)
def test_bad_plates_name_plates(plates):
    with pytest.raises((TypeError, ValueError), match="plates") as err:
        Terrain(plates)
    assert "\n" not in str(err.value)


def test_rough_floor_scenario_rejects_bad_plates_before_simulating():
    with pytest.raises(TypeError, match="plates"):
        rough_floor_run(plates="garbage")


def test_bad_step_arguments():
    plant = Plant(load_robot())
    for dt in (0.0, -1e-4, math.nan):
        with pytest.raises(ValueError, match="dt"):
            plant.step(dt=dt)
    for steps in (-1, 2.5):
        with pytest.raises(ValueError, match="steps"):
            plant.advance(None, steps)
