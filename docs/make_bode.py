"""Bode plot of each arm joint's two-mass loop without and with resonance ratio control, and the numbers quoted in
docs/observers_rrc.md.

Run: /work/venv/bin/python docs/make_bode.py   (writes docs/figures/rrc_bode.png, prints the tables)
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wbc_twmm import load_robot, rrc, wheel  # noqa: E402

OUT = Path(__file__).resolve().parent / "figures" / "rrc_bode.png"
TABLE_VII_KR = np.array([11.5, 8.9, 6.0])


def damped_arm_response(ma, kf, c, kr, kpn, kvn, w):
    """θa/θcmd of Fig. 6 with a spring damper c [N·m·s/rad] in parallel with Kf (the plant's structural damping)."""
    s = 1j * w
    link = (c * s + kf) / (ma * s**2 + c * s + kf)  # θa/θm
    reaction = (c * s + kf) * (1.0 - link)  # τreac/θm
    motor = kpn / (s**2 + kvn * s + kpn + kr * reaction)  # θm/θcmd
    return motor * link


def bode(num, den, w):
    """Magnitude [dB] and phase [deg] of num/den at s = jω (stable or marginal num/den). The phase is the sum of
    the factors' angles, roots on the imaginary axis taken as the limit of light damping (a ±180° step there).
    """
    s = 1j * w
    mag = 20 * np.log10(np.abs(np.polyval(num, s) / np.polyval(den, s)))

    def angle(roots):
        roots = np.where(np.abs(roots.real) < 1e-9 * np.maximum(np.abs(roots), 1.0), roots.imag * 1j - 1e-12, roots)
        return sum(np.angle(s - r) for r in roots) if len(roots) else 0.0  # each in (−90°, 90°) for Re r < 0

    phase = angle(np.roots(num)) - angle(np.roots(den)) + np.angle(num[np.nonzero(num)[0][0]] / den[0])
    return mag, np.degrees(phase)


def main() -> None:
    robot = load_robot()
    p = robot.params
    ma = rrc.effective_arm_inertia(robot)
    kf = np.array([a.stiffness for a in p.arm])
    damping = np.array([a.damping for a in p.arm])
    gains = rrc.design_gains(ma, kf)

    print("Ma per joint at the nominal pose", p.nominal_arm_pose)
    print("joint  Ma_model[kg m2]  Kf[N m/rad]  wa[rad/s]  Kr=4/Ma  Kr_TableVII  4/Kr_VII[kg m2]  ratio")
    for k in range(3):
        print(
            f"{k + 1}  {ma[k]:.4f}  {kf[k]:.1f}  {gains.omega_a[k]:.2f}  {gains.kr[k]:.1f}  {TABLE_VII_KR[k]}"
            f"  {4 / TABLE_VII_KR[k]:.3f}  {4 / TABLE_VII_KR[k] / ma[k]:.2f}"
        )
    print("coupled arm modes (motors held):", robot.arm_modes(np.array([0.0, *p.nominal_arm_pose])))

    lin = wheel.linearise_passive_joint(robot)
    paper_form = wheel.linearise_passive_joint(robot, reaction_torque=False)
    print(f"\nwheel loop: theta0* = {lin.body_angle:.3g} rad, a = {lin.a:.3f} 1/s^2, b = {lin.b:.4f}")
    print(f"  equivalent pendulum length g/a = {lin.equivalent_length:.4f} m (l0 = {p.lengths[0]} m)")
    print(f"  -b = {-lin.b:.4f} (eq 38: R/l0 = {p.wheel_radius / p.lengths[0]:.3f})")
    print(f"  without the motor reaction on the body: a = {paper_form.a:.3f}, b = {paper_form.b:.4f},")
    print(f"  g/a = {paper_form.equivalent_length:.4f} m")
    print(f"  stable iff Kpd > a/(-b) = {lin.a / -lin.b:.3f} 1/s^2 (and Kvd > 0)")
    for name, (kpd, kvd) in {"Table VI": (80.0, 22.6), "Table VII": (10.5, 27.2)}.items():
        eig = wheel.closed_loop_eigenvalues(robot, kpd, kvd)
        _, den = wheel.paper_transfer_function(kpd, kvd, p.wheel_radius, p.lengths[0], p.gravity)
        wn, zeta = wheel.natural_frequency_and_damping(kpd, kvd, p.wheel_radius, p.lengths[0], p.gravity)
        print(f"  {name} Kpd={kpd} Kvd={kvd}: model eigenvalues {np.round(eig, 3)}")
        print(f"     eq 41 as printed: poles {np.round(np.roots(den), 3)}, wn = {wn:.3f} rad/s, zeta = {zeta:.3f}")
    for poles in [(-5.0, -5.0), (-4.0 + 3.0j, -4.0 - 3.0j)]:
        print(f"  design_wheel_gains{poles} -> (Kpd, Kvd) = {np.round(wheel.design_wheel_gains(robot, poles), 3)}")

    # Joint 1 (the three joints' ωa agree within 1%, so their normalised curves coincide).
    k = 0
    wa, kpn, kvn, kr = gains.omega_a[k], gains.kpn[k], gains.kvn[k], gains.kr[k]
    w = np.logspace(np.log10(wa) - 1.3, np.log10(wa) + 1.6, 3000)
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    open_loop = [
        ("θa/θ̈ref, Kr = 0 (eq 13 × 1/s²)", rrc.motor_transfer_function(ma[k], kf[k], 0.0), True, "C0"),
        ("θa/θ̈ref, Kr = 4/Ma (eq 11 × eq 13)", rrc.motor_transfer_function(ma[k], kf[k], kr), True, "C1"),
        ("θm/θ̈ref, Kr = 4/Ma (eq 11)", rrc.motor_transfer_function(ma[k], kf[k], kr), False, "C2"),
    ]
    arm_num, arm_den = rrc.arm_transfer_function(ma[k], kf[k])
    for label, (num, den), to_arm, color in open_loop:
        if to_arm:
            num, den = np.polymul(num, arm_num), np.polymul(den, arm_den)
        num = num * wa**2  # scale: ωa²·θ/θ̈ref, dimensionless
        mag, phase = bode(num, den, w)
        axes[0, 0].semilogx(w, mag, color=color, label=label)
        axes[1, 0].semilogx(w, phase, color=color, label=label)
    closed = [
        ("no RRC: Kr = 0, ideal spring (eq 19)", rrc.closed_loop_arm_transfer_function(ma[k], kf[k], 0, kpn, kvn)),
        ("RRC: eq 20 gains, Λ = (s + ωa)⁴ (eq 19)", rrc.closed_loop_arm_transfer_function(ma[k], kf[k], kr, kpn, kvn)),
    ]
    for label, (num, den) in closed:
        mag, phase = bode(num, den, w)
        axes[0, 1].semilogx(w, mag, label=label)
        axes[1, 1].semilogx(w, phase, label=label)
    h = damped_arm_response(ma[k], kf[k], damping[k], 0.0, kpn, kvn, w)
    label = f"no RRC, with the plant's spring damping c = {damping[k]} N·m·s/rad"
    axes[0, 1].semilogx(w, 20 * np.log10(np.abs(h)), "--", label=label)
    axes[1, 1].semilogx(w, np.degrees(np.unwrap(np.angle(h))), "--", label=label)
    for ax in axes.flat:
        ax.axvline(wa, color="grey", lw=0.8, ls=":")
        ax.axvline(gains.omega_m[k], color="grey", lw=0.8, ls="-.")
        ax.grid(True, which="both", lw=0.3)
    axes[0, 0].set_title("open loop under acceleration control, scaled by ωa²")
    axes[0, 1].set_title("closed loop θa/θcmd, motor-side PD Kpn = ωa², Kvn = 4ωa")
    axes[0, 0].set_ylabel("magnitude [dB]")
    axes[1, 0].set_ylabel("phase [deg]")
    for ax in axes[1]:
        ax.set_xlabel("ω [rad/s]   (dotted: ωa, dash-dot: ωm = √5·ωa)")
    axes[0, 0].set_ylim(-60, 40)
    axes[0, 1].set_ylim(-80, 40)
    axes[0, 0].legend(fontsize=8, loc="lower left")
    axes[0, 1].legend(fontsize=8, loc="lower left")
    fig.suptitle(
        f"Arm joint 1 as a two-mass system at the nominal pose: Ma = {ma[k]:.4f} kg·m², Kf = {kf[k]:g} N·m/rad, "
        f"ωa = {wa:.1f} rad/s, Kr = {kr:.1f} 1/(kg·m²)"
    )
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110)
    print(f"\nwrote {OUT}")


if __name__ == "__main__":
    main()
