"""A humanoid balancing on its soles: COM sway, weight shift, one foot lifted (dynamic QP with two plane contacts).

Talos (example-robot-data, free-flyer root) starts in its ``half_sitting`` posture on both soles. In 1.5 s its COM
sways 5 cm sideways (toward the left sole) and 3 cm down; in the next 1.5 s it moves on over the left sole; at
3.2 s the right sole's contact is switched off and a frame task lifts that foot 3 cm in 0.8 s, holds it, and the run
ends at 5 s. Every tick solves one strict QP hierarchy with the two soles as contacts (forces as unknowns of
M q̈ + h = Sᵀτ + Σ Jcᵀ f, inscribed friction pyramids, CoP inside the soles), the base passive, torques within the
URDF's effort limits:

    level 1: COM (3 rows)    level 2: right-foot pose (6 rows)    level 3: posture of the actuated joints

and integrates with ``pin.integrate`` (semi-implicit Euler on the configuration manifold). It prints, per phase,
the COM error, the support foot's drift, the largest contact acceleration (recomputed with
``pin.getFrameClassicalAcceleration`` from the solved q̈), the smallest normal force, the CoP's margin to the sole's
edge, the largest torque as a fraction of its limit, and the statuses.

Run: ``python examples/humanoid_balance.py [--view] [--out out/humanoid_balance]`` (``--view``: live Meshcat view
on 127.0.0.1; a self-contained replay page is written to ``<out>/replay.html`` unless ``--out ''``).
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np
import pinocchio as pin

from wbc_twmm.stack import TaskStack
from wbc_twmm.tasks import CoMTask, Configuration, Dynamics, FrameTask, PostureTask, load_example_robot
from wbc_twmm.tasks.contacts import PlaneContact

SOLES = ("left_sole_link", "right_sole_link")
SOLE_LENGTH, SOLE_WIDTH = 0.20, 0.13  # [m], inside Talos's 0.21 x 0.138 m sole (an inner approximation)
MU = 0.5
SWAY = np.array([0.0, 0.05, -0.03])  # [m]
LIFT = 0.03  # [m]
PHASES = (("sway", 0.0, 1.5), ("shift", 1.5, 3.2), ("lift", 3.2, 4.0), ("hold", 4.0, 5.0))


def min_jerk(t: float, t0: float, t1: float) -> tuple[float, float, float]:
    """(s, ṡ, s̈) of the minimum-jerk blend from 0 at t0 to 1 at t1 [1, 1/s, 1/s²]."""
    if t <= t0:
        return 0.0, 0.0, 0.0
    if t >= t1:
        return 1.0, 0.0, 0.0
    T = t1 - t0
    u = (t - t0) / T
    return (
        10 * u**3 - 15 * u**4 + 6 * u**5,
        (30 * u**2 - 60 * u**3 + 30 * u**4) / T,
        (60 * u - 180 * u**2 + 120 * u**3) / T**2,
    )


def cop_margin(contact: PlaneContact, wrench: np.ndarray) -> float:
    """Distance of the CoP to the nearest edge of the sole [m] (negative outside)."""
    cop = contact.centre_of_pressure(wrench)
    return float(min(0.5 * contact.length - abs(cop[0]), 0.5 * contact.width - abs(cop[1])))


def run(
    dt: float = 2e-3, view: bool = False, out: Path | None = Path("out/humanoid_balance"), until: float | None = None
) -> dict:
    """Simulate the scenario (up to ``until`` [s] if given); returns the per-phase figures and the final errors."""
    robot = load_example_robot("talos")
    model = robot.model
    data = model.createData()
    q, v = robot.q0.copy(), np.zeros(model.nv)
    config = Configuration(model, q, v)
    actuated = robot.actuated_joints
    tau_max = model.effortLimit[6:].copy()

    com = CoMTask(model, kp=100.0, kd=20.0)
    posture = PostureTask(model, actuated, kp=10.0, kd=6.0)
    posture.set_target(q[7:])
    foot = FrameTask(model, SOLES[1], kp=400.0, kd=40.0, name="right_foot")
    soles = [PlaneContact(model, f, length=SOLE_LENGTH, width=SOLE_WIDTH, mu=MU, kp=100.0, kd=20.0) for f in SOLES]
    dyn = Dynamics(actuated=actuated, tau_max=tau_max, passive=("root_joint",))
    stack = TaskStack(model, [com, foot, posture], method="qp", dynamics=dyn, contacts=soles)

    pin.framesForwardKinematics(model, data, q)
    c0 = pin.centerOfMass(model, data, q).copy()
    left0 = pin.SE3(data.oMf[soles[0].frame_id])
    right0 = pin.SE3(data.oMf[soles[1].frame_id])
    over_left = np.array([left0.translation[0], left0.translation[1], c0[2] + SWAY[2]])  # COM above the left sole
    swayed = c0 + SWAY

    viewer = None
    if view:
        from wbc_twmm.robot_view import RobotView

        viewer = RobotView(model, robot.visual_model, markers=("com", "com_target"), q0=q)
        print(f"live view: {viewer.url}")
    times, qs, coms, targets = [], [], [], []
    rows = {name: Counter() for name, t0, _ in PHASES if until is None or t0 <= until}
    stats = {name: dict(com=0.0, drift=0.0, acc=0.0, fmin=np.inf, cop=np.inf, tau=0.0) for name in rows}
    steps = int(round((PHASES[-1][2] if until is None else until) / dt))
    try:
        for k in range(steps + 1):
            t = k * dt
            phase = next(name for name, t0, t1 in PHASES if t0 <= t < t1 or t1 == PHASES[-1][2])
            s, ds, dds = min_jerk(t, 0.0, 1.5)
            r, dr, ddr = min_jerk(t, 1.5, 3.0)
            c_ref = c0 + s * SWAY + r * (over_left - swayed)
            c_vel = ds * SWAY + dr * (over_left - swayed)
            c_acc = dds * SWAY + ddr * (over_left - swayed)
            com.set_target(c_ref, c_vel, c_acc)
            h, dh, ddh = min_jerk(t, 3.2, 4.0)
            lifted = pin.SE3(right0.rotation, right0.translation + [0.0, 0.0, LIFT * h])
            foot.set_target(lifted, np.r_[0.0, 0.0, LIFT * dh, 0, 0, 0], np.r_[0.0, 0.0, LIFT * ddh, 0, 0, 0])
            if t >= 3.2 and soles[1].active:
                soles[1].deactivate()  # the foot lifts: its forces held at zero, its acceleration free
            sol = stack.solve(config)

            # Independent checks with Pinocchio (from the solved q̈, not from the stack's buffers).
            st = stats[phase]
            rows[phase][sol.status.value] += 1
            pin.forwardKinematics(model, data, q, v, sol.qdd)
            pin.updateFramePlacements(model, data)
            for c in soles:
                if c.active:
                    acc = pin.getFrameClassicalAcceleration(model, data, c.frame_id, pin.LOCAL).vector
                    target = c.acceleration  # the Baumgarte term −Kd·(J v) − Kp·e
                    st["acc"] = max(st["acc"], float(np.abs(acc - target).max()))
                    w = sol.forces[c.name]
                    st["fmin"] = min(st["fmin"], float(w[2]))
                    st["cop"] = min(st["cop"], cop_margin(c, w))
            st["drift"] = max(
                st["drift"], float(np.linalg.norm(data.oMf[soles[0].frame_id].translation - left0.translation))
            )
            st["tau"] = max(st["tau"], float(np.max(np.abs(sol.tau) / tau_max)))
            com_now = pin.centerOfMass(model, data, q)
            st["com"] = max(st["com"], float(np.linalg.norm(com_now - c_ref)))

            times.append(t)
            qs.append(q.copy())
            coms.append(com_now.copy())
            targets.append(c_ref.copy())
            if viewer is not None:
                viewer.maybe_display(t, q, markers={"com": com_now, "com_target": c_ref})
            v = v + dt * sol.qdd
            q = pin.integrate(model, q, dt * v)
            config.update(q, v)
    finally:
        if viewer is not None:
            viewer.close()

    pin.framesForwardKinematics(model, data, q)
    result = {
        "stats": stats,
        "statuses": rows,
        "com_error": float(np.linalg.norm(pin.centerOfMass(model, data, q) - over_left)),
        "foot_height": float(data.oMf[soles[1].frame_id].translation[2] - right0.translation[2]),
        "left_drift": float(np.linalg.norm(data.oMf[soles[0].frame_id].translation - left0.translation)),
    }
    if out is not None:
        from wbc_twmm.robot_view import save_replay_page

        markers = {"com": np.array(coms), "com_target": np.array(targets)}
        result["replay"] = save_replay_page(out / "replay.html", model, robot.visual_model, times, qs, markers=markers)
    return result


def print_table(result: dict) -> None:
    """The per-phase figures, with units."""
    header = (
        f"{'phase':<6} {'COM err [mm]':>12} {'foot drift [mm]':>15} {'max contact acc':>15} {'min Fz [N]':>10}"
        f" {'CoP margin [mm]':>15} {'max |τ|/τ_max':>13}  statuses"
    )
    print(header)
    for name, st in result["stats"].items():
        statuses = ", ".join(f"{k} {n}" for k, n in sorted(result["statuses"][name].items()))
        print(
            f"{name:<6} {1e3 * st['com']:12.3f} {1e3 * st['drift']:15.4f} {st['acc']:15.2e} {st['fmin']:10.1f}"
            f" {1e3 * st['cop']:15.2f} {st['tau']:13.3f}  {statuses}"
        )
    print("(contact acc: |a − a*| [m/s², rad/s²] of the active soles, a* the Baumgarte target)")
    print(
        f"final: COM {1e3 * result['com_error']:.2f} mm from its target over the left sole, right foot lifted "
        f"{1e3 * result['foot_height']:.2f} mm, left sole drift {1e3 * result['left_drift']:.4f} mm"
    )
    if "replay" in result:
        print(f"replay page: {result['replay']}")


def main(argv: list[str] | None = None) -> None:
    """Command line: ``--view``, ``--out``, ``--dt``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--view", action="store_true", help="live Meshcat view (server on 127.0.0.1)")
    parser.add_argument("--out", default="out/humanoid_balance", help="folder of the replay page ('' for none)")
    parser.add_argument("--dt", type=float, default=2e-3, help="control period [s]")
    args = parser.parse_args(argv)
    print_table(run(dt=args.dt, view=args.view, out=Path(args.out) if args.out else None))


if __name__ == "__main__":
    main()
