"""Compiled arithmetic of the plant: terrain contact search, contact and joint forces, semi-implicit Euler update.

Plain arithmetic on small flat arrays, compiled with numba (``cache=True``: a new process loads the machine code
from ``__pycache__`` instead of compiling it). Pinocchio's ``aba`` stays the source of the dynamics; a physics
step of :class:`~wbc_twmm.plant.Plant` is ``physics`` (this module: the forces) -> ``pin.aba`` -> ``physics`` (the
semi-implicit Euler update).
The physics is documented in :mod:`wbc_twmm.plant` and :mod:`wbc_twmm.terrain`; this module is its only
implementation.

The helpers that only other kernels call are inlined into them (``inline="always"``: numba types their code in
the caller, no compilation of their own: ≈ 0.8 s less on first use, the same machine code speed).

Every array the step needs lives in one float64 buffer, so that a kernel call passes one array (numba's call
overhead grows with the number of arguments); the plant's ``q``, ``v`` and motor states are views of it. Layout,
with n = nv + 3 and k plates (``layout`` gives the offsets):

- header: nv, k;
- state S = [q (nv), θm (3), v (nv), θ̇m (3)]: configuration, arm motor angles, their rates;
- params: see the ``P_*`` offsets below; the latched currents sit at its end (written by ``Plant.apply``);
- index = [ix, iz, iw, ib, a1, a2, a3]: velocity indices of base_x, base_z, wheel, body, arm1..3 (as floats);
- work = [τ (nv) | θ̈m (3) | q̈ (nv) | F_x, F_z, slip, depth | features (k + 1, 6)]: the link-side generalised
  forces handed to ``aba``, the motor accelerations, the last link accelerations, the contact summary and a
  scratch table of contact features, rows (x, z, n_x, n_z, depth, normal force);
- plates (3·k): x_start, x_end, thickness of each plate [m], sorted by x_start, non-overlapping.

``wheel_force`` is the 6-vector of the wheel joint's external force (Pinocchio's ``Force.vector``, local frame),
written in place.

The sensors' noise-free reading (``measure``) takes the sensor model as a small array (the ``S_*`` offsets) and
writes the reading in the ``M_*`` layout; the model itself is documented in :class:`wbc_twmm.plant.SensorParams`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import boolean, float64, int64, njit, typeof, types

P_RADIUS = 0
P_STIFFNESS = 1  # contact normal stiffness k [N/m]
P_DAMPING = 2  # contact normal damping c [N·s/m]
P_FRICTION = 3  # μ
P_SLIP_SCALE = 4  # v_s [m/s]
P_RIM_MASS = 5  # lower bound of the contact point's tangential effective mass [kg]
P_BEARING_COULOMB = 6  # F_c [N·m]
P_BEARING_SCALE = 7  # v_0 [rad/s]
P_BEARING_VISCOUS = 8  # D_w + D_0 [N·m·s/rad]
P_BEARING_INERTIA = 9  # lower bound of the relative wheel-body effective inertia [kg·m²]
P_WHEEL_KT = 10  # wheel motor torque constant [N·m/A]
P_ARM_STIFFNESS = 11  # K_k, 3 entries [N·m/rad]
P_ARM_DAMPING = 14  # c_k, 3 entries [N·m·s/rad]
P_ROTOR_INERTIA = 17  # J_m,k, 3 entries [kg·m²]
P_MOTOR_VISCOUS = 20  # D_k, 3 entries [N·m·s/rad]
P_ARM_KT = 23  # K_t,k, 3 entries [N·m/A]
P_CURRENTS = 26  # latched (saturated) currents: arm 1-3, then wheel [A]
P_SIZE = 30

W_CONTACT = 4  # entries of the contact summary in work
FEATURE = 6  # entries per contact feature row: x, z, n_x, n_z, depth, normal force
HEADER = 2  # nv, k
INDEX = 7  # the joint velocity indices

S_MOTOR_RESOLUTION = 0  # arm encoder step [rad] (0: unquantised)
S_WHEEL_RESOLUTION = 1  # wheel encoder step [rad] (0: unquantised)
S_ANGLE_BIAS = 2  # inclinometer offset [rad]
S_RATE_BIAS = 3  # gyro offset [rad/s]
S_HEIGHT = 4  # the inclinometer's height above the axle [m]; NaN: an ideal angle sensor
S_GRAVITY = 5  # g [m/s²]
S_Q_BODY = 6  # configuration indices of the body and the wheel (as floats)
S_Q_WHEEL = 7
S_ACCELEROMETER_HEIGHT = 8  # the accelerometer's height above the axle on the body [m]
S_SIZE = 9

M_MOTORS = 0  # the reading: arm motor encoders (3) [rad]
M_CURRENTS = 3  # arm motor currents (3) [A]
M_WHEEL = 6  # wheel encoder, relative to the body [rad]
M_BODY = 7  # inclinometer [rad]
M_RATE = 8  # gyro [rad/s]
M_WHEEL_CURRENT = 9  # wheel motor current [A]
M_ACCELERATION = 10  # accelerometer: specific force along the body's x and z axes (2) [m/s²]
M_SIZE = 12


def entry_point(kernel: Callable, *examples: object) -> Callable:
    """The compiled ``kernel`` for the types of ``examples``, called without numba's per-call type dispatch.

    A dispatcher works out the argument types on every call (≈ 0.1-0.2 µs per array); the entry point of the
    compiled overload (``Dispatcher.compile``, loaded from the disk cache when there) takes arguments of exactly
    these types and skips that. Callers pass the arrays they built the entry point with.
    """
    return kernel.compile(tuple(typeof(example) for example in examples))


@njit(cache=True)
def layout(nv: int, plates: int) -> tuple[int, int, int, int, int, int]:
    """Offsets of state, params, index, work and plates in the buffer, and the buffer's length."""
    state = HEADER
    params = state + 2 * (nv + 3)
    index = params + P_SIZE
    work = index + INDEX
    plate = work + 2 * nv + 3 + W_CONTACT + FEATURE * (plates + 1)
    return state, params, index, work, plate, plate + 3 * plates


@njit(cache=True, inline="always")
def _views(buffer: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The buffer's state, params, index, work and plates (flat triples)."""
    nv, plates = int(buffer[0]), int(buffer[1])
    state, params, index, work, plate, end = layout(nv, plates)
    return (
        buffer[state:params],
        buffer[params:index],
        buffer[index:work],
        buffer[work:plate],
        buffer[plate:end],
    )


# The terrain search is compiled once, eagerly, for read-only plates (Terrain.plate_array) and accepts the plant's
# writable buffer as well: one specialisation for both callers.
_PLATES = types.Array(float64, 1, "C", readonly=True)


@njit(int64(_PLATES, float64, boolean), cache=True)
def _first_start_above(plates: np.ndarray, x: float, strict: bool) -> int:
    """Binary search: the first plate whose start is >= x (``strict``: > x), as ``bisect_left``/``_right``."""
    low, high = 0, plates.shape[0] // 3
    while low < high:
        mid = (low + high) // 2
        start = plates[3 * mid]
        if start < x or (strict and start == x):
            low = mid + 1
        else:
            high = mid
    return low


@njit(cache=True, inline="always")
def _put(out: np.ndarray, at: int, x: float, z: float, nx: float, nz: float, depth: float) -> None:
    out[at], out[at + 1], out[at + 2], out[at + 3], out[at + 4] = x, z, nx, nz, depth


@njit(int64(_PLATES, float64, float64, float64, float64[::1], int64), cache=True)
def terrain_features(plates: np.ndarray, cx: float, cz: float, radius: float, out: np.ndarray, stride: int) -> int:
    """Every terrain feature a circle penetrates, written as rows (x, z, n_x, n_z, depth) of ``out``; their count.

    The surface and the Voronoi rule are :meth:`wbc_twmm.terrain.Terrain.contacts`'s: the floor z = 0 and, per
    plate, left face, top and right face; a plate's top corners are convex features of their own; a feature
    counts only where the centre lies in its region, so a corner and its segment never both push. ``plates`` is
    the flat (x_start, x_end, thickness) triples; ``out`` is flat, rows of ``stride`` >= 5 entries, room for
    ``plates + 1`` rows.
    """
    count = 0
    first = max(_first_start_above(plates, cx - radius, False) - 1, 0)
    last = _first_start_above(plates, cx + radius, True)
    on_plate = False
    for i in range(first, last):
        a, b, h = plates[3 * i], plates[3 * i + 1], plates[3 * i + 2]
        at = count * stride
        if a < cx < b:  # above the plate top
            on_plate = True
            if h < cz < h + radius:
                _put(out, at, cx, h, 0.0, 1.0, radius - (cz - h))
                count += 1
        elif cx <= a and cx > a - radius:  # left of the plate: its left face or top-left corner
            if cz >= h:
                dist = math.hypot(a - cx, cz - h)
                if 0.0 < dist < radius:
                    _put(out, at, a, h, (cx - a) / dist, (cz - h) / dist, radius - dist)
                    count += 1
            elif cz > 0.0:
                _put(out, at, a, cz, -1.0, 0.0, radius - (a - cx))
                count += 1
        elif cx >= b and cx < b + radius:  # right of the plate: its right face or top-right corner
            if cz >= h:
                dist = math.hypot(cx - b, cz - h)
                if 0.0 < dist < radius:
                    _put(out, at, b, h, (cx - b) / dist, (cz - h) / dist, radius - dist)
                    count += 1
            elif cz > 0.0:
                _put(out, at, b, cz, 1.0, 0.0, radius - (cx - b))
                count += 1
    if not on_plate and 0.0 < cz < radius:
        _put(out, count * stride, cx, 0.0, 0.0, 1.0, radius - cz)
        count += 1
    return count


@njit(cache=True, inline="always")
def _bounded_friction(scale: float, rate: float, rate_scale: float, bound: float) -> float:
    """Regularised Coulomb friction −scale·tanh(rate/rate_scale), its magnitude capped at bound·|rate|.

    ``bound`` [force per unit rate] is the largest secant slope that one explicit step can take without the
    friction alone carrying the rate past zero (:mod:`wbc_twmm.plant` derives it).
    """
    force = -scale * math.tanh(rate / rate_scale)
    cap = bound * abs(rate)
    if abs(force) > cap:
        force = -math.copysign(cap, rate)
    return force


@njit(cache=True, inline="always")
def _contact(
    state: np.ndarray,
    params: np.ndarray,
    index: np.ndarray,
    plates: np.ndarray,
    work: np.ndarray,
    wheel_force: np.ndarray,
    h: float,
) -> None:
    """Terrain force on the wheel into ``wheel_force`` (wheel frame, at the axle) and the work's contact summary."""
    nv = (state.shape[0] - 6) // 2
    ix, iz, iw = int(index[0]), int(index[1]), int(index[2])
    q, v = state[: nv + 3], state[nv + 3 :]
    radius, k, c_n = params[P_RADIUS], params[P_STIFFNESS], params[P_DAMPING]
    mu, v_s = params[P_FRICTION], params[P_SLIP_SCALE]
    cx, cz = q[ix], radius + q[iz]
    vx, vz, omega = v[ix], v[iz], v[iw]
    summary = 2 * nv + 3
    features = work[summary + W_CONTACT :]  # rows of FEATURE entries
    count = terrain_features(plates, cx, cz, radius, features, FEATURE)
    pushing = 0
    for j in range(count):  # first pass: normal forces, F_n = k·δ + c·δ̇ (kept where positive)
        at = FEATURE * j
        rx, rz = features[at] - cx, features[at + 1] - cz  # from the wheel centre to the contact point
        nx, nz = features[at + 2], features[at + 3]
        normal = k * features[at + 4] - c_n * ((vx + omega * rz) * nx + (vz - omega * rx) * nz)
        features[at + 5] = normal
        if normal > 0.0:
            pushing += 1
    # the friction bound shared by the pushing contacts (plant.py: friction cannot overshoot zero slip)
    bound = params[P_RIM_MASS] / (max(pushing, 1) * h)
    fx = fz = moment = slip_weighted = depth_max = 0.0
    for j in range(count):
        at = FEATURE * j
        normal = features[at + 5]
        if normal <= 0.0:
            continue
        nx, nz = features[at + 2], features[at + 3]
        rx, rz = features[at] - cx, features[at + 1] - cz
        # velocity of the wheel's material point at the contact: v_centre + ω ŷ × r
        ux, uz = vx + omega * rz, vz - omega * rx
        slip = ux * nz - uz * nx  # along the tangent (n_z, −n_x), +x on a flat floor
        friction = _bounded_friction(mu * normal, slip, v_s, bound)
        gx, gz = normal * nx + friction * nz, normal * nz - friction * nx
        fx += gx
        fz += gz
        moment += rz * gx - rx * gz  # y component of r × F
        slip_weighted += slip * normal
        depth_max = max(depth_max, features[at + 4])
    # The force acts at the wheel joint's origin (the axle), expressed in the wheel's rotating frame.
    angle = q[iw]
    cos, sin = math.cos(angle), math.sin(angle)
    wheel_force[0] = cos * fx - sin * fz
    wheel_force[2] = sin * fx + cos * fz
    wheel_force[4] = moment
    work[summary] = fx
    work[summary + 1] = fz
    work[summary + 2] = slip_weighted / fz if fz > 0.0 else 0.0
    work[summary + 3] = depth_max


@njit(cache=True, inline="always")
def _spring_torque(params: np.ndarray, joint: int, stretch: float, stretch_rate: float) -> float:
    """τs = K·(θm − q) + c·(θ̇m − q̇) of arm joint ``joint`` (0-2) [N·m], from the stretch and its rate."""
    return params[P_ARM_STIFFNESS + joint] * stretch + params[P_ARM_DAMPING + joint] * stretch_rate


@njit(cache=True)
def spring_torques(states: np.ndarray, buffer: np.ndarray, out: np.ndarray) -> None:
    """τs of the three arm joints for each row of ``states`` (rows of S, shape (N, 2·nv + 6)) into out (N, 3)."""
    _, params, index, _, _ = _views(buffer)
    nv = (states.shape[1] - 6) // 2
    n = nv + 3
    for r in range(states.shape[0]):
        for m in range(3):
            a = int(index[4 + m])
            stretch = states[r, nv + m] - states[r, a]
            out[r, m] = _spring_torque(params, m, stretch, states[r, n + nv + m] - states[r, n + a])


@njit(cache=True)
def physics(
    buffer: np.ndarray, link_acc: np.ndarray, wheel_force: np.ndarray, h: float, integrate: bool, assemble: bool
) -> None:
    """The plant's arithmetic on either side of ``pin.aba``: ``integrate`` one step, then ``assemble`` the next.

    ``integrate``: semi-implicit Euler over h, v += h·a, then q += h·v (new v), with a = ``link_acc`` (aba's q̈,
    kept in work) and the motor accelerations θ̈m that the last assembly left in work.

    ``assemble``: everything before ``aba``: link-side generalised forces τ, motor accelerations θ̈m, the contact
    force. τ_k = τs,k = K_k·(θm,k − q_k) + c_k·(θ̇m,k − q̇_k) on arm joint k; τ_w − τf on the wheel and −τ_w + τf on
    the body, τ_w = K_t,w·i_w, τf = (D_w + D_0)·(θ̇w − θ̇0) + F_c·tanh((θ̇w − θ̇0)/v_0) (the tanh term bounded as
    the contact friction is); J_m,k·θ̈m,k = K_t,k·i_k − τs,k − D_k·θ̇m,k.

    :meth:`~wbc_twmm.plant.Plant.step` calls it to assemble, then ``aba``, then to integrate;
    :meth:`~wbc_twmm.plant.Plant.advance` does both in one call between two substeps' ``aba``. One kernel for the
    three uses: one compilation (the flags are run-time values, not compile-time constants).
    """
    state, params, index, work, plates = _views(buffer)
    nv = (state.shape[0] - 6) // 2
    n = nv + 3
    if integrate:
        for i in range(nv):
            work[n + i] = link_acc[i]
            state[n + i] += h * link_acc[i]
        for m in range(3):
            state[n + nv + m] += h * work[nv + m]
        for i in range(n):
            state[i] += h * state[n + i]
    if not assemble:
        return
    iw, ib = int(index[2]), int(index[3])
    q, v = state[:n], state[n:]
    for i in range(nv):
        work[i] = 0.0
    for m in range(3):
        a = int(index[4 + m])
        spring = _spring_torque(params, m, q[nv + m] - q[a], v[nv + m] - v[a])
        work[a] = spring
        drive = params[P_ARM_KT + m] * params[P_CURRENTS + m] - spring - params[P_MOTOR_VISCOUS + m] * v[nv + m]
        work[nv + m] = drive / params[P_ROTOR_INERTIA + m]
    relative = v[iw] - v[ib]
    coulomb = -_bounded_friction(
        params[P_BEARING_COULOMB], relative, params[P_BEARING_SCALE], params[P_BEARING_INERTIA] / h
    )
    bearing = params[P_BEARING_VISCOUS] * relative + coulomb
    wheel_torque = params[P_WHEEL_KT] * params[P_CURRENTS + 3]
    work[iw] = wheel_torque - bearing
    work[ib] = -wheel_torque + bearing
    _contact(state, params, index, plates, work, wheel_force, h)


@njit(cache=True, inline="always")
def _quantise(value: float, resolution: float) -> float:
    """The encoder reading of ``value``: the nearest step of ``resolution`` (0: unquantised; ties to even)."""
    return value if resolution == 0.0 else np.rint(value / resolution) * resolution


@njit(cache=True, inline="always")
def _point_acceleration(acc: np.ndarray, ix: int, iz: int, ib: int, theta0: float, rate0: float, height: float):
    """World (a_x, a_z) [m/s²] of the body point ``height`` above the axle, from q̈ ``acc`` (rigid-body kinematics)."""
    body_acc = acc[ib]
    sin0, cos0 = math.sin(theta0), math.cos(theta0)
    a_x = acc[ix] + height * (body_acc * cos0 - rate0 * rate0 * sin0)
    a_z = acc[iz] - height * (body_acc * sin0 + rate0 * rate0 * cos0)
    return a_x, a_z


@njit(cache=True)
def measure(buffer: np.ndarray, sensors: np.ndarray, out: np.ndarray) -> None:
    """The sensors' reading of the current state before noise, written to ``out`` (``M_*`` layout).

    Encoders quantised; the inclinometer reads θ0 + bias, or, with a height h, θ0 + bias − atan2(a_x, a_z + g)
    with (a_x, a_z) the acceleration of the body point h above the axle from the last step's q̈ (the apparent
    vertical of an accelerometer); the gyro θ̇0 + bias; the currents the latched (saturated) ones; the
    accelerometer the specific force (a_x, a_z + g) of its point (same q̈) in the body's axes,
    (cos θ0·f_x − sin θ0·f_z, sin θ0·f_x + cos θ0·f_z).
    """
    state, params, index, work, _ = _views(buffer)
    nv = int(buffer[0])
    ix, iz, ib = int(index[0]), int(index[1]), int(index[3])
    theta0, rate0 = state[int(sensors[S_Q_BODY])], state[nv + 3 + ib]
    resolution = sensors[S_MOTOR_RESOLUTION]
    for j in range(3):
        out[M_MOTORS + j] = _quantise(state[nv + j], resolution)
        out[M_CURRENTS + j] = params[P_CURRENTS + j]
    out[M_WHEEL] = _quantise(state[int(sensors[S_Q_WHEEL])] - theta0, sensors[S_WHEEL_RESOLUTION])
    body_angle = theta0 + sensors[S_ANGLE_BIAS]
    height, gravity = sensors[S_HEIGHT], sensors[S_GRAVITY]
    acc = work[nv + 3 : 2 * nv + 3]  # the last step's q̈
    if not math.isnan(height):
        a_x, a_z = _point_acceleration(acc, ix, iz, ib, theta0, rate0, height)
        body_angle -= math.atan2(a_x, a_z + gravity)
    out[M_BODY] = body_angle
    out[M_RATE] = rate0 + sensors[S_RATE_BIAS]
    out[M_WHEEL_CURRENT] = params[P_CURRENTS + 3]
    a_x, a_z = _point_acceleration(acc, ix, iz, ib, theta0, rate0, sensors[S_ACCELEROMETER_HEIGHT])
    sin0, cos0 = math.sin(theta0), math.cos(theta0)
    out[M_ACCELERATION] = cos0 * a_x - sin0 * (a_z + gravity)
    out[M_ACCELERATION + 1] = sin0 * a_x + cos0 * (a_z + gravity)
