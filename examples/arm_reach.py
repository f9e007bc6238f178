"""An arm's hand follows a circle that reaches out to the edge of its workspace (a singular, stretched pose).

The Panda of example-robot-data: the hand's position (``FramePositionTask`` on ``panda_hand``, 3 rows, eq 32)
is the primary task, a posture over the 7 arm joints works in its null space, and the joint position, velocity
and acceleration limits of the URDF bound the QP (``TaskStack(method="qp", limits=JointLimits.from_model(...))``).
The circle lies in the vertical x-z plane through the hand's start; its far point, 0.52 m out, lies at the edge
of the reachable workspace, where the arm is stretched and the hand Jacobian's smallest singular value drops by
orders of magnitude. There the task is damped and the tracking degrades; the accelerations stay within their
bounds and the hand comes back onto the circle.

Prints a table (tracking error on and off the far arc, the smallest singular value of the task Jacobian, how
close the joints came to their limits, the solver's statuses) and writes a self-contained replay page to
``out/arm_reach/replay.html``.

Run: ``python examples/arm_reach.py [--duration 5] [--view]``
"""

from __future__ import annotations

import argparse
import math
from collections import Counter
from pathlib import Path

import numpy as np

from wbc_twmm.stack import TaskStack
from wbc_twmm.tasks import Configuration, FramePositionTask, JointLimits, PostureTask, load_example_robot

ARM = tuple(f"panda_joint{i}" for i in range(1, 8))
HAND = "panda_hand"
RADIUS = 0.26
"""Circle radius [m]: its far point is 2·RADIUS beyond the start, at the edge of the workspace."""
PERIOD = 5.0
"""One lap [s]."""
FAR_ARC = math.radians(60.0)
"""Half-width of the arc around the far point counted as the singular section [rad of the circle]."""
QDD_MAX = 40.0
"""Joint acceleration bound [rad/s²]."""
KP, KD = 400.0, 40.0
"""Hand position gains [1/s², 1/s] (critically damped)."""
DT = 1e-3
"""Control period and integration step [s]."""


def circle(center: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Point, velocity and acceleration of the circle at time t, and its angle from the far point [rad].

    The circle starts at center − (RADIUS, 0, 0), the hand's start, and turns in the x-z plane.
    """
    w = 2.0 * math.pi / PERIOD
    phase = math.pi + w * t  # 0 at the far point
    c, s = math.cos(phase), math.sin(phase)
    p = center + RADIUS * np.array([c, 0.0, s])
    dp = RADIUS * w * np.array([-s, 0.0, c])
    ddp = -RADIUS * w * w * np.array([c, 0.0, s])
    return p, dp, ddp, math.remainder(phase, 2.0 * math.pi)


def run(duration: float = 2 * PERIOD, view: bool = False, out: Path | None = Path("out/arm_reach")) -> dict:
    """Run the reach and return its summary (the figures the table prints); write the replay under ``out``."""
    robot = load_example_robot("panda")
    model, q0 = robot.model, robot.q0
    config = Configuration(model, q0)
    hand = FramePositionTask(model, HAND, kp=KP, kd=KD, name="hand")
    start = config.frame_placement(hand.frame_id).translation.copy()
    center = start + np.array([RADIUS, 0.0, 0.0])
    posture = PostureTask(model, ARM, kp=10.0, kd=2.0 * math.sqrt(10.0))
    posture.set_target(q0[:7])
    limits = JointLimits.from_model(model, ARM, qdd_max=QDD_MAX, horizon=0.05)
    stack = TaskStack(model, [hand, posture], method="qp", joints=ARM, limits=limits)
    lower, upper = model.lowerPositionLimit[:7], model.upperPositionLimit[:7]
    v_max = model.velocityLimit[:7]

    steps = int(round(duration / DT))
    times, qs, hands, targets = [], [], [], []
    statuses: Counter[str] = Counter()
    err_far = err_off = 0.0
    sigma_min = math.inf
    qdd_peak = v_ratio = 0.0
    margin = math.inf
    near_limit_ticks = qdd_bound_ticks = v_bound_ticks = 0
    viewer = None
    if view:
        from wbc_twmm.robot_view import RobotView

        viewer = RobotView(model, robot.visual_model, markers=("hand", "target"))
        print(f"live view: {viewer.url}")
    try:
        for k in range(steps + 1):
            t = k * DT
            p, dp, ddp, angle = circle(center, t)
            hand.set_target(p, dp, ddp)
            sol = stack.solve(config)
            statuses[sol.status.value] += 1
            position = hand.position
            error = float(np.linalg.norm(p - position))
            if abs(angle) <= FAR_ARC:
                err_far = max(err_far, error)
            elif t >= 0.5:  # after the start-up transient
                err_off = max(err_off, error)
            sigma_min = min(sigma_min, float(np.linalg.svd(hand.jacobian[:, :7], compute_uv=False)[-1]))
            qdd_abs = float(np.abs(sol.qdd_joints).max())
            qdd_peak = max(qdd_peak, qdd_abs)
            qdd_bound_ticks += qdd_abs >= QDD_MAX * (1.0 - 1e-6)
            q_arm = config.q[:7]
            gap = float(np.minimum(q_arm - lower, upper - q_arm).min())
            margin = min(margin, gap)
            near_limit_ticks += gap < 0.02
            ratio = float(np.abs(config.v[:7] / v_max).max())
            v_ratio = max(v_ratio, ratio)
            v_bound_ticks += ratio >= 0.98
            if k % 10 == 0:
                times.append(t)
                qs.append(config.q.copy())
                hands.append(position.copy())
                targets.append(p.copy())
            if viewer is not None:
                viewer.maybe_display(t, config.q, markers={"hand": position, "target": p})
            config.step(sol.qdd, DT)
    finally:
        if viewer is not None:
            viewer.close()
    summary = {
        "ticks": steps + 1,
        "max_error_far_mm": 1e3 * err_far,
        "max_error_off_mm": 1e3 * err_off,
        "min_sigma": sigma_min,
        "max_qdd": qdd_peak,
        "min_limit_margin_rad": margin,
        "near_limit_ticks": near_limit_ticks,
        "qdd_bound_ticks": qdd_bound_ticks,
        "velocity_bound_ticks": v_bound_ticks,
        "max_velocity_ratio": v_ratio,
        "statuses": dict(statuses),
        "finite": bool(np.isfinite(config.q).all() and np.isfinite(config.v).all()),
        "replay": None,
    }
    if out is not None:
        from wbc_twmm.robot_view import save_replay_page

        markers = {"hand": np.array(hands), "target": np.array(targets)}
        path = save_replay_page(out / "replay.html", model, robot.visual_model, times, qs, markers=markers)
        summary["replay"] = str(path)
    return summary


def print_table(summary: dict) -> None:
    """The summary as a two-column table."""
    rows = [
        ("ticks (1 kHz)", f"{summary['ticks']}"),
        ("max |hand error| off the far arc (t >= 0.5 s) [mm]", f"{summary['max_error_off_mm']:.3f}"),
        (
            f"max |hand error| within ±{math.degrees(FAR_ARC):.0f}° of the far point [mm]",
            f"{summary['max_error_far_mm']:.3f}",
        ),
        ("min singular value of the hand Jacobian [m/rad]", f"{summary['min_sigma']:.2e}"),
        (f"max |q̈| [rad/s²] (bound {QDD_MAX:g})", f"{summary['max_qdd']:.2f}"),
        ("min margin to a position limit [rad]", f"{summary['min_limit_margin_rad']:.4f}"),
        ("ticks with a joint within 0.02 rad of its limit", f"{summary['near_limit_ticks']}"),
        ("ticks with a joint at the acceleration bound", f"{summary['qdd_bound_ticks']}"),
        ("max |q̇| / velocity limit", f"{summary['max_velocity_ratio']:.3f}"),
        ("ticks with a joint at >= 98% of its velocity limit", f"{summary['velocity_bound_ticks']}"),
        ("statuses", ", ".join(f"{k} {n}" for k, n in sorted(summary["statuses"].items()))),
        ("replay", str(summary["replay"])),
    ]
    width = max(len(r[0]) for r in rows)
    for label, value in rows:
        print(f"{label:<{width}}  {value}")


def main(argv: list[str] | None = None) -> None:
    """Command line: ``--duration`` [s], ``--view`` (live Meshcat on 127.0.0.1), ``--out`` folder."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2 * PERIOD, help="simulated time [s] (default: 2 laps)")
    parser.add_argument("--view", action="store_true", help="live Meshcat view (server on 127.0.0.1)")
    parser.add_argument("--out", type=Path, default=Path("out/arm_reach"), help="folder of the replay page")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.duration) and args.duration > 0):
        parser.error("--duration must be a positive number of seconds")
    print_table(run(args.duration, view=args.view, out=args.out))


if __name__ == "__main__":
    main()
