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

The bound is reached here by a controller that knows the linear model exactly. :func:`design_plant_loop` builds
one that a robot can run on top of another controller (:class:`~wbc_twmm.enhanced.EnhancedController`'s ``lqg``):
the LQ gain on the closed loop of the plant and that controller, on a Kalman filter of the plant alone fed by the
sensors and the currents applied (so it does not depend on how the inner controller computes them), the inner
controller's own states read as they are. Its measured effect is in ``docs/enhanced.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are, solve_discrete_lyapunov

from .bound import PLATE_UNDER_WHEEL, EdgeSystem, PlantModel, _plant_on_plate
from .model import TwmmRobot
from .plant import Command, SensorParams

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
        A, B: the system they were designed on (the filter's model).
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
    A: np.ndarray
    B: np.ndarray


def kalman_gain(A: np.ndarray, C: np.ndarray, W: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The steady Kalman filter of x' = A·x + w, y = C·x + v (covariances W, V per tick): (S, L).

    S: the a-priori error covariance, from the filter Riccati equation (the dual of the control one); L: the
    measurement update's gain, x̂⁺ = x̂⁻ + L·(y − C·x̂⁻). A 1e-24 floor on W keeps the equation regular where the
    edges (rank one) do not reach.
    """
    S = solve_discrete_are(A.T, C.T, W + 1e-24 * np.eye(A.shape[0]), V)
    return S, S @ C.T @ np.linalg.inv(C @ S @ C.T + V)


def output_feedback_cost(
    system: EdgeSystem,
    Cy: np.ndarray,
    variances: np.ndarray,
    weights: tuple[float, float],
    effort: float,
    limits: np.ndarray,
    neutral: int | None,
    edge_rate: float = EDGE_RATE,
) -> OutputFeedback:
    """The LQG optimum of Σ (w_x·z_x² + w_z·z_z²) + uᵀRu per edge with the sensors ``Cy`` (module docstring).

    R = effort·diag(1/I_max²) as in :func:`wbc_twmm.bound.optimal_cost`; ``Cy`` on the plant states (the shaping
    and filter states are not measured). ``neutral``: for the plant alone, the index of the wheel angle in the
    system's state, which only the wheel encoder reads (nothing depends on it): the LQ gain is that of the system
    without it (the optimum does not depend on it, so its column is zero), and the costs are those of the loop
    without its drift. ``None`` when every state matters (a closed loop whose controller reads the wheel angle).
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
    S, L = kalman_gain(A, C, W, V)
    posterior = S - L @ C @ S
    Wr = W[np.ix_(rest, rest)]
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
    return OutputFeedback(edge, noise, total, float(formula), weighted, K, L, closed, A, B)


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
class PlantLoopDesign:
    """An LQG loop whose estimator models the plant alone (:func:`design_plant_loop`).

    The estimator reads the sensors and the currents applied (inner controller's plus the loop's), so it does
    not depend on how the inner controller computes them; the gain acts on the closed loop's state, the inner
    controller's states read as they are.

    Attributes:
        A, B, C, L: the plant with the edge's shaping state (x_p, y) and, if modelled, the friction's equivalent
            wheel current; its current input, the sensors, the Kalman gain.
        K: the LQ gain on the closed loop's state [plant (kept), controller, shaping, filters].
        plant_rows: where x_p's entries sit in the closed loop's state; latched_rows: the latched currents'.
        controller_rows: the entries of the inner controller's state vector the closed loop keeps (they follow
            the plant's in the closed loop's state; a state nothing changes or reads is left out).
        equilibrium: the closed loop's state at the equilibrium (kept entries), readings: the sensors there,
        currents: the equilibrium currents [A].
        cog: C_cog on x_p [m per unit state]; filter: the output filters' (A, B).
        inputs: the currents the loop adds to (indices in arm 1-3, wheel).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L: np.ndarray
    K: np.ndarray
    plant_rows: np.ndarray
    latched_rows: np.ndarray
    controller_rows: np.ndarray
    equilibrium: np.ndarray
    readings: np.ndarray
    currents: np.ndarray
    cog: np.ndarray
    filter: tuple[np.ndarray, np.ndarray]
    inputs: tuple[int, ...]


def design_plant_loop(
    make_controller,
    robot: TwmmRobot,
    weights: tuple[float, float],
    effort: float,
    inputs: tuple[int, ...] = (0, 1, 2),
    force_noise: float = 0.0,
    friction_noise: float = 0.0,
) -> PlantLoopDesign:
    """The LQ gain on the closed loop with ``make_controller``'s controller, on a Kalman filter of the plant alone.

    The gain: :func:`wbc_twmm.bound.optimal_cost` on :func:`wbc_twmm.bound.closed_loop_system` (sliding regime).
    The filter: the plant model of :func:`wbc_twmm.bound.linearise_plant` (wheel angle kept) with the edge's
    shaping state, the sensors of :func:`measurement_model` with their noise (:func:`noise_variances`), the edges
    as process noise, and ``force_noise`` [rad/s per tick]: white noise the filter assumes on every link and
    motor velocity besides the edges (a filter that trusts the model alone reads any mismatch as an edge).
    ``friction_noise`` [A per tick] > 0: the filter also estimates the passive joint's friction torque, as an
    equivalent wheel current (it acts between wheel and body as the wheel motor does), a random walk driven by
    white noise of this standard deviation: at rest it is a 20 N·m·s/rad damper, while driving a constant torque
    (:func:`wbc_twmm.bound.sliding`), and a filter with either model alone reads the other as motion.
    """
    from .bound import (  # noqa: PLC0415
        closed_loop_system,
        current_limits,
        edge_system,
        high_pass_filter,
        linearise_plant,
        optimal_cost,
        sliding,
    )

    plant_robot = sliding(robot)
    loop = closed_loop_system(make_controller, plant_robot)
    system = loop.system
    limits = current_limits(robot)
    chosen = list(inputs)
    part = EdgeSystem(system.A, system.B[:, chosen], system.Cz, system.x0, system.n_plant)
    _, K = optimal_cost(part, weights, effort, limits[chosen])
    model = linearise_plant(plant_robot, wheel_angle=True)
    edge = edge_system(model, plant_robot)
    n = model.A.shape[0] + 1  # plant and shaping state
    A, B = edge.A[:n, :n], edge.B[:n]
    Cy = measurement_model(plant_robot, model)
    C = np.hstack([Cy, np.zeros((Cy.shape[0], 1))])
    W = EDGE_RATE * np.outer(edge.x0[:n], edge.x0[:n])
    n_state = model.keep.size
    W[range(n_state // 2, n_state), range(n_state // 2, n_state)] += force_noise**2  # the velocities
    if friction_noise > 0.0:
        A = np.block([[A, B[:, 3:4]], [np.zeros((1, n)), np.ones((1, 1))]])
        B = np.vstack([B, np.zeros((1, B.shape[1]))])
        C = np.hstack([C, np.zeros((C.shape[0], 1))])
        W = np.block([[W, np.zeros((n, 1))], [np.zeros((1, n)), np.full((1, 1), friction_noise**2)]])
    V = np.diag(noise_variances())
    _, L = kalman_gain(A, C, W, V)
    n_plant = loop.n_plant
    plant_rows = np.searchsorted(loop.keep, model.keep)
    latched_rows = np.searchsorted(loop.keep, np.arange(n_plant - 4, n_plant))
    plant = _plant_on_plate(plant_robot, PLATE_UNDER_WHEEL)
    plant.load_state_vector(loop.equilibrium[:n_plant])
    m = plant.measure()
    readings = np.array([*m.motor_angles, m.wheel_angle, m.body_angle, m.body_rate])
    fa, fb, _, _ = high_pass_filter(model.period)
    return PlantLoopDesign(
        A,
        B,
        C,
        L,
        K,
        plant_rows,
        latched_rows,
        loop.keep[loop.keep >= n_plant] - n_plant,
        loop.equilibrium[loop.keep],
        readings,
        loop.equilibrium[n_plant - 4 : n_plant],
        model.C,
        (fa, fb[:, 0]),
        tuple(chosen),
    )


class PlantLqgLoop:
    """The running filter and gain of a :class:`PlantLoopDesign` (state: x̂⁻ of the plant, the output filters)."""

    def __init__(self, design: PlantLoopDesign) -> None:
        self.design = design
        self._prior = np.zeros(design.A.shape[0])
        self._posterior = self._prior.copy()
        self._filters = np.zeros((2, design.filter[0].shape[0]))

    def correct(self, readings: np.ndarray, controller_state: np.ndarray, latched: np.ndarray) -> np.ndarray:
        """The measurement update; the added currents from the gain on the closed loop's estimated state.

        ``controller_state``: the inner controller's state before this tick's update; ``latched``: the currents
        applied over the last period (the plant's latched currents).
        """
        d = self.design
        self._posterior = self._prior + d.L @ (readings - d.readings - d.C @ self._prior)
        x = np.zeros(d.K.shape[1])
        n_kept = d.equilibrium.size
        n_state = d.cog.shape[1]
        x[d.plant_rows] = self._posterior[:n_state]
        x[d.latched_rows] = latched - d.currents
        n_controller = d.controller_rows.size
        x[n_kept - n_controller : n_kept] = controller_state[d.controller_rows] - d.equilibrium[n_kept - n_controller :]
        x[n_kept] = self._posterior[n_state]
        x[n_kept + 1 :] = self._filters.ravel()
        return -d.K @ x

    def advance(self, total: np.ndarray) -> None:
        """The time update with the currents applied this period (arm 1-3, wheel) [A]."""
        d = self.design
        fa, fb = d.filter
        cog = d.cog @ self._posterior[: d.cog.shape[1]]
        self._filters = self._filters @ fa.T + np.outer(cog, fb)
        self._prior = d.A @ self._posterior + d.B @ (total - d.currents)

    def state_vector(self) -> np.ndarray:
        """[x̂⁻, the filters' states] (a copy)."""
        return np.concatenate([self._prior, self._filters.ravel()])

    def load_state_vector(self, state: np.ndarray) -> None:
        """Restore a :meth:`state_vector`."""
        n = self._prior.size
        self._prior = np.array(state[:n], dtype=float)
        self._filters = np.array(state[n:], dtype=float).reshape(self._filters.shape)


def simulate_output_feedback(
    model: PlantModel,
    result: OutputFeedback,
    robot: TwmmRobot,
    terrain,
    speed: float,
    duration: float,
    start: float = -0.5,
    sensors: SensorParams | None = None,
) -> dict[str, np.ndarray]:
    """The optimal output-feedback (LQG) controller on the nonlinear plant, rolling at ``speed`` over ``terrain``.

    The counterpart of :func:`wbc_twmm.bound.simulate_full_information` that a robot could run: u = u* − K·x̂, x̂
    the Kalman filter's estimate of the deviation from the rolling reference, fed only by the plant's sensors
    (quantised encoders, ``sensors`` as simulated: ``SensorParams()`` by default) and the currents it commanded.
    ``model`` keeps the wheel angle (``linearise_plant(..., wheel_angle=True)``), ``result`` is
    :func:`output_feedback_cost` on its edge system. Returns the log arrays ``t``, ``cog`` (true COG about the axle
    [m]), ``x`` (axle position [m]) and ``currents`` [A].
    """
    from .bound import rolling_plant  # noqa: PLC0415 (bound imports nothing of this module)

    plant, reference = rolling_plant(
        model, robot, terrain, speed, start, SensorParams() if sensors is None else sensors
    )
    wheel = robot.joints["wheel"].idx_q
    Cy = measurement_model(robot, model)
    column = int(np.flatnonzero(model.keep == wheel)[0])
    equilibrium = _plant_on_plate(robot, PLATE_UNDER_WHEEL)
    equilibrium.load_state_vector(model.state)
    m = equilibrium.measure()
    readings = np.array([*m.motor_angles, m.wheel_angle, m.body_angle, m.body_rate])
    readings += Cy[:, column] * (reference[wheel] - model.state[wheel])  # the reference's wheel angle at the start
    n = result.K.shape[1]
    C = np.zeros((Cy.shape[0], n))
    C[:, : Cy.shape[1]] = Cy
    A, B = result.A, result.B
    substeps = round(model.period / plant.dt)
    ticks = int(round(duration / model.period))
    rows = np.empty((ticks, plant.truth_row_size))
    currents = np.empty((ticks, 4))
    prior = np.zeros(n)
    roll = Cy[:, column] * speed / robot.rolling_radius * model.period  # the readings' drift per tick, rolling
    for k in range(ticks):
        m = plant.measure()
        y = np.array([*m.motor_angles, m.wheel_angle, m.body_angle, m.body_rate]) - readings - k * roll
        posterior = prior + result.L @ (y - C @ prior)
        du = -result.K @ posterior
        u = model.currents + du
        command = Command(u[:3].copy(), float(u[3]))
        for _ in range(substeps):
            plant.step(command)
        plant.write_truth_row(rows[k])
        currents[k] = u
        prior = A @ posterior + B @ du
    truth = plant.truth_from_rows(rows)
    return {"t": truth["t"], "cog": truth["cog"], "x": truth["x_axle"][:, 0], "currents": currents}
