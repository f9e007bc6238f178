"""The stale-sensor watchdog's tick as a numba kernel (the rules and their thresholds: :mod:`wbc_twmm.watchdog`).

Channels, in this order (their names: ``wbc_twmm.watchdog.CHANNELS``): the timestamp, the three arm encoders, the
wheel encoder, the inclinometer, the gyro, the three arm currents, the wheel current. :func:`watch` returns 0 or
1 + the index of the first stale channel.
"""

from __future__ import annotations

from numba import njit

N_CHANNELS = 11
T_CHANNEL, ARM_ENCODER, WHEEL_ENCODER, INCLINOMETER, GYRO, ARM_CURRENT, WHEEL_CURRENT = 0, 1, 4, 5, 6, 7, 10

# Per-channel state: last reading, ticks unchanged, and the expected motion since the reading last changed.
LAST, COUNT, ELAPSED, SPEED, SHIFT, SPEED_ABS, SHIFT_ABS = range(7)
FIELDS = 7
ARMED = N_CHANNELS * FIELDS
"""State flag: 0 until the timestamp has advanced once after construction or a reload (see watchdog.py)."""
HAVE_REFERENCE = ARMED + 1
STATE_SIZE = ARMED + 2

# Limits: a header, then per channel (resolution, hold ticks, speed uncertainty, acceleration fraction, margin,
# uncommanded acceleration, the motor's saturating current; for a current: tolerance, hold ticks, the smallest
# current a saturation can read).
ENABLED, PERIOD = 0, 1
RESOLUTION, HOLD, SPEED_TOLERANCE, ACCELERATION_FRACTION, MARGIN, UNCOMMANDED, CURRENT_LIMIT = range(7)
SATURATION = SPEED_TOLERANCE
LIMIT_FIELDS = 7
LIMITS_HEADER = 2
LIMITS_SIZE = LIMITS_HEADER + N_CHANNELS * LIMIT_FIELDS

# The controller's previous tick, as ``expected``: commanded accelerations (arm 3, wheel motor 1) [rad/s²], rate
# estimates (arm 3, wheel motor 1) [rad/s], and the commanded currents (arm 3, wheel 1) [A].
EXPECTED_ACC, EXPECTED_RATE, EXPECTED_CURRENT = 0, 4, 8
EXPECTED_SIZE = 12


@njit(cache=True)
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


@njit(cache=True)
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
            elif _encoder_stale(state, limits, c, expected[EXPECTED_ACC + j], current, period):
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
