"""The stale-sensor watchdog's detection time per frozen channel (the table in docs/controller.md).

The default rough-floor drive; one channel (or the whole measurement) frozen at t = 2 s by
:func:`wbc_twmm.watchdog.freeze`; each run ends 5 s after the freeze or earlier by a fault (the channel it names in
brackets) or a fall. The same run with the watchdog switched off gives what the freeze does on its own.

Run: ``python docs/watchdog_detection.py [--after 5]``.
"""

from __future__ import annotations

import argparse
import re

from wbc_twmm import DriveProfile, Plant, WholeBodyController, load_robot
from wbc_twmm.simulation import simulate
from wbc_twmm.terrain import rough_floor
from wbc_twmm.watchdog import FREEZABLE, freeze

FREEZE_AT = 2.0
"""When the channel freezes [s]."""


def run(channel: str, after: float, watchdog: bool) -> tuple[str, float]:
    """(status, with the channel a fault names; seconds from the freeze to the end of the run)."""
    plant = Plant(load_robot(), terrain=rough_floor())
    freeze(plant, channel, FREEZE_AT)
    controller = WholeBodyController(load_robot(), drive=DriveProfile())
    controller.watchdog.enabled = watchdog
    log = simulate(plant, controller, FREEZE_AT + after)
    status = log.status
    if status == "sensor_fault":
        named = re.search(r"channel (.+?) is stale", log.metadata["status_detail"])
        status += f" ({named.group(1) if named else log.metadata['status_detail']})"
    return status, float(log.arrays["t"][-1]) - FREEZE_AT


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--after", type=float, default=5.0, help="seconds simulated after the freeze")
    args = parser.parse_args()
    print("| frozen at 2 s | watchdog | detected after [s] | without the watchdog |")
    print("| --- | --- | ---: | --- |")
    for channel in FREEZABLE:
        status, detected = run(channel, args.after, True)
        off, end = run(channel, args.after, False)
        without = f"fell after {end:.2f} s" if off == "fell" else f"{off} ({end:.0f} s)"
        print(f"| {channel} | {status} | {detected:.3f} | {without} |", flush=True)


if __name__ == "__main__":
    main()
