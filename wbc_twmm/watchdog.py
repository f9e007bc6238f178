"""Stale-sensor watchdog: a reading that stops changing when physics and the controller say it must move.

A frozen channel (a stuck encoder, a gyro whose driver hangs, an amplifier that stops reporting) is not a NaN: it
looks like a perfectly good reading, and the controller acts on it until the robot falls (from a freeze at 2 s,
the whole measurement: 0.19 s, the wheel encoder 0.25 s, the gyro 0.66 s, the arm encoders 2.5 s, the inclinometer
4.4 s). What "unchanged beyond what quantisation and noise allow" means differs per sensor:

- **timestamp**: must increase strictly every tick; a repeated or earlier ``t`` (the whole measurement repeated)
  is stale at once.
- **encoders** (quantised, step r, noise-free): a joint at rest legitimately repeats its count forever, so a repeat
  alone proves nothing. But every motor is acceleration-controlled: its DOB makes it follow the commanded
  acceleration a (eq 21-23), so since the count last changed the motor has moved by
  D = v̂₀·T + ∫∫a dt (v̂₀: the controller's rate estimate when the count changed, T the time since). The count
  stays put only while the true motion stays within a step, so a count is overdue when
  |D| > m·r + (δv + ΔT/(Mn·g_dis))·T + ε·∫∫|a| dt, with m = 2 steps; δv = 1.5·β·r the pseudo-differentiator's
  quantisation error at a count (β·r/(1 − α), β = 2g/(2 + gTs), α = (2 − gTs)/(2 + gTs) ≥ 1/3); ΔT = 0.75 N·m a
  step of load the DOB has not yet taken out, which speeds the motor up by at most ΔT/(Mn·g_dis); and ε = 0.5
  of the commanded motion allowed as tracking error. A tick whose command saturated the motor's current adds no
  acceleration (it was not realised). The encoder is stale when a count is overdue for 20 ticks in a row. A
  joint at rest (a ≈ 0, v̂₀ → 0) never trips it. The wheel motor's command is the absolute wheel acceleration
  θ̈w_ref, which its DOB (on the motor's own, relative angle) imposes on the encoder's angle. What this rule
  cannot see: an encoder frozen at a quiet moment, while the controller, blind to the joint's motion, commands
  none. The DOB then takes the motor's true motion for a load: with the rate estimate at zero its estimate
  integrates the commanded acceleration (dτ̂dis/dt = g_dis·Mn·q̈ref), the current drifts and the joint truly turns.
- **arm encoders, held joint's torque** (the rule above's blind spot): a held motor passes its torque Kt·I to
  the link through the spring. The joint is a motor J_m·θ̈m = Kt·I − τs − D·θ̇m on a spring τs to a link whose row
  is M_jj·θ̈l = τs − τint − L (τint the rigid model's gravity + Coriolis torque the controller computes, L what it
  leaves out: the axle's and the body's accelerations, the other joints' reactions). With θl = θm − δ (δ the
  spring's deflection) the two add to (J_m + M_jj)·θ̈m − M_jj·δ̈ = Kt·I − τint − L − D·θ̇m; twice integrated over the
  hold, ∬(Kt·I − τint) = (J_m + M_jj)·(Δθm − θ̇m₀·T) − M_jj·(Δδ − δ̇₀·T) + ∬L + D·∫Δθm. Bounds: |Δθm| ≤ m·r and
  |θ̇m₀| ≤ |v̂₀| + δv as above; with the motor held the link rings at ω = √(K/M_jj), and a load step ΔT swings its
  deflection by 2ΔT/K at a rate up to ω·ΔT/K, so M_jj·|Δδ − δ̇₀·T| ≤ ΔT·(2/ω² + T/ω); |L| ≤ m·|c|·a with m·|c|
  the first moment of the links beyond the joint (Pinocchio, nominal pose) and a = ``axle_acceleration``
  (0.5 m/s², 1.5x the default drive's 0.34 m/s² peak), so |∬L| ≤ L·T²/2; D·∫Δθm ≤ D·m·r·T (2e-7·T N·m·s²,
  negligible). A count is overdue (the same 20 ticks in a row) when |∬(Kt·I − τint)| >
  (J_m + M_jj)·(m·r + (|v̂₀| + δv)·T) + ΔT·(2/ω² + T/ω) + L·T²/2. Kt·I is the measured current's torque (what
  acted, saturated or not); τint the previous tick's. A joint at rest carries Kt·I = τint + L and never trips
  it; a load beyond L that the model does not know (a payload picked up after the start), on a joint held
  still for about 0.2 s or longer, would.
- **inclinometer and gyro** (unquantised in :class:`~wbc_twmm.plant.SensorParams`; noise optional): the body of a
  balancing robot is never exactly still, and noise makes every sample differ, so a reading bit-for-bit equal
  to the previous one for ``hold_ticks`` ticks (5 ms) is stale.
- **currents** (noise σ): the measured current is the command of the previous tick (what the amplifier delivers)
  plus noise. A reading repeated bit-for-bit while the command that acted differs from it by more than 4σ (plus
  1e-12 A), other than as a saturated amplifier would (a command beyond the reading on the same side, the reading
  at least half the nominal limit: the plant's true limit may differ), for ``current_hold_ticks`` (5) ticks is
  stale.

The watchdog arms at the first advance of the timestamp after construction or after
:meth:`StaleSensorWatchdog.disarm` (the controller disarms it on ``load_state_vector``): the closed-loop
certificate feeds one frozen measurement to settle the observers and replays perturbed states, which are no faults.

Safe action: :class:`SensorFault` naming the channel; :func:`wbc_twmm.simulation.simulate` stops the run with
status ``sensor_fault``. On a robot the caller must then stop driving: the currents of the last command must not
be held (``Command.zero()`` cuts the torques: the body falls on its stand, which is safer than balancing on a
sensor that lies; ``docs/controller.md``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .model import TwmmRobot
from .params import ARM_JOINTS
from .plant import Measurement, SensorParams

CHANNELS = (
    "t",
    "arm1 encoder",
    "arm2 encoder",
    "arm3 encoder",
    "wheel encoder",
    "inclinometer",
    "gyro",
    "arm1 current",
    "arm2 current",
    "arm3 current",
    "wheel current",
)
"""The channels the watchdog checks, in its order."""


class SensorFault(ValueError):
    """A measurement the controller cannot use (non-finite or stale); the message names the channel."""


@dataclass(frozen=True)
class WatchdogSettings:
    """The watchdog's margins (the module docstring derives each rule).

    Attributes:
        hold_ticks: bit-identical samples in a row that make the inclinometer or the gyro stale.
        current_hold_ticks: ticks in a row a current may repeat while its command moved.
        encoder_margin_steps: m, encoder steps the true motion may stay within without a count.
        encoder_overdue_ticks: ticks in a row a count must be overdue before the encoder is stale.
        acceleration_fraction: ε, the fraction of the commanded motion allowed as tracking error.
        uncommanded_torque: a step of load [N·m] the DOB has not yet taken out: it speeds a motor up by at most
            ΔT/(Mn·g_dis) without a command (2.5% of an arm motor's 30 N·m peak).
        current_noise_sigmas: the current's tolerance in standard deviations of its noise.
        axle_acceleration: the largest sustained acceleration [m/s²] of the axle (the arm's base), a load on a held
            joint that its rigid-model torque τint leaves out (1.5x the default drive's 0.34 m/s² peak).
    """

    hold_ticks: int = 5
    current_hold_ticks: int = 5
    encoder_margin_steps: float = 2.0
    encoder_overdue_ticks: int = 20
    acceleration_fraction: float = 0.5
    uncommanded_torque: float = 0.75
    current_noise_sigmas: float = 4.0
    axle_acceleration: float = 0.5

    def __post_init__(self) -> None:
        for name in ("hold_ticks", "current_hold_ticks", "encoder_overdue_ticks"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"WatchdogSettings.{name} must be an integer >= 1, got {value!r}")
        for name in (
            "encoder_margin_steps",
            "acceleration_fraction",
            "uncommanded_torque",
            "current_noise_sigmas",
            "axle_acceleration",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"WatchdogSettings.{name} must be a non-negative number, got {value!r}")


class StaleSensorWatchdog:
    """Per-channel staleness check of every measurement (module docstring), compiled (numba).

    The controller runs it inside its tick (:mod:`wbc_twmm._controller_kernels`); :meth:`check` runs it alone.

    Args:
        robot: the nominal model (the motors' inertias, torque constants, current limits and stiffnesses; the
            links' inertias and first moments at the nominal pose).
        wheel_inertia: the wheel motor's nominal inertia [kg·m²] (the controller's).
        sensors: the sensor model (encoder steps, noise) the thresholds are designed from.
        period: the control period Ts [s].
        differentiator_cutoff: g of the controller's pseudo-differentiators [rad/s].
        dob_cutoff: g_dis of the controller's DOBs [rad/s].
        settings: the margins.
    """

    def __init__(
        self,
        robot: TwmmRobot,
        wheel_inertia: float,
        sensors: SensorParams | None = None,
        period: float = 1e-3,
        differentiator_cutoff: float = 1000.0,
        dob_cutoff: float = 500.0,
        settings: WatchdogSettings | None = None,
    ) -> None:
        from . import _watchdog_kernels as k

        self._k = k
        self.sensors = SensorParams() if sensors is None else sensors
        self.settings = WatchdogSettings() if settings is None else settings
        s, st = self.sensors, self.settings
        limits = np.zeros(k.LIMITS_SIZE)
        limits[k.ENABLED], limits[k.PERIOD] = 1.0, period
        beta = 2.0 * differentiator_cutoff / (2.0 + differentiator_cutoff * period)
        arm = robot.params.arm
        # An unobserved step of load ΔT moves a DOB-controlled motor at most ΔT/(Mn·g_dis) faster than commanded
        # (the DOB takes it out within 1/g_dis): a speed tolerance [rad/s].
        g_dis = dob_cutoff
        reach = [st.uncommanded_torque / (a.rotor_inertia * g_dis) for a in arm]
        reach.append(st.uncommanded_torque / (wheel_inertia * g_dis))
        held = _held_joint_loads(robot)
        w = robot.params.wheel_motor
        saturation = [0.5 * a.current_limit for a in robot.params.arm] + [0.5 * w.current_limit]
        for c in range(k.N_CHANNELS):
            p = k.LIMITS_HEADER + c * k.LIMIT_FIELDS
            if k.ARM_ENCODER <= c <= k.WHEEL_ENCODER:
                step = s.motor_encoder_resolution if c < k.WHEEL_ENCODER else s.wheel_encoder_resolution
                limits[p + k.RESOLUTION] = step
                limits[p + k.SPEED_TOLERANCE] = 1.5 * beta * step  # the estimate at a count: β·r/(1 − α), α ≥ 1/3
                limits[p + k.ACCELERATION_FRACTION] = st.acceleration_fraction
                limits[p + k.MARGIN] = st.encoder_margin_steps
                limits[p + k.UNCOMMANDED] = reach[c - k.ARM_ENCODER]
                limits[p + k.HOLD] = st.encoder_overdue_ticks
                limits[p + k.CURRENT_LIMIT] = 0.99 * 2.0 * saturation[c - k.ARM_ENCODER]
                if c < k.WHEEL_ENCODER:  # the held joint's torque rule (module docstring)
                    a, (link_inertia, first_moment) = arm[c - k.ARM_ENCODER], held[c - k.ARM_ENCODER]
                    omega = math.sqrt(a.stiffness / link_inertia)  # the link ringing on the spring, motor held
                    limits[p + k.TORQUE_CONSTANT] = a.torque_constant
                    limits[p + k.JOINT_INERTIA] = a.rotor_inertia + link_inertia
                    limits[p + k.RINGING_RATE] = st.uncommanded_torque / omega
                    limits[p + k.RINGING_SHIFT] = 2.0 * st.uncommanded_torque / omega**2
                    limits[p + k.UNMODELLED_LOAD] = first_moment * st.axle_acceleration
            elif c in (k.INCLINOMETER, k.GYRO):
                limits[p + k.HOLD] = st.hold_ticks
            elif c >= k.ARM_CURRENT:
                limits[p + k.RESOLUTION] = st.current_noise_sigmas * s.current_noise + 1e-12
                limits[p + k.HOLD] = st.current_hold_ticks
                limits[p + k.SATURATION] = saturation[c - k.ARM_CURRENT]
        self.limits = limits
        self.state = np.zeros(k.STATE_SIZE)
        self._expected = np.zeros(k.EXPECTED_SIZE)

    @property
    def enabled(self) -> bool:
        """Whether the watchdog checks (True by default)."""
        return bool(self.limits[self._k.ENABLED])

    @enabled.setter
    def enabled(self, value: bool) -> None:
        self.limits[self._k.ENABLED] = 1.0 if value else 0.0

    def disarm(self) -> None:
        """Forget the history; the next advance of the timestamp re-arms (module docstring)."""
        self._k.disarm(self.state)

    def check(self, m: Measurement, expected: np.ndarray | None = None) -> None:
        """Check one (finite) measurement, the next after the last one checked.

        Args:
            m: the measurement.
            expected: the controller's previous tick (``_watchdog_kernels``' layout: commanded accelerations,
                rate estimates, commanded currents, the arm's τint); zeros when omitted (a robot at rest that
                carries no load: a held arm encoder whose current carries torque then trips the torque rule).

        Raises:
            SensorFault: naming the stale channel.
        """
        ex = self._expected if expected is None else np.asarray(expected, dtype=float)
        code = self._k.watch(
            self.state, self.limits, float(m.t), np.asarray(m.motor_angles, dtype=float), float(m.wheel_angle),
            float(m.body_angle), float(m.body_rate), np.asarray(m.arm_currents, dtype=float), float(m.wheel_current),
            ex,
        )  # fmt: skip
        if code:
            raise self.fault(code, m)

    @staticmethod
    def fault(code: int, m: Measurement) -> SensorFault:
        """The :class:`SensorFault` of a channel code returned by the kernel (1 + channel index)."""
        channel = CHANNELS[code - 1]
        if channel == "t":
            return SensorFault(f"sensor channel t is stale: the timestamp {m.t!r} did not increase")
        return SensorFault(f"sensor channel {channel} is stale at t = {m.t:.4f} s: unchanged where it must move")


def _held_joint_loads(robot: TwmmRobot) -> list[tuple[float, float]]:
    """Per arm joint at the nominal pose: (M_jj [kg·m²], m·|c| [kg·m]) from Pinocchio.

    M_jj is the link-side inertia the joint carries (``pin.crba``); m·|c| is the first moment of the links beyond it
    about its axis (its subtree's mass times the subtree COM's distance, ``pin.centerOfMass``): an acceleration a of
    the axle loads the joint by at most m·|c|·a.
    """
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    q = pin.neutral(model)
    q[robot.q_body_arm[1:]] = robot.params.nominal_arm_pose
    inertia = pin.crba(model, data, q)
    pin.centerOfMass(model, data, q, True)
    loads = []
    for name, column in zip(ARM_JOINTS, robot.v_arm, strict=True):
        joint = model.getJointId(name)
        loads.append((float(inertia[column, column]), float(data.mass[joint] * np.linalg.norm(data.com[joint]))))
    return loads


FREEZABLE = ("measurement", *CHANNELS[1:])
"""What :func:`freeze` can freeze: the whole measurement or one channel."""


def freeze(plant, channel: str, at: float) -> None:
    """Fault injection: from time ``at`` [s] on, ``plant.measure()`` repeats one channel's reading of that time.

    ``"measurement"`` repeats the whole measurement (its timestamp included). Used to measure the watchdog's
    detection times (``docs/controller.md``, ``tests/test_watchdog.py``).

    Args:
        plant: a :class:`~wbc_twmm.plant.Plant` (its ``measure`` is wrapped on the instance).
        channel: one of :data:`FREEZABLE`.
        at: when the channel freezes [s].

    Raises:
        ValueError: an unknown channel or a non-finite time.
    """
    if channel not in FREEZABLE:
        raise ValueError(f"channel must be one of {FREEZABLE}, got {channel!r}")
    if not (isinstance(at, (int, float)) and math.isfinite(at)):
        raise ValueError(f"at must be a finite time [s], got {at!r}")
    fields = {
        "inclinometer": ("body_angle", None),
        "gyro": ("body_rate", None),
        "wheel encoder": ("wheel_angle", None),
        "wheel current": ("wheel_current", None),
    }
    for i in range(3):
        fields[f"arm{i + 1} encoder"] = ("motor_angles", i)
        fields[f"arm{i + 1} current"] = ("arm_currents", i)
    measure, held = plant.measure, []

    def frozen() -> Measurement:
        m = measure()
        if m.t < at:
            return m
        if not held:
            held.append(m)
        if channel == "measurement":
            return held[0]
        name, index = fields[channel]
        value = getattr(held[0], name)
        if index is not None:
            value = getattr(m, name).copy()
            value[index] = getattr(held[0], name)[index]
        return dataclasses.replace(m, **{name: value})

    plant.measure = frozen
