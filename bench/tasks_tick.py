"""Microseconds per tick of the generic task layer on example-robot-data robots, against pink and ``pin.aba``.

Problems (each tick: a new state from a slow trajectory, ``Configuration.update`` + ``TaskStack.solve``):

- ``ur5``: COM (3 rows) + posture over the 6 joints, fixed base;
- ``solo12``: COM + posture over the 12 leg joints, free-flyer root (nv = 18);
- ``talos standing``: two sole contacts + COM + posture + torque limits, dynamic QP (``method="qp"`` with
  ``Dynamics`` and ``PlaneContact``), when the contacts exist in :mod:`wbc_twmm.tasks.contacts`.

The two COM + posture problems run ``TaskStack``'s compiled fast path (``tasks._kernels.hierarchy_solve``: the
3-row COM by Cholesky; on solo12 the posture over the 12 actuated joints as a projected second level); the
standing humanoid runs the general path (its contacts first in the analytic hierarchy) and the QP levels.

pink's ``solve_ik`` (velocity IK, proxqp) is timed on the same robot with the same COM and posture targets, and
``pin.aba`` on the same model and states: rounds of the three are interleaved (ours, pink, aba, ours, ...), each
figure is the best round median, so a change of machine speed hits all three alike. pink is a test extra only.

Run: ``python bench/tasks_tick.py [--ticks N]``
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import statistics
import time

import numpy as np
import pinocchio as pin

from wbc_twmm.stack import TaskStack
from wbc_twmm.tasks import CoMTask, Configuration, Dynamics, PostureTask, load_example_robot

PINK_SOLVERS = ("proxqp", "daqp")
"""The QP back-ends pink is timed with (proxqp: the issue's reference; daqp: pink's fastest here)."""

ROUNDS = 7
"""Interleaved rounds; each figure is the best of the round medians (the machine is a shared VM)."""


def trajectory(model: pin.Model, q0: np.ndarray, n: int = 400) -> list[tuple[np.ndarray, np.ndarray]]:
    """States q(t) = q0 ⊕ 0.05·sin(t + k), v = 0.05·cos(t + k), on the configuration manifold."""
    states = []
    phase = np.arange(model.nv)
    for t in np.linspace(0.0, 2.0 * np.pi, n):
        states.append((pin.integrate(model, q0, 0.05 * np.sin(t + phase)), 0.05 * np.cos(t + phase)))
    return states


UR5_POSE = np.array([0.3, -1.2, 1.4, -1.0, -1.5, 0.2])
"""A working pose of the ur5 [rad] (its neutral, all zeros, is the stretched singular arm; its SRDF has none)."""


def com_posture_case(name: str):
    """Our stack and pink's problem for COM (5 cm forward) + posture on the actuated joints of ``name``."""
    robot = load_example_robot(name)
    if name == "ur5":
        robot.q0 = UR5_POSE.copy()
    model, q0 = robot.model, robot.q0
    target = pin.centerOfMass(model, model.createData(), q0) + np.array([0.05, 0.0, 0.0])
    com = CoMTask(model, kp=100.0, kd=20.0)
    com.set_target(target)
    posture = PostureTask(model, kp=10.0, kd=6.0)
    posture.set_target(q0[model.nq - posture.joints.nq :])
    stack = TaskStack(model, [com, posture], method="nullspace")
    return robot, stack, target


def talos_standing_case():
    """Two plane contacts + COM + posture + torque limits on talos, dynamic QP; ``None`` without contacts."""
    try:
        from wbc_twmm.tasks.contacts import PlaneContact
    except ImportError:
        return None
    robot = load_example_robot("talos")
    model, q0 = robot.model, robot.q0
    feet = [PlaneContact(model, sole, length=0.2, width=0.1, mu=0.7) for sole in ("left_sole_link", "right_sole_link")]
    com = CoMTask(model, kp=100.0, kd=20.0)
    com.set_target(pin.centerOfMass(model, model.createData(), q0) + np.array([0.0, 0.02, -0.01]))
    posture = PostureTask(model, kp=10.0, kd=6.0)
    posture.set_target(q0[7:])
    actuated = robot.actuated_joints
    dynamics = Dynamics(actuated=actuated, tau_max=model.effortLimit[6:], passive=("root_joint",))
    stack = TaskStack(model, [com, posture], method="qp", dynamics=dynamics, contacts=feet)
    return robot, stack


STANDING_TICKS = 30
"""Closed-loop ticks of the standing humanoid whose states are timed (each state consistent with both soles down)."""


def standing_states(robot, stack, n: int, dt: float = 1e-3) -> list[tuple[np.ndarray, np.ndarray]]:
    """States of the standing humanoid in closed loop from q0 at rest (the stack's q̈ integrated), feet down."""
    config = Configuration(robot.model, robot.q0)
    states = []
    for _ in range(n):
        states.append((config.q.copy(), config.v.copy()))
        config.step(stack.solve(config).qdd, dt)
    return states


def pink_tick(robot, target, solver: str, failures: list):
    """A closure timing pink's ``solve_ik`` on the same COM + posture problem, or ``None`` without pink.

    pink's QP includes its default configuration limits (the URDF's position and velocity limits); a tick whose
    QP fails (``NoSolutionFound``) is counted in ``failures``.
    """
    if importlib.util.find_spec("pink") is None:
        return None
    import pink
    from pink.tasks import ComTask
    from pink.tasks import PostureTask as PinkPosture

    model = robot.model
    conf = pink.Configuration(model, model.createData(), robot.q0.copy())
    com = ComTask(cost=1.0)
    com.set_target(target)
    posture = PinkPosture(cost=1e-3)
    posture.set_target(robot.q0.copy())

    def tick(q, _v):
        conf.update(q)
        try:
            pink.solve_ik(conf, [com, posture], 1e-3, solver=solver, safety_break=False)
        except pink.exceptions.NoSolutionFound:
            failures.append(q)

    return tick


def interleaved(fns: dict[str, object], states, ticks: int) -> dict[str, float]:
    """Best round median [µs] of each function, the rounds of all functions interleaved."""
    for fn in fns.values():
        fn(*states[0])  # warm-up: QP construction, caches, JIT compilation
    per_round = max(ticks // ROUNDS, 1)
    best = dict.fromkeys(fns, math.inf)
    for _ in range(ROUNDS):
        for name, fn in fns.items():
            times = []
            for k in range(per_round):
                q, v = states[k % len(states)]
                t0 = time.perf_counter_ns()
                fn(q, v)
                times.append(time.perf_counter_ns() - t0)
            best[name] = min(best[name], statistics.median(times) / 1e3)
    return best


def ours_tick(model, stack):
    config = Configuration(model)

    def tick(q, v):
        config.update(q, v)
        stack.solve(config)

    return tick


def aba_tick(model):
    data = model.createData()
    tau = np.zeros(model.nv)

    def tick(q, v):
        pin.aba(model, data, q, v, tau)

    return tick


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=3500, help="ticks per function, over all rounds")
    args = parser.parse_args()
    print(f"pinocchio {pin.__version__}; best of {ROUNDS} interleaved round medians, µs per tick")
    print(f"{'problem':<34}{'ours':>9}{'pink':>9}{'aba':>8}{'ours/pink':>11}{'ours/aba':>10}  target")
    for name, goal in (("ur5", 0.2), ("solo12", 0.3)):
        robot, stack, target = com_posture_case(name)
        model = robot.model
        fns = {"ours": ours_tick(model, stack), "aba": aba_tick(model)}
        failures: dict[str, list] = {}
        for solver in PINK_SOLVERS:
            failures[solver] = []
            tick = pink_tick(robot, target, solver, failures[solver])
            if tick is not None:
                fns[f"pink {solver}"] = tick
        us = interleaved(fns, trajectory(model, robot.q0), args.ticks)
        for solver in PINK_SOLVERS:
            pink_us = us.get(f"pink {solver}", math.nan)
            label = f"{name} COM + posture (nv={model.nv})"
            note = f", pink {solver}" + (f" ({len(failures[solver])} failed QPs)" if failures[solver] else "")
            print(
                f"{label:<34}{us['ours']:>9.1f}{pink_us:>9.1f}{us['aba']:>8.2f}{us['ours'] / pink_us:>10.2f}x"
                f"{us['ours'] / us['aba']:>9.1f}x  <= {goal}x pink{note}"
            )
    case = talos_standing_case()
    if case is None:
        print("talos standing: contacts not available (wbc_twmm.tasks.contacts.PlaneContact)")
        return
    robot, stack = case
    model = robot.model
    states = standing_states(robot, stack, STANDING_TICKS)
    ticks = ROUNDS * STANDING_TICKS  # a dynamic QP with contacts costs milliseconds: fewer ticks
    us = interleaved({"ours": ours_tick(model, stack), "aba": aba_tick(model)}, states, ticks)
    label = f"talos standing, dynamic QP (nv={model.nv})"
    print(f"{label:<34}{us['ours']:>9.1f}{'-':>9}{us['aba']:>8.2f}{'-':>11}{us['ours'] / us['aba']:>9.1f}x  printed")


if __name__ == "__main__":
    main()
