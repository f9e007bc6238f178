"""Push recovery: the largest body-rate impulse the robot survives, with and without RRC, standing and driving.

Run: python docs/push_recovery.py [--workers 2] [--tolerance 0.05] [--out out/push_recovery]

A push adds ω0 [rad/s] to the body rate θ̇0 at one instant (an angular impulse on the body joint alone:
``push.rate``, ``push.time`` of :mod:`wbc_twmm.sweep`), forward (+x). Standing: at t = 1 s, then 7 s to recover
(8 s runs, no drive). Driving: at t = 5 s, mid-way through the 3.8 m drive at its top speed (0.89 m/s), run to
13 s. Both on a flat floor, so that the push is the only disturbance. "Survived" is a run that completed (|θ0|
stayed below 0.5 rad). :func:`wbc_twmm.sweep.threshold.largest_survived` bisects ω0 per condition, all four
conditions of a round in parallel on a local process pool; the rows are kept in ``OUT/push.sqlite``, so a rerun
costs only the runs of the figure. Prints the table that ``docs/results.md`` quotes (with the largest tilt and the
recovery time of the largest push survived: from the push until θ0 stays within 0.01 rad of the unpushed run's;
"> T" when it is not yet back at the end of the run) and
writes ``docs/figures/push_recovery.png``: the thresholds, and θ0(t) of the largest push survived in each condition.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from wbc_twmm.sweep import run_sweep
from wbc_twmm.sweep.case import simulate_case
from wbc_twmm.sweep.study import Study
from wbc_twmm.sweep.threshold import largest_survived

CONDITIONS = {
    "standing, with RRC": {"scenario": "standing", "rrc": True, "duration": 8.0, "push.time": 1.0},
    "standing, without RRC": {"scenario": "standing", "rrc": False, "duration": 8.0, "push.time": 1.0},
    "driving, with RRC": {"scenario": "rough_floor", "rrc": True, "duration": 13.0, "push.time": 5.0},
    "driving, without RRC": {"scenario": "rough_floor", "rrc": False, "duration": 13.0, "push.time": 5.0},
}
FIGURE = Path(__file__).resolve().parent / "figures" / "push_recovery.png"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tolerance", type=float, default=0.05, help="bracket width [rad/s]")
    parser.add_argument("--out", type=Path, default=Path("out/push_recovery"))
    args = parser.parse_args()
    conditions = {label: {**values, "floor.kind": "flat"} for label, values in CONDITIONS.items()}
    store = args.out / "push.sqlite"
    with ProcessPoolExecutor(args.workers) as pool:

        def run(study: Study):
            return run_sweep(study, pool, store, workers=args.workers, progress=False)

        found = largest_survived("push", conditions, "push.rate", high=8.0, tolerance=args.tolerance, run=run)
        cases = [Study("trace", fixed={**conditions[c], "push.rate": t.survived}).cases()[0] for c, t in found.items()]
        calm = [{**case, "push.rate": 0.0} for case in cases]
        logs = list(pool.map(simulate_case, cases + calm))
    logs, calm_logs = logs[: len(cases)], logs[len(cases) :]
    head = f"{'survived [rad/s]':>17} {'fell at [rad/s]':>16} {'runs':>5} {'tilt [rad]':>11} {'recovery [s]':>13}"
    print(f"{'condition':<24} {head}")
    for (label, t), log, reference, case in zip(found.items(), logs, calm_logs, cases, strict=True):
        fell = "—" if t.fell is None else f"{t.fell:.3f}"
        after = log["t"] >= case["push.time"]
        off = (abs(log["theta_body"] - reference["theta_body"])[after] > 0.01).nonzero()[0]
        recovery = log["t"][after][off[-1]] - case["push.time"] if off.size else 0.0
        settled = f"{recovery:.2f}" if not off.size or off[-1] + 1 < after.sum() else f"> {recovery:.2f}"
        tilt = abs(log["theta_body"]).max()
        print(f"{label:<24} {t.survived:>17.3f} {fell:>16} {t.runs:>5} {tilt:>11.3f} {settled:>13}")
    fig, (bars, traces) = plt.subplots(1, 2, figsize=(11, 4))
    labels = list(found)
    bars.barh(labels, [found[c].survived for c in labels], color=["C0", "C1", "C0", "C1"])
    bars.set_xlabel("largest body-rate push survived, ω0 [rad/s]")
    bars.invert_yaxis()
    for label, log, style in zip(labels, logs, ("-", "--", "-", "--"), strict=True):
        traces.plot(log["t"], log["theta_body"], style, label=f"{label}, ω0 = {found[label].survived:.2f} rad/s")
    traces.set_xlabel("t [s]")
    traces.set_ylabel("θ0 [rad]")
    traces.legend(fontsize=7)
    traces.set_title("the largest push survived")
    fig.tight_layout()
    FIGURE.parent.mkdir(exist_ok=True)
    fig.savefig(FIGURE, dpi=110)
    print(f"wrote {FIGURE}")


if __name__ == "__main__":
    main()
