"""The whole-body controller in closed loop: balance, certificate, sensor faults, and the paper's studies.

The rough-floor runs (16 s simulated each) are shared between tests through module-scoped fixtures.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from wbc_twmm import load_robot
from wbc_twmm.balance import DriveProfile
from wbc_twmm.certificate import UnstableGainsWarning, closed_loop_eigenvalues
from wbc_twmm.controller import SensorFault, WholeBodyController
from wbc_twmm.gains import designed, table_vi, table_vii
from wbc_twmm.observers import interactive_torque
from wbc_twmm.params import RobotParams, heavier, longer
from wbc_twmm.plant import Measurement, Plant, SensorParams
from wbc_twmm.scenarios import metrics, rough_floor
from wbc_twmm.simulation import simulate
from wbc_twmm.terrain import flat_floor, random_rough_floor

NOMINAL = load_robot()


def _slowest_growth(certificate):
    keep = np.abs(np.abs(certificate.eigenvalues) - 1.0) > 3e-5
    return float(np.max(certificate.continuous[keep].real))


def test_standing_still_balances_with_the_true_cog_on_its_command():
    plant = Plant(load_robot(), terrain=flat_floor())
    log = simulate(plant, WholeBodyController(NOMINAL), 12.0)
    assert log.status == "completed"
    late = log["t"] > 2.0
    assert np.max(np.abs(log["theta_body"][late])) < 0.02
    np.testing.assert_allclose(log["cog"][late], log["cog_cmd"][late], atol=3e-3)
    assert abs(log["x_wheel"][-1]) < 0.02  # the start-up transient rolls it; the drive loop's integral returns it


def test_certificate_calls_designed_gains_stable_and_table_vii_unstable():
    designed_cert = closed_loop_eigenvalues(lambda r: WholeBodyController(NOMINAL), load_robot())
    assert designed_cert.stable and designed_cert.equilibrium_residual < 1e-8
    assert _slowest_growth(designed_cert) < -0.1
    paper = closed_loop_eigenvalues(lambda r: WholeBodyController(NOMINAL, table_vii()), load_robot())
    assert not paper.stable
    assert _slowest_growth(paper) > 0.03
    # Table VI's K_pd = 80 stabilises the body (no drive loop: the position stays neutral)
    vi = closed_loop_eigenvalues(lambda r: WholeBodyController(NOMINAL, table_vi()), load_robot())
    assert vi.stable


def test_certificate_agrees_with_simulation_about_an_unstable_set():
    # Table VII's gains: the certificate finds a real mode at +0.075 1/s (a 13 s time constant): the robot, started
    # with a 10 mrad tilt on a flat floor, balances for a while but runs away instead of standing still.
    with pytest.warns(UnstableGainsWarning):
        rough_floor(gains=table_vii(), duration=0.2)
    plant = Plant(load_robot(), terrain=flat_floor())
    plant.reset(q_body_arm=np.array([0.01, *NOMINAL.params.nominal_arm_pose]))
    log = simulate(plant, WholeBodyController(NOMINAL, table_vii()), 40.0)
    assert np.max(np.abs(log["x_wheel"])) > 1.0
    plant.reset(q_body_arm=np.array([0.01, *NOMINAL.params.nominal_arm_pose]))
    log = simulate(plant, WholeBodyController(NOMINAL), 40.0)
    assert np.max(np.abs(log["x_wheel"][-1000:])) < 0.02


def test_rrc_damps_the_arm_mode_in_the_linearised_loop():
    def arm_mode_damping(rrc):
        cert = closed_loop_eigenvalues(lambda r: WholeBodyController(NOMINAL, rrc=rrc), load_robot())
        s = cert.continuous[np.abs(np.abs(cert.eigenvalues) - 1.0) > 3e-5]
        near = s[(np.abs(s.imag) > 10.0) & (np.abs(s.imag) < 20.0)]  # modes around the arm's 15 rad/s
        return np.min(-near.real / np.abs(near)) if near.size else 1.0

    assert arm_mode_damping(False) < 0.05  # only the 2% structural damping
    assert arm_mode_damping(True) > 0.3


class _FaultyPlant(Plant):
    def measure(self) -> Measurement:
        m = super().measure()
        if self.t > 0.5:
            return replace(m, body_rate=math.nan)
        return m


def test_nan_sensor_value_stops_the_run_with_a_clear_status():
    with pytest.raises(SensorFault, match="body_rate"):
        WholeBodyController(NOMINAL).update(replace(Plant(NOMINAL).measure(), body_rate=math.nan))
    log = simulate(_FaultyPlant(load_robot()), WholeBodyController(NOMINAL), 2.0)
    assert log.status == "sensor_fault" and "body_rate" in log.metadata["status_detail"]
    assert np.all(np.isfinite(log["command"]))


def test_bad_controller_arguments():
    with pytest.raises(ValueError, match="method"):
        WholeBodyController(NOMINAL, method="magic")
    with pytest.raises(ValueError, match="kpd"):
        replace(designed(NOMINAL), kpd=math.nan)
    with pytest.raises(ValueError, match="weights"):
        replace(designed(NOMINAL), weights=(1.0, 0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="body_angle_crossover"):
        replace(designed(NOMINAL), body_angle_crossover=-1.0)
    with pytest.raises(ValueError, match="needs the estimator"):
        replace(designed(NOMINAL), inclinometer_apparent_vertical=True)
    with pytest.raises(ValueError, match="Nyquist"):
        WholeBodyController(NOMINAL, replace(designed(NOMINAL), body_angle_crossover=1e4))


# -- the rough-floor study, for each plant variant ------------------------------------------------------------
PLANTS = {"nominal": RobotParams, "heavier": heavier, "longer": longer}


@pytest.fixture(scope="module")
def runs():
    cache = {}

    def get(plant, rrc):
        if (plant, rrc) not in cache:
            cache[plant, rrc] = rough_floor(rrc=rrc, plant_params=PLANTS[plant]())
        return cache[plant, rrc]

    return get


def _xfail(plant, reason):
    return pytest.param(plant, marks=pytest.mark.xfail(strict=True, reason=reason))


@pytest.mark.parametrize("plant", PLANTS)
def test_rough_floor_stays_up_with_rrc(runs, plant):
    m = metrics(runs(plant, True))
    assert m["status"] == "completed"
    assert m["max_tilt"] < 0.3


@pytest.mark.parametrize("plant", PLANTS)
def test_rough_floor_ends_within_2_cm_with_rrc(runs, plant):
    """The longer robot's body leans by the nominal model's 0.321 rad per m/s² where it needs 0.229: the drive
    error fed into the commanded acceleration (Gains.kpa, kia) corrects it (wheel feedback alone: 2.1 cm past)."""
    assert abs(metrics(runs(plant, True))["distance"] - 3.8) < 0.02


def test_static_model_error_is_calibrated_at_start():
    """On the heavier plant the nominal τint is off by up to 0.37 N·m at rest; the RTOB reads about zero anyway."""
    plant = Plant(load_robot(heavier()))
    held = plant.truth().spring_torque  # what the motors hold at rest: the true static load
    q_body_arm = plant.truth().q_body_arm
    model_error = np.abs(held - interactive_torque(NOMINAL, q_body_arm, np.zeros(4)))
    assert model_error.max() > 0.3
    a = simulate(plant, WholeBodyController(NOMINAL), 0.5).arrays
    settled = a["t"] > 0.1
    estimate, truth = a["tau_reac_est"][settled], a["tau_reac_true"][settled]
    assert np.abs(estimate.mean(axis=0)).max() < 0.05  # no static offset left (it would be the model error)
    assert np.sqrt(((estimate - truth) ** 2).mean(axis=0)).max() < 0.05


def test_odometry_uses_the_loaded_rolling_radius():
    """After a 3.8 m drive on a flat floor the wheel odometry agrees with the true axle position.

    The plant's wheel rolls at R − M·g/k (its contact sags under the weight); odometry with R alone would be 0.6%
    long, 2.2 cm over the drive.
    """
    a = rough_floor(plates=flat_floor(), duration=10.0).arrays
    assert np.abs(a["x_wheel_measured"] - a["x_wheel"]).max() < 2e-3
    with_r = a["x_wheel_measured"][-1] * NOMINAL.params.wheel_radius / NOMINAL.rolling_radius  # odometry with R
    assert with_r - a["x_wheel"][-1] > 0.01


@pytest.mark.parametrize("plant", PLANTS)
def test_baseline_stays_up(runs, plant):
    m = metrics(runs(plant, False))
    assert m["status"] == "completed" and m["max_tilt"] < 0.3


def _arrival(m):
    return math.inf if math.isnan(m["arrival_time"]) else m["arrival_time"]


NOT_SLOWER = (
    "measured: with RRC the robot is within 2 cm for good {} s after the baseline ({}): RRC on joint 1 also feeds "
    "back the arm's inertial reaction to the plates' shaking of the body, which costs a little wheel tracking (on "
    "a flat floor RRC arrives earlier; docs/results.md)"
)


@pytest.mark.parametrize(
    "plant",
    [
        _xfail("nominal", NOT_SLOWER.format("0.03", "10.48 vs 10.44 s")),
        _xfail("heavier", NOT_SLOWER.format("0.05", "10.65 vs 10.61 s")),
        "longer",
    ],
)
def test_rrc_wheel_response_is_not_slower(runs, plant):
    assert _arrival(metrics(runs(plant, True))) <= _arrival(metrics(runs(plant, False)))


RTOB_LONGER = (
    "measured: 10.1% on the longer robot: the nominal τint (links 50% shorter than the plant's) errs most while "
    "the body leans during the drive (joint 1: RMS 0.34 N·m from 1 to 9 s, 0.08 N·m after; docs/controller.md)"
)


@pytest.mark.parametrize("plant", ["nominal", "heavier", _xfail("longer", RTOB_LONGER)])
def test_rtob_follows_the_true_reaction_torque_in_closed_loop(runs, plant):
    assert metrics(runs(plant, True))["rtob_error"] < 0.10


VIBRATION = (
    "measured: RRC lowers the 1 Hz high-passed COG {} error by {}%, not 50%: the baseline's arm mode is damped "
    "(ζ ≈ 0.02 in the certificate) and rings little, and most of what remains with RRC is the rigid response "
    "to the plate edges, which RRC does not act on (docs/results.md)"
)


@pytest.mark.parametrize(
    "plant", [_xfail("nominal", VIBRATION.format("z", 40)), _xfail("heavier", VIBRATION.format("z", 42)), "longer"]
)
def test_rrc_halves_vertical_vibration(runs, plant):
    with_rrc, without = metrics(runs(plant, True)), metrics(runs(plant, False))
    assert with_rrc["vibration_z"] <= 0.5 * without["vibration_z"]


@pytest.mark.parametrize(
    "plant", [_xfail("nominal", VIBRATION.format("x", 15)), _xfail("heavier", VIBRATION.format("x", 18)), "longer"]
)
def test_rrc_halves_horizontal_vibration(runs, plant):
    with_rrc, without = metrics(runs(plant, True)), metrics(runs(plant, False))
    assert with_rrc["vibration_x"] <= 0.5 * without["vibration_x"]


def test_sensor_noise_and_bias_leave_the_study_intact(runs):
    """Gyro noise 5 mrad/s, inclinometer noise 1 mrad and bias 5 mrad, gyro bias 2 mrad/s, current noise 10 mA
    (docs/results.md, "Sensor noise and bias"): the vibration and the arrival barely move."""
    sensors = SensorParams(
        body_rate_noise=0.005, body_angle_noise=0.001, body_angle_bias=0.005, body_rate_bias=0.002, current_noise=0.01
    )
    noisy, ideal = metrics(rough_floor(sensors=sensors)), metrics(runs("nominal", True))
    assert noisy["status"] == "completed"
    assert noisy["vibration_x"] < 1.05 * ideal["vibration_x"]
    assert noisy["vibration_z"] < 1.05 * ideal["vibration_z"]
    assert abs(noisy["distance"] - 3.8) < 0.02
    assert noisy["rtob_error"] < 0.05


ACCELEROMETER = SensorParams(inclinometer_height=NOMINAL.params.lengths[0])  # at the body's point mass


def test_an_accelerometer_inclinometer_needs_the_body_angle_estimator(runs):
    """An inclinometer that reads the apparent vertical makes the wheel's absolute angle (encoder + θ0) look
    behind whenever the wheel accelerates, and eq 47's loop (gain R·K_p/g ≈ 18) runs away; fused with the gyro
    (BodyAngleEstimator, the drive's acceleration added back) the rough-floor study runs as with an ideal sensor."""
    plant = Plant(load_robot(), terrain=flat_floor(), sensors=ACCELEROMETER)
    assert simulate(plant, WholeBodyController(NOMINAL), 1.0).status == "fell"
    gains = replace(designed(NOMINAL), body_angle_crossover=0.5, inclinometer_apparent_vertical=True)
    assert closed_loop_eigenvalues(lambda _: WholeBodyController(NOMINAL, gains), load_robot()).stable
    fused, ideal = metrics(rough_floor(gains=gains, sensors=ACCELEROMETER)), metrics(runs("nominal", True))
    assert fused["status"] == "completed"
    assert abs(fused["distance"] - 3.8) < 0.02
    assert fused["vibration_x"] < 1.1 * ideal["vibration_x"]
    assert fused["vibration_z"] < 1.1 * ideal["vibration_z"]


def test_the_body_angle_estimator_leaves_an_ideal_inclinometer_alone(runs):
    fused, ideal = (
        metrics(rough_floor(gains=replace(designed(NOMINAL), body_angle_crossover=0.5))),
        metrics(runs("nominal", True)),
    )
    assert fused["vibration_x"] == pytest.approx(ideal["vibration_x"], rel=0.01)
    assert fused["vibration_z"] == pytest.approx(ideal["vibration_z"], rel=0.01)
    assert fused["distance"] == pytest.approx(ideal["distance"], abs=1e-3)


def test_qp_matches_the_paper_method_when_no_bound_binds(runs):
    paper = metrics(runs("nominal", True))
    qp = metrics(rough_floor(method="qp"))
    assert qp["status"] == "completed"
    for key in ("cog_x_rms", "cog_z_rms", "vibration_x", "vibration_z", "wheel_rms", "distance", "max_tilt"):
        assert qp[key] == pytest.approx(paper[key], rel=0.05)


def test_qp_respects_a_binding_current_limit_and_still_balances():
    limit = 0.9  # A: below the ~1.3 A the arm draws on the rough floor
    base = RobotParams()
    limited = replace(base, arm=tuple(replace(a, current_limit=limit) for a in base.arm))
    unlimited_peak = np.max(np.abs(rough_floor(method="qp", duration=6.0)["command"][:, :3]))
    assert unlimited_peak > limit  # the limit does bind
    log = rough_floor(method="qp", plant_params=limited, nominal_params=limited, duration=6.0)
    assert log.status == "completed"
    assert np.max(np.abs(log["command"][:, :3])) <= limit + 1e-9
    assert np.max(np.abs(log["theta_body"])) < 0.3


def test_flat_floor_drive_ends_within_2_cm():
    """Without plates to jostle it the drive ends within 2 cm as well (it did not while the passive joint's
    friction acted against the axle frame: 5.9 cm short, docs/controller.md)."""
    assert abs(metrics(rough_floor(plates=flat_floor()))["distance"] - 3.8) < 0.02


def test_backward_drive_ends_within_2_cm():
    """Driving backwards the lean, the demand and the wheel feedback change sign together (2 m in 4 s: the
    drive loop with wheel feedback alone ended 3.2 cm past the goal)."""
    log = rough_floor(plates=flat_floor(), drive=DriveProfile(distance=-2.0, duration=4.0), duration=10.0)
    assert log.status == "completed"
    assert abs(log["x_wheel"][-1] + 2.0) < 0.02
    t, tilt = log["t"], log["theta_body"]
    assert np.min(tilt[t < 3.0]) < -0.1  # accelerating backwards, the body leans back (+θ0 tilts toward +x)
    assert np.max(tilt[t > 3.0]) > 0.1  # and forward to brake


def test_a_pushed_robot_recovers_and_returns_to_its_place():
    """A 1 rad/s push on the body, standing: the wheel catches it, and the position integrals bring the robot back."""
    plant = Plant(load_robot(), terrain=flat_floor())
    plant.reset(v_body_arm=np.array([1.0, 0.0, 0.0, 0.0]))
    log = simulate(plant, WholeBodyController(NOMINAL), 20.0)
    assert log.status == "completed"
    assert np.max(np.abs(log["x_wheel"])) > 0.05  # it had to roll to catch the body
    assert abs(log["x_wheel"][-1]) < 0.02 and abs(log["theta_body"][-1]) < 0.01


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rrc_lowers_the_vibration_on_other_floors(seed):
    """RRC's benefit is not a property of the default plate layout (ten random floors: x 9-17%, z 30-39%)."""
    floor = random_rough_floor(seed)
    with_rrc, without = metrics(rough_floor(True, floor)), metrics(rough_floor(False, floor))
    assert with_rrc["vibration_x"] < without["vibration_x"]
    assert with_rrc["vibration_z"] < 0.7 * without["vibration_z"]


def test_high_frequency_body_damping_lowers_the_vibration(runs):
    """Gains.kvd_hf (not in the paper): damping the body above 4 rad/s cuts the x vibration with RRC by over a
    third on the default floor, keeps z and the arrival within 2 cm, and the certificate calls it stable."""
    gains = replace(designed(NOMINAL), kvd_hf=35.0, kvd_hf_corner=4.0)
    for params in PLANTS.values():
        assert closed_loop_eigenvalues(lambda _: WholeBodyController(NOMINAL, gains), load_robot(params())).stable
    damped, default = metrics(rough_floor(gains=gains)), metrics(runs("nominal", True))
    assert damped["vibration_x"] < 2.0 / 3.0 * default["vibration_x"]
    assert damped["vibration_z"] <= default["vibration_z"]
    assert abs(damped["distance"] - 3.8) < 0.02
