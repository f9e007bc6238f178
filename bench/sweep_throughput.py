"""Sweep throughput: the same small study on one worker and on two, cases/s and the speed-up.

Run: python bench/sweep_throughput.py [--cases 16] [--duration 2.0]

Each pool is started and warmed (every worker runs a tiny case in its initializer, which imports the package and
loads the numba caches) before it is timed, so the figures are the cases' cost, not process start-up. Each case is
a rough-floor run of ``--duration`` s on its own random floor, stored in a fresh SQLite file. Also printed: a case's
worker time per simulated control tick in µs and as a multiple of ``pin.aba`` on the same model in the same run,
and the load average, which says how much of the machine the other processes left (on a shared 2-core machine the
speed-up measured is indicative only).
"""

import argparse
import multiprocessing
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pinocchio as pin

from wbc_twmm.model import load_robot
from wbc_twmm.sweep import Study, run_sweep
from wbc_twmm.sweep.case import run_case


def _aba_us(repeats: int = 20000) -> float:
    robot = load_robot()
    model, data = robot.model, robot.model.createData()
    q, v, tau = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
    start = time.perf_counter()
    for _ in range(repeats):
        pin.aba(model, data, q, v, tau)
    return (time.perf_counter() - start) / repeats * 1e6


def _warm() -> None:
    """Pool initializer: import the package and run a tiny case in this worker (numba caches loaded)."""
    run_case(Study("warm", fixed={"duration": 0.01}).cases()[0])


def _timed(workers: int, study: Study, folder: Path) -> float:
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_warm) as pool:
        list(pool.map(abs, range(4 * workers)))  # every worker started and through its initializer
        start = time.perf_counter()
        result = run_sweep(study, pool, folder / f"w{workers}.sqlite", workers=workers, progress=False)
        elapsed = time.perf_counter() - start
    bad = [r["status"] for r in result.rows if r["status"] != "completed"]
    if bad or len(result.computed) != len(study.cases()):
        raise SystemExit(f"sweep_throughput: the study did not complete ({bad})")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=16)
    parser.add_argument("--duration", type=float, default=2.0, help="simulated time per case [s]")
    args = parser.parse_args()
    study = Study(
        "throughput",
        fixed={"duration": args.duration, "floor.kind": "random"},
        grid={"floor.seed": list(range(args.cases))},
    )
    load = os.getloadavg()[0]
    print(f"{args.cases} cases of {args.duration:g} s; load average before: {load:.1f} on {os.cpu_count()} cores")
    aba = _aba_us()
    ticks = args.cases * round(args.duration / 1e-3)
    with tempfile.TemporaryDirectory() as folder:
        times = {n: _timed(n, study, Path(folder)) for n in (1, 2)}
    for n, elapsed in times.items():
        per_tick = elapsed * n / ticks * 1e6
        print(
            f"{n} worker(s): {args.cases / elapsed:.3f} cases/s ({elapsed:.1f} s); {per_tick:.0f} µs of worker time per"
            f" control tick = {per_tick / aba:.0f}x pin.aba ({aba:.2f} µs)"
        )
    print(
        f"speed-up, two workers vs one: {times[1] / times[2]:.2f}x (target >= 1.7x on an otherwise idle 2-core machine)"
    )
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
