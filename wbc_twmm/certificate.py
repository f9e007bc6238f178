"""Closed-loop certificate: eigenvalues of plant + controller linearised about the upright pose.

The closed loop is a discrete-time map over one control period: x[k+1] = F(x[k]), with x the plant's state
(link and motor positions and velocities, the latched currents) and the controller's (observer states, the
wheel's integrated command). :func:`linearise` (used by :func:`closed_loop_eigenvalues` and by
:func:`wbc_twmm.bound.closed_loop_cost`) runs the real ``Plant.step`` and ``WholeBodyController.update``
(sensor quantisation off). It starts from the plant's static pose with the motors
holding the springs' preload, lets the observers converge on that frozen measurement, then solves F(x*) = x* by
Newton steps (least squares: the loop has neutral directions, e.g. where the robot stands along the floor) and
differentiates F at x* by central finite differences. The loop is stable when every eigenvalue of ∂F/∂x lies
inside the unit circle (eigenvalues on it are neutral modes, counted as ``marginal``); the continuous-time
equivalents s = ln(z)/Ts are reported too. Linearising at a settled *simulated* state would not do: an unstable
loop saturates its currents, and the saturation hides the instability from the derivative.

The certificate describes small motions about standing still. There the passive joint's regularised Coulomb
friction (0.2 N·m over 0.01 rad/s, between body and wheel) linearises to a 20 N·m·s/rad damper between the two,
in parallel with the wheel motor; while the robot drives it is a ±0.2 N·m torque, which the wheel's DOB takes out.
The drive modes hardly depend on it (default gains, slowest −0.540 ± 1.03j s⁻¹ with the Coulomb term and
−0.541 ± 1.03j s⁻¹ without), the modes of the arm do (with RRC −4.0 ± 26.9j s⁻¹ with it, −4.3 ± 11.6j s⁻¹
without); pass a plant without the Coulomb term as ``plant_robot`` to see the sliding regime.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .controller import WholeBodyController
from .model import TwmmRobot
from .plant import Command, Plant, SensorParams


class UnstableGainsWarning(UserWarning):
    """The closed-loop certificate found an eigenvalue outside the unit circle."""


@dataclass(frozen=True)
class Certificate:
    """Result of :func:`closed_loop_eigenvalues`.

    Attributes:
        eigenvalues: discrete-time eigenvalues z of ∂F/∂x, sorted by decreasing modulus.
        continuous: s = ln(z)/Ts [1/s] in the same order.
        spectral_radius: max |z|.
        stable: no |z| exceeds 1 + tolerance.
        marginal: eigenvalues with |z| within ``tolerance`` of 1 (neutral modes: e.g. the wheel's creep against
            the floor, or the robot's position when no drive-position feedback is used).
        equilibrium_residual: ‖F(x*) − x*‖∞ at the equilibrium used.
    """

    eigenvalues: np.ndarray
    continuous: np.ndarray
    spectral_radius: float
    stable: bool
    marginal: int
    equilibrium_residual: float


@dataclass(frozen=True)
class Linearisation:
    """Result of :func:`linearise`.

    Attributes:
        equilibrium: x* with F(x*) ≈ x*, the plant's state vector followed by the controller's.
        jacobian: ∂F/∂x at x* (central finite differences).
        residual: ‖F(x*) − x*‖∞.
    """

    equilibrium: np.ndarray
    jacobian: np.ndarray
    residual: float


def closed_loop_step(plant: Plant, controller: WholeBodyController) -> Callable[[np.ndarray], np.ndarray]:
    """F: one control period of ``plant`` and ``controller`` from x = [plant state, controller state].

    F loads x into both, runs ``controller.update`` on the plant's measurement and ``Plant.step`` over the period,
    and returns the new x (both are left there). Any controller with the same interface (``update``, ``gains``,
    ``state_vector``, ``load_state_vector``) will do, e.g. :class:`~wbc_twmm.enhanced.EnhancedController`.
    """
    n_plant = plant.state_vector().size
    substeps = round(controller.gains.period / plant.dt)

    def F(x: np.ndarray) -> np.ndarray:
        plant.load_state_vector(x[:n_plant])
        controller.load_state_vector(x[n_plant:])
        command = controller.update(plant.measure())
        for _ in range(substeps):
            plant.step(command)
        return np.concatenate([plant.state_vector(), controller.state_vector()])

    return F


def linearise(plant: Plant, controller: WholeBodyController, newton_steps: int = 6) -> Linearisation:
    """The closed loop's equilibrium and Jacobian about the plant's present state (module docstring).

    The observers first converge on the plant's frozen measurement (200 ticks) and the wheel's integrated command
    is reset; then at most ``newton_steps`` least-squares Newton steps solve F(x*) = x* (:func:`closed_loop_step`)
    and ∂F/∂x is taken at x* by central differences (steps 1e-6·max(1, |x_i|)). Plant and controller are left at
    x*.

    Raises:
        ValueError: the controller drives (``drive`` is not ``None``): there is no equilibrium.
    """
    if controller.drive is not None:
        raise ValueError("the certificate linearises about standing still: build the controller with drive=None")
    frozen = plant.measure()
    for _ in range(200):  # the observers converge on the static measurement
        controller.update(frozen)
    controller.reset_wheel_command(frozen)  # its integrators drifted on the frozen measurement
    F = closed_loop_step(plant, controller)

    def jacobian(x: np.ndarray) -> np.ndarray:
        steps = 1e-6 * np.maximum(1.0, np.abs(x))
        result = np.empty((x.size, x.size))
        for i, h in enumerate(steps):
            plus, minus = x.copy(), x.copy()
            plus[i] += h
            minus[i] -= h
            result[:, i] = (F(plus) - F(minus)) / (2 * h)
        return result

    x = np.concatenate([plant.state_vector(), controller.state_vector()])
    identity = np.eye(x.size)
    for _ in range(newton_steps):
        residual = F(x) - x
        if np.max(np.abs(residual)) < 1e-10:
            break
        x = x + np.linalg.lstsq(jacobian(x) - identity, -residual, rcond=1e-10)[0]
    residual = float(np.max(np.abs(F(x) - x)))
    J = jacobian(x)
    n_plant = plant.state_vector().size
    plant.load_state_vector(x[:n_plant])
    controller.load_state_vector(x[n_plant:])
    return Linearisation(x, J, residual)


def closed_loop_eigenvalues(
    make_controller: Callable[[TwmmRobot], WholeBodyController],
    plant_robot: TwmmRobot,
    tolerance: float = 3e-5,
    newton_steps: int = 6,
) -> Certificate:
    """Linearise plant + controller numerically through their real step functions (:func:`linearise`).

    Args:
        make_controller: builds the controller to check from the plant's model, e.g.
            ``lambda r: WholeBodyController(nominal_robot)``; it must not drive (``drive=None``) so that an
            equilibrium exists.
        plant_robot: the plant's model (the "true" robot).
        tolerance: ||z| − 1| up to which an eigenvalue counts as neutral (marginal) rather than unstable or
            stable. The finite differences split a double eigenvalue at 1 (the robot's free position and speed,
            when nothing feeds position back) by about ±1e-5, so growth rates below 0.03 s⁻¹ (time constants
            above 33 s, longer than any run here) are reported as marginal.
        newton_steps: at most this many Newton steps toward the equilibrium.
    """
    plant = Plant(plant_robot, sensors=SensorParams(motor_encoder_resolution=0.0, wheel_encoder_resolution=0.0))
    controller = make_controller(plant_robot)
    holding = plant.truth().spring_torque / np.array([a.torque_constant for a in plant_robot.params.arm])
    plant.apply(Command(holding, 0.0))
    linear = linearise(plant, controller, newton_steps)
    z = np.linalg.eigvals(linear.jacobian)
    z = z[np.argsort(-np.abs(z))]
    with np.errstate(divide="ignore", invalid="ignore"):  # z = 0: a state that the next tick overwrites
        s = np.log(z.astype(complex)) / controller.gains.period
    marginal = int(np.sum(np.abs(np.abs(z) - 1.0) <= tolerance))
    stable = bool(np.all(np.abs(z) <= 1.0 + tolerance))
    return Certificate(z, s, float(np.abs(z[0])), stable, marginal, linear.residual)


def warn_if_unstable(certificate: Certificate, label: str) -> None:
    """Warn (:class:`UnstableGainsWarning`) when a certificate found the loop unstable."""
    if not certificate.stable:
        warnings.warn(
            f"{label}: the linearised closed loop is unstable (spectral radius {certificate.spectral_radius:.4f})",
            UnstableGainsWarning,
            stacklevel=2,
        )
