"""The balance-point observer against the physics of the simulated robot (wbc_twmm.balance_point).

The plant integrates its own contact dynamics; the observer reads only Pinocchio's momenta and COG of a model at the
plant's state. The law they must agree on is the textbook one: about the contact point the angular momentum changes
only by gravity's moment.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from wbc_twmm import load_robot
from wbc_twmm.balance import DriveProfile
from wbc_twmm.balance_point import BalancePointObserver
from wbc_twmm.controller import WholeBodyController
from wbc_twmm.enhanced import EnhancedController
from wbc_twmm.params import RobotParams
from wbc_twmm.plant import Plant
from wbc_twmm.simulation import simulate
from wbc_twmm.terrain import flat_floor

NOMINAL = load_robot()
PAYLOAD = NOMINAL.params.with_tool_payload(0.5)  # unknown to the model


def _observe(
    plant_params: RobotParams,
    drive: DriveProfile | None,
    duration: float,
    adapt_until: float = math.inf,
    converge: bool = False,
):
    """Run the paper's controller on a flat floor; feed the nominal model's observer the plant's true state.

    The observer adapts until ``adapt_until`` [s], then holds (with ``converge``, its last stage keeps converging).
    """
    plant = Plant(load_robot(plant_params), terrain=flat_floor())
    observer = BalancePointObserver(NOMINAL)
    rows = []

    def tick(plant: Plant, _controller) -> None:
        offset = observer.update(plant.q, plant.v, plant.t < adapt_until, converge)
        cog_lead = pin.centerOfMass(NOMINAL.model, NOMINAL.data, plant.q)[0] - plant.q[0]
        rows.append((offset, cog_lead))

    simulate(plant, WholeBodyController(NOMINAL, drive=drive), duration, on_tick=tick)
    return plant, np.array(rows)


def test_a_model_that_is_right_sees_no_offset_while_the_robot_leans_into_its_drive():
    """The nominal plant driving 1.5 m in 3 s: its COG leads the axle by centimetres, which is the angular momentum's
    rate over M·g, not an offset; the observer, told the plant's state, stays at zero to within 1% of that lead."""
    _, rows = _observe(RobotParams(), DriveProfile(1.5, 3.0, 0.5), 4.0)
    lead = np.abs(rows[:, 1]).max()
    assert lead > 0.01
    assert np.abs(rows[:, 0]).max() < 0.01 * lead


def test_an_unmodelled_payload_is_the_mass_moment_the_model_misses():
    """0.5 kg more on the last link, standing: the observer of the nominal model converges to (M_t·G_t − M·G)/M along
    x, the difference of the two models' mass moments about the contact at the plant's configuration (Pinocchio's
    centerOfMass of each, no momentum)."""
    plant, rows = _observe(PAYLOAD, None, 8.0)
    expected = _missed_mass_moment(plant)
    assert abs(expected) > 1e-3  # millimetres: the offset that left the robot 9.5 cm short
    assert rows[-1, 0] == pytest.approx(expected, rel=0.02)


def test_a_converging_hold_completes_the_start_up_lag_on_the_estimate_reached():
    """The payload plant caught from its switch-on pose; the observer adapts for the 1 s a robot stands before its
    drive, then holds. A plain hold keeps the three stages' lag (about 40% of the offset); a converging one settles
    on the second stage, which lags about half as much, whatever the state does meanwhile."""
    held = _observe(PAYLOAD, None, 4.0, adapt_until=1.0)[1][-1, 0]
    plant, rows = _observe(PAYLOAD, None, 4.0, adapt_until=1.0, converge=True)
    expected = _missed_mass_moment(plant)
    assert abs(held / expected - 1.0) > 0.3
    assert abs(rows[-1, 0] / expected - 1.0) < 0.5 * abs(held / expected - 1.0)


def _missed_mass_moment(plant: Plant) -> float:
    """(M_t·G_t − M·G)/M along x about the contact at the plant's configuration [m]: the offset the model misses."""
    contact = plant.q[NOMINAL.joints["base_x"].idx_q]  # the axle's x, the contact's on a flat floor

    def moment(robot):
        lead = pin.centerOfMass(robot.model, robot.model.createData(), plant.q)[0] - contact
        return pin.computeTotalMass(robot.model) * lead

    return (moment(plant.robot) - moment(NOMINAL)) / pin.computeTotalMass(NOMINAL.model)


def test_holding_freezes_the_estimate_and_the_state_round_trips():
    observer = BalancePointObserver(NOMINAL)
    q, v = pin.neutral(NOMINAL.model), np.zeros(NOMINAL.model.nv)
    q[NOMINAL.joints["body"].idx_q] = 0.05  # leaning: the model's COG ahead of the contact, the robot at rest
    for _ in range(50):
        observer.update(q, v)
    moving = observer.offset
    assert moving < 0.0
    state = observer.state_vector()
    held = [observer.update(q, v, adapt=False) for _ in range(50)]
    assert held == [moving] * 50
    observer.load_state_vector(state)
    assert observer.state_vector() == pytest.approx(state)
    observer.reset(0.002)
    assert observer.offset == 0.002


@pytest.mark.parametrize("cutoff", [0.0, -1.0, math.nan, math.inf, 4000.0, "3"])
def test_a_bad_cutoff_is_refused(cutoff):
    with pytest.raises(ValueError, match="cutoff"):
        BalancePointObserver(NOMINAL, cutoff)
    with pytest.raises(ValueError, match="^balance_point_cutoff: cutoff must be"):
        EnhancedController(NOMINAL, balance_point_cutoff=cutoff)
