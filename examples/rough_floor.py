"""The rough-floor study (paper Section VII). Until the controller lands this runs the plant alone: a fall."""

import numpy as np

from wbc_twmm import load_robot
from wbc_twmm.plant import Command, Plant
from wbc_twmm.terrain import rough_floor


def main() -> None:
    plant = Plant(load_robot(), terrain=rough_floor())
    plant.reset(q_body_arm=np.array([0.02, 0.5, -1.2, 0.0073]))
    command = Command.zero()
    while plant.t < 1.0:
        plant.step(command)
    truth = plant.truth()
    print(f"uncontrolled after {truth.t:.2f} s: body angle {truth.q_body_arm[0]:.2f} rad, axle at {truth.x_axle}")


if __name__ == "__main__":
    main()
