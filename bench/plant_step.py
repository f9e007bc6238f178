"""Microseconds per physics step of the plant, as a ratio to ``pin.aba`` on the same model in the same run.

The robot rolls at 0.5 m/s over the default rough floor with its body clamped (an enormous armature), the arm
held by its motors: contact, springs and friction all active. Each round times ``pin.aba`` on the same model
(the plain call, q, v, τ, no external forces: the anchor of every ratio in ``bench/``), then ``Plant.step``, then
``Plant.advance`` (a control period's 10 substeps in one call), interleaved so that the VM's changing speed
affects all three alike; the ratio is taken per round and its median printed.

Then the numba kernels' compile time in a first process and load time in a second one (both in fresh processes
with a temporary ``NUMBA_CACHE_DIR``, so the project's own cache is left alone).

``--check`` runs the plant and, from the state before each step, an independent reference step written here from
the documented equations (:mod:`wbc_twmm.plant`, :mod:`wbc_twmm.terrain`): NumPy force assembly, a brute-force
terrain search over every plate (no bisection), the friction bound and semi-implicit Euler around ``pin.aba``. It
prints the largest differences of the next state and of the contact force over a run that crosses every plate,
for the default tyre and a stiff (6e6 N/m) one.

Run: ``python bench/plant_step.py [--rounds 300] [--check] [--no-compile-times | --compile-times-only]``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np
import pinocchio as pin

from wbc_twmm import RobotParams, load_robot
from wbc_twmm.plant import Command, Plant
from wbc_twmm.terrain import rough_floor

_BLOCK = 100  # calls per timed block: short, so that aba and the step see the same load


def _rolling_plant(params: RobotParams | None = None) -> tuple[Plant, Command]:
    robot = load_robot(params)
    plant = Plant(robot, terrain=rough_floor())
    plant.reset(forward_speed=0.5, x=0.4)
    robot.model.armature[robot.joints["body"].idx_v] = 1e9  # keep the unbalanced body from falling
    hold = Command(plant.truth().spring_torque / np.array([a.torque_constant for a in robot.params.arm]), 0.0)
    return plant, hold


def _per_call_us(function, calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        function()
    return (time.perf_counter() - start) / calls * 1e6


def timing(rounds: int) -> None:
    """Print µs of aba, step and advance (per step) and their ratios to aba, from interleaved short blocks.

    Each round times a block of each; the ratio is taken per round (median printed) and between the fastest
    blocks (the least disturbed by other processes on a shared machine).
    """
    plant, hold = _rolling_plant()
    model = plant.robot.model
    data = model.createData()
    q, v, tau = plant.q.copy(), plant.v.copy(), np.zeros(model.nv)

    def aba() -> None:
        pin.aba(model, data, q, v, tau)

    def step() -> None:
        plant.step(hold)

    def advance() -> None:
        plant.advance(hold, 10)

    timed = {"aba": (aba, _BLOCK, 1), "step": (step, _BLOCK, 1), "advance": (advance, _BLOCK // 10, 10)}
    samples: dict[str, list[float]] = {name: [] for name in timed}
    for k in range(rounds + 10):  # the first 10 rounds warm up
        for name, (function, calls, steps) in timed.items():
            us = _per_call_us(function, calls) / steps
            if k >= 10:
                samples[name].append(us)
        if plant.q[plant.robot.joints["base_x"].idx_q] > 3.6:  # past the last plate: roll again from the start
            plant.reset(forward_speed=0.5, x=0.4)
    aba_us = samples["aba"]
    print(
        f"pin.aba (same model, no external force): median {statistics.median(aba_us):.2f} µs, fastest block "
        f"{min(aba_us):.2f} µs ({rounds} rounds of {_BLOCK} calls, interleaved with the plant)"
    )
    for name, label in (("step", "Plant.step"), ("advance", "Plant.advance(·, 10), per step")):
        ratios = [s / a for s, a in zip(samples[name], aba_us, strict=True)]
        print(
            f"{label}: median {statistics.median(samples[name]):.2f} µs = {statistics.median(ratios):.2f}x aba "
            f"(per-round ratio, quartiles {np.percentile(ratios, 25):.2f}-{np.percentile(ratios, 75):.2f}); "
            f"fastest block {min(samples[name]):.2f} µs = {min(samples[name]) / min(aba_us):.2f}x aba's fastest"
        )
    factor = plant.dt * 1e6 / statistics.median(samples["advance"])
    print(f"physics step {plant.dt * 1e3:.2f} ms: real-time factor {factor:.1f} (advance)")


_FIRST_STEP = """
import time
clocks = (time.perf_counter, time.process_time)
t0 = [c() for c in clocks]
from numba import njit
from wbc_twmm import load_robot
from wbc_twmm.plant import Plant
from wbc_twmm.terrain import rough_floor
robot = load_robot()
t1 = [c() for c in clocks]
@njit(cache=True)
def noop(x):
    return x
noop(1.0)  # numba's own first-use set-up (its compiler and target), paid once by any kernel in the process
t2 = [c() for c in clocks]
plant = Plant(robot, terrain=rough_floor())
plant.step()
plant.advance(None, 2)
plant.truth()
plant.terrain.contacts(0.6, 0.2, 0.2)
t3 = [c() for c in clocks]
print(*(b[k] - a[k] for a, b in ((t0, t1), (t1, t2), (t2, t3)) for k in range(2)))
"""


def compile_times() -> None:
    """Print the kernels' compile time (first process) and load time (second process), fresh numba cache.

    The compilation is the first process's time (imports to the first steps) less the second's. Wall and CPU
    seconds: on a shared machine the wall time also counts other processes' load.
    """
    with tempfile.TemporaryDirectory() as cache:
        script = os.path.join(cache, "first_step.py")  # a file, so that its own function can be cached too
        with open(script, "w") as f:
            f.write(_FIRST_STEP)
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = []
        for _ in range(2):
            out = subprocess.run([sys.executable, script], env=env, capture_output=True, text=True)
            if out.returncode != 0:
                raise RuntimeError(out.stderr)
            runs.append([float(x) for x in out.stdout.split()])
    (wall_1, wall_2), (cpu_1, cpu_2) = ([sum(run[k::2]) for run in runs] for k in (0, 1))  # whole process, each
    imports, setup, kernels = (f"{runs[1][i]:.2f} s ({runs[1][i + 1]:.2f} s CPU)" for i in (0, 2, 4))
    print(
        f"plant kernels in a new process, imports included (the terrain search compiles on import): empty numba cache "
        f"{wall_1:.2f} s ({cpu_1:.2f} s CPU), cache filled {wall_2:.2f} s ({cpu_2:.2f} s CPU)"
    )
    print(
        f"  compilation: {wall_1 - wall_2:.2f} s ({cpu_1 - cpu_2:.2f} s CPU); second process: the imports with the "
        f"model {imports}, numba's own first-use set-up {setup} (once per process, shared by every kernel), loading "
        f"the kernels and the first steps {kernels}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )


# -- the independent reference step (--check) ------------------------------------------------------------------
def _reference_features(plates: list, cx: float, cz: float, radius: float) -> list[tuple[float, ...]]:
    """Every penetrated feature (x, z, n_x, n_z, depth), all plates visited (terrain.py's Voronoi rule)."""
    found, on_plate = [], False
    for p in plates:
        a, b, h = p.x_start, p.x_end, p.thickness
        if a < cx < b:
            on_plate = True
            if h < cz < h + radius:
                found.append((cx, h, 0.0, 1.0, radius - (cz - h)))
            continue
        for edge, side in ((a, -1.0), (b, 1.0)):
            beside = (cx <= edge and cx > edge - radius) if side < 0 else (cx >= edge and cx < edge + radius)
            if not beside:
                continue
            if cz >= h:  # the top corner
                d = math.hypot(cx - edge, cz - h)
                if 0.0 < d < radius:
                    found.append((edge, h, (cx - edge) / d, (cz - h) / d, radius - d))
            elif cz > 0.0:  # the face
                found.append((edge, cz, side, 0.0, radius - abs(cx - edge)))
    if not on_plate and 0.0 < cz < radius:
        found.append((cx, 0.0, 0.0, 1.0, radius - cz))
    return found


def _reference_step(plant: Plant, state: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, int]:
    """(next state S, contact force (F_x, F_z), contacts whose friction bound acted) from ``state``.

    ``state`` is a :meth:`Plant.state_vector`; the step follows the documented equations.
    """
    robot, p = plant.robot, plant.robot.params
    nv, n = robot.model.nv, robot.model.nv + 3
    q, theta_m, v, rate_m = state[:nv], state[nv:n], state[n : n + nv], state[n + nv : 2 * n]
    arm_i, wheel_i = state[2 * n : 2 * n + 3], state[2 * n + 3]
    j = robot.joints
    ix, iz, iw, ib = (j[name].idx_v for name in ("base_x", "base_z", "wheel", "body"))
    arm = robot.v_arm
    stiffness, damping = np.array([a.stiffness for a in p.arm]), np.array([a.damping for a in p.arm])
    spring = stiffness * (theta_m - q[arm]) + damping * (rate_m - v[arm])
    tau = np.zeros(nv)
    tau[arm] = spring
    torque = p.wheel_motor.torque_constant * wheel_i
    slip_rate = v[iw] - v[ib]
    bearing_viscous = (p.wheel_motor.viscous_friction + p.passive_joint.viscous) * slip_rate
    # The bearing's Coulomb term and its bound (plant.py): |τ_c| <= I_rel·|Δω|/h.
    wheel_in, body_in = (robot.model.inertias[j[name].joint_id] for name in ("wheel", "body"))
    m_w, i_w = wheel_in.mass, wheel_in.inertia[1, 1]
    lever2 = body_in.lever[0] ** 2 + body_in.lever[2] ** 2
    i_b = body_in.inertia[1, 1] + lever2 * m_w * body_in.mass / (m_w + body_in.mass)
    coulomb = p.passive_joint.coulomb * math.tanh(slip_rate / p.passive_joint.velocity_scale)
    coulomb = math.copysign(min(abs(coulomb), abs(slip_rate) / (1 / i_w + 1 / i_b) / h), coulomb)
    tau[iw] = torque - bearing_viscous - coulomb
    tau[ib] = -torque + bearing_viscous + coulomb
    # contact
    c, radius = p.contact, p.wheel_radius
    cx, cz = q[ix], radius + q[iz]
    pushing = []
    for px, pz, nx, nz, depth in _reference_features(plant.terrain.plates, cx, cz, radius):
        r = np.array([px - cx, pz - cz])
        u = np.array([v[ix] + v[iw] * r[1], v[iz] - v[iw] * r[0]])
        normal = c.stiffness * depth - c.damping * (u @ np.array([nx, nz]))
        if normal > 0.0:
            pushing.append((r, u, np.array([nx, nz]), normal))
    rim_mass = 1.0 / (1.0 / m_w + radius**2 / i_w)
    total, moment, bounded = np.zeros(2), 0.0, 0
    for r, u, nrm, normal in pushing:
        tangent = np.array([nrm[1], -nrm[0]])
        slip = u @ tangent
        friction = -c.friction * normal * math.tanh(slip / c.slip_velocity_scale)
        cap = rim_mass * abs(slip) / (len(pushing) * h)
        bounded += abs(friction) > cap
        friction = math.copysign(min(abs(friction), cap), friction)
        force = normal * nrm + friction * tangent
        total += force
        moment += r[1] * force[0] - r[0] * force[1]
    # the world-frame force and moment about the axle, in the wheel joint's frame (Pinocchio's placement)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    wheel = j["wheel"].joint_id
    world_to_wheel = data.oMi[wheel].rotation.T
    fext = pin.StdVec_Force()
    for _ in range(robot.model.njoints):
        fext.append(pin.Force.Zero())
    fext[wheel] = pin.Force(world_to_wheel @ [total[0], 0.0, total[1]], world_to_wheel @ [0.0, moment, 0.0])
    link_acc = pin.aba(robot.model, data, q, v, tau, fext)
    motor_acc = (np.array([a.torque_constant for a in p.arm]) * arm_i - spring) / np.array(
        [a.rotor_inertia for a in p.arm]
    ) - np.array([a.viscous_friction for a in p.arm]) / np.array([a.rotor_inertia for a in p.arm]) * rate_m
    new_v = np.concatenate([v + h * link_acc, rate_m + h * motor_acc])
    new_q = np.concatenate([q, theta_m]) + h * new_v
    return np.concatenate([new_q, new_v]), total, bounded


def check() -> None:
    """Print the largest differences between Plant.step and the reference step, per state part and force."""
    base = RobotParams()
    stiff = replace(base, contact=replace(base.contact, stiffness=6e6))
    for label, params in (("default tyre", base), ("stiff tyre 6e6 N/m", stiff)):
        plant, hold = _rolling_plant(params)
        nv, n = plant.robot.model.nv, plant.robot.model.nv + 3
        worst = dict.fromkeys(("q", "motor angle", "v", "motor rate"), 0.0)
        force_diff, scale, steps, bounded = 0.0, 0.0, 0, 0
        while plant.q[plant.robot.joints["base_x"].idx_q] < 1.0 and steps < 20_000:  # across the first plate
            before = plant.state_vector()
            expected, force, active = _reference_step(plant, before, plant.dt)
            bounded += active > 0
            plant.step(hold)
            after = plant.state_vector()[: 2 * n]
            for name, part in zip(
                worst, (slice(0, nv), slice(nv, n), slice(n, n + nv), slice(n + nv, 2 * n)), strict=True
            ):
                worst[name] = max(worst[name], float(np.max(np.abs(after[part] - expected[part]))))
            contact = np.array([plant.contact.force_x, plant.contact.force_z])
            force_diff = max(force_diff, float(np.max(np.abs(contact - force))))
            scale = max(scale, float(np.max(np.abs(force))))
            steps += 1
        x = plant.q[plant.robot.joints["base_x"].idx_q]
        print(f"--check, {label}: {steps} steps from x = 0.4 to {x:.2f} m over the first plate's two edges")
        print(f"  (reference: this file's documented-equation step; friction bound acting in {bounded} steps)")
        print("  largest |difference| of the next state: " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
        print(f"  contact force: {force_diff:.1e} N (largest force {scale:.0f} N)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=300, help="timed rounds (a block of aba, step, advance each)")
    parser.add_argument("--check", action="store_true", help="compare with the reference step instead of timing")
    parser.add_argument("--no-compile-times", action="store_true", help="skip the compile/load measurement")
    parser.add_argument("--compile-times-only", action="store_true", help="only the compile/load measurement")
    args = parser.parse_args()
    if args.check:
        check()
        return
    if args.compile_times_only:
        compile_times()
        return
    timing(args.rounds)
    if not args.no_compile_times:
        compile_times()


if __name__ == "__main__":
    main()
