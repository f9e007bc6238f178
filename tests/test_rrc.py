"""Resonance ratio control (eq 11-20) against an independent state-space model of the two-mass loop (Figs 4-6)."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.signal import ss2tf

from wbc_twmm import load_robot, rrc

CASES = [(0.01, 5.0), (0.0162, 10.0), (0.106, 66.0), (0.254, 160.0), (0.35, 80.0), (2.0, 3000.0)]


def two_mass_loop(ma, kf, kr, kpn, kvn):
    """State x = (θm, θ̇m, θa, θ̇a), input θcmd (or θ̈ref when kpn = kvn = 0), written from Figs 4-6.

    Motor (ideal acceleration control): θ̈m = θ̈ref − Kr·τreac, τreac = Kf·(θm − θa), with the PD
    θ̈ref = Kpn·(θcmd − θm) − Kvn·θ̇m + u_acc. Arm: Ma·θ̈a = Kf·(θm − θa).
    Returns A, B_cmd (θcmd input), B_acc (θ̈ref input).
    """
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-kpn - kr * kf, -kvn, kr * kf, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [kf / ma, 0.0, -kf / ma, 0.0],
        ]
    )
    return A, np.array([0.0, kpn, 0.0, 0.0]), np.array([0.0, 1.0, 0.0, 0.0])


def response(A, B, C, w):
    return np.array([C @ np.linalg.solve(1j * wk * np.eye(4) - A, B) for wk in w])


def open_loop_resonances(ma, kf, kr):
    """(ωm, ωa) of the two-mass loop without PD, from its state space alone (not from wbc_twmm.rrc).

    ωm: the largest |pole| (the motor-side oscillation, eigenvalues of A); ωa: the antiresonance, the zeros ±jωa of
    θm/θ̈ref (the numerator of scipy.signal.ss2tf's transfer function).
    """
    A, _, B_acc = two_mass_loop(ma, kf, kr, 0.0, 0.0)
    num, _ = ss2tf(A, B_acc[:, None], np.array([[1.0, 0.0, 0.0, 0.0]]), np.zeros((1, 1)))
    leading = np.argmax(np.abs(num[0]) > 1e-9 * np.abs(num[0]).max())  # ss2tf leaves round-off in front
    zeros = np.roots(num[0][leading:])
    assert zeros.size == 2 and np.max(np.abs(zeros.real)) < 1e-6 * np.max(np.abs(zeros))  # a pair ±jωa
    return float(np.max(np.abs(np.linalg.eigvals(A)))), float(np.mean(np.abs(zeros)))


@pytest.mark.parametrize("ma,kf", CASES)
def test_design_gains_put_all_poles_at_minus_omega_a(ma, kf):
    gains = rrc.design_gains(ma, kf)
    wa = np.sqrt(kf / ma)
    lam = rrc.characteristic_polynomial(ma, kf, gains.kr, gains.kpn, gains.kvn)
    roots = np.roots(lam)
    # A fourfold root is ill-conditioned (perturbations grow as ε^(1/4)); the relative error of 1e-3 still holds.
    assert np.max(np.abs(roots + wa)) / wa < 1e-3
    # Independent check: the state-space loop with these gains has all eigenvalues at −ωa too.
    A, _, _ = two_mass_loop(ma, kf, float(gains.kr), float(gains.kpn), float(gains.kvn))
    assert np.max(np.abs(np.linalg.eigvals(A) + wa)) / wa < 1e-3
    assert np.isclose(gains.resonance_ratio, np.sqrt(5.0))
    # Eq 16-17 against the state space: with the designed Kr the open-loop pole is at √5 times the antiresonance.
    omega_m, omega_a = open_loop_resonances(ma, kf, float(gains.kr))
    assert np.isclose(omega_a, wa, rtol=1e-9)
    assert np.isclose(gains.omega_m, omega_m, rtol=1e-9)
    assert np.isclose(omega_m / omega_a, np.sqrt(5.0), rtol=1e-9)


def test_design_gains_is_vectorised_per_joint():
    ma = np.array([0.254, 0.106, 0.0162])
    kf = np.array([160.0, 66.0, 10.0])
    gains = rrc.design_gains(ma, kf)
    for k in range(3):
        one = rrc.design_gains(ma[k], kf[k])
        assert np.isclose(gains.kr[k], one.kr) and np.isclose(gains.kvn[k], one.kvn)
    assert gains.kr.shape == (3,)


@pytest.mark.parametrize("seed", range(5))
def test_lambda_roots_equal_state_space_eigenvalues(seed):
    rng = np.random.default_rng(seed)
    ma, kf = 10 ** rng.uniform(-2, 0), 10 ** rng.uniform(0, 3)
    kr, kpn, kvn = rng.uniform(0, 20 / ma), rng.uniform(1, 1000), rng.uniform(1, 100)
    A, _, _ = two_mass_loop(ma, kf, kr, kpn, kvn)
    expected = np.sort_complex(np.linalg.eigvals(A))
    got = np.sort_complex(np.roots(rrc.characteristic_polynomial(ma, kf, kr, kpn, kvn)))
    assert np.allclose(got, expected, rtol=1e-7, atol=1e-7 * np.max(np.abs(expected)))


@pytest.mark.parametrize("seed", range(3))
def test_transfer_functions_match_state_space(seed):
    rng = np.random.default_rng(10 + seed)
    ma, kf = 10 ** rng.uniform(-2, 0), 10 ** rng.uniform(0, 3)
    kr, kpn, kvn = rng.uniform(0, 20 / ma), rng.uniform(1, 1000), rng.uniform(1, 100)
    wa = np.sqrt(kf / ma)
    w = wa * np.logspace(-1.5, 1.5, 37) * 1.0137  # avoid hitting ±jωa exactly
    c_motor, c_arm = np.array([1.0, 0, 0, 0]), np.array([0, 0, 1.0, 0])

    A_open, _, B_acc = two_mass_loop(ma, kf, kr, 0.0, 0.0)
    num, den = rrc.motor_transfer_function(ma, kf, kr)  # eq 11-12
    assert np.allclose(np.polyval(num, 1j * w) / np.polyval(den, 1j * w), response(A_open, B_acc, c_motor, w))
    num, den = rrc.arm_transfer_function(ma, kf)  # eq 13-14: θa/θm = (θa/θ̈ref)/(θm/θ̈ref)
    ratio = response(A_open, B_acc, c_arm, w) / response(A_open, B_acc, c_motor, w)
    assert np.allclose(np.polyval(num, 1j * w) / np.polyval(den, 1j * w), ratio)

    A, B_cmd, _ = two_mass_loop(ma, kf, kr, kpn, kvn)
    num, den = rrc.closed_loop_motor_transfer_function(ma, kf, kr, kpn, kvn)  # eq 18
    assert np.allclose(np.polyval(num, 1j * w) / np.polyval(den, 1j * w), response(A, B_cmd, c_motor, w))
    num, den = rrc.closed_loop_arm_transfer_function(ma, kf, kr, kpn, kvn)  # eq 19
    assert np.allclose(np.polyval(num, 1j * w) / np.polyval(den, 1j * w), response(A, B_cmd, c_arm, w))


@pytest.mark.parametrize("ma,kf,kr", [(0.2, 50.0, 7.0), (0.0162, 10.0, 100.0), (0.254, 160.0, 0.5)])
def test_resonances_from_open_loop_poles_and_zeros(ma, kf, kr):
    # ωm from the poles of the state space, ωa from the zeros of θm/θ̈ref (the arm alone, motor held), and their
    # ratio: each against wbc_twmm.rrc's formula (eq 15-17).
    omega_m, omega_a = open_loop_resonances(ma, kf, kr)
    assert np.isclose(rrc.motor_resonance(ma, kf, kr), omega_m, rtol=1e-9)
    assert np.isclose(rrc.arm_resonance(ma, kf), omega_a, rtol=1e-9)
    assert np.isclose(rrc.resonance_ratio(ma, kr), omega_m / omega_a, rtol=1e-9)


def test_without_reaction_feedback_the_arm_mode_is_undamped():
    # Λ(Kr = 0) = (s² + ωa²)(s² + Kvn·s + Kpn): motor-side PD alone cannot damp the arm (why RRC is needed).
    ma, kf = 0.1, 40.0
    wa = np.sqrt(kf / ma)
    roots = np.roots(rrc.characteristic_polynomial(ma, kf, 0.0, wa**2, 4 * wa))
    assert np.min(np.abs(roots.real)) < 1e-6 * wa


def test_effective_arm_inertia_equals_point_mass_sum():
    robot = load_robot()
    p = robot.params
    pose = np.array([0.4, -0.9, 0.6])
    ma = rrc.effective_arm_inertia(robot, pose, body_angle=0.1)
    # Independent: Σ m_j·|r_j|² of the tip masses beyond joint k, positions from planar kinematics.
    angles = np.cumsum(pose)
    tips = np.cumsum(
        [[p.lengths[j + 1] * np.sin(angles[j]), p.lengths[j + 1] * np.cos(angles[j])] for j in range(3)], 0
    )
    joints = np.vstack([[0.0, 0.0], tips[:2]])
    expected = [sum(p.masses[j + 1] * np.sum((tips[j] - joints[k]) ** 2) for j in range(k, 3)) for k in range(3)]
    assert np.allclose(ma, expected, rtol=1e-12)
    # "Others held": the torque for a unit acceleration of joint k alone (RNEA, gravity removed).
    q = robot.configuration(np.array([0.1, *pose]))
    zero = np.zeros(robot.model.nv)
    for k, iv in enumerate(robot.v_arm):
        acc = zero.copy()
        acc[iv] = 1.0
        tau = pin.rnea(robot.model, robot.data, q, zero, acc) - pin.rnea(robot.model, robot.data, q, zero, zero)
        assert np.isclose(tau[iv], ma[k])


@pytest.mark.parametrize(
    "call,name",
    [
        (lambda: rrc.design_gains(0.0, 10.0), "arm_inertia"),
        (lambda: rrc.design_gains(-1.0, 10.0), "arm_inertia"),
        (lambda: rrc.design_gains(0.1, 0.0), "stiffness"),
        (lambda: rrc.design_gains([0.1, np.nan], 10.0), "arm_inertia"),
        (lambda: rrc.characteristic_polynomial(0.1, -5.0, 1.0, 1.0, 1.0), "stiffness"),
        (lambda: rrc.characteristic_polynomial(0.1, 5.0, -1.0, 1.0, 1.0), "kr"),
        (lambda: rrc.motor_transfer_function(0.0, 5.0, 1.0), "arm_inertia"),
        (lambda: rrc.arm_transfer_function(0.1, 0.0), "stiffness"),
        (lambda: rrc.effective_arm_inertia(load_robot(), [0.1, 0.2]), "pose"),
    ],
)
def test_bad_input_raises_value_error_naming_it(call, name):
    with pytest.raises(ValueError, match=name):
        call()
