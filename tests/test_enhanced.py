"""The enhanced design of issue #17 and the bound: acceptance on the rough floor, certificate, the bound's checks.

Five 16 s rough-floor runs in all, shared through the session (conftest.py): on the default floor the paper baseline
(rrc=False), the paper with RRC and the enhanced design; on a random floor never used in the design (seed 7) the
baseline and the enhanced design. The heavier and longer robots' runs are in ``docs/enhanced_design.py`` (their
certificates are checked here).
"""

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.signal import butter, freqz

from wbc_twmm import load_robot
from wbc_twmm.balance import DriveProfile
from wbc_twmm.bound import (
    BOUND_EFFORTS,
    closed_loop_cost,
    closed_loop_system,
    edge_system,
    full_information_bound,
    high_pass_filter,
    linearise_plant,
    optimal_cost,
    peak_currents,
    rigid_path_height,
    sliding,
)
from wbc_twmm.certificate import closed_loop_eigenvalues
from wbc_twmm.controller import SensorFault, WholeBodyController
from wbc_twmm.enhanced import EnhancedController, enhanced_gains
from wbc_twmm.gains import designed
from wbc_twmm.lqg import (
    EDGE_RATE,
    measurement_model,
    noise_variances,
    output_feedback_cost,
    simulate_linear,
    simulate_output_feedback,
)
from wbc_twmm.model import urdf_text
from wbc_twmm.params import RobotParams, heavier, longer
from wbc_twmm.plant import Measurement, Plant
from wbc_twmm.scenarios import metrics, rough_floor
from wbc_twmm.terrain import Terrain, random_rough_floor

NOMINAL = load_robot()
HELD_OUT_FLOOR = 7
LIMITS = np.array([10.0, 10.0, 10.0, 15.0])


@pytest.fixture(scope="module")
def runs(shared_runs, run_metrics):
    """Metrics of each run, simulated once per session for all xdist workers (conftest.py's ``shared_runs``); the
    paper's runs on the default floor are the ones tests/test_controller.py uses."""

    def get(design, rrc, floor="default"):
        if design == "paper" and floor == "default":
            return run_metrics("nominal", rrc)
        plates = None if floor == "default" else random_rough_floor(HELD_OUT_FLOOR)
        name = f"enhanced_study-{design}-rrc{int(rrc)}-{floor}"
        return shared_runs.metrics(name, lambda: rough_floor(rrc=rrc, plates=plates, design=design))

    return get


@pytest.mark.parametrize("floor", ["default", "random"])
def test_enhanced_stays_up_and_ends_within_2_cm(runs, floor):
    m = runs("enhanced", True, floor)
    assert m["status"] == "completed" and m["max_tilt"] < 0.3
    assert abs(m["distance"] - 3.8) < 0.02


def test_enhanced_arrives_no_later_than_the_paper_with_rrc(runs):
    assert runs("enhanced", True)["arrival_time"] <= runs("paper", True)["arrival_time"]


def test_the_longer_robot_arrives_no_later_than_with_the_papers_rrc(shared_runs, run_metrics):
    """The plant the nominal model misjudges overshoots the end by 5 cm; with the paper's K_px = 15.5 the enhanced
    design's way back stalled above the 2 cm band (13.60 s against 13.19 s); K_px = 24 arrives at 11.29 s."""
    enhanced = shared_runs.metrics(
        "enhanced_study-enhanced-longer", lambda: rough_floor(plant_params=longer(), design="enhanced")
    )
    assert enhanced["status"] == "completed" and abs(enhanced["distance"] - 3.8) < 0.02
    assert enhanced["arrival_time"] <= run_metrics("longer", True)["arrival_time"]


def _assert_arrives_no_later_than_the_papers_rrc(shared_runs, label: str, **options) -> None:
    """The enhanced design up, within 2 cm of 3.8 m, no later than the paper with RRC on ``rough_floor(**options)``."""
    enhanced, paper = (
        shared_runs.metrics(f"enhanced_study-{label}-{d}", lambda d=d: rough_floor(design=d, **options))
        for d in ("enhanced", "paper")
    )
    assert enhanced["status"] == "completed" and abs(enhanced["distance"] - 3.8) < 0.02
    assert enhanced["arrival_time"] <= paper["arrival_time"]


def test_a_faster_drive_arrives_no_later_than_with_the_papers_rrc(shared_runs):
    """3.8 m in 6 s, a target the design never used. With the drive integrals (the paper controller's K_ix, K_ia)
    the design overshot by 6 cm, rang around the 2 cm band and arrived at 10.37 s against the paper with RRC's
    9.42 s; the balance-point observer takes their place and it arrives at 8.7 s (docs/enhanced.md, item 12)."""
    _assert_arrives_no_later_than_the_papers_rrc(shared_runs, "fast", drive=DriveProfile(3.8, 6.0))


def test_a_plate_edge_just_past_the_goal_is_not_overrun():
    """The last plate's far edge 4 cm past the goal: with the drive integrals the end's overshoot (4.5 cm, their store
    of each climb's lag) carried the wheel over it and the robot ended 13.5 cm past the goal; without them it stops
    on the plate (docs/enhanced.md, "Robustness")."""
    plates = Terrain([(0.6, 0.3, 0.004), (1.4, 0.25, 0.005), (2.2, 0.4, 0.004), (3.54, 0.3, 0.005)])
    m = metrics(rough_floor(design="enhanced", plates=plates))
    assert m["status"] == "completed" and abs(m["distance"] - 3.8) < 0.02 and np.isfinite(m["arrival_time"])


def test_an_unmodelled_tool_payload_arrives_without_drive_integrals(shared_runs):
    """0.5 kg at the tool that the model does not know: without an integral of the drive error (and without the
    observer) the robot stops 9.5 cm short; the balance-point observer corrects the static offset, so it arrives
    within 2 cm, no later than the paper with RRC, which integrates the drive error (docs/enhanced.md, item 12)."""
    payload = NOMINAL.params.with_tool_payload(0.5)
    _assert_arrives_no_later_than_the_papers_rrc(shared_runs, "payload", plant_params=payload)


def test_a_tool_payload_twice_the_last_links_mass_arrives_with_rrc_set_for_it(shared_runs):
    """1 kg at the tool (the last link's 0.5 kg three times over). With K_r by eq 20 on the model's inertia (37.8 on
    joint 2, where the arm's inertia makes it 16) the robot fell during the drive, and the paper with RRC arrived
    at 15.33 s; with K_r set for the payload identified at switch-on it arrives at 11.7 s (docs/enhanced.md, item
    13)."""
    payload = NOMINAL.params.with_tool_payload(1.0)
    _assert_arrives_no_later_than_the_papers_rrc(shared_runs, "payload-1kg", plant_params=payload)


def test_a_plant_with_other_masses_and_lengths_arrives_no_later_than_with_the_papers_rrc(shared_runs):
    """Every mass and length off the model's by up to 20% (random plant 5 of docs/enhanced_design.py's robustness
    set). The balance-point observer reaches only part of the offset in the 1 s the robot stands; while it held that
    part through the drive the robot arrived at 10.99 s against the paper with RRC's 10.89 s; converging on the second
    stage while the robot drives, it arrives at 10.4 s (docs/enhanced.md, item 12)."""
    plant = RobotParams(masses=(11.7915, 1.2213, 0.8433, 0.5694), lengths=(0.132, 0.2193, 0.1673, 0.183))
    _assert_arrives_no_later_than_the_papers_rrc(shared_runs, "random-plant", plant_params=plant)


def test_gains_without_drive_integrals_leave_no_state_counting_up():
    """The design's K_ix = K_ia = 0: the unused integral stays put (the certificate's equilibrium then exists on a
    plant the model misjudges, where the drive error settles away from zero without the balance-point observer), and
    the closed loop that the bound and the LQG design linearise leaves that inert state out (its neutral mode, which
    no input reaches, has no Riccati solution)."""
    gains = enhanced_gains(NOMINAL)
    assert gains.kix == gains.kia == 0.0
    certificate = closed_loop_eigenvalues(
        lambda _: EnhancedController(NOMINAL, balance_point=False), load_robot(heavier())
    )
    assert certificate.stable and certificate.equilibrium_residual < 1e-6
    loop = closed_loop_system(lambda _: EnhancedController(NOMINAL), NOMINAL)
    assert loop.keep.size == loop.equilibrium.size - 2  # the robot's position along the floor and the integral


@pytest.mark.parametrize("floor", ["default", "random"])
def test_enhanced_halves_the_horizontal_vibration_of_the_paper_baseline(runs, floor):
    assert runs("enhanced", True, floor)["vibration_x"] <= 0.5 * runs("paper", False, floor)["vibration_x"]


@pytest.mark.parametrize("floor", ["default", "random"])
def test_enhanced_halves_the_vertical_vibration_of_the_paper_baseline(runs, floor):
    assert runs("enhanced", True, floor)["vibration_z"] <= 0.5 * runs("paper", False, floor)["vibration_z"]


@pytest.mark.parametrize("params", [RobotParams, heavier, longer], ids=["nominal", "heavier", "longer"])
def test_certificate_calls_the_enhanced_design_stable_on_all_three_plants(params):
    certificate = closed_loop_eigenvalues(lambda _: EnhancedController(NOMINAL), load_robot(params()))
    assert certificate.stable and certificate.equilibrium_residual < 1e-6
    s = certificate.continuous[np.abs(np.abs(certificate.eigenvalues) - 1.0) > 3e-5]
    assert np.max(s.real) < -0.1  # every mode decays (the slowest: the drive loop)
    arm = s[(np.abs(s.imag) > 5.0) & (np.abs(s.imag) < 120.0)]
    assert np.min(-arm.real / np.abs(arm)) > 0.15  # the arm's modes stay damped (measured ζ 0.19-0.28)


def test_enhanced_gains_follow_eq_20_per_joint():
    gains = enhanced_gains(NOMINAL)
    inertia = NOMINAL.mass_matrix_diagonal(np.array([0.0, *NOMINAL.params.nominal_arm_pose]))[1:]
    np.testing.assert_allclose(gains.kr[:2], 4.0 / inertia[:2])
    assert gains.kr[2] < 4.0 / inertia[2]  # capped
    assert gains.kvd_hf > 0.0


def _switched_on(plant_params: RobotParams, **options) -> EnhancedController:
    """The enhanced controller after its first tick on ``plant_params``' robot, switched on at rest."""
    controller = EnhancedController(NOMINAL, **options)
    controller.update(Plant(load_robot(plant_params)).measure())
    return controller


def test_the_reaction_gains_follow_eq_20_for_the_payload_identified_at_switch_on():
    """K_r = 4/M_kk of the plant that carries 0.8 kg at its tool (Pinocchio's crba of that plant's own model), on
    the joints eq 20 does not cap; the cap scaled by the same ratio; the model's gains on the nominal plant."""
    plant = NOMINAL.params.with_tool_payload(0.8)
    controller = _switched_on(plant)
    assert controller.payload.mass == pytest.approx(0.8, rel=1e-3)  # the switch-on pose is not exactly at rest
    pose = np.array([0.0, *NOMINAL.params.nominal_arm_pose])
    true_inertia = load_robot(plant).mass_matrix_diagonal(pose)[1:]
    kr = np.array(controller.identified()["reaction_gains"])
    np.testing.assert_allclose(kr[:2], 4.0 / true_inertia[:2], rtol=2e-3)
    model_inertia = NOMINAL.mass_matrix_diagonal(pose)[1:]
    assert kr[2] == pytest.approx(enhanced_gains(NOMINAL).kr[2] * model_inertia[2] / true_inertia[2], rel=2e-3)
    nominal = _switched_on(RobotParams())
    assert abs(nominal.payload.mass) < 1e-4  # kg: the encoders are quantised
    np.testing.assert_allclose(nominal.identified()["reaction_gains"], enhanced_gains(NOMINAL).kr, rtol=1e-6)
    unidentified = _switched_on(plant, identify_payload=False)
    np.testing.assert_array_equal(unidentified.identified()["reaction_gains"], enhanced_gains(NOMINAL).kr)


def test_the_run_log_records_the_payload_and_the_reaction_gains_in_use():
    log = rough_floor(design="enhanced", plant_params=NOMINAL.params.with_tool_payload(0.8), duration=0.01)
    identified = log.metadata["identified"]
    assert identified["payload_mass"] == pytest.approx(0.8, rel=1e-3)
    assert identified["reaction_gains"][1] < log.metadata["gains"]["kr"][1]
    assert "identified" not in rough_floor(design="paper", duration=0.01).metadata


def test_a_lighter_arm_than_the_model_keeps_the_models_reaction_gains():
    controller = _switched_on(NOMINAL.params.with_tool_payload(-0.2))
    assert controller.payload.mass == pytest.approx(-0.2, rel=1e-2)
    np.testing.assert_array_equal(controller.identified()["reaction_gains"], enhanced_gains(NOMINAL).kr)


def test_the_certificate_calls_a_heavier_payload_stable_only_with_the_gains_set_for_it():
    """1.25 kg at the tool: eq 20 on the model's inertia leaves the standing loop unstable, on the identified one
    it is stable (docs/enhanced.md, item 13)."""
    plant = load_robot(NOMINAL.params.with_tool_payload(1.25))
    for identify, stable in ((False, False), (True, True)):
        make = lambda _, i=identify: EnhancedController(NOMINAL, identify_payload=i)  # noqa: E731
        certificate = closed_loop_eigenvalues(make, plant)
        assert certificate.stable is stable, identify


def test_enhanced_controller_reads_sensors_only_and_rejects_bad_input():
    controller = EnhancedController(NOMINAL)
    m = Plant(NOMINAL).measure()
    command = controller.update(m)
    assert np.all(np.isfinite(command.arm_currents)) and math.isfinite(command.wheel_current)
    with pytest.raises(SensorFault, match="body_rate"):
        EnhancedController(NOMINAL).update(type(m)(**{**vars(m), "body_rate": math.nan}))
    with pytest.raises(ValueError, match="cog_joints"):
        EnhancedController(NOMINAL, cog_joints="legs")
    with pytest.raises(ValueError, match="method"):
        EnhancedController(NOMINAL, method="qp")
    with pytest.raises(TypeError, match="lqg"):
        EnhancedController(NOMINAL, lqg="yes")  # not silently left off
    with pytest.raises(ValueError, match="design"):
        rough_floor(design="magic", duration=0.01)


def test_identifying_the_payload_needs_a_frame_to_put_it_at(tmp_path):
    path = tmp_path / "no_tool.urdf"
    path.write_text(urdf_text().replace('<joint name="tool"', '<joint name="flange"'))
    robot = load_robot(urdf_path=path)
    with pytest.raises(ValueError, match="identify_payload.*'tool'"):
        EnhancedController(robot)
    assert EnhancedController(robot, identify_payload=False).payload is None


def test_the_bounds_filter_has_the_zero_phase_filters_magnitude():
    a, b, c, d = high_pass_filter(1e-3)
    w = np.linspace(0.01, 3.0, 50)  # rad/sample
    z = np.exp(1j * w)
    h = np.array([(c @ np.linalg.solve(zk * np.eye(4) - a, b) + d)[0, 0] for zk in z])
    _, reference = freqz(*butter(2, 1.0, "highpass", fs=1000.0), worN=w)
    np.testing.assert_allclose(np.abs(h), np.abs(reference) ** 2, rtol=1e-6, atol=1e-9)


def test_rigid_wheel_path_over_a_plate():
    floor = Terrain([(1.0, 0.5, 0.005)])
    r = 0.2
    assert rigid_path_height(floor, 0.5, r) == 0.0
    assert rigid_path_height(floor, 1.2, r) == 0.005
    reach = math.sqrt(r**2 - (r - 0.005) ** 2)  # where the wheel first touches the corner
    assert rigid_path_height(floor, 1.0 - reach - 1e-4, r) == 0.0
    assert rigid_path_height(floor, 1.0 - reach * (1.0 - 1e-9), r) == pytest.approx(0.0, abs=1e-7)  # continuous
    assert 0.0 < rigid_path_height(floor, 1.0 - 0.5 * reach, r) < 0.005


@pytest.fixture(scope="module")
def edge():
    plant_robot = sliding(NOMINAL)
    model = linearise_plant(plant_robot)
    return plant_robot, model, edge_system(model, plant_robot)


def test_linearised_plant_has_the_inverted_bodys_unstable_mode(edge):
    _, model, _ = edge
    growth = np.log(np.abs(np.linalg.eigvals(model.A))) / model.period
    assert growth.max() > 1.0  # with the currents held, the body falls (and the unheld arm sags)
    assert np.all(np.isfinite(model.B)) and np.abs(model.B).max() > 0.0


def test_full_information_bound_is_below_every_controller(edge):
    """The bound is an infimum: the paper's controllers and the enhanced one cannot beat it, and it falls with R."""
    plant_robot, _, system = edge
    bound_loose, _ = optimal_cost(system, (1.0, 0.0), 1e-6, LIMITS)
    bound_tight, _ = optimal_cost(system, (1.0, 0.0), 1e-10, LIMITS)
    assert bound_tight[0] < bound_loose[0]
    for make in (lambda _: WholeBodyController(NOMINAL, rrc=False), lambda _: EnhancedController(NOMINAL)):
        assert bound_tight[0] < closed_loop_cost(make, plant_robot)[0]


def test_the_bound_takes_the_least_effort_whose_currents_stay_within_the_limits(edge):
    """full_information_bound: within the limits at its effort, over them at the next smaller one (the currents of
    u = −K·x run over the edge's response), and an error when no effort fits (limits of 1 mA)."""
    _, _, system = edge
    bound = full_information_bound(system, LIMITS)
    assert bound.peak_current <= 1.0
    smaller = max(e for e in BOUND_EFFORTS if e < bound.effort)
    gains = [optimal_cost(system, w, smaller, LIMITS)[1] for w in ((1.0, 0.0), (0.0, 1.0))]
    assert max(float(np.max(peak_currents(system, k) / LIMITS)) for k in gains) > 1.0
    np.testing.assert_allclose(bound.cost[0], optimal_cost(system, (1.0, 0.0), bound.effort, LIMITS)[0][0])
    with pytest.raises(ValueError, match="exceeds the current limits"):
        full_information_bound(system, np.full(4, 1e-3), efforts=(1e-4, 1e-6))


def _growth_of_arm_mode(make):
    certificate = closed_loop_eigenvalues(make, NOMINAL)
    s = certificate.continuous[np.abs(np.abs(certificate.eigenvalues) - 1.0) > 3e-5]
    arm = s[(np.abs(s.imag) > 10.0) & (np.abs(s.imag) < 20.0)]
    return float(np.max(arm.real))


def test_the_arm_alone_cog_task_needs_eq_31s_rrc_at_table_vi_gains():
    """docs/enhanced.md: with the COG task on the arm alone at K_hp = 900, the projected RRC (eq 29) leaves the arm
    mode growing (+1.97 s⁻¹ measured); added as in eq 31 it damps it."""
    gains = designed(NOMINAL)
    projected = _growth_of_arm_mode(lambda _: EnhancedController(NOMINAL, gains, cog_joints="arm", method="nullspace"))
    added = _growth_of_arm_mode(lambda _: EnhancedController(NOMINAL, gains, cog_joints="arm", method="paper"))
    assert projected > 0.5 and added < -0.5


@pytest.fixture(scope="module")
def sensed():
    """The plant model with the wheel angle (the wheel encoder reads it), its sensors, and the baseline's cost."""
    plant_robot = sliding(NOMINAL)
    model = linearise_plant(plant_robot, wheel_angle=True)
    baseline = closed_loop_cost(lambda _: WholeBodyController(NOMINAL, rrc=False), plant_robot)
    wheel = int(np.flatnonzero(model.keep == NOMINAL.joints["wheel"].idx_q)[0])
    return edge_system(model, plant_robot), measurement_model(plant_robot, model), wheel, baseline, model


def test_sensor_model_reads_the_encoders_inclinometer_and_gyro(sensed):
    Cy = sensed[1]
    # each channel reads one state with unit gain, but the wheel encoder: the wheel angle relative to the body
    assert np.allclose(np.sort(np.abs(Cy), axis=1)[:, -1], 1.0, atol=1e-6)
    assert np.count_nonzero(np.abs(Cy[3]) > 0.5) == 2 and np.count_nonzero(np.abs(np.delete(Cy, 3, 0)) > 1e-6) == 5


@pytest.mark.parametrize("axis", [0, 1], ids=["x", "z"])
def test_output_feedback_bound_halves_both_axes_with_the_robots_sensors(sensed, edge, axis):
    """docs/enhanced.md: the LQG optimum with the encoders, inclinometer and gyro (currents within their limits at
    effort 1e-8) is far below half the baseline, and above the full-information bound (it knows less)."""
    system, Cy, wheel, baseline, _ = sensed
    weights = (1.0, 0.0) if axis == 0 else (0.0, 1.0)
    lqg = output_feedback_cost(system, Cy, noise_variances(), weights, 1e-8, LIMITS, wheel)
    full, _ = optimal_cost(edge[2], weights, 1e-8, LIMITS)
    assert full[axis] <= lqg.total[axis] <= 0.25 * baseline[axis]  # RMS at most half (measured 0.001 / 0.03)
    assert lqg.formula == pytest.approx(lqg.weighted, rel=1e-3)  # separation formula = Lyapunov solve
    _, currents = simulate_linear(system, lqg, Cy, noise_variances(), 1500)
    assert np.all(np.abs(currents).max(axis=0) < LIMITS)


def test_output_feedback_cost_matches_a_tick_by_tick_run_of_the_lqg_loop(sensed):
    """Second method: the estimator and gain run on the linear model; the edge's energy (no noise) and the
    noise's (uniform, as the encoders' quantisation error) against the Lyapunov solves."""
    system, Cy, wheel, _, _ = sensed
    variances = noise_variances()
    lqg = output_feedback_cost(system, Cy, variances, (0.0, 1.0), 1e-8, LIMITS, wheel)
    z, _ = simulate_linear(system, lqg, Cy, 0.0 * variances, 3000)
    assert (z**2).sum(axis=0) == pytest.approx(lqg.edge, rel=0.02)
    z, _ = simulate_linear(system, lqg, Cy, variances, 30000, seed=2, edge=False)
    assert (z[1000:] ** 2).mean(axis=0) / EDGE_RATE == pytest.approx(lqg.noise, rel=0.25)


def test_the_lqg_loop_on_the_enhanced_design_is_stable_at_rest_and_adds_its_state():
    """docs/enhanced.md: the LQG loop (gain on the closed loop, filter on the sliding plant alone) at its tuning is
    stable in the certificate (at rest: the passive joint's friction a damper the filter does not model)."""
    controller = EnhancedController(NOMINAL, lqg=True)
    assert controller.state_vector().size > EnhancedController(NOMINAL).state_vector().size
    certificate = closed_loop_eigenvalues(lambda _: EnhancedController(NOMINAL, lqg=True), NOMINAL)
    assert certificate.stable and certificate.equilibrium_residual < 1e-6
    s = certificate.continuous[np.abs(np.abs(certificate.eigenvalues) - 1.0) > 3e-5]
    assert np.max(s.real) < -0.1  # measured −0.35 ± 1.08j s⁻¹


def test_the_lqg_controller_reading_only_the_sensors_holds_the_standing_robot(sensed):
    """lqg.simulate_output_feedback on the nonlinear plant with the quantised encoders: standing, its currents stay
    within 1e-3 A of the equilibrium's (measured 8e-5 A over 1 s), so the estimator tracks the plant it reads."""
    system, Cy, wheel, _, model = sensed
    lqg = output_feedback_cost(system, Cy, noise_variances(), (1.0, 0.0), 1e-8, LIMITS, wheel)
    log = simulate_output_feedback(model, lqg, sliding(NOMINAL), Terrain([(-1.0, 2.0, 0.01)]), 0.0, 0.3)
    assert np.abs(log["currents"] - model.currents).max() < 1e-3


def test_the_deflection_model_counts_the_inertial_load_of_a_measured_base_acceleration():
    """A steady axle acceleration a (the wheel's absolute rate a ramp) and body acceleration α: once the
    pseudo-derivatives have settled, the load the enhanced controller adds to τint is M(q)·(a, α)'s arm rows, the
    joint-space inertia from Pinocchio's CRBA (rnea − nle in the controller: another algorithm)."""
    robot = NOMINAL
    controller = EnhancedController(robot)
    pose, a, alpha = np.array([0.03, 0.5, -1.2, 0.2]), 0.8, -1.5  # [rad], [m/s²], [rad/s²]
    angles = pose[1:].tolist()
    nle = controller._rigid_torque(pose[0], 0.0, angles, [0.0, 0.0, 0.0])  # the pose, at rest
    period, radius = controller.gains.period, robot.rolling_radius  # the axle rolls on the loaded tyre's radius
    for k in range(2000):  # 2 s: 100 time constants of the 50 rad/s pseudo-derivatives
        load = controller._inertial_load(a / radius * k * period, alpha * k * period, nle)
    mass = pin.crba(robot.model, robot.model.createData(), robot.configuration(pose))
    mass = np.triu(mass) + np.triu(mass, 1).T
    arm, base_x, body = robot.v_arm, robot.joints["base_x"].idx_v, robot.v_body_arm[0]
    expected = mass[arm, base_x] * a + mass[arm, body] * alpha
    assert np.abs(expected).min() > 1e-3  # a load worth checking on every joint [N·m]
    np.testing.assert_allclose(load, expected, rtol=1e-6, atol=1e-9)


def test_the_links_rate_estimate_counts_the_rate_of_the_inertial_load():
    """A constant jerk j of the axle (the wheel's angle a cubic in time, the accelerometer reading (j·t, g), the body
    and the motors held): once the pseudo-derivatives have settled, the links' rate estimate is the motors' (zero)
    less the load deflection's rate, M(q)[arm, x]·j / K, with M from Pinocchio's CRBA and K the joints' stiffness."""
    robot = NOMINAL
    controller = EnhancedController(robot)
    jerk, period, radius = 0.4, controller.gains.period, robot.rolling_radius  # [m/s³], [s], [m]
    motors = np.array(robot.params.nominal_arm_pose)
    for k in range(4000):  # 4 s: 40 time constants of the 10 rad/s load-rate pseudo-derivative
        t = k * period
        accelerometer = np.array([jerk * t, robot.params.gravity])
        controller.update(Measurement(t, motors, jerk * t**3 / 6.0 / radius, 0.0, 0.0, np.zeros(3), 0.0, accelerometer))
    link_rate = controller._v[robot.v_arm]
    mass = pin.crba(robot.model, robot.model.createData(), robot.configuration(np.array([0.0, *motors])))
    mass = np.triu(mass) + np.triu(mass, 1).T
    stiffness = np.array([a.stiffness for a in robot.params.arm])
    expected = -mass[robot.v_arm, robot.joints["base_x"].idx_v] * jerk / stiffness
    assert np.abs(expected).min() > 1e-4  # a rate worth checking on every joint [rad/s]
    np.testing.assert_allclose(link_rate, expected, rtol=1e-4)


def test_the_accelerometer_gives_the_vertical_load_and_the_motors_lead():
    """The body upright and held, the motors held, the axle's vertical acceleration growing as ½·c·t² (the
    accelerometer reading (0, g + ½·c·t²)): the vertical load is M(q)[arm, z]·z̈ with M from Pinocchio's CRBA, and
    once the pseudo-derivatives have settled the motors' added acceleration is its deflection's second derivative,
    M(q)[arm, z]·c / K."""
    robot = NOMINAL
    controller = EnhancedController(robot)
    curvature, g = 30.0, robot.params.gravity  # c [m/s⁴]
    motors = np.array(robot.params.nominal_arm_pose)
    mass = pin.crba(robot.model, robot.model.createData(), robot.configuration(np.array([0.0, *motors])))
    mass = np.triu(mass) + np.triu(mass, 1).T
    column = mass[robot.v_arm, robot.joints["base_z"].idx_v]
    stiffness = np.array([a.stiffness for a in robot.params.arm])
    plain = EnhancedController(robot, vertical_acceleration=False)
    for k in range(400):  # 0.4 s: 40 time constants of the 100 rad/s pseudo-derivatives
        t = k * controller.gains.period
        vertical = 0.5 * curvature * t**2
        reading = Measurement(t, motors, 0.0, 0.0, 0.0, np.zeros(3), 0.0, np.array([0.0, g + vertical]))
        nle = controller._rigid_torque(0.0, 0.0, motors.tolist(), [0.0, 0.0, 0.0])
        np.testing.assert_allclose(controller._vertical_load(reading, 0.0, 0.0, 0.0, nle), column * vertical, atol=1e-9)
        with_lead = controller.update(reading).arm_currents
        without = plain.update(reading).arm_currents
    lead = controller.last.qdd_ref[1:] - plain.last.qdd_ref[1:]  # the stack's references, without the lead
    added = (with_lead - without) * np.array([a.torque_constant for a in robot.params.arm])
    inertia = np.array([a.rotor_inertia for a in robot.params.arm])
    expected = column * curvature / stiffness  # joint 1 carries no vertical load at this pose (its column ≈ 0)
    assert np.abs(expected[1:]).min() > 0.05  # a lead worth checking on joints 2 and 3 [rad/s²]
    np.testing.assert_allclose(added / inertia - lead, expected, rtol=1e-6, atol=1e-9)


def test_the_vertical_acceleration_needs_an_accelerometer_reading():
    controller = EnhancedController(NOMINAL)
    m = Plant(NOMINAL).measure()
    for bad in (np.full(2, math.nan), np.array([0.0, math.inf]), None, np.zeros(3)):
        with pytest.raises(SensorFault, match="body_acceleration"):
            EnhancedController(NOMINAL).update(replace(m, body_acceleration=bad))
    no_reading = replace(m, body_acceleration=np.full(2, math.nan))  # a measurement without an accelerometer
    assert np.all(np.isfinite(EnhancedController(NOMINAL, vertical_acceleration=False).update(no_reading).arm_currents))
    assert np.all(np.isfinite(controller.update(m).arm_currents))
    for height in (-0.1, math.nan, "0.1", True):
        with pytest.raises(ValueError, match="accelerometer_height"):
            EnhancedController(NOMINAL, accelerometer_height=height)


@pytest.mark.parametrize("scale", [0.5, 2.0])
def test_certificate_stays_stable_with_the_rotor_inertias_off_by_a_factor_of_two(scale):
    """K_r3 = 60 (REACTION_GAIN_CAP) makes the RRC loop depend on the motors' reflected inertia: the plant's joint
    2-3 rotor inertias at half and at twice the model's leave the design stable (measured: stable from 0.25x to 4x;
    at K_r3 = 100 it was unstable at 0.4x)."""
    arm = list(NOMINAL.params.arm)
    for k in (1, 2):
        arm[k] = replace(arm[k], rotor_inertia=arm[k].rotor_inertia * scale)
    plant = load_robot(replace(NOMINAL.params, arm=tuple(arm)))
    certificate = closed_loop_eigenvalues(lambda _: EnhancedController(NOMINAL), plant)
    assert certificate.stable
