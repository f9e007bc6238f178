"""The output-feedback bound: the least plate-edge COG error of any linear controller with the robot's sensors.

:mod:`wbc_twmm.bound` gives the full-information bound (the whole state known). Here the controller knows only
what the sensors give (issue #17), and the H2/LQG problem on the same linearisation answers what *any* linear
controller reading them can reach (``docs/enhanced.md`` has the derivation and the numbers):

1. **The plant and the edge**: :func:`wbc_twmm.bound.linearise_plant` (one control period, the four currents as
   held inputs) with the wheel angle kept, and :func:`wbc_twmm.bound.edge_system` (the edge's shaping state, the
   1 Hz high-pass filters on G_x and G_z): x_a[k+1] = A·x_a + B·u, z = C_z·x_a, an edge being x_a[0] = x0.
2. **The sensors**, y[k] = C_y·x_a[k] + v[k], read at the start of the tick: C_y by central differences of the
   plant's own :meth:`~wbc_twmm.plant.Plant.measure` (ideal readings) — the three motor encoders, the wheel encoder
   (relative to the body), the inclinometer and the gyro. The motor currents are the commanded input of the last
   tick, known to the controller: they say nothing about the state a linear model does not already know. The
   encoders' quantisation is uniform noise of variance q²/12 (q their resolution, ``SensorParams``); the simulated
   inclinometer and gyro are noise-free (``SensorParams``'s defaults), which the filter cannot take (its Riccati
   equation needs V > 0), so they get :data:`ANGLE_NOISE_FLOOR` and :data:`RATE_NOISE_FLOOR` (the bound's
   sensitivity to them is measured and printed by ``docs/enhanced_design.py``).
3. **The edges as process noise**: a run meets an edge every 1/ρ ticks (the default floor: 8 edges in 16 000
   ticks, ρ = 5·10⁻⁴); to the second moments a linear estimator sees, that is white noise w with covariance
   ρ·x0·x0ᵀ per tick. The H2 cost per tick divided by ρ is then the energy per edge, the measure
   :mod:`wbc_twmm.bound` uses: the edge's own response plus the sensor noise the loop turns into COG error
   between edges.
4. **Separation**: the optimal linear controller is the LQ gain of the control Riccati equation (as in the
   full-information bound) on the estimate of the Kalman filter (the filter Riccati equation,
   ``scipy.linalg.solve_discrete_are`` on the dual problem), in its current form (u[k] uses y[k], as the robot's
   controllers do). Its cost per tick is tr(P·W) + tr(Kᵀ(R + BᵀPB)K·Σ), Σ the filter's a-posteriori error
   covariance; :func:`output_feedback_cost` evaluates it instead on the closed loop of plant and estimator by a
   Lyapunov solve (the edge's response and the noise's share separately), which does not rely on the formula.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are, solve_discrete_lyapunov

from .bound import PLATE_UNDER_WHEEL, EdgeSystem, PlantModel, _plant_on_plate
from .model import TwmmRobot
from .plant import SensorParams

SENSORS = ("motor 1", "motor 2", "motor 3", "wheel", "inclinometer", "gyro")
"""The channels of :func:`measurement_model`, in order."""

ANGLE_NOISE_FLOOR = 1.0e-6
"""Standard deviation [rad] given to the simulated (noise-free) inclinometer: below the motor encoders' 2.3e-6."""

RATE_NOISE_FLOOR = 1.0e-5
"""Standard deviation [rad/s] given to the simulated (noise-free) gyro."""

EDGE_RATE = 8.0 / 16000.0
"""Edges per control tick on the default rough floor (4 plates in a 16 s run)."""


def sensor_matrix(robot: TwmmRobot, state: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """C_y of :data:`SENSORS` [per unit state] by central differences of the plant's ideal ``measure``.

    ``state``: a plant state vector (with the latched currents) to differentiate at; ``columns``: the entries of
    it that are the columns of C_y.
    """
    plant = _plant_on_plate(robot, PLATE_UNDER_WHEEL)

    def read(x: np.ndarray) -> np.ndarray:
        plant.load_state_vector(x)
        m = plant.measure()
        return np.array([*m.motor_angles, m.wheel_angle, m.body_angle, m.body_rate])

    C = np.empty((len(SENSORS), len(columns)))
    for k, i in enumerate(columns):
        h = 1e-7 * max(1.0, abs(state[i]))
        plus, minus = state.copy(), state.copy()
        plus[i] += h
        minus[i] -= h
        C[:, k] = (read(plus) - read(minus)) / (2 * h)
    return C


def measurement_model(robot: TwmmRobot, model: PlantModel) -> np.ndarray:
    """C_y of :data:`SENSORS` on the plant model's states (it must keep the wheel angle: ``wheel_angle=True``)."""
    if robot.joints["wheel"].idx_q not in model.keep:
        raise ValueError("model: the wheel encoder needs the wheel angle, linearise_plant(..., wheel_angle=True)")
    return sensor_matrix(robot, model.state, model.keep)


def noise_variances(
    sensors: SensorParams | None = None,
    angle_floor: float = ANGLE_NOISE_FLOOR,
    rate_floor: float = RATE_NOISE_FLOOR,
) -> np.ndarray:
    """Variances of :data:`SENSORS`: quantisation q²/12 for the encoders, the noise (at least the floors) else.

    ``sensors``: the plant's sensor model (``SensorParams()``, the simulated one, by default).
    """
    sensors = SensorParams() if sensors is None else sensors
    motor, wheel = sensors.motor_encoder_resolution, sensors.wheel_encoder_resolution
    angle = max(sensors.body_angle_noise, angle_floor)
    rate = max(sensors.body_rate_noise, rate_floor)
    return np.array([motor**2 / 12] * 3 + [wheel**2 / 12, angle**2, rate**2])


@dataclass(frozen=True)
class OutputFeedback:
    """Result of :func:`output_feedback_cost`.

    Attributes:
        edge: Σ z² per axis [m²·tick] of the closed loop's response to one edge (no sensor noise).
        noise: Σ z² per axis [m²·tick] the sensor noise causes per edge interval (its per-tick variance / ρ).
        total: edge + noise: the H2 cost per edge.
        formula: the separation formula's cost per edge, tr(P·W) + tr(Kᵀ(R + BᵀPB)K·Σ) over ρ (it includes the
            currents' uᵀRu and the weights; equal to :attr:`weighted` when the Lyapunov solve agrees).
        weighted: Σ w·z² + uᵀRu per edge from the Lyapunov solve (the number the formula predicts).
        K: the LQ gain (u = −K·x̂), L: the Kalman gain (x̂⁺ = x̂⁻ + L·(y − C_y·x̂⁻)).
        closed: the closed loop's matrix on [x_a without the wheel angle, e = x_a − x̂⁻].
    """

    edge: np.ndarray
    noise: np.ndarray
    total: np.ndarray
    formula: float
    weighted: float
    K: np.ndarray
    L: np.ndarray
    closed: np.ndarray


def output_feedback_cost(
    system: EdgeSystem,
    Cy: np.ndarray,
    variances: np.ndarray,
    weights: tuple[float, float],
    effort: float,
    limits: np.ndarray,
    neutral: int | None,
    edge_rate: float = EDGE_RATE,
    design_noise: np.ndarray | None = None,
) -> OutputFeedback:
    """The LQG optimum of Σ (w_x·z_x² + w_z·z_z²) + uᵀRu per edge with the sensors ``Cy`` (module docstring).

    R = effort·diag(1/I_max²) as in :func:`wbc_twmm.bound.optimal_cost`; ``Cy`` on the plant states (the shaping
    and filter states are not measured). ``neutral``: for the plant alone, the index of the wheel angle in the
    system's state, which only the wheel encoder reads (nothing depends on it): the LQ gain is that of the system
    without it (the optimum does not depend on it, so its column is zero), and the costs are those of the loop
    without its drift. ``None`` when every state matters (a closed loop whose controller reads the wheel angle).
    ``design_noise``: process-noise covariance per tick added to the edges' in the *filter's* design only (a
    robust filter, :func:`design_loop`); the costs are still those of the true noise (edges and sensors), and
    :attr:`OutputFeedback.formula` is then the separation formula of the filter's noise model.
    """
    A, B = system.A, system.B
    n = A.shape[0]
    C = np.zeros((Cy.shape[0], n))
    C[:, : Cy.shape[1]] = Cy
    rest = np.setdiff1d(np.arange(n), [] if neutral is None else [neutral])
    Q = weights[0] * np.outer(system.Cz[0], system.Cz[0]) + weights[1] * np.outer(system.Cz[1], system.Cz[1])
    Q[: system.n_plant, : system.n_plant] += 1e-12 * np.eye(system.n_plant)
    R = effort * np.diag(1.0 / np.asarray(limits) ** 2)
    Ar, Br, Qr = A[np.ix_(rest, rest)], B[rest], Q[np.ix_(rest, rest)]
    Pr = solve_discrete_are(Ar, Br, Qr, R)
    K = np.zeros((B.shape[1], n))
    K[:, rest] = np.linalg.solve(R + Br.T @ Pr @ Br, Br.T @ Pr @ Ar)
    W = edge_rate * np.outer(system.x0, system.x0)
    V = np.diag(variances)
    W_filter = W + (1e-24 * np.eye(n) if design_noise is None else design_noise)
    S = solve_discrete_are(A.T, C.T, W_filter, V)  # the a-priori error covariance
    L = S @ C.T @ np.linalg.inv(C @ S @ C.T + V)
    posterior = S - L @ C @ S
    Wr = W_filter[np.ix_(rest, rest)]
    formula = (np.trace(Pr @ Wr) + np.trace(K.T @ (R + Br.T @ Pr @ Br) @ K @ posterior)) / edge_rate
    # The closed loop on [x (without the wheel angle), e = x − x̂⁻]: x̂⁺ = x − e⁺, e⁺ = (I − LC)·e − L·v,
    # u = −K·x̂⁺, x' = A·x + B·u, e' = A·e⁺ (+ the edge, in both x and e).
    m = rest.size
    gain_e = np.eye(n) - L @ C
    closed = np.block([[Ar - Br @ K[:, rest], B[rest] @ K @ gain_e], [np.zeros((n, m)), A @ gain_e]])
    noise_in = np.vstack([-B[rest] @ K @ L, -A @ L])
    u_rows = np.hstack([-K[:, rest], K @ gain_e])
    z_rows = np.hstack([system.Cz[:, rest], np.zeros((2, n))])
    x0 = np.concatenate([system.x0[rest], system.x0])  # the edge is unknown: x̂⁻ = 0, e = x0
    edge_cov = solve_discrete_lyapunov(closed, np.outer(x0, x0))  # Σ_k x[k]·x[k]ᵀ of the edge's response
    noise_cov = solve_discrete_lyapunov(closed, noise_in @ V @ noise_in.T)  # stationary covariance per tick
    edge = np.einsum("ij,jk,ik->i", z_rows, edge_cov, z_rows)
    noise = np.einsum("ij,jk,ik->i", z_rows, noise_cov, z_rows) / edge_rate
    kl = K @ L
    effort_edge = np.trace(u_rows.T @ R @ u_rows @ edge_cov)
    effort_noise = (np.trace(u_rows.T @ R @ u_rows @ noise_cov) + np.trace(kl.T @ R @ kl @ V)) / edge_rate
    total = edge + noise
    state_cost = np.trace(Qr @ edge_cov[:m, :m]) + np.trace(Qr @ noise_cov[:m, :m]) / edge_rate
    weighted = float(state_cost + effort_edge + effort_noise)
    return OutputFeedback(edge, noise, total, float(formula), weighted, K, L, closed)


def simulate_linear(
    system: EdgeSystem,
    result: OutputFeedback,
    Cy: np.ndarray,
    variances: np.ndarray,
    ticks: int,
    seed: int = 0,
    edge: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The second method: the LQG loop run tick by tick on the linear model, with uniform sensor noise.

    One edge at tick 0 (``edge``; else none); each channel's noise is uniform with the variance of ``variances``
    (the encoders' quantisation error is uniform). Returns the filtered COG error (G_x, G_z) [m] and the currents
    [A] per tick.
    """
    rng = np.random.default_rng(seed)
    n = system.A.shape[0]
    C = np.zeros((Cy.shape[0], n))
    C[:, : Cy.shape[1]] = Cy
    half = np.sqrt(3.0 * np.asarray(variances))
    x = system.x0.copy() if edge else np.zeros(n)
    prior = np.zeros(n)
    out, currents = np.empty((ticks, 2)), np.empty((ticks, system.B.shape[1]))
    noise = rng.uniform(-half, half, size=(ticks, half.size))
    for k in range(ticks):
        out[k] = system.Cz @ x
        posterior = prior + result.L @ (C @ x + noise[k] - C @ prior)
        currents[k] = -result.K @ posterior
        x = system.A @ x + system.B @ currents[k]
        prior = system.A @ posterior + system.B @ currents[k]
    return out, currents


__all__ = [
    "ANGLE_NOISE_FLOOR",
    "EDGE_RATE",
    "OutputFeedback",
    "RATE_NOISE_FLOOR",
    "SENSORS",
    "measurement_model",
    "noise_variances",
    "output_feedback_cost",
    "simulate_linear",
]


@dataclass(frozen=True)
class LoopDesign:
    """An LQG loop on top of a controller: its estimator and gain, designed on the linearised closed loop.

    Attributes:
        A, B, drive: the closed loop of plant and controller (:func:`wbc_twmm.bound.closed_loop_system`) with the
            edge's shaping state and the output filters; B: the added currents it acts with; drive: the input of
            the controller's drive sample.
        C: the sensors (:data:`SENSORS`) on its states; readings: their values at the equilibrium.
        K: u = −K·x̂⁺; L: x̂⁺ = x̂⁻ + L·(y − C·x̂⁻).
        inputs: the currents it adds to (indices in arm 1-3, wheel).
        predicted: the linear loop's Σ z² per edge [m²·tick] (edge and sensor noise), G_x and G_z.
    """

    A: np.ndarray
    B: np.ndarray
    drive: np.ndarray
    C: np.ndarray
    readings: np.ndarray
    K: np.ndarray
    L: np.ndarray
    inputs: tuple[int, ...]
    predicted: np.ndarray


def design_loop(
    make_controller,
    robot: TwmmRobot,
    weights: tuple[float, float],
    effort: float,
    inputs: tuple[int, ...] = (0, 1, 2),
    sensors: SensorParams | None = None,
    force_noise: float = 0.0,
    sensor_scale: float = 1.0,
) -> LoopDesign:
    """The LQG loop (module docstring, steps 2-4) on the closed loop of the plant ``robot`` and ``make_controller``.

    ``make_controller(robot)`` builds the inner controller standing still; the plant is ``robot`` in the sliding
    regime (:func:`wbc_twmm.bound.sliding`), as in the bound. ``force_noise`` [rad/s per tick]: the standard
    deviation of white noise the filter assumes on every link and motor velocity besides the edges (a robust
    filter: an estimator that trusts the model alone reads any mismatch as an edge; 0: the optimal filter);
    ``sensor_scale``: the sensors' noise variances multiplied by it (a slower filter; 1: the sensors' own).
    The edge's push is seen by the sensors in the tick it starts (:attr:`wbc_twmm.bound.ClosedLoop.seen`), so
    the sensor rows read the shaping state through it.
    """
    from .bound import closed_loop_system, sliding  # noqa: PLC0415 (bound imports nothing of this module)

    plant_robot = sliding(robot)
    loop = closed_loop_system(make_controller, plant_robot)
    system = loop.system
    limits = np.array([a.current_limit for a in robot.params.arm] + [robot.params.wheel_motor.current_limit])
    chosen = list(inputs)
    part = EdgeSystem(system.A, system.B[:, chosen], system.Cz, system.x0, system.n_plant)
    columns = loop.keep[loop.keep < loop.n_plant]
    Cy = sensor_matrix(plant_robot, loop.equilibrium[: loop.n_plant], columns)
    variances = sensor_scale * noise_variances(sensors)
    C = np.zeros((len(SENSORS), system.A.shape[0]))
    C[:, : Cy.shape[1]] = Cy
    C[:, loop.keep.size] = Cy @ loop.seen[: Cy.shape[1]]  # the shaping state, read through the push it makes
    n_plant = loop.n_plant - 4  # without the latched currents
    velocities = [k for k, i in enumerate(loop.keep) if n_plant // 2 <= i < n_plant]
    extra = np.zeros_like(system.A)
    extra[velocities, velocities] = force_noise**2
    result = output_feedback_cost(part, C, variances, weights, effort, limits[chosen], None, design_noise=extra)
    plant = _plant_on_plate(plant_robot, PLATE_UNDER_WHEEL)
    plant.load_state_vector(loop.equilibrium[: loop.n_plant])
    m = plant.measure()
    readings = np.array([*m.motor_angles, m.wheel_angle, m.body_angle, m.body_rate])
    return LoopDesign(part.A, part.B, loop.drive, C, readings, result.K, result.L, tuple(chosen), result.total)


class LqgLoop:
    """The running estimator and gain of a :class:`LoopDesign` (its state: the a-priori estimate x̂⁻)."""

    def __init__(self, design: LoopDesign) -> None:
        self.design = design
        self._prior = np.zeros(design.A.shape[0])
        self._posterior = self._prior.copy()

    def correct(self, readings: np.ndarray) -> np.ndarray:
        """The measurement update on this tick's sensor readings (:data:`SENSORS`); returns the added currents."""
        d = self.design
        self._posterior = self._prior + d.L @ (readings - d.readings - d.C @ self._prior)
        return -d.K @ self._posterior

    def advance(self, applied: np.ndarray, drive: tuple[float, float, float, float]) -> None:
        """The time update with the added currents as applied and the inner controller's drive sample."""
        d = self.design
        self._prior = d.A @ self._posterior + d.B @ applied + d.drive @ np.asarray(drive)

    def state_vector(self) -> np.ndarray:
        """x̂⁻ (a copy)."""
        return self._prior.copy()

    def load_state_vector(self, state: np.ndarray) -> None:
        """Restore a :meth:`state_vector`."""
        self._prior = np.array(state, dtype=float)
