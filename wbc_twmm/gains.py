"""Controller gains: the paper's Tables VI and VII, and the set designed for this model.

Units: K_hp [1/s²], K_hv [1/s] (eq 33); K_pn [1/s²], K_vn [1/s], K_r [1/(kg·m²)] (eq 37); K_pd [1/s²],
K_vd [1/s] (eq 40), K_vd,hf [1/s] above ω_c [rad/s] (an option beyond eq 40); K_px [rad/(s²·m)],
K_vx [rad/(s·m)], K_ix [rad/(s³·m)] (the drive loop's wheel feedback), K_pa [1/s²], K_ia [1/s³] (its acceleration
demand; the drive loop is an addition to the paper); K_p [1/s²], K_v [1/s] (eq 47).
Observer cutoffs and the body-angle estimator's crossover in rad/s, the control period in s.

Every deviation from the paper's numbers is in :func:`designed` with its reason; ``docs/results.md`` has the
closed-loop eigenvalues that justify them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from .model import TwmmRobot
from .observers import DEFAULT_DIFFERENTIATOR_CUTOFF, DEFAULT_DOB_CUTOFF, DEFAULT_RTOB_CUTOFF


@dataclass(frozen=True)
class Gains:
    """All controller gains (see the module docstring for units).

    Attributes:
        khp, khv: COG work-space PD (eq 33).
        khv_z: K_hv of the COG's z row alone [1/s] (not in the paper); 0 (default): ``khv`` on both rows, as
            eq 33. The COG's z command is constant, so a larger z damping costs no tracking (the enhanced
            design's, ``docs/enhanced.md``).
        kpn, kvn: null-space joint PD per arm joint (eq 37).
        kr: reaction-torque feedback per arm joint (eq 37); zero disables RRC.
        kpd, kvd: passive-joint stabilisation through the wheel (eq 40).
        kvd_hf, kvd_hf_corner: extra body-rate gain above a corner frequency [1/s, rad/s] (not in the paper; zero
            by default): eq 40's K_vd becomes K_vd + K_vd,hf·s/(s + ω_c), more damping of the body in the 1-5 Hz
            band where plate edges shake it, the slow drive loop left as designed (:mod:`wbc_twmm.balance`).
        kpx, kvx: wheel feedback on the drive error, K_px·(x − x_cmd) + K_vx·(ẋ − ẋ_cmd) (positive: a robot
            behind its command first backs its wheel to tilt forward; :mod:`wbc_twmm.balance`, not in the paper).
        kix: integral of the drive-position error [rad/(s³·m)]. The COG task can hold the COG over the axle with
            the body tilted, so a tilt and a position error can cancel in the wheel law and persist; the
            integral removes the position error (the arm then holds a slightly tilted body).
        kpa, kia: feedback of the drive error into the acceleration the robot is asked for,
            ẍ_dem = ẍ_cmd − K_pa·(x − x_cmd) − K_ia·∫(x − x_cmd)dt (not in the paper; zero disables it). The COG
            lean, the body-angle command and the wheel's feed-forward all follow ẍ_dem (:mod:`wbc_twmm.balance`),
            so a robot behind its command leans into the correction instead of waiting for the wheel feedback to
            tilt it, and a misjudged lean per acceleration (the longer robot's) is corrected at the source.
        kp, kv: wheel position/velocity loop on the integrated command (eq 47).
        weights: diagonal W of the weighted pseudo-inverse over (θ0..θ3) (eq 30).
        differentiator_cutoff, dob_cutoff, rtob_cutoff: observer cutoffs.
        body_angle_crossover: ω [rad/s] of :class:`~wbc_twmm.observers.BodyAngleEstimator`, which fuses the
            inclinometer with the gyro (not in the paper); 0 (default): the inclinometer and the gyro are read as
            they are, as eq 40 does.
        inclinometer_apparent_vertical: the inclinometer is an accelerometer and reads the apparent vertical; the
            estimator then adds back atan(ẍ_cmd/g) of the drive's commanded acceleration (needs the estimator).
        period: control period Ts.
    """

    khp: float = 900.0
    khv: float = 60.0
    khv_z: float = 0.0
    kpn: tuple[float, float, float] = (225.0, 225.0, 225.0)
    kvn: tuple[float, float, float] = (60.0, 60.0, 60.0)
    kr: tuple[float, float, float] = (10.4, 10.4, 10.4)
    kpd: float = 80.0
    kvd: float = 22.6
    kvd_hf: float = 0.0
    kvd_hf_corner: float = 4.0
    kpx: float = 0.0
    kvx: float = 0.0
    kix: float = 0.0
    kpa: float = 0.0
    kia: float = 0.0
    kp: float = 900.0
    kv: float = 48.0
    weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    differentiator_cutoff: float = DEFAULT_DIFFERENTIATOR_CUTOFF
    dob_cutoff: float = DEFAULT_DOB_CUTOFF
    rtob_cutoff: float = DEFAULT_RTOB_CUTOFF
    body_angle_crossover: float = 0.0
    inclinometer_apparent_vertical: bool = False
    period: float = 1.0e-3

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            values = value if isinstance(value, (tuple, list)) else (value,)
            if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
                raise ValueError(f"Gains.{name} must be finite, got {value!r}")
        for name in ("kpn", "kvn", "kr"):
            if len(getattr(self, name)) != 3:
                raise ValueError(f"Gains.{name} needs one value per arm joint (3)")
        for name in ("khp", "khv", "kp", "kv", "period", "differentiator_cutoff", "dob_cutoff", "rtob_cutoff"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"Gains.{name} must be positive, got {getattr(self, name)!r}")
        if self.khv_z < 0.0:
            raise ValueError(f"Gains.khv_z must be >= 0 (0: khv), got {self.khv_z!r}")
        if self.kvd_hf < 0.0 or self.kvd_hf_corner <= 0.0:
            raise ValueError(
                f"Gains.kvd_hf must be non-negative and Gains.kvd_hf_corner positive, got {self.kvd_hf!r} and "
                f"{self.kvd_hf_corner!r}"
            )
        if self.body_angle_crossover < 0.0:
            raise ValueError(f"Gains.body_angle_crossover must be >= 0 (0: off), got {self.body_angle_crossover!r}")
        if self.inclinometer_apparent_vertical and self.body_angle_crossover == 0.0:
            raise ValueError("Gains.inclinometer_apparent_vertical needs the estimator: set body_angle_crossover > 0")
        if min(self.kr) < 0.0 or min(self.kpn) < 0.0 or min(self.kvn) < 0.0:
            raise ValueError("Gains.kpn, kvn and kr must be non-negative")
        if len(self.weights) != 4 or min(self.weights) <= 0.0:
            raise ValueError("Gains.weights must be four positive numbers (W of eq 30 over θ0..θ3)")

    @property
    def cog_damping(self) -> tuple[float, float]:
        """K_hv of the COG task's (x, z) rows [1/s]: ``khv``, and ``khv_z`` where it is set."""
        return (self.khv, self.khv_z or self.khv)

    def without_rrc(self) -> Gains:
        """The same gains with K_r = 0: the paper's baseline (line 4 of Figs 11-12)."""
        return replace(self, kr=(0.0, 0.0, 0.0))

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def table_vi() -> Gains:
    """The simulation gains of the paper's Table VI, as printed (one K_r for all joints)."""
    return Gains()


def table_vii() -> Gains:
    """The experiment gains of the paper's Table VII, as printed (its K_pd = 10.5 does not stabilise the model)."""
    return Gains(
        kpd=10.5,
        kvd=27.2,
        khp=900.0,
        khv=60.5,
        kpn=(246.7, 246.7, 246.7),
        kvn=(62.8, 62.8, 62.8),
        kr=(11.5, 8.9, 6.0),
        kp=900.0,
        kv=60.0,
    )


WHEEL_GAINS = {"kpd": 81.0, "kvd": 35.0, "kpx": 15.5, "kvx": 43.0, "kix": 4.7, "kpa": 0.55, "kia": 0.16}
"""K_pd [1/s²], K_vd [1/s], the drive loop's wheel feedback K_px, K_vx, K_ix and acceleration demand K_pa, K_ia.

Chosen with the closed-loop certificate (:mod:`wbc_twmm.certificate`: plant + observers + task stack + wheel loop
linearised through the real step functions): ``python docs/design_wheel_gains.py --search`` maximises the slowest
decay rate below 8 rad/s of the slowest case over the nominal and heavier robots with and without RRC and the
longer robot with RRC (penalising damping ratios under 0.45, and any mode slower than 0.2 s⁻¹, which keeps the
baseline's arm damping), and lands here (rounded; slowest modes −0.54 ± 1.03j / −0.57 s⁻¹ nominal with / without
RRC, −0.52 / −0.57 heavier, −0.51 ± 0.25j longer; the longer robot's 6.3 rad/s mode keeps ζ = 0.20). Its K_pd
comes out at Table VI's 80. Both paths are needed: without the acceleration demand (K_pa = K_ia = 0) the same wheel
gains leave the drive loop at −0.17 ± 0.36j s⁻¹, the demand without the wheel feedback is unstable
(+0.13 ± 0.78j), and the best wheel feedback alone reaches −0.53 nominal but −0.32 s⁻¹ on the longer robot, whose
lean per acceleration the nominal model misjudges. A pole placement on the body + drive model with the arm
held (:func:`wbc_twmm.wheel.linearise_passive_joint`) does not transfer: the COG task moves the arm to hold the COG
over the axle, which takes most of the gravity instability out of the body, leaves a neutral tilt, and reverses the
sign that position feedback needs (``docs/controller.md``).
"""


def designed(robot: TwmmRobot) -> Gains:
    """The gains this project uses by default, derived from the nominal model rather than copied.

    - COG PD K_hp = 900, K_hv = 60 (Tables VI/VII: critically damped at 30 rad/s).
    - Null space: eq 20's K_pn = ω_a², K_vn = 4·ω_a with ω_a the arm's lowest mode on this model
      (:meth:`wbc_twmm.model.TwmmRobot.arm_modes`, 15.0 rad/s: Table VI's 225 and 60), and Table VI's K_r = 10.4.
      Eq 20 applied per joint (K_r = 4/M_a,k = 15.8, 37.8, 247 with ω_a = 25 rad/s per joint) damps the arm as
      well but, added unprojected by eq 31, its stiffer null-space PD fights the COG task (docs/results.md).
    - Wheel: the paper's K_pd = 10.5 does not stabilise the body once eq 38's gravity sign is corrected; K_pd,
      K_vd and the drive-position gains are :data:`WHEEL_GAINS`, tuned on the full closed loop.
    - Eq 47's K_p = 900, K_v = 60 (Table VII).
    - W = diag(M_00, M_11, M_22, M_33) of the nominal mass matrix at the nominal pose, the virtual inertia of
      Section V-A.
    """
    pose = np.array([0.0, *robot.params.nominal_arm_pose])
    omega_a = float(robot.arm_modes(pose)[0])
    weights = robot.mass_matrix_diagonal(pose)
    return Gains(
        khp=900.0,
        khv=60.0,
        kpn=(omega_a**2,) * 3,
        kvn=(4.0 * omega_a,) * 3,
        kr=table_vi().kr,
        **WHEEL_GAINS,
        kp=900.0,
        kv=60.0,
        weights=tuple(float(w) for w in weights),
    )
