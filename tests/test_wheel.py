"""Passive-joint loop (eq 38-42): analytic linearisation vs finite differences of the nonlinear constrained model."""

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm import load_robot, wheel

ROBOT = load_robot()
POSES = [None, np.array([0.3, -0.8, 0.9]), np.array([-0.2, 0.4, -1.0])]


def body_acceleration(robot, theta0, dtheta0, wheel_acc, pose, reaction=True):
    """θ̈0 of the nonlinear rigid robot by a KKT solve, written independently of wbc_twmm.wheel.

    Unknowns: v̇ (nv), the ground force (Fx, Fz) at the contact point, the wheel motor torque τ and the arm
    torques. Equations: M·v̇ + h = B·τ + Jcᵀ·F + E·τarm with B = +1 on the wheel, −1 on the body (0 without the
    reaction, the paper's eq 8 assumption); rolling
    ẍ − R·θ̈w = 0 and z̈ = 0 (Jc·v̇ = 0, no drift on a flat floor); v̇_arm = 0; v̇_wheel = wheel_acc.
    """
    model, data = robot.model, robot.data
    nv = model.nv
    j = robot.joints
    ix, iz, iw, ib = j["base_x"].idx_v, j["base_z"].idx_v, j["wheel"].idx_v, j["body"].idx_v
    q = robot.configuration(np.array([theta0, *pose]))
    v = np.zeros(nv)
    v[ib] = dtheta0
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(model, data, q, v, np.zeros(nv))
    Jc = np.zeros((2, nv))
    Jc[0, ix], Jc[0, iw] = 1.0, -robot.params.wheel_radius  # contact-point velocity: ẋ − R·θ̇w
    Jc[1, iz] = 1.0
    B = np.zeros(nv)
    B[iw], B[ib] = 1.0, (-1.0 if reaction else 0.0)
    E = np.zeros((nv, 3))
    for k, idx in enumerate(robot.v_arm):
        E[idx, k] = 1.0
    n = nv + 2 + 1 + 3
    K = np.zeros((n, n))
    rhs = np.zeros(n)
    K[:nv, :nv] = M
    K[:nv, nv : nv + 2] = -Jc.T
    K[:nv, nv + 2] = -B
    K[:nv, nv + 3 :] = -E
    rhs[:nv] = -h
    rows = [Jc[0], Jc[1], *np.eye(nv)[robot.v_arm], np.eye(nv)[iw]]
    K[nv:, :nv] = np.array(rows)
    rhs[nv:] = [0.0, 0.0, 0.0, 0.0, 0.0, wheel_acc]
    return np.linalg.solve(K, rhs)[ib]


def equilibrium(robot, pose):
    lo, hi = -0.5, 0.5  # bisection on θ̈0(θ0) at rest with no wheel acceleration
    f_lo = body_acceleration(robot, lo, 0.0, 0.0, pose)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        f_mid = body_acceleration(robot, mid, 0.0, 0.0, pose)
        if np.sign(f_mid) == np.sign(f_lo):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def fd_closed_loop_eigenvalues(robot, kpd, kvd, pose, eps=1e-6):
    pose = np.asarray(robot.params.nominal_arm_pose if pose is None else pose)
    theta_star = equilibrium(robot, pose)

    def f(x):
        u = kpd * (x[0] - theta_star) + kvd * x[1]  # eq 40 with θ0cmd = θ0*, θ̇0cmd = 0, arm held
        return np.array([x[1], body_acceleration(robot, x[0], x[1], u, pose)])

    x0 = np.array([theta_star, 0.0])
    A = np.column_stack([(f(x0 + eps * e) - f(x0 - eps * e)) / (2 * eps) for e in np.eye(2)])
    return np.sort_complex(np.linalg.eigvals(A)), theta_star


@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("gains", [(80.0, 22.6), (10.5, 27.2), (40.0, 8.0)])
def test_closed_loop_eigenvalues_match_finite_differences(gains, pose):
    expected, theta_star = fd_closed_loop_eigenvalues(ROBOT, *gains, pose)
    got = np.sort_complex(wheel.closed_loop_eigenvalues(ROBOT, *gains, pose=pose))
    assert np.allclose(got, expected, rtol=1e-5, atol=1e-5)
    assert wheel.linearise_passive_joint(ROBOT, pose).body_angle == pytest.approx(theta_star, abs=1e-9)


def test_gravity_sign_is_that_of_an_inverted_pendulum_not_eq_38():
    lin = wheel.linearise_passive_joint(ROBOT)
    eps = 1e-6
    theta_star = equilibrium(ROBOT, np.asarray(ROBOT.params.nominal_arm_pose))
    a_fd = (
        body_acceleration(ROBOT, theta_star + eps, 0.0, 0.0, ROBOT.params.nominal_arm_pose)
        - body_acceleration(ROBOT, theta_star - eps, 0.0, 0.0, ROBOT.params.nominal_arm_pose)
    ) / (2 * eps)
    assert lin.a == pytest.approx(a_fd, rel=1e-6)
    assert lin.a > 0.0  # eq 38 prints −g/l0 < 0 (a hanging pendulum)
    assert lin.b < 0.0  # accelerating forward tips the body back, as eq 38's −R/l0
    assert lin.open_loop_poles.real.max() == pytest.approx(np.sqrt(lin.a))


def test_table_vi_gains_stabilise_table_vii_gains_do_not():
    fd_vi, _ = fd_closed_loop_eigenvalues(ROBOT, 80.0, 22.6, None)
    fd_vii, _ = fd_closed_loop_eigenvalues(ROBOT, 10.5, 27.2, None)
    assert np.all(fd_vi.real < 0.0)
    assert np.any(fd_vii.real > 0.0)
    # Eq 41 as printed (hanging-pendulum sign) calls both stable.
    for kpd, kvd in [(80.0, 22.6), (10.5, 27.2)]:
        _, den = wheel.paper_transfer_function(kpd, kvd, 0.2, 0.125)
        assert np.all(np.roots(den).real < 0.0)


def test_linearisation_without_reaction_torque_matches_its_own_finite_differences():
    # The paper's eq 8 (no torque at the body joint) is a different loop; both agree with their KKT models.
    pose = np.asarray(ROBOT.params.nominal_arm_pose)
    theta_star = equilibrium(ROBOT, pose)
    eps = 1e-6
    for reaction in (True, False):
        lin = wheel.linearise_passive_joint(ROBOT, reaction_torque=reaction)
        a_fd = (
            body_acceleration(ROBOT, theta_star + eps, 0.0, 0.0, pose, reaction)
            - body_acceleration(ROBOT, theta_star - eps, 0.0, 0.0, pose, reaction)
        ) / (2 * eps)
        b_fd = body_acceleration(ROBOT, theta_star, 0.0, 1.0, pose, reaction) - body_acceleration(
            ROBOT, theta_star, 0.0, 0.0, pose, reaction
        )
        assert lin.a == pytest.approx(a_fd, rel=1e-6)
        assert lin.b == pytest.approx(b_fd, rel=1e-9)
    assert wheel.linearise_passive_joint(ROBOT).b != pytest.approx(
        wheel.linearise_passive_joint(ROBOT, reaction_torque=False).b, rel=0.1
    )


@pytest.mark.parametrize("poles", [(-3.0 + 2.0j, -3.0 - 2.0j), (-4.0, -9.0), (-6.0, -6.0)])
def test_design_wheel_gains_places_the_poles(poles):
    kpd, kvd = wheel.design_wheel_gains(ROBOT, poles)
    expected, _ = fd_closed_loop_eigenvalues(ROBOT, kpd, kvd, None)
    assert np.allclose(np.sort_complex(np.array(poles, dtype=complex)), expected, atol=1e-5)


def test_eq_41_42_as_printed_against_eq_38_40_state_space():
    # Eq 38 (paper's sign) + eq 39 + eq 40 with θd fixed: θ̈0 = −(1/l0)(R·θ̈w + g·θ0),
    # θ̈w = Kpd(θ0 − θ0cmd) + Kvd(θ̇0 − θ̇0cmd). State (θ0, θ̇0); inputs θ0cmd and θ̇0cmd = s·θ0cmd.
    R, l0, g, kpd, kvd = 0.2, 0.125, 9.81, 80.0, 22.6
    A = np.array([[0.0, 1.0], [-(R * kpd + g) / l0, -R * kvd / l0]])
    b_pos, b_vel = np.array([0.0, R * kpd / l0]), np.array([0.0, R * kvd / l0])
    num, den = wheel.paper_transfer_function(kpd, kvd, R, l0, g)
    for w in (0.0, 0.7, 5.0, 40.0):
        s = 1j * w
        expected = np.linalg.solve(s * np.eye(2) - A, b_pos + s * b_vel)[0]
        assert np.polyval(num, s) / np.polyval(den, s) == pytest.approx(expected)
    wn, zeta = wheel.natural_frequency_and_damping(kpd, kvd, R, l0, g)
    assert wn**2 == pytest.approx(np.linalg.det(A))
    assert 2 * zeta * wn == pytest.approx(-np.trace(A))


@pytest.mark.parametrize(
    "call,name",
    [
        (lambda: wheel.design_wheel_gains(ROBOT, (1.0, -2.0)), "negative real parts"),
        (lambda: wheel.design_wheel_gains(ROBOT, (-1.0 + 1j, -2.0 - 1j)), "conjugate"),
        (lambda: wheel.design_wheel_gains(ROBOT, (-1.0,)), "two"),
        (lambda: wheel.paper_transfer_function(1.0, 1.0, 0.0, 0.1), "wheel_radius"),
        (lambda: wheel.paper_transfer_function(1.0, 1.0, 0.2, -0.1), "body_length"),
        (lambda: wheel.natural_frequency_and_damping(-100.0, 1.0, 0.2, 0.125), "natural frequency"),
        (lambda: wheel.closed_loop_eigenvalues(ROBOT, 1.0, 1.0, pose=[0.1]), "pose"),
        (lambda: wheel.closed_loop_eigenvalues(ROBOT, float("nan"), 1.0), "kpd"),
    ],
)
def test_bad_input_raises_value_error_naming_it(call, name):
    with pytest.raises(ValueError, match=name):
        call()
