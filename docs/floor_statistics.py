"""How much of the rough-floor result belongs to the default plate layout: the same run over other floors.

Run: python docs/floor_statistics.py [--floors 10] [--kvd-hf 0] [--corner 4] [--plant nominal]   (about 1 min)

For the default floor, a flat floor and ``--floors`` seeded random floors (``terrain.random_rough_floor``: four
plates 4-6 mm thick, 0.2-0.45 m long, anywhere along the path) it runs ``scenarios.rough_floor`` with and without
RRC and prints the vibration (1 Hz high-pass RMS of the true COG error, x and z), RRC's reduction and the final
position; then the medians and ranges over the random floors. ``--kvd-hf`` and ``--corner`` set
``Gains.kvd_hf`` and ``Gains.kvd_hf_corner`` (extra body damping above the corner; 0: the default controller).
``docs/results.md`` quotes this script's output.
"""

import argparse
import warnings
from dataclasses import replace

import numpy as np

from wbc_twmm import load_robot
from wbc_twmm.certificate import UnstableGainsWarning
from wbc_twmm.gains import designed
from wbc_twmm.params import heavier, longer, nominal
from wbc_twmm.report import compare_rrc
from wbc_twmm.scenarios import metrics, rough_floor
from wbc_twmm.terrain import flat_floor, random_rough_floor
from wbc_twmm.terrain import rough_floor as default_floor

PLANTS = {"nominal": nominal, "heavier": heavier, "longer": longer}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--floors", type=int, default=10, help="number of random floors (seeds 0..N-1)")
    parser.add_argument("--kvd-hf", type=float, default=0.0, help="Gains.kvd_hf [1/s]")
    parser.add_argument("--corner", type=float, default=4.0, help="Gains.kvd_hf_corner [rad/s]")
    parser.add_argument("--plant", choices=sorted(PLANTS), default="nominal")
    args = parser.parse_args()
    gains = replace(designed(load_robot()), kvd_hf=args.kvd_hf, kvd_hf_corner=args.corner)
    floors = [("default", default_floor()), ("flat", flat_floor())]
    floors += [(f"random {seed}", random_rough_floor(seed)) for seed in range(args.floors)]
    print(f"plant {args.plant}, K_vd,hf = {args.kvd_hf:g} 1/s above {args.corner:g} rad/s")
    print(
        f"{'floor':<10} {'vib x with/without [mm]':>24} {'red. x':>7} {'vib z with/without [mm]':>24} {'red. z':>7}"
        f" {'final with/without [m]':>23}"
    )
    random_rows = []
    for label, terrain in floors:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnstableGainsWarning)  # the certificate is printed elsewhere
            runs = {rrc: metrics(rough_floor(rrc, terrain, PLANTS[args.plant](), gains=gains)) for rrc in (True, False)}
        on, off = runs[True], runs[False]
        reduction = compare_rrc(on, off)["vibration_reduction_percent"]
        red_x, red_z = reduction["x"], reduction["z"]
        print(
            f"{label:<10} {on['vibration_x'] * 1e3:11.3f} /{off['vibration_x'] * 1e3:7.3f}      {red_x:5.0f}%"
            f" {on['vibration_z'] * 1e3:11.3f} /{off['vibration_z'] * 1e3:7.3f}      {red_z:5.0f}%"
            f" {on['distance']:11.3f} /{off['distance']:7.3f}"
        )
        if label.startswith("random"):
            random_rows.append((on["vibration_x"], red_x, red_z, on["distance"]))
    if random_rows:
        rows = np.array(random_rows)
        summaries = (
            ("vibration x with RRC", 0, 1e3, "mm", 3),
            ("reduction x", 1, 1, "%", 0),
            ("reduction z", 2, 1, "%", 0),
            ("final position", 3, 1, "m", 3),
        )
        for name, column, scale, unit, digits in summaries:
            values = rows[:, column] * scale
            print(
                f"random floors, {name}: median {np.median(values):.{digits}f} {unit}, range "
                f"{values.min():.{digits}f}..{values.max():.{digits}f} {unit}"
            )


if __name__ == "__main__":
    main()
