"""Median microseconds per task-stack tick (Configuration.update + TaskStack.solve), per method, and ratios to aba.

Every figure is printed in µs and as a ratio to ``pin.aba`` on the two-wheel model (the anchor of every ratio in
``bench/``), timed the same way just before it in the same run, so that the VM's changing speed affects both alike.

Robots: the two-wheel mobile manipulator (COG task over θ0..θ3 relative to the axle + resonance ratio task on the
arm, eq 31-37) and the Panda of example-robot-data (whole-body COM task + posture task on the 7 arm joints).
Each tick gets a new state from a slowly varying trajectory, so the warm-started QPs do real iterations. No bound
is active, so "qp" returns the analytic strict-priority solution without calling the solver (the equivalence is
argued in ``TaskStack._qp_solve``); the solver's own time and its distance to that solution are printed as well.

pink's ``solve_ik`` (velocity IK with proxqp) is timed on the Panda COM + posture problem for comparison if pink is
importable. It is not a dependency of wbc_twmm; install it aside, without touching the project's environment:

    python -m pip install --no-deps --target /work/pinkpkg pin-pink

Run: ``python bench/stack_tick.py [--ticks N]``. ``--check`` only prints the largest differences between the
library's solutions and the hand-fused one and the QP solver (no timing).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from wbc_twmm import load_robot
from wbc_twmm.stack import METHODS, TaskStack
from wbc_twmm.tasks import CoMTask, Configuration, PostureTask, ResonanceRatioTask, load_panda

PINK_DIR = Path("/work/pinkpkg")
PANDA_ARM = tuple(f"panda_joint{i}" for i in range(1, 8))
PANDA_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.0, 0.0])


ROUNDS = 5
"""Each figure is the best of this many round medians: the machine is a shared VM whose speed varies by ±20%."""


def median_us(fn, states: list[tuple[np.ndarray, np.ndarray]], ticks: int) -> float:
    fn(*states[0])  # first QP init, caches
    per_round = max(ticks // ROUNDS, 1)
    best = math.inf
    for _ in range(ROUNDS):
        times = []
        for k in range(per_round):
            q, v = states[k % len(states)]
            t0 = time.perf_counter_ns()
            fn(q, v)
            times.append(time.perf_counter_ns() - t0)
        best = min(best, statistics.median(times))
    return best / 1e3


def aba_tick(case) -> tuple:
    """(tick, states): ``pin.aba`` on the two-wheel model at the case's states (zero torque)."""
    model, _, _, states = case
    data = model.createData()
    tau = np.zeros(model.nv)

    def tick(q, v):
        pin.aba(model, data, q, v, tau)

    return tick, states


class _Anchor:
    """µs of ``pin.aba`` measured just before each figure; the figure's ratio to it."""

    def __init__(self, case, ticks: int) -> None:
        self._tick, self._states = aba_tick(case)
        self._ticks = ticks
        self.samples: list[float] = []

    def ratio(self, us: float, aba_us: float) -> str:
        return f"{us:.1f} µs = {us / aba_us:.2f}x aba"

    def now(self) -> float:
        us = median_us(self._tick, self._states, self._ticks)
        self.samples.append(us)
        return us


def twmm_case():
    robot = load_robot()
    model = robot.model
    joints = ("body", "arm1", "arm2", "arm3")
    q4 = np.array([0.02, 0.6, -0.9, 0.4])
    cog = CoMTask(model, subtree="body", relative_to="body", axes="xz", kp=400.0, kd=40.0, name="cog")
    cog.set_target(robot.cog(q4))
    rrc = ResonanceRatioTask(model, joints[1:], kpn=225.0, kvn=30.0, kr=0.05, zero_joints=("body",))
    rrc.set_target(q4[1:])
    rrc.set_reaction_torque([0.3, -0.1, 0.05])
    t = np.linspace(0.0, 2.0 * np.pi, 400)
    states = []
    for tk in t:
        q = robot.configuration(q4 + 0.05 * np.sin(tk + np.arange(4)))
        v = np.zeros(model.nv)
        v[robot.v_body_arm] = 0.05 * np.cos(tk + np.arange(4))
        states.append((q, v))
    return model, joints, [cog, rrc], states


def panda_case():
    model = load_panda()
    com = CoMTask(model, kp=100.0, kd=20.0, name="com")
    data = model.createData()
    com.set_target(pin.centerOfMass(model, data, PANDA_HOME) + np.array([0.05, 0.0, 0.0]))
    posture = PostureTask(model, PANDA_ARM, kp=10.0, kd=6.0)
    posture.set_target(PANDA_HOME[:7])
    t = np.linspace(0.0, 2.0 * np.pi, 400)
    states = [
        (PANDA_HOME + 0.05 * np.sin(tk + np.arange(9)) * (np.arange(9) < 7), 0.05 * np.cos(tk + np.arange(9)))
        for tk in t
    ]
    return model, PANDA_ARM, [com, posture], states


def time_stack(case, method: str, ticks: int, shortcut: bool = True) -> float:
    model, joints, levels, states = case
    config = Configuration(model)
    stack = TaskStack(model, levels, method=method, joints=joints)
    stack._qp_shortcut = shortcut  # False: always call the QP solver (for comparison)

    def tick(q, v):
        config.update(q, v)
        stack.solve(config)

    return median_us(tick, states, ticks)


def fused_floor(case) -> tuple[float, float]:
    """The two-wheel "paper" tick written out by hand for this one problem: the floor of numpy + Pinocchio calls.

    The same computation as ``Configuration.update`` + ``TaskStack.solve`` with method "paper" (W = I), with every
    generic step removed: no task objects, no checks beyond the NaN test, no status. Returns (median µs, largest
    |q̈_fused − q̈_library| over the trajectory [rad/s²]), so the figure is of a real computation of the same q̈.
    """
    model, joints, (cog, rrc), states = case
    data = model.createData()
    q_buf, v_buf = np.zeros(model.nq), np.zeros(model.nv)
    body = model.getJointId("body")
    rows_q = np.array([model.idx_qs[model.getJointId(n)] for n in (*rrc.acting_joints.names, "body")])
    rows_v = np.array([model.idx_vs[model.getJointId(n)] for n in (*rrc.acting_joints.names, "body")])
    stack_v = np.array([model.idx_vs[model.getJointId(n)] for n in joints])
    to_stack = np.argsort([list(stack_v).index(i) for i in rows_v])
    cols = slice(int(stack_v[0]), int(stack_v[-1]) + 1)
    (x_cmd, v_cmd, _), (q_cmd, qd_cmd) = cog.target, rrc._target
    kp, kd, kpn, kvn, kr, tau = cog.kp, cog.kd, rrc.kp, rrc.kd, rrc.kr, rrc._tau
    views = []
    frame = pin.LOCAL_WORLD_ALIGNED

    def tick(q, v):
        if q.shape != q_buf.shape or not math.isfinite(q.dot(q) + v.dot(v)):
            raise ValueError("bad state")
        q_buf[:] = q
        v_buf[:] = v
        jac = pin.jacobianSubtreeCenterOfMass(model, data, q_buf, body)
        if not views:
            views.extend((data.com[body], data.oMi[body].translation))
        jac = (jac - pin.getJointJacobian(model, data, body, frame)[:3])[0::2]
        acc = kp * (x_cmd - (views[0] - views[1])[0::2]) + kd * (v_cmd - jac.dot(v_buf))
        phi = (kpn * (q_cmd - q_buf[rows_q]) + kvn * (qd_cmd - v_buf[rows_v]) - kr * tau).take(to_stack)
        A = jac[:, cols]
        (a, b), (_, c) = A.dot(A.T).tolist()
        det = a * c - b * b
        t0, t1 = acc.tolist()
        qdd = np.zeros(model.nv)
        qdd[cols] = np.dot(((c * t0 - b * t1) / det, (a * t1 - b * t0) / det), A) + phi
        return qdd

    config = Configuration(model)
    stack = TaskStack(model, [cog, rrc], method="paper", joints=joints)
    gap = 0.0
    for q, v in states:
        config.update(q, v)
        gap = max(gap, float(np.abs(tick(q, v) - stack.solve(config).qdd).max()))
    return median_us(tick, states, 5000), gap


def shortcut_gap(case) -> float:
    """Largest |q̈_qp − q̈_qp-solver| over the trajectory [rad/s²]: the shortcut against the proxsuite solver."""
    model, joints, levels, states = case
    config = Configuration(model)
    fast = TaskStack(model, levels, method="qp", joints=joints)
    solver = TaskStack(model, levels, method="qp", joints=joints)
    solver._qp_shortcut = False
    gap = 0.0
    for q, v in states:
        config.update(q, v)
        x = fast.solve(config).qdd_joints
        gap = max(gap, float(np.abs(x - solver.solve(config).qdd_joints).max()))
    return gap


def time_pink(ticks: int) -> tuple[float | None, str]:
    if PINK_DIR.is_dir() and str(PINK_DIR) not in sys.path:
        sys.path.append(str(PINK_DIR))
    if importlib.util.find_spec("pink") is None:
        return None, f"pink not installed: python -m pip install --no-deps --target {PINK_DIR} pin-pink"
    import pink
    from pink.tasks import ComTask
    from pink.tasks import PostureTask as PinkPosture

    model = load_panda()
    data = model.createData()
    conf = pink.Configuration(model, data, PANDA_HOME.copy())
    com = ComTask(cost=1.0)
    com.set_target(pin.centerOfMass(model, data, PANDA_HOME) + np.array([0.05, 0.0, 0.0]))
    posture = PinkPosture(cost=1e-3)
    posture.set_target(PANDA_HOME.copy())
    states = [(PANDA_HOME + 0.05 * np.sin(tk + np.arange(9)) * (np.arange(9) < 7), None) for tk in range(400)]

    failures = []

    def tick(q, _v):
        conf.update(q)
        try:
            pink.solve_ik(conf, [com, posture], 1e-3, solver="proxqp", safety_break=False)
        except pink.exceptions.NoSolutionFound:
            failures.append(q)

    us = median_us(tick, states, ticks)
    note = f", {len(failures)} ticks without solution" if failures else ""
    return us, f"pink {pink.__version__} solve_ik (proxqp), COM + posture, Panda{note}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=5000)
    parser.add_argument("--check", action="store_true", help="print the solutions' differences only")
    args = parser.parse_args()
    cases = {"two-wheel (COG + RRC)": twmm_case(), "panda (COM + posture)": panda_case()}
    if args.check:
        for name, case in cases.items():
            print(f"{name}: max |qp shortcut − solver| = {shortcut_gap(case):.1e} rad/s²")
        print(
            f"two-wheel paper: max |hand-fused − library| = {fused_floor(cases['two-wheel (COG + RRC)'])[1]:.1e} rad/s²"
        )
        return
    anchor = _Anchor(cases["two-wheel (COG + RRC)"], args.ticks)
    results = {}
    for name, case in cases.items():
        results[name] = {}
        for m in METHODS:
            a = anchor.now()
            results[name][m] = (time_stack(case, m, args.ticks), a)
    print("median µs per tick (Configuration.update + TaskStack.solve), and x pin.aba of the two-wheel model")
    print(f"{'robot / tasks':<24}" + "".join(f"{m:>20}" for m in METHODS))
    for name, row in results.items():
        print(f"{name:<24}" + "".join(f"{f'{us:.1f} µs = {us / a:.2f}x':>20}" for us, a in row.values()))
    print(f"pin.aba of the two-wheel model in this run: {statistics.median(anchor.samples):.2f} µs (median)")
    print("qp without the shortcut (the solver on every tick; no bound is active on these trajectories):")
    for name, case in cases.items():
        a = anchor.now()
        us = time_stack(case, "qp", args.ticks, shortcut=False)
        print(f"  {name:<24}{anchor.ratio(us, a):>24}, max |shortcut − solver| = {shortcut_gap(case):.1e} rad/s²")
    a = anchor.now()
    floor_us, floor_gap = fused_floor(cases["two-wheel (COG + RRC)"])
    print(
        f"hand-fused two-wheel paper tick (numpy + Pinocchio floor, not a library path): {anchor.ratio(floor_us, a)},"
        f" max |fused − library| = {floor_gap:.1e} rad/s²"
    )
    pink_us, label = time_pink(args.ticks)
    if pink_us is None:
        print(label)
    else:
        ours = results["panda (COM + posture)"]
        print(f"{label}: {pink_us:.1f} µs")
        print("pink / ours on the Panda: " + ", ".join(f"{m} x{pink_us / ours[m][0]:.1f}" for m in METHODS))


if __name__ == "__main__":
    main()
