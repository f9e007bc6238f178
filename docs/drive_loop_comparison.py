"""The rough-floor study with the drive loop's wheel feedback alone and with its acceleration demand (the default).

Run: python docs/drive_loop_comparison.py   (about 1 min)

For the nominal, heavier and longer robots, with and without RRC, on the default rough floor: the vibration (1 Hz
high-pass RMS of the true COG error), RRC's reductions, the final position, the arrival within 2 cm and the RTOB
error. "wheel feedback alone" is the best gain set the certificate search found without the demand (K_pa = K_ia = 0;
``docs/design_wheel_gains.py``), the default before the demand was added. ``docs/results.md`` ("The drive loop,
before and after its acceleration demand") quotes this script's output. The longer robot's runs without RRC warn
(UnstableGainsWarning): its arm mode grows without RRC under either drive loop, as the certificate finds.
"""

from dataclasses import replace

from wbc_twmm import load_robot
from wbc_twmm.gains import designed
from wbc_twmm.params import heavier, longer, nominal
from wbc_twmm.report import compare_rrc
from wbc_twmm.scenarios import metrics, rough_floor

WHEEL_FEEDBACK_ALONE = {"kpd": 81.0, "kvd": 31.5, "kpx": 21.0, "kvx": 42.5, "kix": 4.0, "kpa": 0.0, "kia": 0.0}
"""The drive gains searched on the certificate for the wheel feedback alone (the default before the demand)."""

PLANTS = {"nominal": nominal, "heavier": heavier, "longer": longer}


def main() -> None:
    default = designed(load_robot())
    loops = {"wheel feedback alone": replace(default, **WHEEL_FEEDBACK_ALONE), "with the demand": default}
    print(
        f"{'drive loop':<22} {'plant':<8} {'vib x with/without [mm]':>24} {'red. x / z':>11}"
        f" {'final with/without [m]':>23} {'arrival with/without [s]':>25} {'RTOB':>6}"
    )
    for loop, gains in loops.items():
        for plant, params in PLANTS.items():
            on, off = (metrics(rough_floor(rrc, plant_params=params(), gains=gains)) for rrc in (True, False))
            reduction = compare_rrc(on, off)["vibration_reduction_percent"]
            print(
                f"{loop:<22} {plant:<8} {on['vibration_x'] * 1e3:11.3f} /{off['vibration_x'] * 1e3:7.3f}     "
                f"{reduction['x']:3.0f}% / {reduction['z']:2.0f}% {on['distance']:11.3f} /{off['distance']:7.3f}"
                f" {on['arrival_time']:13.2f} /{off['arrival_time']:6.2f} {on['rtob_error']:6.1%}"
            )


if __name__ == "__main__":
    main()
