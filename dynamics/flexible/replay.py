"""Replay of a 2-link arm torque history on flexible links, in space and on the ideal ground rig.

The verification's entry point (``spacebed verify RUN_DIR --flexible``): the motors' torques
on the plan's 1 ms grid drive the paper's 2-link arm (:class:`TwoLinkParams`) with flexible
links (:class:`FlexibleLinkParams` per link) twice: in space, the links straight at the
start; on the ground (1 g, vertical wires at joint 2 and at the tip with the constant
tensions of paper Eq. 30), the links at the start in their static sag under gravity between
the held joints.  Both start from the same chord angles and rates, the links at rest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dynamics.flexible.model import FlexibleChain
from dynamics.flexible.params import FlexibleLinkParams, two_link_chain
from dynamics.flexible.simulate import FlexibleResult, simulate_flexible
from dynamics.outcome import Outcome, Status
from dynamics.params import STANDARD_GRAVITY, TwoLinkParams


@dataclass(frozen=True)
class FlexibleReplay(Outcome):
    """A torque history replayed on flexible links in space and on the ground.

    Fields:
    - status, message: OK when both runs reached the end; FAILED names the one that did not.
    - space, ground: the two runs (:class:`FlexibleResult`, same time grid).
    - static_sag_m: each link's mid-span sag (m, down positive for a horizontal link) at the
      start of the ground run, shape (2,).
    """

    status: Status
    message: str
    space: FlexibleResult
    ground: FlexibleResult
    static_sag_m: np.ndarray

    @property
    def max_joint_diff_rad(self) -> float:
        """Largest |θ_ground - θ_space| over time and joints, chord angles, in rad."""
        return float(np.max(np.abs(self.ground.theta - self.space.theta)))

    @property
    def max_motor_angle_diff_rad(self) -> float:
        """Largest |φ_ground - φ_space| over time and joints, motor (encoder) angles, in rad."""
        return float(np.max(np.abs(self.ground.motor_angle - self.space.motor_angle)))

    @property
    def max_tip_deflection_diff_m(self) -> float:
        """Largest distance between the ground's and the space's tip deflections (m)."""
        return float(np.max(np.linalg.norm(self.ground.tip_deflection_m - self.space.tip_deflection_m, axis=1)))


def replay_flexible(tau_Nm: np.ndarray, q0_rad: Sequence[float] | np.ndarray, v0_rad_s: Sequence[float] | np.ndarray,
                    beams: Sequence[FlexibleLinkParams], arm: TwoLinkParams = TwoLinkParams(),
                    gravity_m_s2: float = STANDARD_GRAVITY, dt_s: float = 1e-3) -> FlexibleReplay:
    """Replay the motor torques ``tau_Nm`` (K - 1, 2) N·m, row k held over ``[k dt_s, (k + 1) dt_s)``,
    from joint angles ``q0_rad`` (2,) and rates ``v0_rad_s`` (2,) (our convention, that of
    :func:`dynamics.robot.two_link_arm`), with the links ``beams`` (one per link; their line
    densities must be the link masses of ``arm`` over the lengths, ``uniform_beams`` gives them).

    The joint angles of the results are the chord angles (where the joints are); the motor
    angles and the tip deflections are in the results too.  Raises ValueError for inputs
    of the wrong shape or non-finite values."""
    chain = FlexibleChain(two_link_chain(arm, beams))
    theta0, rate0 = np.asarray(q0_rad, dtype=float), np.asarray(v0_rad_s, dtype=float)
    if theta0.shape != (2,):
        raise ValueError(f"q0_rad has shape {theta0.shape}: expected (2,)")
    sag = chain.static_modes(theta0, gravity_m_s2)
    space = simulate_flexible(chain, tau_Nm, theta0, rate0, "space", dt_s=dt_s, gravity_m_s2=gravity_m_s2)
    ground = simulate_flexible(chain, tau_Nm, theta0, rate0, "ground", modes0=sag, dt_s=dt_s,
                               gravity_m_s2=gravity_m_s2)
    failed = [f"{run.environment}: {run.message}" for run in (space, ground) if not run.ok]
    return FlexibleReplay(
        status=Status.FAILED if failed else Status.OK,
        message="; ".join(failed) if failed else "both runs reached the end of the time span",
        space=space, ground=ground, static_sag_m=chain.midspan_deflection_m(ground.modes[0]))
