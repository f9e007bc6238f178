"""One case of a sweep: build the plant, floor, gains, sensors and push from plain data, run, reduce to a row.

:func:`run_case` is what the executors call: a module-level function of a plain dict (picklable, so it runs in a
local process pool or on a Dask worker that has ``wbc_twmm`` installed). It never raises: a case that fails is a row
with status ``error`` and the exception's text.
"""

from __future__ import annotations

import os
import platform
import time
import traceback
import warnings
from collections.abc import Callable, Mapping
from dataclasses import replace

from ..balance import DriveProfile
from ..certificate import UnstableGainsWarning
from ..enhanced import enhanced_gains
from ..gains import Gains, designed
from ..logs import RunLog
from ..model import load_robot
from ..params import PRESETS, RobotParams
from ..plant import Plant, SensorParams
from ..report import run_metrics
from ..scenarios import rough_floor
from ..terrain import Terrain, flat_floor, random_rough_floor
from ..terrain import rough_floor as default_rough_floor

THICKNESS = (0.004, 0.006)
"""Plate thickness range of the random floors at ``floor.height_scale`` = 1 [m] (the default floor's)."""


def plant_params(case: Mapping) -> RobotParams:
    """The plant's true parameters: ``plant.preset`` with the ``plant.*_scale`` factors applied."""
    base = PRESETS[case["plant.preset"]]()
    mass, arm_mass = case["plant.mass_scale"], case["plant.arm_mass_scale"]
    length, arm_length = case["plant.length_scale"], case["plant.arm_length_scale"]
    masses = (base.masses[0] * mass, *(m * mass * arm_mass for m in base.masses[1:]))
    lengths = (base.lengths[0] * length, *(v * length * arm_length for v in base.lengths[1:]))
    arm = tuple(
        replace(
            a,
            stiffness=a.stiffness * case["plant.arm_stiffness_scale"],
            damping=a.damping * case["plant.arm_damping_scale"],
        )
        for a in base.arm
    )
    friction = case["plant.bearing_friction_scale"]
    bearing = replace(base.passive_joint, viscous=base.passive_joint.viscous * friction)
    bearing = replace(bearing, coulomb=bearing.coulomb * friction)
    return replace(
        base,
        masses=masses,
        lengths=lengths,
        arm=arm,
        passive_joint=bearing,
        wheel_radius=base.wheel_radius * case["plant.wheel_radius_scale"],
        wheel_mass=base.wheel_mass * case["plant.wheel_mass_scale"],
    )


def terrain(case: Mapping) -> Terrain:
    """The floor of ``floor.kind``; a random one from ``floor.seed``, ``floor.plates``, ``floor.height_scale``, gap."""
    kind = case["floor.kind"]
    if kind == "flat":
        return flat_floor()
    if kind == "default":
        return default_rough_floor()
    scale = case["floor.height_scale"]
    return random_rough_floor(
        case["floor.seed"],
        plates=case["floor.plates"],
        thickness=(THICKNESS[0] * scale, THICKNESS[1] * scale),
        gap=case["floor.gap"],
    )


def _overrides(case: Mapping, group: str) -> dict:
    prefix = f"{group}."
    return {k.removeprefix(prefix): v for k, v in case.items() if k.startswith(prefix)}


def gains(case: Mapping) -> Gains | None:
    """The design's gains with the case's ``gains.*`` values (a scalar for a per-joint field sets all three).

    ``None`` without ``gains.*`` values: the design's own gains (``designed`` for the paper's controller,
    ``enhanced_gains`` for the enhanced one).
    """
    values = _overrides(case, "gains")
    if not values:
        return None
    design = enhanced_gains if case.get("design") == "enhanced" else designed
    base = design(load_robot())
    triples = {k: (v,) * len(getattr(base, k)) if isinstance(getattr(base, k), tuple) else v for k, v in values.items()}
    return replace(base, **triples)


def sensors(case: Mapping) -> SensorParams | None:
    """The sensor model with the case's ``sensors.*`` values (``None``: the default sensors)."""
    values = _overrides(case, "sensors")
    return SensorParams(**values) if values else None


def push(case: Mapping) -> Callable[[Plant, object], None] | None:
    """An ``on_tick`` that adds ``push.rate`` [rad/s] to the body rate θ̇0 once, at ``push.time`` [s].

    The first control tick at or after ``push.time`` (a push at 0 lands after the first tick, t = 1 ms) adds the
    rate: a body-rate impulse, an angular impulse on the body joint alone (wheel and arm rates untouched).
    """
    rate, at = case["push.rate"], case["push.time"]
    if rate == 0.0:
        return None
    done = False

    def on_tick(plant: Plant, controller: object) -> None:
        nonlocal done
        if not done and plant.t >= at - 0.5 * plant.dt:
            plant.v[plant.robot.joints["body"].idx_v] += rate
            done = True

    return on_tick


def simulate_case(case: Mapping) -> RunLog:
    """The log of one case: ``scenarios.rough_floor`` with the case's floor, plant, gains, sensors, drive, push.

    ``scenario = "standing"`` is the same run with a drive of zero distance; ``design`` (the paper's controller by
    default) is :func:`~wbc_twmm.scenarios.rough_floor`'s. Gains other than the default are
    checked by the closed-loop certificate first (an :class:`~wbc_twmm.certificate.UnstableGainsWarning` if unstable).
    """
    drive = DriveProfile(distance=0.0) if case["scenario"] == "standing" else DriveProfile()
    return rough_floor(
        rrc=case["rrc"],
        plates=terrain(case),
        plant_params=plant_params(case),
        method=case["method"],
        duration=case["duration"],
        gains=gains(case),
        sensors=sensors(case),
        drive=drive,
        on_tick=push(case),
        design=case.get("design", "paper"),
    )


def run_case(case: Mapping) -> dict:
    """Run one case (:func:`simulate_case`) and reduce its log to a row; never raises.

    Returns:
        ``{"status", "error", "metrics", "elapsed", "worker", "warnings"}``: ``status`` is the run's
        (``completed``, ``fell``, ``nonfinite``, ``sensor_fault``) or ``error`` (then ``error`` holds the
        exception's last traceback line and ``metrics`` is empty); ``metrics`` is
        :func:`~wbc_twmm.scenarios.metrics` plus ``t_end`` and ``status_detail``; ``elapsed`` the wall time [s];
        ``warnings`` the first lines of the certificate's warnings.
    """
    start = time.perf_counter()
    worker = f"{platform.node()}:{os.getpid()}"
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UnstableGainsWarning)
            log = simulate_case(case)
            row_metrics = run_metrics(log)
        status, error = log.status, ""
    except Exception as err:  # a case that fails is a row, not a crash of the sweep
        caught = []
        status, row_metrics = "error", {}
        error = "".join(traceback.format_exception_only(type(err), err)).strip()
    return {
        "status": status,
        "error": error,
        "metrics": row_metrics,
        "elapsed": time.perf_counter() - start,
        "worker": worker,
        "warnings": sorted({str(w.message).splitlines()[0] for w in caught}),
    }
