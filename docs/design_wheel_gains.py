"""Print the closed-loop certificate for candidate wheel/drive gains: the scan behind gains.WHEEL_GAINS.

Run: python docs/design_wheel_gains.py   (about 10 s)
For each candidate it prints the slowest non-neutral closed-loop modes s [1/s] of plant + controller linearised
about standing still, and how many neutral modes (|z| = 1) remain.
"""

from dataclasses import replace

import numpy as np

from wbc_twmm import load_robot
from wbc_twmm.certificate import closed_loop_eigenvalues
from wbc_twmm.controller import WholeBodyController
from wbc_twmm.gains import designed

CANDIDATES = [
    # (K_pd, K_vd, K_px, K_vx, K_ix)
    (80.0, 22.6, 0.0, 0.0, 0.0),  # Table VI, no drive loop
    (208.0, 22.0, 12.0, 46.0, 0.0),
    (208.0, 35.0, 20.0, 60.0, 0.0),
    (208.0, 22.0, 12.0, 46.0, 1.0),
    (208.0, 35.0, 20.0, 60.0, 1.0),
    (208.0, 35.0, 20.0, 60.0, 3.0),  # the default
    (208.0, 35.0, 20.0, 60.0, 6.0),
    (208.0, 50.0, 25.0, 70.0, 0.0),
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


if __name__ == "__main__":
    main()
