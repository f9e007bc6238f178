"""Print the closed-loop certificate for candidate wheel/drive gains: the scan behind gains.WHEEL_GAINS.

Run: python docs/design_wheel_gains.py   (about 10 s)
For each candidate it prints the slowest non-neutral closed-loop modes s [1/s] of plant + controller linearised
about standing still, and how many neutral modes (|z| = 1) remain.

Run: python docs/design_wheel_gains.py --search   (about 9 min)
A Nelder-Mead search over the seven drive gains (log scale) from START: the wheel feedback K_pd, K_vd, K_px, K_vx,
K_ix and the acceleration demand K_pa, K_ia. It maximises the slowest decay rate below 8 rad/s of the slowest case
(and a tenth of their sum) over the nominal and heavier robots with and without RRC and the longer robot with RRC,
penalising damping ratios under 0.45 there and any mode of any case decaying slower than MARGIN; it prints each
improvement (decay [1/s] / damping ratio / slowest decay of any mode, per case). From START it ends (700
evaluations) at K_pd 81.3, K_vd 35.1, K_px 15.5, K_vx 43.1, K_ix 4.71, K_pa 0.555, K_ia 0.163, rounded into the
default (slowest modes −0.53, −0.56, −0.52, −0.56 and −0.51 s⁻¹ in the order above).
"""

import sys
from dataclasses import replace

import numpy as np
from scipy.optimize import minimize

from wbc_twmm import load_robot
from wbc_twmm.certificate import closed_loop_eigenvalues
from wbc_twmm.controller import WholeBodyController
from wbc_twmm.gains import designed
from wbc_twmm.params import heavier, longer

START = {"kpd": 81.0, "kvd": 31.5, "kpx": 21.0, "kvx": 42.5, "kix": 4.0, "kpa": 0.5, "kia": 0.2}
"""Where the search starts: the wheel feedback designed without the acceleration demand, and a guess for it."""

MARGIN = 0.2
"""Slowest decay rate [1/s] the search accepts for any mode of any case: a 5 s time constant, a mode that a 16 s
run would not see settle. It keeps the search from buying speed with the baseline's arm damping, which the drive
feedback takes (docs/controller.md): the no-RRC arm modes are the slowest modes above 8 rad/s."""


CANDIDATES = [
    # (K_pd, K_vd, K_px, K_vx, K_ix, K_pa, K_ia)
    (80.0, 22.6, 0.0, 0.0, 0.0, 0.0, 0.0),  # Table VI, no drive loop
    (208.0, 35.0, 20.0, 60.0, 3.0, 0.0, 0.0),  # the default until the passive joint's friction acted on the wheel
    (81.0, 31.5, 21.0, 42.5, 4.0, 0.0, 0.0),  # the wheel feedback alone, searched on the corrected plant
    (81.0, 35.0, 15.5, 43.0, 4.7, 0.0, 0.0),  # the default without its acceleration demand
    (81.0, 35.0, 0.0, 0.0, 0.0, 0.55, 0.16),  # the acceleration demand alone
    (81.0, 35.0, 15.5, 43.0, 4.7, 0.55, 0.16),  # the default: the --search optimum, rounded
]


def main() -> None:
    nominal = load_robot()
    base = designed(nominal)
    print(" K_pd  K_vd  K_px  K_vx  K_ix  K_pa  K_ia  neutral  slowest modes [1/s]")
    for candidate in CANDIDATES:
        gains = replace(base, **dict(zip(START, candidate, strict=True)))
        cert = closed_loop_eigenvalues(lambda r, g=gains: WholeBodyController(nominal, g), load_robot())
        keep = np.abs(np.abs(cert.eigenvalues) - 1.0) > 1e-5
        modes = cert.continuous[keep]
        slow = modes[np.argsort(-modes.real)][:4]
        text = "  ".join(f"{m.real:+.2f}{m.imag:+.2f}j" for m in slow)
        columns = " ".join(f"{value:5.1f}" if value >= 1.0 or value == 0.0 else f"{value:5.2f}" for value in candidate)
        print(f"{columns}  {cert.marginal:7d}  {text}")


def _decay(gains, nominal, plant, rrc: bool) -> tuple[float, float, float]:
    """(slowest decay rate below 8 rad/s [1/s], its least damping ratio, slowest decay rate of any mode [1/s])."""
    cert = closed_loop_eigenvalues(lambda r: WholeBodyController(nominal, gains, rrc=rrc), plant)
    modes = cert.continuous[np.abs(cert.continuous) > 0.02]  # the neutral position mode sits at 0
    slow = modes[np.abs(modes) < 8.0]
    return float(-slow.real.max()), float(np.min(-slow.real / np.abs(slow))), float(-modes.real.max())


def search() -> None:
    """Nelder-Mead over the log-gains of START: the slowest case's decay first, every case's second."""
    nominal = load_robot()
    base = designed(nominal)
    cases = [(load_robot(params), rrc) for params in (None, heavier()) for rrc in (True, False)]
    cases.append((load_robot(longer()), True))  # the longer robot's baseline arm is unstable under any design tried
    names = list(START)
    best = [np.inf]

    def cost(log_gains: np.ndarray) -> float:
        gains = replace(base, **dict(zip(names, np.exp(log_gains).tolist(), strict=True)))
        scores = [_decay(gains, nominal, plant, rrc) for plant, rrc in cases]
        capped = [min(d, 2.0) for d, _, _ in scores]
        value = -min(capped) - 0.1 * sum(capped)
        value += sum(3.0 * max(0.0, 0.45 - z) + 25.0 * max(0.0, MARGIN - m) for _, z, m in scores)
        if value < best[0]:
            best[0] = value
            text = "  ".join(f"{d:.3f}/{z:.2f}/{m:.2f}" for d, z, m in scores)
            print(
                f"cost {value:+.3f}  "
                + " ".join(f"{k}={v:.3g}" for k, v in zip(names, np.exp(log_gains), strict=True))
                + f"  decay/zeta/slowest: {text}",
                flush=True,
            )
        return value

    start = np.log(list(START.values()))
    simplex = np.vstack([start, start + 0.4 * np.eye(start.size)])  # the default 5% steps vanish at log(1) = 0
    minimize(cost, start, method="Nelder-Mead", options={"maxfev": 700, "xatol": 0.01, "initial_simplex": simplex})


if __name__ == "__main__":
    search() if "--search" in sys.argv else main()
