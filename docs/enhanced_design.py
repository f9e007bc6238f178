"""The enhanced design (issue #17) against the paper's controller and against the bound: the tables of docs/enhanced.md.

Run: python docs/enhanced_design.py [--skip-runs] [--skip-bound] [--skip-certificate] [--output-feedback]
[--lqg-loop] [--edge-windows] [--seeds 100 101 102] [--workers 2]
or: python docs/enhanced_design.py --held-out 1 2 3 [--held-out-plants nominal heavier longer]
or: python docs/enhanced_design.py --sweep-compare PAPER/rows.csv ENHANCED/rows.csv
or: python docs/enhanced_design.py --robustness
(about 15 min of CPU with the runs; the certificate and the bound alone take about 2 min; --output-feedback alone
about 30 s; --lqg-loop about 5 min; --edge-windows about 1 min; --robustness about 8 min)

1. Certificate (``wbc_twmm.certificate``) of the paper baseline (rrc=False), the paper with RRC and the enhanced
   design on the nominal, heavier and longer plants: stable or not, the slowest mode, the least-damped modes of
   10-40 rad/s (the arm's lowest modes) and of 5-120 rad/s (with its higher ones), with their damping ratios.
2. The bound (``wbc_twmm.bound``): the filtered COG error energy per plate edge of the three controllers in the
   linearised loop, the full-information optimum over the control effort, and its second check, the optimal
   full-information controller on the nonlinear plant over a real plate.
3. The rough floor (``scenarios.rough_floor``) for the three controllers on the default floor for the three
   plants, and on held-out random floors (seeds not used in the design): vibration x / z as
   ``scenarios.metrics`` measures it (the true COG minus each controller's own command), the same against a
   common command (the nominal COG led by the drive profile's acceleration, the same for every controller), the
   reductions against the paper baseline, the final position and the arrival time.

4. ``--output-feedback``: the output-feedback (H2/LQG) bound with the robot's sensors (``wbc_twmm.lqg``) against
   the full-information bound over the control effort, its sensitivity to the inclinometer's and gyro's noise,
   the separation formula against the Lyapunov solve, and the second method (the LQG loop run tick by tick on the
   linear model).
5. ``--lqg-loop``: LQG loops on top of the enhanced design (``wbc_twmm.lqg.design_plant_loop``): their cost in
   the linearised loop, the certificate on the three plants, and the first plate (3.0-5.5 s) of the default
   rough floor on the nonlinear plant against the enhanced design alone.
6. ``--edge-windows``: where the z error of the paper baseline and of the enhanced design sits (nominal, default
   floor): its energy in windows after the plate edges, its frequency bands, the currents' peaks against their
   limits and the contact's normal force.
7. ``--held-out SEED ...``: only the acceptance on those random floors (x and z halved, within 2 cm of 3.8 m, no
   later than the paper with RRC), one row per floor, and the median and worst z change.
8. ``--sweep-compare``: the same acceptance per plant from the rows of ``wbc-twmm sweep
   examples/rough_floor_study.toml`` and ``wbc-twmm sweep examples/enhanced_study.toml``.
9. ``--robustness``: the same acceptance (within 2 cm of each drive's own goal) on conditions the design never
   used (:data:`ROBUSTNESS`): other drive distances and durations, thinner and thicker plates, other layouts and
   seeds, a plant with other masses and lengths, a wheel 10% smaller than the model's, MEMS-grade sensor noise,
   the last plate's far edge moved from 10 cm before the goal to 4 cm past it, tool payloads of 0.25-1 kg that the
   model does not know, and eight plants whose masses and lengths are each 0.8-1.2 times the model's.

Figures go to docs/figures/enhanced_*.png.
"""

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wbc_twmm import load_robot  # noqa: E402
from wbc_twmm.balance import DriveProfile, cog_lean_per_acceleration  # noqa: E402
from wbc_twmm.bound import (  # noqa: E402
    closed_loop_cost,
    current_limits,
    edge_system,
    linearise_plant,
    optimal_cost,
    peak_currents,
    response,
    simulate_full_information,
    sliding,
)
from wbc_twmm.certificate import closed_loop_eigenvalues  # noqa: E402
from wbc_twmm.controller import WholeBodyController  # noqa: E402
from wbc_twmm.enhanced import EnhancedController  # noqa: E402
from wbc_twmm.lqg import (  # noqa: E402
    EDGE_RATE,
    design_plant_loop,
    measurement_model,
    noise_variances,
    output_feedback_cost,
    simulate_linear,
    simulate_output_feedback,
)
from wbc_twmm.params import RobotParams, heavier, longer, nominal  # noqa: E402
from wbc_twmm.plant import Plant, SensorParams  # noqa: E402
from wbc_twmm.scenarios import default_rough_floor, high_pass, metrics, rough_floor  # noqa: E402
from wbc_twmm.simulation import simulate  # noqa: E402
from wbc_twmm.terrain import DEFAULT_PLATES, Terrain, flat_floor, random_rough_floor  # noqa: E402

PLANTS = {"nominal": nominal, "heavier": heavier, "longer": longer}
DESIGNS = {"paper baseline": ("paper", False), "paper + RRC": ("paper", True), "enhanced": ("enhanced", True)}
FIGURES = Path(__file__).resolve().parent / "figures"
NOMINAL = load_robot()
LIMITS = current_limits(NOMINAL)


def _map(function, cases: list, workers: int) -> dict:
    """``function`` of every case, on ``workers`` processes: {case: result}."""
    with ProcessPoolExecutor(workers) as pool:
        return dict(zip(cases, pool.map(function, cases), strict=True))


def controller(design: str, drive=None):
    """The controller of a row of DESIGNS, on the nominal model."""
    kind, rrc = DESIGNS[design]
    if kind == "enhanced":
        return EnhancedController(NOMINAL, drive=drive)
    return WholeBodyController(NOMINAL, rrc=rrc, drive=drive)


def arm_mode(certificate, band: tuple[float, float] = (5.0, 120.0)) -> tuple[complex, float]:
    """The least-damped mode with |Im s| in ``band`` [rad/s] and its damping ratio."""
    s = certificate.continuous[np.abs(np.abs(certificate.eigenvalues) - 1.0) > 3e-5]
    near = s[(np.abs(s.imag) > band[0]) & (np.abs(s.imag) < band[1])]
    zeta = -near.real / np.abs(near)
    i = int(np.argmin(zeta))
    return complex(near[i]), float(zeta[i])


def certificates() -> None:
    print(
        "\n## Certificate (stable; slowest mode [1/s]; the least-damped arm mode of 10-40 rad/s and that of"
        " 5-120 rad/s [1/s], with their damping ratios)"
    )
    for design in DESIGNS:
        for plant, params in PLANTS.items():
            c = closed_loop_eigenvalues(lambda _, d=design: controller(d), load_robot(params()))
            s = c.continuous[np.abs(np.abs(c.eigenvalues) - 1.0) > 3e-5]
            slow = s[np.argmax(s.real)]
            mode, zeta = arm_mode(c)
            lowest, zeta_lowest = arm_mode(c, (10.0, 40.0))
            print(
                f"| {design} | {plant} | {'stable' if c.stable else 'UNSTABLE'} | {slow.real:.2f} {slow.imag:+.2f}j"
                f" | {lowest.real:.2f} {abs(lowest.imag):+.2f}j, ζ {zeta_lowest:.3f}"
                f" | {mode.real:.2f} {abs(mode.imag):+.2f}j, ζ {zeta:.3f} |"
            )


def bound() -> dict:
    print("\n## Bound: filtered COG error per plate edge (5 mm at 0.6 m/s), sqrt(sum z^2) [mm·sqrt(tick)]")
    plant_robot = sliding(NOMINAL)
    costs = {d: np.sqrt(closed_loop_cost(lambda _, d=d: controller(d), plant_robot)) for d in DESIGNS}
    base = costs["paper baseline"]
    for design, c in costs.items():
        print(f"| {design} | {c[0] * 1e3:.3f} | {c[1] * 1e3:.3f} | {c[0] / base[0]:.3f} | {c[1] / base[1]:.3f} |")
    model = linearise_plant(plant_robot)
    system = edge_system(model, plant_robot)
    efforts = 10.0 ** np.arange(-4, -13, -1)  # below 1e-12 the Riccati solver fails
    rows = []
    for effort in efforts:
        zx, kx = optimal_cost(system, (1.0, 0.0), effort, LIMITS)
        zz, kz = optimal_cost(system, (0.0, 1.0), effort, LIMITS)
        peak = max(float(np.max(peak_currents(system, k) / LIMITS)) for k in (kx, kz))
        rows.append((effort, math.sqrt(zx[0]), math.sqrt(zz[1]), peak))
        print(
            f"| full information, effort {effort:.0e} | {rows[-1][1] * 1e3:.4f} | {rows[-1][2] * 1e3:.5f} |"
            f" {rows[-1][1] / base[0]:.4f} | {rows[-1][2] / base[1]:.5f} | peak current / limit {peak:.2f} |"
        )
    within = [r for r in rows if r[3] <= 1.0]
    effort = min(r[0] for r in within)
    print(f"smallest effort with the peak currents within the limits: {effort:.0e}")
    # Second method: the x-optimal full-information controller at that effort on the nonlinear plant, one plate.
    z, gain = optimal_cost(system, (1.0, 0.0), effort, LIMITS)
    blind = gain.copy()
    blind[:, system.n_plant] = 0.0  # what it does without knowing the edge's shaping state
    z_blind = (response(system, system.A - system.B @ blind) ** 2).sum(axis=0)
    logs = {
        name: simulate_full_information(model, system, gain, NOMINAL, terrain, 0.6, 2.5)
        for name, terrain in (("plate", Terrain([(0.0, 0.6, 0.005)])), ("flat", flat_floor()))
    }
    simulated = np.sqrt((high_pass(logs["plate"]["cog"] - logs["flat"]["cog"], 1000.0) ** 2).sum(axis=0) / 2.0)
    print(
        f"second method (x-optimal, effort {effort:.0e}): predicted per edge x {math.sqrt(z[0]) * 1e3:.4f},"
        f" without the edge's state {math.sqrt(z_blind[0]) * 1e3:.4f}, simulated on the plant over a 5 mm plate"
        f" at 0.6 m/s {simulated[0] * 1e3:.4f} mm·sqrt(tick) ({simulated[0] / base[0]:.3f} of the baseline's"
        f" linear cost)"
    )
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.loglog([r[0] for r in rows], [r[1] / base[0] for r in rows], "o-", label="bound, x")
    ax.loglog([r[0] for r in rows], [r[2] / base[1] for r in rows], "s-", label="bound, z")
    for design, style in (("paper + RRC", ":"), ("enhanced", "--")):
        ax.axhline(costs[design][0] / base[0], color="C0", ls=style, lw=1)
        ax.axhline(costs[design][1] / base[1], color="C1", ls=style, lw=1)
    ax.axhline(0.5, color="k", lw=0.8)
    ax.set_xlabel("control effort weight")
    ax.set_ylabel("per-edge error / paper baseline")
    ax.set_title("full-information bound (dotted: paper+RRC, dashed: enhanced)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIGURES / "enhanced_bound.png", dpi=120)
    plt.close(fig)
    return costs


def output_feedback() -> None:
    print("\n## Output-feedback bound: per edge, RMS relative to the paper baseline's (sqrt of the energies)")
    plant_robot = sliding(NOMINAL)
    base = np.sqrt(closed_loop_cost(lambda _: controller("paper baseline"), plant_robot))
    full_system = edge_system(linearise_plant(plant_robot), plant_robot)
    model = linearise_plant(plant_robot, wheel_angle=True)
    system = edge_system(model, plant_robot)
    Cy = measurement_model(plant_robot, model)
    wheel = int(np.flatnonzero(model.keep == NOMINAL.joints["wheel"].idx_q)[0])
    print(
        "| effort | x: full information | x: LQG (noise's share) | z: full information | z: LQG (noise's share) |"
        " peak currents / limits | separation formula / Lyapunov |"
    )
    for effort in (1e-6, 1e-8, 1e-10, 1e-11):
        cells, peak, ratio = [], 0.0, []
        for axis, weights in ((0, (1.0, 0.0)), (1, (0.0, 1.0))):
            full, _ = optimal_cost(full_system, weights, effort, LIMITS)
            lqg = output_feedback_cost(system, Cy, noise_variances(), weights, effort, LIMITS, wheel)
            _, currents = simulate_linear(system, lqg, Cy, noise_variances(), 3000)
            peak = max(peak, float(np.max(np.abs(currents).max(axis=0) / LIMITS)))
            ratio.append(lqg.formula / lqg.weighted)
            cells += [
                f"{math.sqrt(full[axis]) / base[axis]:.5f}",
                f"{math.sqrt(lqg.total[axis]) / base[axis]:.5f} ({math.sqrt(lqg.noise[axis]) / base[axis]:.5f})",
            ]
        print(f"| {effort:.0e} | {' | '.join(cells)} | {peak:.2f} | {ratio[0]:.4f}, {ratio[1]:.4f} |")
    print("\nsensitivity (effort 1e-8): inclinometer / gyro noise [rad, rad/s], encoders' resolution")
    motor, wheel_step = SensorParams().motor_encoder_resolution, SensorParams().wheel_encoder_resolution
    cases = {
        "the floors (the simulated sensors are noise-free)": SensorParams(),
        "1e-4 / 1e-3": SensorParams(body_angle_noise=1e-4, body_rate_noise=1e-3),
        "1e-3 / 1e-2": SensorParams(body_angle_noise=1e-3, body_rate_noise=1e-2),
        "1e-3 / 1e-2, encoders 10x coarser": SensorParams(
            motor_encoder_resolution=10 * motor,
            wheel_encoder_resolution=10 * wheel_step,
            body_angle_noise=1e-3,
            body_rate_noise=1e-2,
        ),
    }
    for label, sensors in cases.items():
        cells = []
        for axis, weights in ((0, (1.0, 0.0)), (1, (0.0, 1.0))):
            lqg = output_feedback_cost(system, Cy, noise_variances(sensors), weights, 1e-8, LIMITS, wheel)
            cells.append(f"{'xz'[axis]} {math.sqrt(lqg.total[axis]) / base[axis]:.4f}")
        print(f"| {label} | {' | '.join(cells)} |")
    print("\nsecond method (effort 1e-8): the LQG loop run tick by tick on the linear model, energies [m²·tick]")
    for axis, weights in ((0, (1.0, 0.0)), (1, (0.0, 1.0))):
        lqg = output_feedback_cost(system, Cy, noise_variances(), weights, 1e-8, LIMITS, wheel)
        quiet, _ = simulate_linear(system, lqg, Cy, 0.0 * noise_variances(), 6000)
        noisy, _ = simulate_linear(system, lqg, Cy, noise_variances(), 100000, seed=2, edge=False)
        print(
            f"| {'xz'[axis]} | edge: Lyapunov {lqg.edge[axis]:.4e}, run {np.sum(quiet[:, axis] ** 2):.4e} |"
            f" noise per edge: Lyapunov {lqg.noise[axis]:.4e}, run {np.mean(noisy[1000:, axis] ** 2) / EDGE_RATE:.4e} |"
        )


def _per_edge_on_the_plant(run) -> np.ndarray | str:
    """√(Σ z²/2) [m·√tick] of a 5 mm plate at 0.6 m/s (two edges) on the nonlinear plant, less a flat floor."""
    try:
        logs = {n: run(t) for n, t in (("plate", Terrain([(0.0, 0.6, 0.005)])), ("flat", flat_floor()))}
    except ValueError:  # the currents became non-finite: the loop diverged
        return "diverged"
    return np.sqrt((high_pass(logs["plate"]["cog"] - logs["flat"]["cog"], 1000.0) ** 2).sum(axis=0) / 2.0)


def nonlinear_check() -> None:
    print("\nthe optimal controllers (effort 1e-8) on the nonlinear plant over one plate, per edge / baseline's")
    plant_robot = sliding(NOMINAL)
    base = np.sqrt(closed_loop_cost(lambda _: controller("paper baseline"), plant_robot))
    full_model = linearise_plant(plant_robot)
    full_system = edge_system(full_model, plant_robot)
    model = linearise_plant(plant_robot, wheel_angle=True)
    system = edge_system(model, plant_robot)
    Cy = measurement_model(plant_robot, model)
    wheel = int(np.flatnonzero(model.keep == NOMINAL.joints["wheel"].idx_q)[0])
    for axis, weights in ((0, (1.0, 0.0)), (1, (0.0, 1.0))):
        _, gain = optimal_cost(full_system, weights, 1e-8, LIMITS)
        lqg = output_feedback_cost(system, Cy, noise_variances(), weights, 1e-8, LIMITS, wheel)
        runs = {
            "full information": lambda t, g=gain: simulate_full_information(
                full_model, full_system, g, NOMINAL, t, 0.6, 2.5
            ),
            "LQG, the sensors": lambda t, r=lqg: simulate_output_feedback(model, r, NOMINAL, t, 0.6, 2.5),
        }
        for name, run in runs.items():
            cost = _per_edge_on_the_plant(run)
            text = cost if isinstance(cost, str) else f"x {cost[0] / base[0]:.4f}, z {cost[1] / base[1]:.4f}"
            print(f"| {'xz'[axis]}-optimal | {name} | {text} |")


LOOPS = {
    "filter on the sliding plant, effort 1e-3, velocity noise 1e-2": dict(effort=1e-3, force_noise=1e-2),
    "filter on the sliding plant, effort 1e-4, velocity noise 1e-2": dict(effort=1e-4, force_noise=1e-2),
    "with the friction state (0.1 A), effort 1e-4, velocity noise 0.1": dict(
        effort=1e-4, force_noise=1e-1, friction_noise=1e-1
    ),
}


def _window(case: tuple[str, str]) -> tuple[float, float, str]:
    """The first plate (3.0-5.5 s) of the default rough floor: vibration x, z [mm] and the status."""
    loop, plant = case
    design = None if loop == "none" else _loop_design(loop)
    made = Plant(load_robot(PLANTS[plant]()), terrain=default_rough_floor())
    log = simulate(made, EnhancedController(NOMINAL, drive=DriveProfile(), lqg=design or False), 5.5)
    a = log.arrays
    v = high_pass(a["cog"] - a["cog_cmd"], 1000.0)[a["t"] >= 3.0]
    rms = np.sqrt((v**2).mean(axis=0)) * 1e3
    return float(rms[0]), float(rms[1]), log.status


def _loop_design(name: str):
    settings = dict(LOOPS[name])
    effort = settings.pop("effort")
    return design_plant_loop(lambda _: EnhancedController(NOMINAL), NOMINAL, (0.0, 1.0), effort, **settings)


def lqg_loop(workers: int) -> None:
    print("\n## LQG loops on the enhanced design (z weight only): linearised cost / baseline, certificate, window")
    plant_robot = sliding(NOMINAL)
    base = np.sqrt(closed_loop_cost(lambda _: controller("paper baseline"), plant_robot))
    alone = np.sqrt(closed_loop_cost(lambda _: controller("enhanced"), plant_robot))
    print(f"| enhanced alone | {alone[0] / base[0]:.3f} / {alone[1] / base[1]:.3f} |")
    for name in LOOPS:
        design = _loop_design(name)
        cost = np.sqrt(closed_loop_cost(lambda _, d=design: EnhancedController(NOMINAL, lqg=d), plant_robot))
        cells = []
        for plant, params in PLANTS.items():
            c = closed_loop_eigenvalues(lambda _, d=design: EnhancedController(NOMINAL, lqg=d), load_robot(params()))
            s = c.continuous[np.abs(np.abs(c.eigenvalues) - 1.0) > 3e-5]
            slow = s[np.argmax(s.real)]
            state = "stable" if c.stable else "UNSTABLE"
            cells.append(f"{plant}: {state}, slowest {slow.real:.2f} {slow.imag:+.2f}j, arm ζ {arm_mode(c)[1]:.3f}")
        print(f"| {name} | {cost[0] / base[0]:.3f} / {cost[1] / base[1]:.3f} | {'; '.join(cells)} |")
    cases = [(loop, plant) for loop in ("none", *LOOPS) for plant in PLANTS]
    windows = _map(_window, cases, workers)
    for loop in ("none", *LOOPS):
        cells = [f"{p}: {windows[loop, p][0]:.4f} / {windows[loop, p][1]:.5f} ({windows[loop, p][2]})" for p in PLANTS]
        print(f"| window, {loop} | {' | '.join(cells)} |")


def _run(case: tuple[str, str, str]) -> dict:
    design, plant, floor = case
    kind, rrc = DESIGNS[design]
    terrain = None if floor == "default" else random_rough_floor(int(floor))
    log = rough_floor(rrc=rrc, plates=terrain, plant_params=PLANTS[plant](), design=kind)
    m = metrics(log)
    a = log.arrays
    drive, pose = DriveProfile(), np.array([0.0, *NOMINAL.params.nominal_arm_pose])
    lean = cog_lean_per_acceleration(NOMINAL, pose)
    common = np.tile(NOMINAL.cog(pose), (a["t"].size, 1))
    common[:, 0] += lean * np.array([drive.sample(t)[2] for t in a["t"]])
    common_vib = np.sqrt((high_pass(a["cog"] - common, 1000.0) ** 2).mean(axis=0))
    out = {k: m[k] for k in ("status", "vibration_x", "vibration_z", "distance", "arrival_time", "max_tilt")}
    out["common_x"], out["common_z"] = float(common_vib[0]), float(common_vib[1])
    if plant == "nominal" and floor == "default":
        out["trace"] = (a["t"], high_pass(a["cog"] - a["cog_cmd"], 1000.0))
    return out


def runs(seeds: list[int], workers: int) -> None:
    cases = [(d, p, "default") for p in PLANTS for d in DESIGNS]
    cases += [(d, "nominal", str(s)) for s in seeds for d in DESIGNS]
    cases += [(d, p, str(seeds[0])) for p in ("heavier", "longer") for d in DESIGNS]
    start = time.time()
    results = _map(_run, cases, workers)
    print(f"\n## Rough floor ({len(cases)} runs of 16 s, {time.time() - start:.0f} s)")
    print(
        "| plant | floor | design | vibration x / z [mm] | vs baseline x / z | common command x / z [mm] |"
        " final [m] | arrival [s] |"
    )
    for plant, floor in dict.fromkeys((p, f) for _, p, f in cases):
        base = results["paper baseline", plant, floor]
        for design in DESIGNS:
            r = results[design, plant, floor]
            print(
                f"| {plant} | {floor} | {design} | {r['vibration_x'] * 1e3:.3f} / {r['vibration_z'] * 1e3:.4f} |"
                f" {1 - r['vibration_x'] / base['vibration_x']:+.0%} /"
                f" {1 - r['vibration_z'] / base['vibration_z']:+.0%}"
                f" | {r['common_x'] * 1e3:.3f} / {r['common_z'] * 1e3:.4f} | {r['distance']:.4f} |"
                f" {r['arrival_time']:.2f} | {r['status']}"
            )
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for design in DESIGNS:
        t, v = results[design, "nominal", "default"]["trace"]
        for axis, ax in enumerate(axes):
            ax.plot(t, v[:, axis] * 1e3, lw=0.7, label=design)
    axes[0].set_ylabel("G_x error, 1 Hz HP [mm]")
    axes[1].set_ylabel("G_z error, 1 Hz HP [mm]")
    axes[1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, loc="upper right")
    fig.suptitle("nominal robot, default rough floor", fontsize=9)
    fig.tight_layout()
    fig.savefig(FIGURES / "enhanced_cog_error.png", dpi=120)
    plt.close(fig)


def _meets_acceptance(
    status: str, x_change: float, z_change: float, final: float, arrival: float, rrc: float, goal: float = 3.8
) -> bool:
    """Issue #17's acceptance for one run: up, x and z halved, within 2 cm of the goal, no later than the paper + RRC.

    A paper + RRC run that never arrives (NaN) is later than any arrival.
    """
    no_later = arrival <= rrc or (math.isnan(rrc) and not math.isnan(arrival))
    return status == "completed" and max(x_change, z_change) <= -0.5 and abs(final - goal) < 0.02 and no_later


def held_out(seeds: list[int], plants: list[str], workers: int) -> None:
    """The acceptance on many random floors never used in the design: one row per plant and floor."""
    cases = [(d, p, str(s)) for p in plants for s in seeds for d in DESIGNS]
    start = time.time()
    results = _map(_run, cases, workers)
    print(f"\n## Held-out random floors ({len(cases)} runs of 16 s, {time.time() - start:.0f} s)")
    print("| plant | seed | enhanced x / z vs baseline | arrival enhanced / paper + RRC [s] | final [m] | met |")
    print("| --- | ---: | ---: | ---: | ---: | --- |")
    z_changes = []
    for plant, floor in dict.fromkeys((p, f) for _, p, f in cases):
        base, rrc, new = (results[d, plant, floor] for d in DESIGNS)
        dx, dz = (new[k] / base[k] - 1.0 for k in ("vibration_x", "vibration_z"))
        z_changes.append(dz)
        met = _meets_acceptance(new["status"], dx, dz, new["distance"], new["arrival_time"], rrc["arrival_time"])
        print(
            f"| {plant} | {floor} | {dx:+.1%} / {dz:+.1%} | {new['arrival_time']:.2f} / {rrc['arrival_time']:.2f} |"
            f" {new['distance']:.4f} | {'yes' if met else '**no**'} |"
        )
    print(f"z change: median {np.median(z_changes):+.1%}, worst {max(z_changes):+.1%}")


def sweep_compare(paper_rows: Path, enhanced_rows: Path) -> None:
    """The acceptance per plant from two sweeps' rows.csv: examples/rough_floor_study.toml (the paper's controller
    with and without RRC) and examples/enhanced_study.toml (the enhanced design), case by case."""
    import csv

    def read(path: Path) -> dict:
        return {(r["variant"], r["floor.seed"], r["rrc"]): r for r in csv.DictReader(path.open())}

    paper, enhanced = read(paper_rows), read(enhanced_rows)
    print("\n## The sweeps compared (the same floors and plants)")
    print(
        "| plant | met | z change: median / worst | x change: worst | not met: seed (x / z, final [m], arrival [s]) |"
    )
    print("| --- | ---: | ---: | ---: | --- |")
    for variant in dict.fromkeys(k[0] for k in enhanced):
        seeds = sorted({k[1] for k in enhanced if k[0] == variant}, key=int)
        dx, dz, missed = [], [], []
        for seed in seeds:
            base, rrc, new = (
                paper[variant, seed, "False"],
                paper[variant, seed, "True"],
                enhanced[variant, seed, "True"],
            )
            x, z = (float(new[f"vibration_{a}"]) / float(base[f"vibration_{a}"]) - 1.0 for a in "xz")
            arrival, rrc_arrival = (float(r["arrival_time"] or "nan") for r in (new, rrc))
            final = float(new["distance"])
            dx.append(x)
            dz.append(z)
            if not _meets_acceptance(new["status"], x, z, final, arrival, rrc_arrival):
                missed.append(f"{seed} ({x:+.1%} / {z:+.1%}, {final:.3f}, {arrival:.2f} / RRC {rrc_arrival:.2f})")
        print(
            f"| {variant} | {len(seeds) - len(missed)}/{len(seeds)} | {np.median(dz):+.1%} / {max(dz):+.1%} |"
            f" {max(dx):+.1%} | {'; '.join(missed)} |"
        )


def _far_edge_floor(edge: float) -> Terrain:
    """The default floor with its last plate (5 mm) moved so that its far edge is at ``edge`` [m]."""
    return Terrain([*DEFAULT_PLATES[:3], (edge - 0.3, 0.3, 0.005)])


def _random_plants(count: int, seed: int = 7, spread: float = 0.2) -> list[RobotParams]:
    """Plants whose four masses and four lengths are each the nominal one times U(1 − spread, 1 + spread)."""
    base, rng = RobotParams(), np.random.default_rng(seed)
    plants = []
    for _ in range(count):
        masses, lengths = (np.array(v) * rng.uniform(1 - spread, 1 + spread, 4) for v in (base.masses, base.lengths))
        plants.append(RobotParams(masses=tuple(masses.tolist()), lengths=tuple(lengths.tolist())))
    return plants


ROBUSTNESS = {
    "drive 2 m in 6 s": ("target", dict(drive=DriveProfile(2.0, 6.0), duration=14.0)),
    "drive 5 m in 10 s": ("target", dict(drive=DriveProfile(5.0, 10.0), duration=18.0)),
    "drive 5 m in 10 s, longer": ("target", dict(drive=DriveProfile(5.0, 10.0), duration=18.0, plant_params=longer())),
    "3.8 m in 6 s": ("target", dict(drive=DriveProfile(3.8, 6.0), duration=14.0)),
    "3.8 m in 6 s, heavier": ("target", dict(drive=DriveProfile(3.8, 6.0), duration=14.0, plant_params=heavier())),
    "3.8 m in 6 s, longer": ("target", dict(drive=DriveProfile(3.8, 6.0), duration=14.0, plant_params=longer())),
    "plates 2 mm": ("floor", dict(plates=Terrain([(s, n, 0.002) for s, n, _ in DEFAULT_PLATES]))),
    "plates 8 mm": ("floor", dict(plates=Terrain([(s, n, 0.008) for s, n, _ in DEFAULT_PLATES]))),
    "plates 10 mm": ("floor", dict(plates=Terrain([(s, n, 0.010) for s, n, _ in DEFAULT_PLATES]))),
    "six plates 0.1-0.3 m": ("floor", dict(plates=random_rough_floor(31, 6, (0.3, 3.3), (0.1, 0.3)))),
    "two plates 0.6-1 m": ("floor", dict(plates=random_rough_floor(32, 2, length=(0.6, 1.0)))),
    **{f"random seed {s}": ("floor", dict(plates=random_rough_floor(s))) for s in (40, 41, 43, 44)},
    "masses (12, 1.3, 1.0, 0.7) kg, lengths (0.15, 0.22, 0.22, 0.2) m": (
        "plant",
        dict(plant_params=RobotParams(masses=(12.0, 1.3, 1.0, 0.7), lengths=(0.15, 0.22, 0.22, 0.2))),
    ),
    "wheel radius 0.18 m (the model's 0.2)": ("plant", dict(plant_params=RobotParams(wheel_radius=0.18))),
    "MEMS-grade sensor noise": (
        "sensors",
        dict(
            sensors=SensorParams(
                body_angle_noise=1e-3, body_rate_noise=1e-2, acceleration_noise=0.05, current_noise=0.01
            )
        ),
    ),
    **{f"last plate's far edge at {e:.2f} m": ("goal near an edge", dict(plates=_far_edge_floor(e))) for e in
       (3.70, 3.72, 3.74, 3.76, 3.78, 3.80, 3.82, 3.84)},
    **{f"tool payload {m} kg": ("plant", dict(plant_params=RobotParams().with_tool_payload(m)))
       for m in (0.25, 0.5, 0.75, 1.0)},
    **{f"random plant {k}: masses, lengths x U(0.8, 1.2)": ("plant", dict(plant_params=p))
       for k, p in enumerate(_random_plants(8))},
}  # fmt: skip
"""Conditions never used in the design (``--robustness``): other targets, floors, plants and sensors."""


def _robustness_run(case: tuple[str, str]) -> dict:
    design, name = case
    kind, rrc = DESIGNS[design]
    return metrics(rough_floor(rrc=rrc, design=kind, **ROBUSTNESS[name][1]))


def robustness(workers: int) -> None:
    """The acceptance on targets, floors, plants and sensors never used in the design: one row per condition."""
    cases = [(d, name) for name in ROBUSTNESS for d in DESIGNS]
    start = time.time()
    results = _map(_robustness_run, cases, workers)
    print(f"\n## Robustness: conditions never used ({len(cases)} runs, {time.time() - start:.0f} s)")
    print(
        "| kind | condition | enhanced x / z vs baseline | paper + RRC x / z | final enhanced / paper + RRC [m] |"
        " arrival enhanced / paper + RRC [s] | met |"
    )
    print("| --- | --- | ---: | ---: | ---: | ---: | --- |")
    met = 0
    for name, (kind, options) in ROBUSTNESS.items():
        base, rrc, new = (results[d, name] for d in DESIGNS)
        goal = options.get("drive", DriveProfile()).distance
        dx, dz = (new[k] / base[k] - 1.0 for k in ("vibration_x", "vibration_z"))
        rx, rz = (rrc[k] / base[k] - 1.0 for k in ("vibration_x", "vibration_z"))
        ok = _meets_acceptance(new["status"], dx, dz, new["distance"], new["arrival_time"], rrc["arrival_time"], goal)
        met += ok
        print(
            f"| {kind} | {name} | {dx:+.1%} / {dz:+.1%} | {rx:+.1%} / {rz:+.1%} |"
            f" {new['distance']:.4f} / {rrc['distance']:.4f} | {new['arrival_time']:.2f} / {rrc['arrival_time']:.2f} |"
            f" {'yes' if ok else '**no**'} |"
        )
    print(f"met: {met} of {len(ROBUSTNESS)}")


EDGE_BINS = ((-0.02, 0.03), (0.03, 0.1), (0.1, 0.3))
"""Windows after each edge event [s]: the corner met (or the far edge passed), the first cycle, the ringing."""
Z_BANDS = ((1, 3), (3, 6), (6, 9), (9, 15), (15, 40))
"""Frequency bands of the z error's energy [Hz]."""


def _edge_events(x_wheel: np.ndarray, t: np.ndarray, terrain: Terrain, radius: float) -> list[float]:
    """Times the wheel meets each plate's near corner (axle √(2Rh) before it) and the axle passes its far edge."""
    events = []
    for plate in terrain.plates:
        for x in (plate.x_start - math.sqrt(2.0 * radius * plate.thickness), plate.x_end):
            events.append(float(t[np.argmax(x_wheel >= x)]))
    return sorted(events)


def _edge_split(design: str) -> dict:
    kind, rrc = DESIGNS[design]
    log = rough_floor(rrc=rrc, design=kind)
    a, rate = log.arrays, 1000.0
    t, z = a["t"], high_pass(a["cog"] - a["cog_cmd"], rate)[:, 1]
    near = np.zeros(t.size, bool)
    split = np.zeros(len(EDGE_BINS) + 1)
    for event in _edge_events(a["x_wheel"], t, default_rough_floor(), NOMINAL.params.wheel_radius):
        for k, (lo, hi) in enumerate(EDGE_BINS):
            rows = (t >= event + lo) & (t < event + hi)
            split[k] += (z[rows] ** 2).sum()
            near |= rows
    split[-1] = (z[~near] ** 2).sum()
    f, power = np.fft.rfftfreq(t.size, 1.0 / rate), np.abs(np.fft.rfft(z)) ** 2
    bands = [power[(f >= lo) & (f < hi)].sum() / power[f >= 1.0].sum() for lo, hi in Z_BANDS]
    return {
        "split": split / t.size,
        "bands": bands,
        "peak_currents": np.abs(a["command"]).max(axis=0) / LIMITS,
        "normal_force": (float(a["contact_force"][:, 1].min()), float(a["contact_force"][:, 1].max())),
    }


def edge_windows(workers: int) -> None:
    """Where the z error's energy sits: windows after the edge events, frequency bands, the actuators' use."""
    designs = ["paper baseline", "enhanced"]
    results = _map(_edge_split, designs, workers)
    bins = " | ".join(f"{lo * 1e3:.0f} to {hi * 1e3:.0f} ms" for lo, hi in EDGE_BINS)
    print("\n## Where the z error sits (nominal, default floor; mean square [mm²] by window after the 8 edge events)")
    print(f"| design | {bins} | elsewhere | total | RMS [mm] |")
    for design, r in results.items():
        split = r["split"] * 1e6
        cells = " | ".join(f"{v:.2e}" for v in split)
        print(f"| {design} | {cells} | {split.sum():.2e} | {math.sqrt(split.sum()):.4f} |")
    target = 0.25 * results["paper baseline"]["split"].sum() * 1e6
    print(f"half the baseline's RMS is a mean square of {target:.2e} mm²")
    print(
        "| design | " + " | ".join(f"{lo}-{hi} Hz" for lo, hi in Z_BANDS) + " | peak |I| / limit (arm 1-3, wheel) |"
        " contact normal force min-max [N] |"
    )
    for design, r in results.items():
        bands = " | ".join(f"{b:.0%}" for b in r["bands"])
        peaks = ", ".join(f"{p:.2f}" for p in r["peak_currents"])
        low, high = r["normal_force"]
        print(f"| {design} | {bands} | {peaks} | {low:.0f}-{high:.0f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--skip-runs", action="store_true", help="certificate and bound only")
    parser.add_argument("--skip-bound", action="store_true", help="certificate and runs only")
    parser.add_argument("--skip-certificate", action="store_true", help="no certificate table")
    parser.add_argument("--output-feedback", action="store_true", help="the output-feedback bound's tables")
    parser.add_argument("--lqg-loop", action="store_true", help="the LQG loops on the enhanced design")
    parser.add_argument("--edge-windows", action="store_true", help="where the z error sits, in time and frequency")
    parser.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102], help="held-out random floors")
    parser.add_argument(
        "--held-out", type=int, nargs="+", metavar="SEED", help="only the acceptance survey on these random floors"
    )
    parser.add_argument("--held-out-plants", nargs="+", default=["nominal"], choices=list(PLANTS))
    parser.add_argument(
        "--sweep-compare",
        nargs=2,
        type=Path,
        metavar=("PAPER_ROWS", "ENHANCED_ROWS"),
        help="only the acceptance per plant from the two sweeps' rows.csv",
    )
    parser.add_argument(
        "--robustness", action="store_true", help="only the acceptance on targets, floors and plants never used"
    )
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    if args.robustness:
        robustness(args.workers)
        return
    if args.sweep_compare:
        sweep_compare(*args.sweep_compare)
        return
    if args.held_out:
        held_out(args.held_out, args.held_out_plants, args.workers)
        return
    FIGURES.mkdir(exist_ok=True)
    if not args.skip_certificate:
        certificates()
    if not args.skip_bound:
        bound()
    if args.output_feedback:
        output_feedback()
        nonlinear_check()
    if args.lqg_loop:
        lqg_loop(args.workers)
    if args.edge_windows:
        edge_windows(args.workers)
    if not args.skip_runs:
        runs(args.seeds, args.workers)


if __name__ == "__main__":
    main()
