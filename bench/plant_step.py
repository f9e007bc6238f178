"""Median microseconds per physics step of the plant, and its real-time factor at the default step.

Run: python bench/plant_step.py
"""

import statistics
import time

import numpy as np

from wbc_twmm import load_robot
from wbc_twmm.plant import Command, Plant
from wbc_twmm.terrain import rough_floor


def _time_steps(plant: Plant, command: Command, steps: int) -> float:
    start = time.perf_counter()
    for _ in range(steps):
        plant.step(command)
    return (time.perf_counter() - start) / steps * 1e6


def main() -> None:
    robot = load_robot()
    # the arm held by its motors, rolling forward over the rough floor: contact, springs and friction all active
    plant = Plant(robot, terrain=rough_floor())
    plant.reset(forward_speed=0.5, x=0.4)
    robot.model.armature[robot.joints["body"].idx_v] = 1e9  # keep the unbalanced body from falling
    hold = Command(plant.truth().spring_torque / np.array([a.torque_constant for a in robot.params.arm]), 0.0)
    _time_steps(plant, hold, 2000)  # warm-up
    samples = [_time_steps(plant, hold, 2000) for _ in range(25)]
    median = statistics.median(samples)
    print(f"plant step: median {median:.2f} µs (min {min(samples):.2f}, max {max(samples):.2f}) over 25x2000 steps")
    print(f"physics step {plant.dt * 1e3:.2f} ms -> real-time factor {plant.dt * 1e6 / median:.1f}")


if __name__ == "__main__":
    main()
