"""Discrete-time observers for acceleration control (paper Section IV, eq 21-25), and a body-angle estimator.

Three observers, each vectorised over joints (the arm: 3; the wheel motor: 1), run once per control period Ts
with an ``update(...)`` method returning an array and an explicit ``reset(...)``. Each keeps its state in one float
array and steps it with a compiled kernel of :mod:`wbc_twmm._observer_kernels` (numba, imported at the first
construction), the only implementation of its formula: the controller's fused tick calls the same kernels on the
same state arrays (it lends each observer a view of its own buffer). ``update_floats(...)`` is the same tick on
lists of Python floats.

- :class:`PseudoDifferentiator`: velocity from sampled angles, g·s/(s+g), discretised with Tustin's rule
  (bilinear, no pre-warping): v[k] = α·v[k−1] + β·(θ[k] − θ[k−1]), α = (2 − gTs)/(2 + gTs), β = 2g/(2 + gTs).
  Its gain is exact at low frequency and its frequency response matches g·s/(s+g) within 1% up to g/3 for
  g·Ts ≤ 1 (the frequency warping of Tustin grows as (ωTs)²/12).
- :class:`DisturbanceObserver` (DOB, eq 21-23): eq 23 is algebraically τ̂dis = g/(s+g)·(Ktn·I − Mn·s·θ̇).
  It is discretised as a zero-order-hold-exact first-order low-pass of the disturbance averaged over the last
  sampling interval,

      d[k] = Ktn·I[k] − Mn·(θ̇[k] − θ̇[k−1]) / Ts,      τ̂[k] = e^(−g·Ts)·τ̂[k−1] + (1 − e^(−g·Ts))·d[k],

  where I[k] is the current that acted over (t[k−1], t[k]] (the measured current, or the previous tick's command
  under zero-order hold). For a rigid inertia with exact velocity samples, d[k] is exactly the mean of the true
  disturbance over the interval, so the only dynamics left are the first-order lag g/(s+g).
- :class:`ReactionTorqueObserver` (RTOB, eq 24-25): the same filter with the known torques removed,
  d[k] = Ktn·I[k] − Mn·Δθ̇/Ts − mean(τint + F + D·θ̇) (interval means by the trapezoidal rule).

Reaction torque, precisely: for a motor of nominal inertia Mn, torque constant Ktn and viscous friction D, with
Mn·θ̈ = Ktn·I − τload − D·θ̇, the RTOB estimates τreac = τload − τint − F, low-passed by g/(s+g). On a flexible arm
joint (rotor − spring − link) τload is the spring torque τs the rotor feels; with τint = 0 the RTOB estimates τs,
with τint = :func:`interactive_torque` (gravity + Coriolis/centrifugal of the rigid nominal model at the
measured angles) it estimates the part of τs that the rigid model does not explain: the inertial and vibration
torque that resonance ratio control (eq 37) feeds back.

:class:`BodyAngleEstimator` (not in the paper) fuses an inclinometer with a gyro, for inclinometers that feel
the robot's acceleration.

Cutoffs are angular frequencies [rad/s] and must lie below the Nyquist frequency π/Ts.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .model import TwmmRobot
from .params import RobotParams

DEFAULT_PERIOD = 1.0e-3
"""Control period Ts [s]."""
DEFAULT_DIFFERENTIATOR_CUTOFF = 1000.0
"""Pseudo-differentiator cutoff g [rad/s] (g·Ts = 1: within 1% of g·s/(s+g) up to g/3)."""
DEFAULT_DOB_CUTOFF = 500.0
"""DOB cutoff g_dis [rad/s]; half the differentiator's, so the chain encoder → DOB settles in 5/g_dis."""
DEFAULT_RTOB_CUTOFF = 500.0
"""RTOB cutoff g_reac [rad/s]."""


def _period(period: float) -> float:
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0.0):
        raise ValueError(f"period must be a positive number of seconds, got {period!r}")
    return float(period)


def _per_joint(name: str, value: float | np.ndarray, size: int, *, allow_zero: bool = False) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.shape != (size,):
        raise ValueError(f"{name} must be a scalar or have shape ({size},), got shape {array.shape}")
    bad = ~np.isfinite(array) | ((array < 0.0) if allow_zero else (array <= 0.0))
    if np.any(bad):
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be {kind} and finite, got {value!r}")
    return array


def _cutoff(value: float | np.ndarray, size: int, period: float) -> np.ndarray:
    cutoff = _per_joint("cutoff", value, size)
    nyquist = math.pi / period
    if np.any(cutoff >= nyquist):
        raise ValueError(f"cutoff {value!r} rad/s must lie below the Nyquist frequency π/period = {nyquist:.6g} rad/s")
    return cutoff


def _size(value: float | np.ndarray) -> int:
    array = np.asarray(value)
    if array.ndim > 1:
        raise ValueError(f"per-joint parameters must be scalars or 1-D arrays, got shape {array.shape}")
    return 1 if array.ndim == 0 else array.shape[0]


def _floats(value: float | np.ndarray, size: int) -> list[float]:
    """``value`` (a scalar or an array of ``size``) as ``size`` Python floats.

    The per-tick arithmetic of the observers runs on floats: for a few joints, array operations cost more in call
    overhead than in work.
    """
    if isinstance(value, float):
        return [value] * size
    return _array(value, size).tolist()


def _kernels():
    """The observers' compiled kernels (imports numba on first use)."""
    from . import _observer_kernels

    return _observer_kernels


def _array(value: float | np.ndarray, size: int) -> np.ndarray:
    """``value`` (a scalar or an array of ``size``) as a new float array of shape (size,).

    Raises:
        ValueError: a shape that does not broadcast to (size,).
    """
    array = np.array(value, dtype=float)
    if array.shape != (size,):
        array = np.broadcast_to(array, (size,)).copy()
    return array


class _Stateful:
    """Keeps the dynamic state in one float array, ``_state``, and exposes it as a flat vector.

    Used to linearise a closed loop numerically (:mod:`wbc_twmm.certificate`); not needed to run the observers.
    """

    _state: np.ndarray

    def state_vector(self) -> np.ndarray:
        """The observer's internal state, concatenated (a copy)."""
        return self._state.copy()

    def load_state_vector(self, state: np.ndarray) -> None:
        """Overwrite the internal state with a vector of :meth:`state_vector`'s layout.

        Raises:
            ValueError: a vector of another length.
        """
        state = np.asarray(state, dtype=float)
        if state.shape != self._state.shape:
            raise ValueError(f"state must have shape {self._state.shape}, got {state.shape}")
        self._state[:] = state

    def _adopt(self, buffer: np.ndarray) -> None:
        """Keep the state in ``buffer`` (a view of the caller's array, e.g. the controller's), starting from now."""
        buffer[:] = self._state
        self._state = buffer


class PseudoDifferentiator(_Stateful):
    """Velocity from sampled angles: g·s/(s+g), Tustin-discretised (see the module docstring).

    Args:
        cutoff: g [rad/s], scalar or one per joint; below π/period.
        period: sampling period Ts [s].
        size: number of joints (used when ``cutoff`` is a scalar).

    Raises:
        ValueError: non-positive period or cutoff, or a cutoff at or above the Nyquist frequency.
    """

    def __init__(
        self, cutoff: float | np.ndarray = DEFAULT_DIFFERENTIATOR_CUTOFF, period: float = DEFAULT_PERIOD, size: int = 1
    ) -> None:
        self.period = _period(period)
        n = _size(cutoff) if np.ndim(cutoff) else int(size)
        if n < 1:
            raise ValueError(f"size must be at least 1, got {size!r}")
        self.cutoff = _cutoff(cutoff, n, self.period)
        gt = self.cutoff * self.period
        self._alpha = (2.0 - gt) / (2.0 + gt)
        self._beta = 2.0 * self.cutoff / (2.0 + gt)
        self._state = np.zeros(2 * n)  # θ[k−1] [rad], v[k−1] [rad/s]
        self._primed = False
        self._kernel = _kernels().differentiate

    @property
    def size(self) -> int:
        """Number of joints."""
        return self._alpha.shape[0]

    def reset(self, position: float | np.ndarray | None = None, velocity: float | np.ndarray = 0.0) -> None:
        """Restart the filter.

        Args:
            position: the angle at the reset [rad]; ``None``: the next :meth:`update` takes its input as the
                previous sample (no spurious step).
            velocity: the velocity estimate to start from [rad/s].
        """
        n = self.size
        self._state[n:] = _floats(velocity, n)
        if position is None:
            self._primed = False
        else:
            self._state[:n] = _floats(position, n)
            self._primed = True

    def update(self, position: float | np.ndarray) -> np.ndarray:
        """Take the angle sample θ[k] [rad] and return the velocity estimate v[k] [rad/s] (a copy)."""
        n = self.size
        position = _array(position, n)
        if not self._primed:
            self._state[:n] = position
            self._primed = True
        out = np.empty(n)
        self._kernel(self._alpha, self._beta, self._state, position, out)
        return out

    def update_floats(self, position: list[float]) -> list[float]:
        """:meth:`update` on a list of :attr:`size` Python floats [rad], returning floats [rad/s]."""
        return self.update(position).tolist()


class DisturbanceObserver(_Stateful):
    """Disturbance observer of eq 21-23: τ̂dis = g/(s+g)·(Ktn·I − Mn·θ̈) [N·m], per joint.

    Discretisation: zero-order-hold-exact low-pass of the interval-mean disturbance (module docstring).

    Args:
        inertia: nominal inertia Mn [kg·m²], scalar or per joint.
        torque_constant: nominal torque constant Ktn [N·m/A], scalar or per joint.
        cutoff: g_dis [rad/s], below π/period.
        period: sampling period Ts [s].

    Raises:
        ValueError: a non-positive inertia, torque constant, cutoff or period, or a cutoff above Nyquist.
    """

    def __init__(
        self,
        inertia: float | np.ndarray,
        torque_constant: float | np.ndarray,
        cutoff: float | np.ndarray = DEFAULT_DOB_CUTOFF,
        period: float = DEFAULT_PERIOD,
    ) -> None:
        self.period = _period(period)
        n = max(_size(inertia), _size(torque_constant), _size(cutoff))
        self.inertia = _per_joint("inertia", inertia, n)
        self.torque_constant = _per_joint("torque_constant", torque_constant, n)
        self.cutoff = _cutoff(cutoff, n, self.period)
        decay = np.exp(-self.cutoff * self.period)
        # Per joint (e^(−g·Ts), 1 − e^(−g·Ts), Ktn, Mn/Ts): the constants of one tick.
        self._constants = (decay, 1.0 - decay, self.torque_constant.copy(), self.inertia / self.period)
        self._state = np.zeros(2 * n)  # τ̂ [N·m], θ̇[k−1] [rad/s]
        self._no_torque = np.zeros(n)
        self._observe = _kernels().observe

    @property
    def size(self) -> int:
        """Number of joints."""
        return self._no_torque.shape[0]

    def reset(self, velocity: float | np.ndarray = 0.0, estimate: float | np.ndarray = 0.0) -> None:
        """Restart at a known velocity [rad/s] with a given estimate [N·m] (both default to 0)."""
        n = self.size
        self._state[n : 2 * n] = _floats(velocity, n)
        self._state[:n] = _floats(estimate, n)

    def update(self, current: float | np.ndarray, velocity: float | np.ndarray) -> np.ndarray:
        """One control tick: τ̂dis[k] [N·m] from I[k] [A] (acting over the last interval) and θ̇[k] [rad/s]."""
        n = self.size
        out = np.empty(n)
        self._observe(*self._constants, self._state, _array(current, n), _array(velocity, n), self._no_torque, out)
        return out

    def update_floats(self, current: list[float], velocity: list[float]) -> list[float]:
        """:meth:`update` on lists of :attr:`size` Python floats, returning floats."""
        return self.update(current, velocity).tolist()

    @classmethod
    def for_arm(
        cls, params: RobotParams, cutoff: float | np.ndarray = DEFAULT_DOB_CUTOFF, period: float = DEFAULT_PERIOD
    ) -> DisturbanceObserver:
        """The DOB of the three arm motors with the nominal rotor inertias and torque constants of ``params``."""
        return cls(
            [a.rotor_inertia for a in params.arm], [a.torque_constant for a in params.arm], cutoff=cutoff, period=period
        )


class ReactionTorqueObserver(DisturbanceObserver):
    """Reaction torque observer of eq 24-25: τ̂reac = g/(s+g)·(Ktn·I − Mn·θ̈ − τint − F − D·θ̇) [N·m].

    See the module docstring for the definition of the reaction torque and the discretisation.

    Args:
        inertia: nominal inertia Mn [kg·m²].
        torque_constant: nominal torque constant Ktn [N·m/A].
        viscous_friction: D [N·m·s/rad], ≥ 0.
        cutoff: g_reac [rad/s], below π/period.
        period: sampling period Ts [s].
    """

    def __init__(
        self,
        inertia: float | np.ndarray,
        torque_constant: float | np.ndarray,
        viscous_friction: float | np.ndarray = 0.0,
        cutoff: float | np.ndarray = DEFAULT_RTOB_CUTOFF,
        period: float = DEFAULT_PERIOD,
    ) -> None:
        super().__init__(inertia, torque_constant, cutoff, period)
        self.viscous_friction = _per_joint("viscous_friction", viscous_friction, self.size, allow_zero=True)
        self._state = np.zeros(3 * self.size)  # τ̂ [N·m], θ̇[k−1] [rad/s], known torque at k−1 [N·m]
        self._known_primed = False
        self._react = _kernels().reaction_torque

    def reset(self, velocity: float | np.ndarray = 0.0, estimate: float | np.ndarray = 0.0) -> None:
        """Restart at a known velocity [rad/s] with a given estimate [N·m] (both default to 0)."""
        super().reset(velocity, estimate)
        self._known_primed = False

    def update(
        self,
        current: float | np.ndarray,
        velocity: float | np.ndarray,
        interactive_torque: float | np.ndarray | None = None,
        friction: float | np.ndarray | None = None,
    ) -> np.ndarray:
        """One control tick: τ̂reac[k] [N·m].

        Args:
            current: I[k], the current that acted over the last interval [A].
            velocity: θ̇[k] [rad/s].
            interactive_torque: τint[k] [N·m] (e.g. :func:`interactive_torque`); ``None`` means 0.
            friction: other known friction F[k] (e.g. Coulomb) [N·m]; ``None`` means 0.
        """
        n = self.size
        zero = self._no_torque
        tau_int = zero if interactive_torque is None else _array(interactive_torque, n)
        known = zero if friction is None else _array(friction, n)
        out = np.empty(n)
        self._react(
            *self._constants, self.viscous_friction, self._state, self._known_primed, _array(current, n),
            _array(velocity, n), tau_int, known, out,
        )  # fmt: skip
        self._known_primed = True
        return out

    def update_floats(  # type: ignore[override]
        self,
        current: list[float],
        velocity: list[float],
        interactive_torque: list[float] | None = None,
        friction: list[float] | None = None,
    ) -> list[float]:
        """:meth:`update` on lists of :attr:`size` Python floats, returning floats."""
        return self.update(current, velocity, interactive_torque, friction).tolist()

    @classmethod
    def for_arm(
        cls, params: RobotParams, cutoff: float | np.ndarray = DEFAULT_RTOB_CUTOFF, period: float = DEFAULT_PERIOD
    ) -> ReactionTorqueObserver:
        """The RTOB of the three arm motors with the nominal rotor inertias, torque constants and frictions."""
        return cls(
            [a.rotor_inertia for a in params.arm],
            [a.torque_constant for a in params.arm],
            [a.viscous_friction for a in params.arm],
            cutoff=cutoff,
            period=period,
        )


class BodyAngleEstimator(_Stateful):
    """The body angle and rate from an inclinometer and a gyro: a complementary filter that learns the gyro's bias.

    Not in the paper (eq 40 reads θ0 from its sensors as they are). An accelerometer-based inclinometer reads the
    apparent vertical, tilted by atan(ẍ/g) while the robot accelerates, and the controller cannot use that reading
    as the body angle: the wheel's absolute angle is its encoder plus θ0, so a wheel acceleration ẍ makes the wheel
    look ẍ/g behind, and eq 47's position loop answers with R·K_p·ẍ/g more: a loop gain of R·K_p/g ≈ 18, and the
    current saturates within 35 ms (``tests/test_controller.py``). The estimator trusts the gyro above ω and the
    inclinometer below it:

        e = θ_incl + atan2(a, g) − θ̂,   ḃ = −ω²·e,   θ̂' = (θ̇_gyro − b) + 2ζω·e,

    i.e. θ̂ = (2ζωs + ω²)/(s² + 2ζωs + ω²)·θ_incl + s²/(s² + 2ζωs + ω²)·(θ̇_gyro/s): the two paths add up to one, and
    a constant gyro bias b is learnt instead of integrated. a is the horizontal acceleration the inclinometer is
    known to feel (the drive's commanded ẍ for an accelerometer, 0 for an angle sensor). Each tick integrates the
    bias-corrected rate by the trapezoidal rule over the last period, then corrects with e (semi-implicit Euler).

    Args:
        crossover: ω [rad/s], below π/period.
        period: sampling period Ts [s].
        damping: ζ of the error dynamics (critically damped by default).
        gravity: g [m/s²] for the apparent-vertical correction.

    Raises:
        ValueError: a non-positive crossover, period, damping or gravity, or a crossover above Nyquist.
    """

    def __init__(
        self, crossover: float, period: float = DEFAULT_PERIOD, damping: float = 1.0, gravity: float = 9.81
    ) -> None:
        self.period = _period(period)
        self.crossover = float(_cutoff(crossover, 1, self.period)[0])
        if not (math.isfinite(damping) and damping > 0.0 and math.isfinite(gravity) and gravity > 0.0):
            raise ValueError(f"damping and gravity must be positive, got {damping!r} and {gravity!r}")
        self.damping, self.gravity = float(damping), float(gravity)
        self._gains = (2.0 * damping * self.crossover, self.crossover**2)
        self._state = np.zeros(3)  # θ̂ [rad], gyro bias b [rad/s], last corrected rate [rad/s]
        self._step = _kernels().body_angle

    @property
    def gyro_bias(self) -> float:
        """The gyro bias learnt so far [rad/s]."""
        return float(self._state[1])

    def reset(self, angle: float, rate: float = 0.0, gyro_bias: float = 0.0) -> None:
        """Start at an angle [rad] and corrected rate [rad/s] with a known gyro bias [rad/s].

        The next :meth:`update` is the sample one period later.
        """
        self._state[:] = (angle, gyro_bias, rate)

    def update(self, inclination: float, gyro_rate: float, acceleration: float = 0.0) -> tuple[float, float]:
        """One tick, one period after the last: (θ̂ [rad], θ̇ [rad/s]).

        Args:
            inclination: the inclinometer's reading [rad].
            gyro_rate: the gyro's reading [rad/s].
            acceleration: the horizontal acceleration the inclinometer feels [m/s²] (0 for an angle sensor).
        """
        k_angle, k_bias = self._gains
        return self._step(self.period, k_angle, k_bias, self.gravity, self._state, inclination, gyro_rate, acceleration)


def interactive_torque(robot: TwmmRobot, q_body_arm: np.ndarray, v_body_arm: np.ndarray) -> np.ndarray:
    """τint of the arm joints: gravity + Coriolis/centrifugal torques of the rigid nominal model [N·m].

    Evaluated with ``pin.nonLinearEffects`` (RNEA at zero acceleration) at the given angles, with the base and
    wheel at rest; pass the measured (motor-side) arm angles and rates.

    Args:
        robot: the nominal model.
        q_body_arm: (θ0, θ1, θ2, θ3) [rad].
        v_body_arm: (θ̇0, θ̇1, θ̇2, θ̇3) [rad/s].

    Returns:
        (τint1, τint2, τint3) [N·m].
    """
    q_body_arm = np.asarray(q_body_arm, dtype=float)
    v_body_arm = np.asarray(v_body_arm, dtype=float)
    if q_body_arm.shape != (4,) or v_body_arm.shape != (4,):
        raise ValueError(f"q_body_arm and v_body_arm must have shape (4,), got {q_body_arm.shape}, {v_body_arm.shape}")
    q = robot.configuration(q_body_arm)
    v = np.zeros(robot.model.nv)
    v[robot.v_body_arm] = v_body_arm
    return pin.nonLinearEffects(robot.model, robot.data, q, v)[robot.v_arm].copy()
