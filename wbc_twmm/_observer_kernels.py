"""Compiled arithmetic of the observers, the wheel stabiliser and the drive profile (eq 21-25, 38-47).

numba ``njit(cache=True)`` kernels on small float arrays: the only implementation of each formula. The Python
classes (:class:`~wbc_twmm.observers.PseudoDifferentiator`, :class:`~wbc_twmm.observers.DisturbanceObserver`,
:class:`~wbc_twmm.observers.ReactionTorqueObserver`, :class:`~wbc_twmm.observers.BodyAngleEstimator`,
:class:`~wbc_twmm.balance.WheelStabiliser`, :meth:`~wbc_twmm.balance.DriveProfile.sample`) call them, and so does
the controller's fused tick (:mod:`wbc_twmm._controller_kernels`). The formulas and their discretisation are
documented in :mod:`wbc_twmm.observers` and :mod:`wbc_twmm.balance`; each kernel keeps the operation order of the
Python code it replaced, so results agree to the last bit where the compiler keeps IEEE order (no fastmath).

Imported lazily, at the first construction of one of those classes: ``import wbc_twmm`` does not import numba.
"""

from __future__ import annotations

import math

from numba import njit

# Parameter block of the wheel stabiliser (WheelStabiliser._params and the controller's copy), by position.
KPD, KVD, KP, KV, PERIOD, KVD_HF, CORNER_STEP, RADIUS, KPX, KVX, KIX, LEAN, KPA, KIA = range(14)
WHEEL_PARAMS = 14
"""Length of the wheel stabiliser's parameter block."""
# Its state block: θw_cmd [rad], θ̇w_cmd [rad/s], ∫(x − x_cmd)dt [m·s], body-rate low-pass [rad/s].
ANGLE_COMMAND, RATE_COMMAND, ERROR_INTEGRAL, BODY_RATE_LOWPASS = range(4)


@njit(cache=True)
def differentiate(alpha, beta, state, position, out):
    """Pseudo-differentiator step: v[k] = α·v[k−1] + β·(θ[k] − θ[k−1]) [rad/s] per joint.

    ``state`` = (θ[k−1] (n), v[k−1] (n)) is advanced in place; ``out`` receives v[k].
    """
    n = alpha.shape[0]
    for i in range(n):
        v = alpha[i] * state[n + i] + beta[i] * (position[i] - state[i])
        state[n + i] = v
        state[i] = position[i]
        out[i] = v


@njit(cache=True)
def observe(decay, gain, kt, inertia_rate, state, current, velocity, known, out):
    """DOB step (eq 21-23), with known torques removed (the RTOB, eq 24-25; zeros for the plain DOB).

    d = Ktn·I − Mn·(θ̇[k] − θ̇[k−1])/Ts − known,  τ̂ ← e^(−g·Ts)·τ̂ + (1 − e^(−g·Ts))·d  [N·m].
    ``state`` = (τ̂ (n), θ̇[k−1] (n)) is advanced in place; ``out`` receives τ̂[k].
    """
    n = decay.shape[0]
    for i in range(n):
        v = velocity[i]
        e = decay[i] * state[i] + gain[i] * ((kt[i] * current[i] - inertia_rate[i] * (v - state[n + i])) - known[i])
        state[i] = e
        state[n + i] = v
        out[i] = e


@njit(cache=True)
def reaction_torque(decay, gain, kt, inertia_rate, viscous, state, primed, current, velocity, tau_int, friction, out):
    """RTOB step (eq 24-25): the DOB with τint + F + D·θ̇ removed as interval means (trapezoidal rule).

    ``state`` = (τ̂ (n), θ̇[k−1] (n), known torque at k−1 (n)); ``primed`` false: the previous known torque is
    taken equal to this one. ``tau_int``, ``friction`` [N·m] (zeros when not given); ``out`` receives τ̂reac[k].
    """
    n = decay.shape[0]
    mean = out  # the interval means go through ``out`` (overwritten by the estimate below)
    for i in range(n):
        known = (viscous[i] * velocity[i] + tau_int[i]) + friction[i]
        previous = state[2 * n + i] if primed else known
        state[2 * n + i] = known
        mean[i] = 0.5 * (known + previous)
    observe(decay, gain, kt, inertia_rate, state, current, velocity, mean, out)


@njit(cache=True)
def body_angle(period, k_angle, k_bias, gravity, state, inclination, gyro_rate, acceleration):
    """Body-angle estimator step (complementary filter with bias learning): returns (θ̂ [rad], θ̇ [rad/s]).

    ``state`` = (θ̂, gyro bias b, last corrected rate), advanced in place (see
    :class:`~wbc_twmm.observers.BodyAngleEstimator` for the law).
    """
    angle, bias, previous_rate = state[0], state[1], state[2]
    predicted = angle + 0.5 * period * (previous_rate + gyro_rate - bias)
    error = inclination + math.atan2(acceleration, gravity) - predicted
    bias -= period * k_bias * error
    angle = predicted + period * k_angle * error
    rate = gyro_rate - bias
    state[0], state[1], state[2] = angle, bias, rate
    return angle, rate


@njit(cache=True)
def drive_sample(distance, duration, start, t):
    """Minimum-jerk drive command at ``t``: (x [m], ẋ [m/s], ẍ [m/s²], x⃛ [m/s³])."""
    s = min(max((t - start) / duration, 0.0), 1.0)
    if s <= 0.0 or s >= 1.0:
        return distance * s, 0.0, 0.0, 0.0
    T = duration
    shape = math.pow(s, 3.0) * (10.0 - 15.0 * s + 6.0 * math.pow(s, 2.0))
    rate = 30.0 * math.pow(s, 2.0) * math.pow(1.0 - s, 2.0) / T
    acceleration = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / math.pow(T, 2.0)
    jerk = 60.0 * (1.0 - 6.0 * s + 6.0 * math.pow(s, 2.0)) / math.pow(T, 3.0)
    d = distance
    return d * shape, d * rate, d * acceleration, d * jerk


@njit(cache=True, inline="always")  # only kernels call it: typed in them, not compiled alone
def drive_error(params, wheel_angle, wheel_rate, x_cmd, v_cmd):
    """(x − x_cmd [m], ẋ − ẋ_cmd [m/s]) with x = radius·θw."""
    radius = params[RADIUS]
    return radius * wheel_angle - x_cmd, radius * wheel_rate - v_cmd


@njit(cache=True, inline="always")  # inlined into front/wheel_update (the Python class compiles its own)
def wheel_demand(params, state, wheel_angle, wheel_rate, x_cmd, v_cmd, acceleration, jerk):
    """The drive command with its acceleration corrected by the drive error: (x_cmd, ẋ_cmd, ẍ_dem, x⃛_dem).

    ẍ_dem = ẍ_cmd − K_pa·e − K_ia·∫e dt, x⃛_dem = x⃛_cmd − K_pa·ė − K_ia·e; the integral is only read.
    """
    error, rate = drive_error(params, wheel_angle, wheel_rate, x_cmd, v_cmd)
    integral = state[ERROR_INTEGRAL]
    kpa, kia = params[KPA], params[KIA]
    return x_cmd, v_cmd, acceleration - kpa * error - kia * integral, jerk - kpa * rate - kia * error


@njit(cache=True, inline="always")  # inlined into front/wheel_update (the Python class compiles its own)
def drive_feedback(params, state, wheel_angle, wheel_rate, x_cmd, v_cmd):
    """K_px·e + K_vx·ė + K_ix·∫e dt [rad/s²]; advances the error's integral in ``state`` if K_ix or K_ia uses it.

    (An unused integral would count a static error up without end: a state of the loop that never settles.)
    """
    error, rate = drive_error(params, wheel_angle, wheel_rate, x_cmd, v_cmd)
    if params[KIX] != 0.0 or params[KIA] != 0.0:
        state[ERROR_INTEGRAL] += params[PERIOD] * error
    return params[KPX] * error + params[KVX] * rate + params[KIX] * state[ERROR_INTEGRAL]


@njit(cache=True, inline="always")  # inlined into the controller's tail (the Python class compiles its own)
def wheel_update(
    params, interaction, state, body_angle, body_rate, wheel_angle, wheel_rate, x_cmd, v_cmd, acceleration, jerk, arm
):
    """One tick of the wheel stabiliser (eq 40, 43-47): θ̈w_ref [rad/s²]; ``state`` advanced in place.

    ``arm``: the arm's acceleration references (θ̈1..θ̈3) of this tick [rad/s²].
    """
    lean = params[LEAN]
    rate_error = body_rate - lean * jerk
    high_pass = rate_error - state[BODY_RATE_LOWPASS]
    state[BODY_RATE_LOWPASS] += params[CORNER_STEP] * high_pass
    interactive = 0.0
    for i in range(interaction.shape[0]):
        interactive += interaction[i] * arm[i]
    balance = (
        params[KPD] * (body_angle - lean * acceleration)
        + params[KVD] * rate_error
        + params[KVD_HF] * high_pass
        + acceleration / params[RADIUS]
        + drive_feedback(params, state, wheel_angle, wheel_rate, x_cmd, v_cmd)
        + interactive
    )
    period = params[PERIOD]
    rate_command = state[RATE_COMMAND] + period * balance  # eq 43
    angle_command = state[ANGLE_COMMAND] + period * rate_command
    state[RATE_COMMAND], state[ANGLE_COMMAND] = rate_command, angle_command
    return balance + params[KP] * (angle_command - wheel_angle) + params[KV] * (rate_command - wheel_rate)
