"""The enhanced design (issue #17) against the paper's controller and against the bound: the tables of docs/enhanced.md.

Run: python docs/enhanced_design.py [--skip-runs] [--skip-bound] [--seeds 100 101 102] [--workers 2]
(about 15 min of CPU with the runs; the certificate and the bound alone take about 2 min)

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

Figures go to docs/figures/enhanced_*.png.
"""

import argparse
import math
import time
import warnings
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
    edge_system,
    linearise_plant,
    optimal_cost,
    response,
    simulate_full_information,
    sliding,
)
from wbc_twmm.certificate import UnstableGainsWarning, closed_loop_eigenvalues  # noqa: E402
from wbc_twmm.controller import WholeBodyController  # noqa: E402
from wbc_twmm.enhanced import EnhancedController  # noqa: E402
from wbc_twmm.params import heavier, longer, nominal  # noqa: E402
from wbc_twmm.scenarios import high_pass, metrics, rough_floor  # noqa: E402
from wbc_twmm.terrain import Terrain, flat_floor, random_rough_floor  # noqa: E402

PLANTS = {"nominal": nominal, "heavier": heavier, "longer": longer}
DESIGNS = {"paper baseline": ("paper", False), "paper + RRC": ("paper", True), "enhanced": ("enhanced", True)}
FIGURES = Path(__file__).resolve().parent / "figures"
NOMINAL = load_robot()
LIMITS = np.array([a.current_limit for a in NOMINAL.params.arm] + [NOMINAL.params.wheel_motor.current_limit])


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
        peak = max(_peak_current(system, k) for k in (kx, kz))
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


def _peak_current(system, gain) -> float:
    x, peak = system.x0.copy(), np.zeros(4)
    closed = system.A - system.B @ gain
    for _ in range(3000):
        peak = np.maximum(peak, np.abs(gain @ x))
        x = closed @ x
    return float(np.max(peak / LIMITS))


def _run(case: tuple[str, str, str]) -> dict:
    design, plant, floor = case
    kind, rrc = DESIGNS[design]
    terrain = None if floor == "default" else random_rough_floor(int(floor))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableGainsWarning)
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
    with ProcessPoolExecutor(workers) as pool:
        results = dict(zip(cases, pool.map(_run, cases), strict=True))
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--skip-runs", action="store_true", help="certificate and bound only")
    parser.add_argument("--skip-bound", action="store_true", help="certificate and runs only")
    parser.add_argument("--skip-certificate", action="store_true", help="no certificate table")
    parser.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102], help="held-out random floors")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    FIGURES.mkdir(exist_ok=True)
    if not args.skip_certificate:
        certificates()
    if not args.skip_bound:
        bound()
    if not args.skip_runs:
        runs(args.seeds, args.workers)


if __name__ == "__main__":
    main()
