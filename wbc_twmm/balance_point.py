"""Where the robot really balances: the COG offset the model misjudges, from the momentum balance at the wheel.

A wheeled robot touches the floor at one point, under its axle. Gravity and that contact are the only external
forces (the wheel motor's torque is internal), so about the contact point c

    dL_c/dt + (ċ × p)_y = M·g·(G_x − c_x) + M·g·δ,

with L_c the angular momentum about c (y axis, Pinocchio's pitch), p = M·Ġ the linear momentum, G the whole
robot's COG and M its mass. For the controller's model the balance holds with δ = 0: δ is the moment the model
does not explain, over M·g, a length. A mass the model does not know (a tool payload), a link whose mass or length
differs, a floor slope, all show as δ ≠ 0; at rest the true COG is over the contact, so there δ = −(Ĝ_x − c_x): the
model's COG sits −δ away from where the robot balances. This is the wheeled robot's form of the ZMP residual used to
estimate a humanoid's COM offset; the momenta L_c, p and the COG come from Pinocchio
(``pin.computeCentroidalMomentum``) at the controller's estimate of the state, so no acceleration is measured.

:class:`BalancePointObserver` low-passes δ in the form of a momentum observer, with one low-pass g/(s + g) for
both sides of the balance (the derivative of L_c inside the same filter, so nothing is differentiated twice):

    r = g·L_c/(M·g₀) + y,    y ← y + (1 − e^(−g·Ts))·(u − y),    u = −(ẋ·p_z)/(M·g₀) − (G_x − c_x) − g·L_c/(M·g₀)

(g₀ gravity, ẋ the axle's speed, ċ = (ẋ, 0, 0) on a flat floor) gives r = g/(s + g)·δ, and two more stages of
the same low-pass, advanced only while ``adapt`` is true, give the estimate δ̂ = (g/(s + g))³·δ. The plate edges'
corner contacts put short moments into r, which those stages smooth (with one stage the estimate follows them
after the drive: ``docs/enhanced.md``, item 12), and a controller holds δ̂ while the robot drives, where a
misjudged plant's momentum error (∝ its accelerations) would enter it. A hold with ``converge`` freezes only the
second stage and lets the third settle on it: when the robot starts to drive before the three stages have
converged (they lag a step by 42% after 1 s at g = 3 rad/s, the second stage alone by 20%), δ̂ completes that lag
on the estimate reached, with nothing of the state fed back.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .model import TwmmRobot
from .observers import DEFAULT_PERIOD, _period, _Stateful

DEFAULT_BALANCE_POINT_CUTOFF = 3.0
"""Cutoff g [rad/s] of each of the observer's three low-pass stages (within 2% of a step in 2.4 s; the robot
stands for 1 s before its drive in the scenarios, and is caught from its switch-on pose meanwhile)."""


class BalancePointObserver(_Stateful):
    """The COG offset δ̂ [m] of the whole robot along x, true minus model, from the momentum balance at the contact.

    Args:
        robot: the controller's (nominal) model; its mass and the contact's depth below the axle
            (:attr:`~wbc_twmm.model.TwmmRobot.rolling_radius`) are used.
        cutoff: g [rad/s] of the three low-pass stages (module docstring).
        period: sampling period Ts [s].

    Raises:
        ValueError: a cutoff that is not a positive number below the Nyquist frequency π/Ts, or a bad period.
    """

    def __init__(self, robot: TwmmRobot, cutoff: float = DEFAULT_BALANCE_POINT_CUTOFF, period: float = DEFAULT_PERIOD):
        self.period = _period(period)
        if not (isinstance(cutoff, (int, float)) and math.isfinite(cutoff) and 0.0 < cutoff < math.pi / self.period):
            raise ValueError(f"cutoff must be a positive number below π/period [rad/s], got {cutoff!r}")
        self.robot, self.cutoff = robot, float(cutoff)
        self._step = 1.0 - math.exp(-self.cutoff * self.period)
        self._data = robot.model.createData()
        self._weight = float(pin.computeTotalMass(robot.model)) * robot.params.gravity  # M·g₀ [N]
        self._axle_speed = int(robot.joints["base_x"].idx_v)
        self._axle_joint = robot.joints["body"].joint_id
        self._depth = robot.rolling_radius
        self._state = np.zeros(3)  # y (first stage), the second stage, δ̂ (the third) [m]

    @property
    def offset(self) -> float:
        """δ̂ [m]: the true COG's x minus the model's, whole robot (positive: the robot balances further forward)."""
        return float(self._state[2])

    def reset(self, offset: float = 0.0) -> None:
        """Restart with the estimate ``offset`` [m] (the gated stages at it, the first at rest)."""
        self._state[:] = (0.0, float(offset), float(offset))

    def update(self, q: np.ndarray, v: np.ndarray, adapt: bool = True, converge: bool = False) -> float:
        """One tick at the model configuration ``q`` and velocity ``v`` (the controller's estimate); returns δ̂ [m].

        Args:
            q: configuration of the robot's model (``robot.model.nq``), the axle's position included.
            v: its velocity (``robot.model.nv``): the axle's speed, the wheel's absolute rate, body and links.
            adapt: advance the second and third stages; ``False`` holds δ̂ (the first stage always runs).
            converge: while not adapting, advance the third stage on the held second one, so that δ̂ settles on the
                estimate reached when adapting stopped (module docstring).
        """
        model, data = self.robot.model, self._data
        pin.computeCentroidalMomentum(model, data, q, v)
        com, momentum = data.com[0], data.hg
        axle = data.oMi[self._axle_joint].translation
        linear = momentum.linear
        arm_x, arm_z = com[0] - axle[0], com[2] - (axle[2] - self._depth)  # G − c
        about_contact = momentum.angular[1] + arm_z * linear[0] - arm_x * linear[2]
        axle_speed = v[self._axle_speed]
        g, weight = self.cutoff, self._weight
        lead = g * about_contact / weight
        state = self._state
        state[0] += self._step * (-(axle_speed * linear[2]) / weight - arm_x - lead - state[0])
        if adapt:
            state[1] += self._step * (lead + state[0] - state[1])
        if adapt or converge:
            state[2] += self._step * (state[1] - state[2])
        return float(state[2])
