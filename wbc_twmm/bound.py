"""The bound: the least 1 Hz high-passed COG error any linear controller can reach under a plate edge (issue #17).

Derivation (``docs/enhanced.md`` has it in full):

1. **The plant alone, linearised** about standing upright by central finite differences through the real
   ``Plant.step`` (as :mod:`wbc_twmm.certificate` does for the closed loop), over one control period with the four
   motor currents as inputs held (zero-order hold): x[k+1] = A·x[k] + B·u[k] + E·w[k]. The robot's position
   along the floor and its wheel angle are left out (the floor is flat: no state depends on them).
2. **The plate edge as a disturbance**, from its geometry: a wheel of radius R meeting an edge of height h at speed
   v pivots about the corner for a time T = √(2Rh)/v. The contact normal, through the axle, tilts back by up to
   √(2h/R) and pushes the axle back; the floor under the wheel rises by h. So an edge is two inputs:
   - a horizontal force on the axle, F_x(t) = −P/τ·e^(−t/τ) with τ = T/2 and the impulse P = M·g·h/v (the
     horizontal momentum that climbing h at v costs: M·g·h = M·v·Δv). It enters as the impulse M⁻¹·e_x·F_x·Ts
     on the velocities, propagated over the period (Pinocchio's mass matrix of the plant's model);
   - the floor height, d(t) = h·(1 − e^(−t/τ)), through the plant's own contact: the derivative of the step with
     respect to the thickness of a plate under the wheel. In deviations from the equilibrium on top of the plate
     the wheel starts h too low while the floor's deviation −h·e^(−t/τ) decays.
   Both decays are one shaping state y (y[0] = 1, y[k+1] = e^(−Ts/τ)·y[k]). Leaving the plate is the same event
   with the signs reversed, so its cost is the same.
3. **The output**: the COG error (G_x, G_z) through the 1 Hz high-pass that :func:`wbc_twmm.scenarios.metrics`
   applies. There it is zero-phase (forward-backward, magnitude |H|²); here it is causal with the same magnitude,
   two cascaded 2nd-order Butterworth sections, so the energy of the filtered error is the same (Parseval).
4. **The bound**: with the full state known (plant, shaping and filter states: more than any sensor gives, and the
   edge's arrival known as it happens), the least Σ_k z[k]² + u[k]ᵀ·R·u[k] from the edge's initial state x0 is
   x0ᵀ·P·x0 with P from the discrete Riccati equation (``scipy.linalg.solve_discrete_are``). Its infimum over R → 0
   is the bound on the filtered error's energy per edge for *every* linear controller; with R chosen so that the
   currents stay within the amplifiers' limits it is the bound with these actuators.
5. **A controller's cost** under the same event: the closed loop of the plant and that controller, linearised
   through both step functions, run from the same initial state (:func:`closed_loop_cost`). The ratio of two costs
   is the ratio of the RMS errors that the edges cause in a run (edges far apart add energies).

The bound is on the plates' share of the error only: the drive's share is a known reference, which a two-degree-
of-freedom design can in principle take out entirely with a perfect model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from scipy.linalg import solve_discrete_are

from .certificate import closed_loop_step, linearise
from .model import TwmmRobot, load_robot
from .plant import Command, Plant, SensorParams
from .terrain import Terrain

PLATE_UNDER_WHEEL = 0.01
"""Thickness [m] of the wide plate the linearised robot stands on (the floor-height input is its thickness)."""

_IDEAL = SensorParams(motor_encoder_resolution=0.0, wheel_encoder_resolution=0.0)


@dataclass(frozen=True)
class Edge:
    """A plate edge met at speed v: height h [m], speed v [m/s] (the default floor's plates at mid-drive)."""

    height: float = 0.005
    speed: float = 0.6

    def __post_init__(self) -> None:
        for name in ("height", "speed"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"Edge.{name} must be positive, got {value!r}")

    def time_constant(self, radius: float) -> float:
        """τ = T/2 with T = √(2Rh)/v the time the wheel pivots about the corner [s]."""
        return 0.5 * math.sqrt(2.0 * radius * self.height) / self.speed

    def impulse(self, mass: float, gravity: float) -> float:
        """P = M·g·h/v [N·s]: the horizontal momentum climbing the edge costs."""
        return mass * gravity * self.height / self.speed


@dataclass(frozen=True)
class PlantModel:
    """The plant linearised over one control period (module docstring, step 1).

    Attributes:
        A, B: x[k+1] = A·x + B·u (u: arm currents 1-3, wheel current [A]).
        E_force: input of a horizontal force on the axle [N] held over the period.
        E_floor: input of the floor height [m].
        C: (G_x, G_z) rows [m per unit state].
        base_z: index of the axle height in x.
        keep: indices of the plant's state vector kept in x.
        state: the equilibrium plant state (full), currents: the equilibrium currents [A].
        period: control period [s].
    """

    A: np.ndarray
    B: np.ndarray
    E_force: np.ndarray
    E_floor: np.ndarray
    C: np.ndarray
    base_z: int
    keep: np.ndarray
    state: np.ndarray
    currents: np.ndarray
    period: float


def sliding(robot: TwmmRobot) -> TwmmRobot:
    """The robot without the passive joint's Coulomb friction: the regime of a driving robot.

    At rest the regularised Coulomb term linearises to a 20 N·m·s/rad damper between body and wheel
    (:mod:`wbc_twmm.certificate`); while the robot drives over the plates the wheel turns against the body and the
    term is a constant torque. The bound and the controllers' costs are computed in that regime.
    """
    p = robot.params
    return load_robot(replace(p, passive_joint=replace(p.passive_joint, coulomb=0.0)))


def _plant_on_plate(robot: TwmmRobot, thickness: float) -> Plant:
    return Plant(robot, terrain=Terrain([(-1.0, 2.0, thickness)]), sensors=_IDEAL)


def linearise_plant(
    robot: TwmmRobot, period: float = 1.0e-3, newton_steps: int = 8, wheel_angle: bool = False
) -> PlantModel:
    """The plant alone about standing upright, inputs the currents, by central differences (module docstring).

    ``wheel_angle``: keep the wheel's angle in x (a neutral state: nothing depends on it on a flat floor), so that
    the wheel encoder has a state to read (:mod:`wbc_twmm.lqg`).
    """
    plants = {s: _plant_on_plate(robot, PLATE_UNDER_WHEEL + s * 1e-6) for s in (-1, 0, 1)}
    plant = plants[0]
    substeps = round(period / plant.dt)
    n_full = plant.state_vector().size

    def step(x: np.ndarray, u: np.ndarray, which: int = 0) -> np.ndarray:
        p = plants[which]
        p.load_state_vector(np.concatenate([x, u]))
        command = Command(u[:3].copy(), float(u[3]))
        for _ in range(substeps):
            p.step(command)
        return p.state_vector()[: n_full - 4]

    full = plant.state_vector()
    x, u = full[:-4].copy(), full[-4:].copy()
    nv = robot.model.nv
    j = robot.joints
    neutral = [j["base_x"].idx_q] + ([] if wheel_angle else [j["wheel"].idx_q])  # flat floor: nothing depends on them
    keep = np.setdiff1d(np.arange(x.size), neutral)

    def jacobians(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ax, bu = np.empty((x.size, x.size)), np.empty((x.size, 4))
        for i in range(x.size):
            h = 1e-7 * max(1.0, abs(x[i]))
            e = np.zeros(x.size)
            e[i] = h
            ax[:, i] = (step(x + e, u) - step(x - e, u)) / (2 * h)
        for i in range(4):
            e = np.zeros(4)
            e[i] = 1e-4
            bu[:, i] = (step(x, u + e) - step(x, u - e)) / 2e-4
        return ax, bu

    for _ in range(newton_steps):  # an equilibrium: F(x, u) = x (least squares: the neutral directions)
        residual = step(x, u) - x
        if np.max(np.abs(residual)) < 1e-11:
            break
        ax, bu = jacobians(x, u)
        delta = np.linalg.lstsq(np.hstack([ax - np.eye(x.size), bu]), -residual, rcond=1e-10)[0]
        x, u = x + delta[: x.size], u + delta[x.size :]
    ax, bu = jacobians(x, u)
    floor = (step(x, u, 1) - step(x, u, -1)) / 2e-6
    # A horizontal force F on the axle held over the period: the velocity impulse M⁻¹·e_x·F·Ts, propagated by A.
    plant.load_state_vector(np.concatenate([x, u]))
    mass = pin.crba(robot.model, robot.model.createData(), plant.q.copy())
    mass = np.triu(mass) + np.triu(mass, 1).T
    impulse = np.zeros(x.size)
    impulse[nv + 3 : 2 * nv + 3] = np.linalg.solve(mass, np.eye(nv)[j["base_x"].idx_v]) * period
    force = ax @ impulse
    cog = np.empty((2, x.size))
    for i in range(x.size):
        h = 1e-7
        e = np.zeros(x.size)
        e[i] = h
        plant.load_state_vector(np.concatenate([x + e, u]))
        up = plant.truth().cog
        plant.load_state_vector(np.concatenate([x - e, u]))
        cog[:, i] = (up - plant.truth().cog) / (2 * h)
    sub = np.ix_(keep, keep)
    base_z = int(np.flatnonzero(keep == j["base_z"].idx_q)[0])
    return PlantModel(
        ax[sub], bu[keep], force[keep], floor[keep], cog[:, keep], base_z, keep, np.concatenate([x, u]), u, period
    )


def high_pass_filter(period: float, cutoff: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Discrete (A, B, C, D) of two cascaded 2nd-order Butterworth high-passes at ``cutoff`` [Hz].

    The cascade has the magnitude |H|² of the zero-phase filter of :func:`wbc_twmm.scenarios.high_pass`.
    """
    from scipy.signal import butter, tf2ss  # imported here: scipy.signal costs ~1.4 s, a plain run never needs it

    b, a = butter(2, cutoff, "highpass", fs=1.0 / period)
    a1, b1, c1, d1 = tf2ss(b, a)
    A = np.block([[a1, np.zeros((2, 2))], [b1 @ c1, a1]])
    B = np.vstack([b1, b1 @ d1])
    C = np.hstack([d1 @ c1, c1])
    D = d1 @ d1
    return A, B, C, D


@dataclass(frozen=True)
class EdgeSystem:
    """A linear system with the edge's shaping state and the output filter: x_a = [x, y, filter (x), filter (z)].

    Attributes:
        A, B: augmented dynamics and current input (B has no columns for a closed loop).
        Cz: rows of the filtered G_x and G_z error (the outputs the bound is about).
        x0: the augmented state right after the edge (module docstring, step 2).
        n_plant: size of x.
    """

    A: np.ndarray
    B: np.ndarray
    Cz: np.ndarray
    x0: np.ndarray
    n_plant: int


def _edge_inputs(robot: TwmmRobot, edge: Edge, parts: str) -> tuple[float, float, float]:
    """(τ [s], the force on the axle per unit shaping state [N], the rise h [m]) of ``parts`` of the edge."""
    if parts not in ("both", "force", "floor"):
        raise ValueError(f"parts must be 'both', 'force' or 'floor', got {parts!r}")
    tau = edge.time_constant(robot.params.wheel_radius)
    push = -edge.impulse(robot.total_mass, robot.params.gravity) / tau if parts != "floor" else 0.0
    return tau, push, edge.height if parts != "force" else 0.0


def _augment(
    A: np.ndarray,
    B: np.ndarray,
    disturbance: np.ndarray,
    C: np.ndarray,
    base_z: int,
    edge: tuple[float, float, float],
    period: float,
) -> EdgeSystem:
    """Append the shaping state (entering through ``disturbance``, decaying as e^(−Ts/τ)) and the filters on C·x."""
    tau, _, rise = edge
    n = A.shape[0]
    fa, fb, fc, fd = high_pass_filter(period)
    nf = fa.shape[0]
    size = n + 1 + 2 * nf
    augmented = np.zeros((size, size))
    augmented[:n, :n] = A
    augmented[:n, n] = disturbance
    augmented[n, n] = math.exp(-period / tau)
    Cz = np.zeros((2, size))
    for axis in range(2):
        rows = slice(n + 1 + axis * nf, n + 1 + (axis + 1) * nf)
        augmented[rows, rows] = fa
        augmented[rows, :n] = fb @ C[axis : axis + 1]
        Cz[axis, rows] = fc[0]
        Cz[axis, :n] = fd[0, 0] * C[axis]
    inputs = np.zeros((size, B.shape[1]))
    inputs[:n] = B
    x0 = np.zeros(size)
    x0[n] = 1.0
    x0[base_z] = -rise  # in deviations from the equilibrium on top of the plate the wheel starts h too low
    return EdgeSystem(augmented, inputs, Cz, x0, n)


def edge_system(model: PlantModel, robot: TwmmRobot, edge: Edge = Edge(), parts: str = "both") -> EdgeSystem:
    """The plant model under an edge; ``parts``: ``"both"``, ``"force"`` (the push) or ``"floor"`` (the rise)."""
    inputs = _edge_inputs(robot, edge, parts)
    _, push, rise = inputs
    disturbance = push * model.E_force - rise * model.E_floor  # F_x = push·y, floor deviation = −h·y
    return _augment(model.A, model.B, disturbance, model.C, model.base_z, inputs, model.period)


def optimal_cost(
    system: EdgeSystem, weights: tuple[float, float], effort: float, limits: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The full-information optimum of Σ (w_x·z_x² + w_z·z_z²) + Σ uᵀRu from x0: (Σ z² per axis [m²·tick], K).

    u = −K·x_a. R = effort·diag(1/I_max²): ``effort`` trades the filtered COG error [m²] against the currents
    relative to their limits. With ``weights`` (1, 0) the x cost is the least any controller reaches (for this
    effort), and likewise (0, 1) for z.
    """
    Q = weights[0] * np.outer(system.Cz[0], system.Cz[0]) + weights[1] * np.outer(system.Cz[1], system.Cz[1])
    Q[: system.n_plant, : system.n_plant] += 1e-12 * np.eye(system.n_plant)  # the free rolling speed: detectable
    R = effort * np.diag(1.0 / np.asarray(limits) ** 2)
    P = solve_discrete_are(system.A, system.B, Q, R)
    K = np.linalg.solve(R + system.B.T @ P @ system.B, system.B.T @ P @ system.A)
    z = response(system, system.A - system.B @ K)
    return (z**2).sum(axis=0), K


def current_limits(robot: TwmmRobot) -> np.ndarray:
    """The amplifiers' current limits [A] in the order of the plant's inputs: arm motors 1-3, then the wheel."""
    p = robot.params
    return np.array([*(a.current_limit for a in p.arm), p.wheel_motor.current_limit])


BOUND_EFFORTS = tuple(10.0**-k for k in range(4, 13))
"""Effort weights :func:`full_information_bound` tries, 1e-4 down to 1e-12 (below, the Riccati solver fails)."""


@dataclass(frozen=True)
class FullInformationBound:
    """The full-information bound at the least effort whose currents stay within their limits.

    Attributes:
        cost: Σ z² per edge [m²·tick] of the x-optimal controller in x and of the z-optimal one in z.
        effort: the effort weight R/diag(1/I_max²) they use.
        peak_current: the larger of their peak currents over the edge's response, relative to the limits (≤ 1).
    """

    cost: np.ndarray
    effort: float
    peak_current: float


def peak_currents(system: EdgeSystem, gain: np.ndarray, ticks: int = 3000) -> np.ndarray:
    """The largest |u| per input [A] of u = −K·x over the edge's response (the first ``ticks`` periods)."""
    x, peak = system.x0.copy(), np.zeros(gain.shape[0])
    closed = system.A - system.B @ gain
    for _ in range(ticks):
        peak = np.maximum(peak, np.abs(gain @ x))
        x = closed @ x
    return peak


def full_information_bound(
    system: EdgeSystem, limits: np.ndarray, efforts: tuple[float, ...] = BOUND_EFFORTS
) -> FullInformationBound:
    """The x- and z-optimal costs (:func:`optimal_cost`) at the least of ``efforts`` with the currents in ``limits``.

    Raises:
        ValueError: no effort keeps both optimal controllers' peak currents within the limits.
    """
    limits = np.asarray(limits, dtype=float)
    best = None
    for effort in sorted(efforts, reverse=True):
        (cost_x, gain_x), (cost_z, gain_z) = (optimal_cost(system, w, effort, limits) for w in ((1.0, 0.0), (0.0, 1.0)))
        peak = max(float(np.max(peak_currents(system, k) / limits)) for k in (gain_x, gain_z))
        if peak <= 1.0:
            best = FullInformationBound(np.array([cost_x[0], cost_z[1]]), effort, peak)
    if best is None:
        raise ValueError(f"full_information_bound: every effort in {efforts} exceeds the current limits {limits}")
    return best


def response(system: EdgeSystem, A_closed: np.ndarray, ticks: int = 20000) -> np.ndarray:
    """The filtered COG error (G_x, G_z) [m] of a closed loop x[k+1] = A_closed·x[k] from the edge, per tick."""
    if A_closed.shape != system.A.shape:
        raise ValueError(f"A_closed must have the augmented system's shape {system.A.shape}, got {A_closed.shape}")
    x = system.x0.copy()
    out = np.empty((ticks, 2))
    for k in range(ticks):
        out[k] = system.Cz @ x
        x = A_closed @ x
    return out


class _Offset:
    """A controller whose command has ``offset`` currents added (the closed loop's current input)."""

    def __init__(self, controller, offset: np.ndarray) -> None:
        self.controller, self.offset, self.gains = controller, offset, controller.gains
        self.state_vector, self.load_state_vector = controller.state_vector, controller.load_state_vector

    def update(self, m):
        command = self.controller.update(m)
        return Command(command.arm_currents + self.offset[:3], command.wheel_current + float(self.offset[3]))


@dataclass(frozen=True)
class ClosedLoop:
    """The plant with a controller, linearised under the edge (:func:`closed_loop_system`).

    Attributes:
        system: the closed loop with the edge's shaping state and the output filters; its B is the input of
            currents [A] added to the controller's command (arm 1-3, wheel).
        keep: indices of the closed loop's state vector (plant, then controller) kept in ``system``.
        equilibrium: that state vector at the equilibrium (full).
        n_plant: size of the plant's state vector.
    """

    system: EdgeSystem
    keep: np.ndarray
    equilibrium: np.ndarray
    n_plant: int


def _inert(jacobian: np.ndarray, inputs: np.ndarray, i: int) -> bool:
    """State ``i`` of a linearised loop stays as it is and acts on nothing: its row and column are those of I."""
    unit = np.eye(jacobian.shape[0])[i]
    return bool(np.all(jacobian[i] == unit) and np.all(jacobian[:, i] == unit) and not np.any(inputs[i]))


def closed_loop_system(
    make_controller: Callable[[TwmmRobot], object], robot: TwmmRobot, edge: Edge = Edge(), parts: str = "both"
) -> ClosedLoop:
    """The plant with a controller linearised about their common equilibrium, under the edge.

    Through both step functions (:func:`wbc_twmm.certificate.linearise`, as the certificate does), with the
    floor-height input and the horizontal force on the axle as the edge's inputs, and currents added to the
    controller's command as the input. ``make_controller`` builds it from the plant's model; it
    must stand still (``drive=None``).
    """
    model = linearise_plant(robot)
    plants = {s: _plant_on_plate(robot, PLATE_UNDER_WHEEL + s * 1e-6) for s in (-1, 0, 1)}
    plant = plants[0]
    controller = make_controller(robot)
    period = controller.gains.period
    plant.load_state_vector(model.state)
    linear = linearise(plant, controller)  # leaves the plant at the equilibrium x*
    x, J = linear.equilibrium, linear.jacobian
    floor = (closed_loop_step(plants[1], controller)(x) - closed_loop_step(plants[-1], controller)(x)) / 2e-6
    offset = np.zeros(4)
    shifted = closed_loop_step(plant, _Offset(controller, offset))
    currents = np.empty((x.size, 4))
    for i in range(4):
        offset[:] = 0.0
        offset[i] = 1e-4
        plus = shifted(x)
        offset[i] = -1e-4
        currents[:, i] = (plus - shifted(x)) / 2e-4
    offset[:] = 0.0
    mass = pin.crba(robot.model, robot.model.createData(), plant.q.copy())
    mass = np.triu(mass) + np.triu(mass, 1).T
    nv = robot.model.nv
    impulse = np.zeros(x.size)
    impulse[nv + 3 : 2 * nv + 3] = np.linalg.solve(mass, np.eye(nv)[robot.joints["base_x"].idx_v]) * period
    force = J @ impulse
    # The closed loop without the robot's position along the floor (nothing depends on it; the wheel angle stays:
    # the controller's odometry reads it), nor a controller state that nothing changes and nothing reads (a drive
    # integral whose gains are zero: a neutral mode no input reaches, which the Riccati equations cannot stabilise).
    inert = [i for i in range(plant.state_vector().size, x.size) if _inert(J, currents, i)]
    keep = np.setdiff1d(np.arange(x.size), [robot.joints["base_x"].idx_q, *inert])
    plant_rows = np.searchsorted(keep, model.keep)  # where the plant model's states sit in the closed loop's
    inputs = _edge_inputs(robot, edge, parts)
    _, push, rise = inputs
    C = np.zeros((2, keep.size))
    C[:, plant_rows] = model.C
    disturbance = push * force[keep] - rise * floor[keep]
    closed = _augment(J[np.ix_(keep, keep)], currents[keep], disturbance, C, plant_rows[model.base_z], inputs, period)
    plant.load_state_vector(x[: plant.state_vector().size])
    return ClosedLoop(closed, keep, x, plant.state_vector().size)


def closed_loop_cost(
    make_controller: Callable[[TwmmRobot], object],
    robot: TwmmRobot,
    edge: Edge = Edge(),
    parts: str = "both",
    ticks: int = 20000,
) -> np.ndarray:
    """Σ z² per axis [m²·tick] of the plant with a controller under the edge (module docstring, step 5).

    The closed loop of :func:`closed_loop_system` (the controller built by ``make_controller`` from the plant's
    model, standing still) run from the edge's initial state.
    """
    closed = closed_loop_system(make_controller, robot, edge, parts).system
    z = response(closed, closed.A, ticks)
    return (z**2).sum(axis=0)


def rolling_plant(
    model: PlantModel, robot: TwmmRobot, terrain: Terrain, speed: float, start: float, sensors: SensorParams
) -> tuple[Plant, np.ndarray]:
    """The plant at the model's equilibrium, rolling at ``speed`` from ``start`` [m] over ``terrain``.

    Returns the plant and the reference state (the plant's state vector without the latched currents: the
    equilibrium with the rolling speed; the robot's position and wheel angle as at the start).
    """
    plant = Plant(robot, terrain=terrain, sensors=sensors)
    plant.load_state_vector(model.state)
    j = robot.joints
    state = plant.state_vector()
    state[j["base_x"].idx_q] = start
    state[j["wheel"].idx_q] = start / robot.rolling_radius
    nv = robot.model.nv
    velocity_x, velocity_w = nv + 3 + j["base_x"].idx_v, nv + 3 + j["wheel"].idx_v
    state[velocity_x], state[velocity_w] = speed, speed / robot.rolling_radius
    reference = state[:-4].copy()
    state[j["base_z"].idx_q] += rigid_path_height(terrain, start, robot.params.wheel_radius) - PLATE_UNDER_WHEEL
    plant.load_state_vector(state)
    return plant, reference


def simulate_full_information(
    model: PlantModel,
    system: EdgeSystem,
    gain: np.ndarray,
    robot: TwmmRobot,
    terrain: Terrain,
    speed: float,
    duration: float,
    start: float = -0.5,
) -> dict[str, np.ndarray]:
    """The optimal full-information controller on the nonlinear plant, rolling at ``speed`` over ``terrain``.

    The bound's second method: u = u* − K·(x − x_ref) with x the plant's *true* state (this is the bound's oracle,
    not a controller a robot could run: no sensor gives the link rates or the axle height), the output filter run
    on the true COG error, and the shaping state left at zero (the controller does not know that an edge comes,
    only what it does to the state). x_ref rolls at ``speed``. Returns the log arrays ``t``, ``cog`` (true COG
    about the axle [m]), ``x`` (axle position [m]) and ``currents`` [A].
    """
    plant, reference = rolling_plant(model, robot, terrain, speed, start, _IDEAL)
    n_full = plant.state_vector().size
    j = robot.joints
    reference_z = reference[j["base_z"].idx_q] - PLATE_UNDER_WHEEL  # the axle's height over a floor at z = 0
    reference = reference[model.keep]
    radius = robot.params.wheel_radius
    fa, fb, fc, fd = high_pass_filter(model.period)
    nf = fa.shape[0]
    filters = np.zeros((2, nf))
    cog_ref = plant.truth().cog  # the equilibrium's COG: the filters start at rest
    substeps = round(model.period / plant.dt)
    ticks = int(round(duration / model.period))
    rows = np.empty((ticks, plant.truth_row_size))
    currents = np.empty((ticks, 4))
    n = model.keep.size
    for k in range(ticks):
        x = plant.state_vector()[: n_full - 4][model.keep] - reference
        axle_height = reference_z + rigid_path_height(terrain, float(plant.q[j["base_x"].idx_q]), radius)
        x[model.base_z] += reference[model.base_z] - axle_height  # the axle follows the floor under the wheel
        u = model.currents - gain[:, :n] @ x - gain[:, n + 1 :] @ filters.ravel()
        command = Command(u[:3].copy(), float(u[3]))
        for _ in range(substeps):
            plant.step(command)
        plant.write_truth_row(rows[k])
        currents[k] = u
        error = plant.truth().cog - cog_ref
        for axis in range(2):
            filters[axis] = fa @ filters[axis] + fb[:, 0] * error[axis]
    truth = plant.truth_from_rows(rows)
    return {"t": truth["t"], "cog": truth["cog"], "x": truth["x_axle"][:, 0], "currents": currents}


def rigid_path_height(terrain: Terrain, x: float, radius: float) -> float:
    """Height [m] of the floor under a rigid wheel of ``radius`` with its axle at ``x``.

    The plate tops, and the circles of ``radius`` about the plates' top corners that the axle follows while the
    wheel pivots on them.
    """
    height = 0.0
    for plate in terrain.plates:
        h = plate.thickness
        if plate.x_start <= x <= plate.x_end:
            return h
        for corner in (plate.x_start, plate.x_end):
            d = abs(x - corner)
            if d < radius:
                height = max(height, h + math.sqrt(radius * radius - d * d) - radius)
    return height
