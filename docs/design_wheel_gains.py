"""Print the closed-loop certificate for candidate wheel/drive gains: the scan behind gains.WHEEL_GAINS.

Run: python docs/design_wheel_gains.py   (about 10 s)
For each candidate it prints the slowest non-neutral closed-loop modes s [1/s] of plant + controller linearised
about standing still, and how many neutral modes (|z| = 1) remain.

Run: python docs/design_wheel_gains.py --search   (about 5 min)
A Nelder-Mead search over the five gains from the default, maximising the slowest decay rate below 8 rad/s
(penalising damping ratios under 0.45 and unstable modes) over the nominal robot with and without RRC and the
heavier and longer robots with RRC; it prints each improvement (decay [1/s], damping ratio, unstable?) per case.
Started from K_pd 208, K_vd 35, K_px 20, K_vx 60, K_ix 3 (the default until the passive joint's friction was moved
to the wheel) it ends at K_pd 80.8, K_vd 31.4, K_px 21.2, K_vx 42.6, K_ix 4.0, rounded into the default.
"""

import sys
from dataclasses import replace

import numpy as np
from scipy.optimize import minimize

from wbc_twmm import load_robot
from wbc_twmm.certificate import closed_loop_eigenvalues
from wbc_twmm.controller import WholeBodyController
from wbc_twmm.gains import WHEEL_GAINS, designed
from wbc_twmm.params import heavier, longer

CANDIDATES = [
    # (K_pd, K_vd, K_px, K_vx, K_ix)
    (80.0, 22.6, 0.0, 0.0, 0.0),  # Table VI, no drive loop
    (208.0, 22.0, 12.0, 46.0, 0.0),
    (208.0, 35.0, 20.0, 60.0, 0.0),
    (208.0, 22.0, 12.0, 46.0, 1.0),
    (208.0, 35.0, 20.0, 60.0, 1.0),
    (208.0, 35.0, 20.0, 60.0, 3.0),  # the default until the passive joint's friction acted on the wheel
    (208.0, 35.0, 20.0, 60.0, 6.0),
    (208.0, 50.0, 25.0, 70.0, 0.0),
    (81.0, 31.5, 21.0, 42.5, 0.0),
    (81.0, 31.5, 21.0, 42.5, 4.0),  # the default: the --search optimum, rounded
]


def main() -> None:
    nominal = load_robot()
    base = designed(nominal)
    print(" K_pd  K_vd  K_px  K_vx  K_ix  neutral  slowest modes [1/s]")
    for kpd, kvd, kpx, kvx, kix in CANDIDATES:
        gains = replace(base, kpd=kpd, kvd=kvd, kpx=kpx, kvx=kvx, kix=kix)
        cert = closed_loop_eigenvalues(lambda r, g=gains: WholeBodyController(nominal, g), load_robot())
        keep = np.abs(np.abs(cert.eigenvalues) - 1.0) > 1e-5
        modes = cert.continuous[keep]
        slow = modes[np.argsort(-modes.real)][:4]
        text = "  ".join(f"{m.real:+.2f}{m.imag:+.2f}j" for m in slow)
        print(f"{kpd:5.0f} {kvd:5.1f} {kpx:5.1f} {kvx:5.1f} {kix:5.1f}  {cert.marginal:7d}  {text}")


def _slow_decay(gains, nominal, plant, rrc: bool) -> tuple[float, float, bool]:
    """(slowest decay rate below 8 rad/s [1/s], its least damping ratio, whether any mode grows)."""
    cert = closed_loop_eigenvalues(lambda r: WholeBodyController(nominal, gains, rrc=rrc), plant)
    modes = cert.continuous[np.abs(cert.continuous) > 0.02]  # the neutral position mode sits at 0
    slow = modes[np.abs(modes) < 8.0]
    return float(-slow.real.max()), float(np.min(-slow.real / np.abs(slow))), bool(modes.real.max() > 0.0)


def search() -> None:
    nominal = load_robot()
    base = designed(nominal)
    cases = ((load_robot(), True, 1.0), (load_robot(), False, 0.5))
    cases += ((load_robot(heavier()), True, 0.5), (load_robot(longer()), True, 0.5))
    best = [np.inf]

    def cost(log_gains: np.ndarray) -> float:
        gains = replace(base, **dict(zip(WHEEL_GAINS, np.exp(log_gains).tolist(), strict=True)))
        scores = [_slow_decay(gains, nominal, plant, rrc) for plant, rrc, _ in cases]
        value = sum(
            w * (-min(d, 2.0) + 3.0 * max(0.0, 0.45 - z) + 5.0 * grows)
            for (_, _, w), (d, z, grows) in zip(cases, scores, strict=True)
        )
        if value < best[0]:
            best[0] = value
            text = "  ".join(f"{d:.3f}/{z:.2f}{'/unstable' if g else ''}" for d, z, g in scores)
            print(
                f"cost {value:+.3f}  "
                + " ".join(f"{k}={v:.1f}" for k, v in zip(WHEEL_GAINS, np.exp(log_gains), strict=True))
                + f"  decay/zeta: {text}",
                flush=True,
            )
        return value

    minimize(cost, np.log(list(WHEEL_GAINS.values())), method="Nelder-Mead", options={"maxfev": 500, "xatol": 0.01})


if __name__ == "__main__":
    search() if "--search" in sys.argv else main()
