"""Flexible links: what a wire rig cannot cancel (paper Sec. II, Eq. 11d), on the Fig. 9 manoeuvre.

The paper's 2-link arm (Fig. 8) with each link an Euler-Bernoulli beam
(:mod:`dynamics.flexible`, 2 pinned-pinned modes per link) runs the Fig. 9 bang-bang torque
(:data:`studies._common.FIG09_TORQUE`, 3 s) in space and on the ideal ground rig (1 g,
vertical wires at joint 2 and the tip, the constant tensions of Eq. 30), for a range of
bending rigidities EI (both links alike) from very stiff (1e5 N·m²; an aluminium tube of
80 x 2 mm has 2.6e4) down to the EI whose first bending mode (arm in 0 g, joints free, θ = 0)
sits at the tension loop's 7.8 Hz (paper Fig. 14).  The ground run starts with the links in
their static sag between the held joints, the space run with straight links.

Figures per EI (keys: EI in N·m², 3 significant digits):
- ``max_joint_diff_rad``: largest |θ_ground - θ_space| of the chord angles (the joints' places).
- ``max_motor_angle_diff_rad``: the same for the motor (encoder) angles, which also see the
  links' end slopes.
- ``max_tip_deflection_diff_m``: largest distance between the tip deflections (tip against the
  rigid arm at the motor angles) of the two runs.
- ``static_sag_m``: the mid-span sag of link 2 (between the wires at joint 2 and the tip) at
  the start, 5 q L⁴ / (384 EI) to 0.4 %.
- ``first_mode_hz``: the arm's first bending frequency.
- ``stiffness_within_0_006_rad_Nm2``: the EI above which the chord angles of the ground test
  stay within 0.006 rad of space (a tenth of the paper's 0.06 rad between its experiment and
  its simulation), by bisection between the sweep's points.

Result (measured): every difference falls as 1/EI.  Chord angles: 4.0/EI rad (EI in N·m²),
0.128 rad at the 7.8 Hz links (EI = 32 N·m²), 4.0e-3 rad at 1e3, 4.0e-5 rad at 1e5; the
ground test stays within 0.006 rad for EI above 664 N·m² (first mode above 35 Hz), links
40 times softer than the aluminium tube.  Motor angles: 5.4/EI rad.  Tip deflection:
2.2/EI m (69 mm at 7.8 Hz, 2.2 mm at 1e3), nearly all of it the ground's static end slopes
q L³/(24 EI), which turn the encoders away from the chords.  Static sag of link 2:
0.19/EI m (6.0 mm at 7.8 Hz).  What the rig cannot cancel is the beams' weight between the
joints: the sag and, once a link inclines by α, the weight of the sagged line mass off the
chord, a moment ρ g sin α ∫ v du about the joints that the joint wires do not carry.  That
moment is nearly all of the joint error: taken out of the equations, 3e-4 of the 0.040 rad
at EI = 100 N·m² remain (measured).  It acts as long as a link is inclined, so the joint
error still grows after the torque ends at 2 s (the arm at rest drifts): the largest errors
are those at the end of the 3 s run.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from dynamics.flexible import (
    FlexibleChain,
    FlexibleReplay,
    replay_flexible,
    two_link_chain,
    uniform_beams,
)
from dynamics.params import RigParams, TwoLinkParams
from studies._common import FIG09_DURATION_S, FIG09_TORQUE, main, panels, save_figure

JOINT_LIMIT_RAD = 0.006
"""The ground test's allowed joint error in rad: a tenth of the paper's 0.06 rad (Sec. IV)."""

STIFF_SWEEP_NM2 = (1e2, 3e2, 1e3, 3e3, 1e4, 3e4, 1e5)
"""Bending rigidities of the sweep beyond the 7.8 Hz links, in N·m²."""

N_MODES = 2
"""Bending modes per link (the issue's target)."""

BISECTIONS = 12
"""Halvings of the log-EI bracket of the 0.006 rad crossing (to 0.03 % of EI)."""


def fig09_torques_Nm(dt_s: float = 1e-3) -> np.ndarray:
    """The Fig. 9 torques (K - 1, 2) N·m held over each step of ``dt_s`` s, over FIG09_DURATION_S."""
    starts = dt_s * np.arange(int(round(FIG09_DURATION_S / dt_s)))
    return np.array([FIG09_TORQUE(t, np.zeros(2), np.zeros(2)) for t in starts])


def first_mode_hz(arm: TwoLinkParams, bending_rigidity_Nm2: float) -> float:
    """The arm's first bending frequency (Hz) in 0 g at θ = 0, joints free."""
    chain = FlexibleChain(two_link_chain(arm, uniform_beams(arm, bending_rigidity_Nm2, N_MODES)))
    return float(chain.natural_frequencies_hz(np.zeros(chain.nq))[0])


def rigidity_for_first_mode(arm: TwoLinkParams, frequency_hz: float) -> float:
    """The EI (N·m², both links) putting the arm's first bending mode at ``frequency_hz``;
    the frequencies grow as √EI (the stiffness is EI times a constant matrix)."""
    reference = 1.0e3
    return reference * (frequency_hz / first_mode_hz(arm, reference)) ** 2


def replay(arm: TwoLinkParams, bending_rigidity_Nm2: float, gravity_m_s2: float) -> FlexibleReplay:
    """The Fig. 9 manoeuvre in space and on the ground with links of ``bending_rigidity_Nm2``."""
    run = replay_flexible(fig09_torques_Nm(), np.zeros(2), np.zeros(2),
                          uniform_beams(arm, bending_rigidity_Nm2, N_MODES), arm, gravity_m_s2)
    if not run.ok:
        raise RuntimeError(f"flexible Fig. 9 replay at EI = {bending_rigidity_Nm2:g} N·m² failed: {run.message}")
    return run


def key(bending_rigidity_Nm2: float) -> str:
    """The short string of an EI (N·m²) used as a key: 3 significant digits, ``1e+03`` as ``1e3``."""
    return f"{bending_rigidity_Nm2:.3g}".replace("e+0", "e").replace("e+", "e")


def crossing_Nm2(arm: TwoLinkParams, gravity_m_s2: float, sweep: dict[float, float]) -> float:
    """The EI (N·m²) above which the joint error stays within JOINT_LIMIT_RAD: the softest swept EI
    from which every stiffer one is within, refined by bisection in log EI towards the softer
    neighbour; nan if even the stiffest is not within."""
    rigidities = sorted(sweep)
    within = [ei for i, ei in enumerate(rigidities) if all(sweep[e] <= JOINT_LIMIT_RAD for e in rigidities[i:])]
    if not within:
        return math.nan
    upper = within[0]
    index = rigidities.index(upper)
    if index == 0:
        return upper
    lower = rigidities[index - 1]
    for _ in range(BISECTIONS):
        middle = math.sqrt(lower * upper)
        if replay(arm, middle, gravity_m_s2).max_joint_diff_rad <= JOINT_LIMIT_RAD:
            upper = middle
        else:
            lower = middle
    return upper


def plot_sweep(figures: dict[str, dict[str, float]], rigidities: list[float], crossing: float,
               out_dir: Path) -> Path:
    """Joint, motor-angle and tip errors and the static sag against EI (log-log)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 6.4), sharex=True)
    fig.suptitle("Flexible links, Fig. 9 manoeuvre: ground rig (1 g, wires) against space")
    keys = [key(ei) for ei in rigidities]
    top.loglog(rigidities, [figures["max_joint_diff_rad"][k] for k in keys], "o-", label="chord (joint) angles")
    top.loglog(rigidities, [figures["max_motor_angle_diff_rad"][k] for k in keys], "s--", label="motor angles")
    top.axhline(JOINT_LIMIT_RAD, color="k", lw=0.8, ls=":", label=f"{JOINT_LIMIT_RAD} rad")
    if math.isfinite(crossing):
        top.axvline(crossing, color="C3", lw=0.8, label=f"EI = {crossing:.3g} N·m²")
    top.set_ylabel("max |ground − space| (rad)")
    top.legend(fontsize=8)
    bottom.loglog(rigidities, [figures["max_tip_deflection_diff_m"][k] for k in keys], "o-",
                  label="tip deflection, max |ground − space|")
    bottom.loglog(rigidities, [figures["static_sag_m"][k] for k in keys], "s--", label="static sag of link 2")
    bottom.set_xlabel("bending rigidity EI (N·m²)")
    bottom.set_ylabel("m")
    bottom.legend(fontsize=8)
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.3)
    return save_figure(fig, out_dir, "flexible_links_sweep")


def plot_histories(runs: dict[float, FlexibleReplay], out_dir: Path) -> Path:
    """|θ_ground - θ_space| per joint and the tip-deflection difference against time (log scale)."""
    fig, axes = panels(3, "Flexible links, Fig. 9 manoeuvre: |ground − space|")
    for ei, run in runs.items():
        t, label = run.space.t, f"EI = {ei:.3g} N·m²"
        difference = np.abs(run.ground.theta - run.space.theta)
        axes[0].semilogy(t[1:], difference[1:, 0], label=label)
        axes[1].semilogy(t[1:], difference[1:, 1], label=label)
        axes[2].semilogy(t, np.linalg.norm(run.ground.tip_deflection_m - run.space.tip_deflection_m, axis=1),
                         label=label)
    for ax, name in zip(axes, ("|Δθ1| (rad)", "|Δθ2| (rad)", "|Δ tip deflection| (m)")):
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[:2]:
        ax.axhline(JOINT_LIMIT_RAD, color="k", lw=0.8, ls=":")
        ax.set_ylim(bottom=1e-6)
    axes[0].legend(fontsize=8)
    return save_figure(fig, out_dir, "flexible_links_histories")


def study(out_dir: Path) -> dict[str, float | dict[str, float]]:
    """Run the flexible-links study: write its PNGs into ``out_dir`` and return its figures."""
    arm, gravity = TwoLinkParams(), RigParams().gravity_m_s2
    resonant = rigidity_for_first_mode(arm, RigParams().tension_loop.natural_frequency_hz)
    rigidities = [resonant, *STIFF_SWEEP_NM2]
    runs = {ei: replay(arm, ei, gravity) for ei in rigidities}
    figures: dict[str, dict[str, float]] = {name: {} for name in (
        "max_joint_diff_rad", "max_motor_angle_diff_rad", "max_tip_deflection_diff_m", "static_sag_m",
        "first_mode_hz")}
    for ei, run in runs.items():
        k = key(ei)
        figures["max_joint_diff_rad"][k] = run.max_joint_diff_rad
        figures["max_motor_angle_diff_rad"][k] = run.max_motor_angle_diff_rad
        figures["max_tip_deflection_diff_m"][k] = run.max_tip_deflection_diff_m
        figures["static_sag_m"][k] = float(run.static_sag_m[1])
        figures["first_mode_hz"][k] = first_mode_hz(arm, ei)
    crossing = crossing_Nm2(arm, gravity, {ei: run.max_joint_diff_rad for ei, run in runs.items()})
    plot_sweep(figures, rigidities, crossing, out_dir)
    plot_histories({ei: runs[ei] for ei in (resonant, 1e3, 1e4)}, out_dir)
    return {**figures, "stiffness_within_0_006_rad_Nm2": crossing}


if __name__ == "__main__":
    main("flexible_links")
