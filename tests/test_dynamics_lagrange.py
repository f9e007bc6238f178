"""The Pinocchio model's rigid dynamics against an independent Lagrangian derivation (sympy).

Generalised coordinates (θw, θ0, θ1, θ2, θ3) with the rolling constraint x = R·θw on flat ground: point masses m0..m3
at the link tips, the wheel a rigid body of mass m_w and inertia I_w. L = T - U, eq (1)-(2) of the paper.
"""

import numpy as np
import pinocchio as pin
import pytest
import sympy as sp

from wbc_twmm import RobotParams, load_robot
from wbc_twmm.params import longer


def _lagrangian_model(p: RobotParams):
    tw, t0, t1, t2, t3 = sp.symbols("tw t0 t1 t2 t3")
    dq = sp.symbols("dtw dt0 dt1 dt2 dt3")
    coords = [tw, t0, t1, t2, t3]
    g = p.gravity
    R = p.wheel_radius
    x = R * tw
    positions = []
    px, pz, angle = x, R, 0
    for k in range(4):
        angle = angle + coords[k + 1]
        px = px + p.lengths[k] * sp.sin(angle)
        pz = pz + p.lengths[k] * sp.cos(angle)
        positions.append((px, pz))

    def ddt(expr):
        return sum(sp.diff(expr, c) * d for c, d in zip(coords, dq, strict=True))

    T = sp.Rational(1, 2) * p.wheel_mass * ddt(x) ** 2 + sp.Rational(1, 2) * p.wheel_rotational_inertia * dq[0] ** 2
    U = p.wheel_mass * g * R
    for m, (px, pz) in zip(p.masses, positions, strict=True):
        T += sp.Rational(1, 2) * m * (ddt(px) ** 2 + ddt(pz) ** 2)
        U += m * g * pz
    M = sp.hessian(T, dq)
    # Euler-Lagrange: M q̈ + (d/dt ∂T/∂q̇ - M q̈) - ∂T/∂q + ∂U/∂q = τ
    dTdq = sp.Matrix([sp.diff(T, c) for c in coords])
    dTdqd = sp.Matrix([sp.diff(T, d) for d in dq])
    coriolis = sp.Matrix([ddt(e) for e in dTdqd]) - dTdq
    gravity = sp.Matrix([sp.diff(U, c) for c in coords])
    args = (*coords, *dq)
    return (
        sp.lambdify(args, M, "numpy"),
        sp.lambdify(args, coriolis, "numpy"),
        sp.lambdify(args, gravity, "numpy"),
    )


@pytest.mark.parametrize("params", [RobotParams(), longer()])
def test_reduced_rigid_dynamics_match_lagrangian(params):
    robot = load_robot(params)
    model, data = robot.model, robot.data
    mass_fn, coriolis_fn, gravity_fn = _lagrangian_model(params)
    j = robot.joints
    # T maps (θ̇w, θ̇0..θ̇3) to Pinocchio's v under x = R·θw (base_z fixed); constant, so no Ṫ·q̇ term.
    T = np.zeros((model.nv, 5))
    T[j["base_x"].idx_v, 0] = params.wheel_radius
    T[j["wheel"].idx_v, 0] = 1.0
    for k, name in enumerate(("body", "arm1", "arm2", "arm3")):
        T[j[name].idx_v, k + 1] = 1.0
    rng = np.random.default_rng(7)
    for _ in range(10):
        s, ds = rng.uniform(-2, 2, 5), rng.uniform(-3, 3, 5)
        q = robot.configuration(s[1:], x=params.wheel_radius * s[0], wheel=s[0])
        v = T @ ds
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        gravity = pin.computeGeneralizedGravity(model, data, q)
        bias = pin.nonLinearEffects(model, data, q, v) - gravity
        args = (*s, *ds)
        np.testing.assert_allclose(T.T @ M @ T, np.array(mass_fn(*args), dtype=float), atol=1e-9)
        np.testing.assert_allclose(T.T @ gravity, np.array(gravity_fn(*args), dtype=float).ravel(), atol=1e-9)
        np.testing.assert_allclose(T.T @ bias, np.array(coriolis_fn(*args), dtype=float).ravel(), atol=1e-9)
