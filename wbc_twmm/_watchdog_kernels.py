"""The stale-sensor watchdog's tick as a numba kernel (the rules and their thresholds: :mod:`wbc_twmm.watchdog`).

Channels, in this order (their names: ``wbc_twmm.watchdog.CHANNELS``): the timestamp, the three arm encoders, the
wheel encoder, the inclinometer, the gyro, the three arm currents, the wheel current. :func:`watch` returns 0 or
1 + the index of the first stale channel.

The helpers only :func:`watch` calls are inlined into it (``inline="always"``: typed in the caller, no compilation
of their own), but for ``_restart``: called from four places, it costs less compiled once.
"""

from __future__ import annotations

from numba import njit

N_CHANNELS = 11
T_CHANNEL, ARM_ENCODER, WHEEL_ENCODER, INCLINOMETER, GYRO, ARM_CURRENT, WHEEL_CURRENT = 0, 1, 4, 5, 6, 7, 10

# Per-channel state: last reading, ticks unchanged, the expected motion since the reading last changed, and (arm
# encoders) the rate estimate at the count and the first and second time integrals of Kt·I − τint since it.
LAST, COUNT, ELAPSED, SPEED, SHIFT, SPEED_ABS, SHIFT_ABS, RATE_AT_COUNT, IMPULSE, MOMENT = range(10)
FIELDS = 10
ARMED = N_CHANNELS * FIELDS
"""State flag: 0 until the timestamp has advanced once after construction or a reload (see watchdog.py)."""
HAVE_REFERENCE = ARMED + 1
STATE_SIZE = ARMED + 2

# Limits: a header, then per channel (resolution, hold ticks, speed uncertainty, acceleration fraction, margin,
# uncommanded acceleration, the motor's saturating current; for an arm encoder also the torque rule's torque constant,
# joint inertia J_m + M_jj, ringing allowance ΔT/ω and 2ΔT/ω², and unmodelled load; for a current: tolerance, hold
# ticks, the smallest current a saturation can read).
ENABLED, PERIOD = 0, 1
RESOLUTION, HOLD, SPEED_TOLERANCE, ACCELERATION_FRACTION, MARGIN, UNCOMMANDED, CURRENT_LIMIT = range(7)
TORQUE_CONSTANT, JOINT_INERTIA, RINGING_RATE, RINGING_SHIFT, UNMODELLED_LOAD = range(7, 12)
SATURATION = SPEED_TOLERANCE
LIMIT_FIELDS = 12
LIMITS_HEADER = 2
LIMITS_SIZE = LIMITS_HEADER + N_CHANNELS * LIMIT_FIELDS

# The controller's previous tick, as ``expected``: commanded accelerations (arm 3, wheel motor 1) [rad/s²], rate
# estimates (arm 3, wheel motor 1) [rad/s], the commanded currents (arm 3, wheel 1) [A], and the arm's rigid-model
# link torques τint (3) [N·m].
EXPECTED_ACC, EXPECTED_RATE, EXPECTED_CURRENT, EXPECTED_TAU_INT = 0, 4, 8, 12
EXPECTED_SIZE = 15


@njit(cache=True, inline="always")  # only watch calls it: typed in it, not compiled alone
def _reading(c, t, motors, wheel_angle, inclination, gyro, currents, wheel_current):
    if c == T_CHANNEL:
        return t
    if c < WHEEL_ENCODER:
        return motors[c - ARM_ENCODER]
    if c == WHEEL_ENCODER:
        return wheel_angle
    if c == INCLINOMETER:
        return inclination
    if c == GYRO:
        return gyro
    if c < WHEEL_CURRENT:
        return currents[c - ARM_CURRENT]
    return wheel_current


@njit(cache=True)
def _restart(state, c, value, speed):
    """A new reading: the channel's window starts (for an encoder, ``speed`` is the rate estimate at the count)."""
    s = c * FIELDS
    state[s + LAST] = value
    state[s + COUNT] = 0.0
    state[s + ELAPSED] = 0.0
    state[s + SPEED] = speed
    state[s + SHIFT] = 0.0
    state[s + SPEED_ABS] = 0.0
    state[s + SHIFT_ABS] = 0.0
    state[s + RATE_AT_COUNT] = speed
    state[s + IMPULSE] = 0.0
    state[s + MOMENT] = 0.0


@njit(cache=True, inline="always")  # only watch calls it: typed in it, not compiled alone
def _encoder_stale(state, limits, c, acceleration, current, period):
    """One more tick without a count: whether the encoder is stale (the rules: watchdog.py).

    Stale if the commanded motion must have crossed a step. A tick whose command saturated the motor's current adds
    no commanded acceleration: it was not realised.
    """
    s, p = c * FIELDS, LIMITS_HEADER + c * LIMIT_FIELDS
    if abs(current) >= limits[p + CURRENT_LIMIT]:
        acceleration = 0.0
    state[s + ELAPSED] += period
    state[s + SPEED] += acceleration * period  # v̂₀ + ∫a: the speed expected since the count changed
    state[s + SHIFT] += state[s + SPEED] * period  # v̂₀·T + ∫∫a
    state[s + SPEED_ABS] += abs(acceleration) * period
    state[s + SHIFT_ABS] += state[s + SPEED_ABS] * period  # ∫∫|a|
    allowed = (
        limits[p + MARGIN] * limits[p + RESOLUTION]
        + limits[p + SPEED_TOLERANCE] * state[s + ELAPSED]
        + limits[p + ACCELERATION_FRACTION] * state[s + SHIFT_ABS]
        + limits[p + UNCOMMANDED] * state[s + ELAPSED]
    )
    return abs(state[s + SHIFT]) > allowed


@njit(cache=True, inline="always")  # only _torque_implausible calls it: typed in watch, not compiled alone
def torque_bound(state, limits, c):
    """(|∬(Kt·I − τint)|, its bound) over arm encoder channel ``c``'s current hold [N·m·s²] (watchdog.py).

    A held motor passes its torque Kt·I to the link through the spring; what the rigid model τint and a bounded
    unmodelled load do not carry accelerates motor and link together, so over the hold
    |∬(Kt·I − τint)| ≤ (J_m + M_jj)·(m·r + (|v̂₀| + δv)·T) + ΔT·(2/ω² + T/ω) + L·T²/2.
    """
    s, p = c * FIELDS, LIMITS_HEADER + c * LIMIT_FIELDS
    elapsed = state[s + ELAPSED]
    allowed = (
        limits[p + JOINT_INERTIA]
        * (
            limits[p + MARGIN] * limits[p + RESOLUTION]
            + (abs(state[s + RATE_AT_COUNT]) + limits[p + SPEED_TOLERANCE]) * elapsed
        )
        + limits[p + RINGING_SHIFT]
        + limits[p + RINGING_RATE] * elapsed
        + 0.5 * limits[p + UNMODELLED_LOAD] * elapsed * elapsed
    )
    return abs(state[s + MOMENT]), allowed


@njit(cache=True, inline="always")  # only watch calls it: typed in it, not compiled alone
def _torque_implausible(state, limits, c, current, tau_int, period):
    """One more tick without a count: whether the arm motor's torque moved the joint beyond a step (``torque_bound``).

    Runs after :func:`_encoder_stale`, which advanced the hold's time this tick.
    """
    s, p = c * FIELDS, LIMITS_HEADER + c * LIMIT_FIELDS
    state[s + IMPULSE] += (limits[p + TORQUE_CONSTANT] * current - tau_int) * period
    state[s + MOMENT] += state[s + IMPULSE] * period
    statistic, allowed = torque_bound(state, limits, c)
    return statistic > allowed


@njit(cache=True)
def watch(state, limits, t, motors, wheel_angle, inclination, gyro, currents, wheel_current, expected):
    """One tick of the watchdog on a (finite) measurement; returns 0 or 1 + the stale channel's index.

    ``expected``: the controller's previous tick (layout above); ``state``, ``limits``: see the module constants.
    """
    if limits[ENABLED] == 0.0:
        return 0
    if state[ARMED] == 0.0:
        if state[HAVE_REFERENCE] != 0.0 and t > state[T_CHANNEL * FIELDS + LAST]:
            state[ARMED] = 1.0
        else:
            for c in range(N_CHANNELS):
                value = _reading(c, t, motors, wheel_angle, inclination, gyro, currents, wheel_current)
                speed = expected[EXPECTED_RATE + c - ARM_ENCODER] if ARM_ENCODER <= c <= WHEEL_ENCODER else 0.0
                _restart(state, c, value, speed)
            state[HAVE_REFERENCE] = 1.0
            return 0
    period = limits[PERIOD]
    if not t > state[T_CHANNEL * FIELDS + LAST]:
        return 1 + T_CHANNEL
    state[T_CHANNEL * FIELDS + LAST] = t
    for c in range(1, N_CHANNELS):
        value = _reading(c, t, motors, wheel_angle, inclination, gyro, currents, wheel_current)
        s, p = c * FIELDS, LIMITS_HEADER + c * LIMIT_FIELDS
        if c <= WHEEL_ENCODER:
            j = c - ARM_ENCODER
            current = expected[EXPECTED_CURRENT + j]
            if value != state[s + LAST]:
                _restart(state, c, value, expected[EXPECTED_RATE + j])
                continue
            overdue = _encoder_stale(state, limits, c, expected[EXPECTED_ACC + j], current, period)
            if c < WHEEL_ENCODER:  # both rules advance every tick (no short-circuit)
                torque = _torque_implausible(state, limits, c, currents[j], expected[EXPECTED_TAU_INT + j], period)
                overdue = overdue or torque
            if overdue:
                state[s + COUNT] += 1.0  # ticks in a row the count is overdue
                if state[s + COUNT] >= limits[p + HOLD]:
                    return 1 + c
            else:
                state[s + COUNT] = 0.0
        elif c <= GYRO:
            if value != state[s + LAST]:
                _restart(state, c, value, 0.0)
            else:
                state[s + COUNT] += 1.0
                if state[s + COUNT] >= limits[p + HOLD]:
                    return 1 + c
        else:
            command = expected[EXPECTED_CURRENT + c - ARM_CURRENT]
            if value != state[s + LAST]:
                _restart(state, c, value, 0.0)
                continue
            # A repeated current is stale when the command that acted differs from it beyond the noise, and not
            # as a saturated amplifier would (a command beyond the reading, on its side).
            saturated = command * value > 0.0 and abs(command) >= abs(value) >= limits[p + SATURATION]
            if abs(command - value) > limits[p + RESOLUTION] and not saturated:
                state[s + COUNT] += 1.0
                if state[s + COUNT] >= limits[p + HOLD]:
                    return 1 + c
            else:
                state[s + COUNT] = 0.0
    return 0


@njit(cache=True)
def disarm(state):
    """Forget the history (after a reload of the controller's state): the next advance of time re-arms."""
    state[ARMED] = 0.0
    state[HAVE_REFERENCE] = 0.0
