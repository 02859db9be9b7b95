"""Parameters of a flexible link and of the planar chain of links built from them.

- :class:`FlexibleLinkParams`: one link as an Euler-Bernoulli beam (paper Sec. II,
  assumptions 1 and 2): bending rigidity, line density, number of assumed modes.
- :class:`ChainLink`: a link of the planar chain: its length, its beam, the rotary
  inertia turning with its chord and the point mass at its far end.
- :func:`two_link_chain`: the paper's 2-link arm (Fig. 8, :class:`TwoLinkParams`) as a
  chain, its beams given per link; with ``n_modes = 0`` both links are rigid (the default).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from dynamics.params import TwoLinkParams
from dynamics.params.checks import check_finite, check_non_negative, check_positive, fail

DENSITY_TOLERANCE = 1e-9
"""Allowed relative mismatch between a beam's mass (line density x length) and the link mass."""


@dataclass(frozen=True)
class FlexibleLinkParams:
    """One link as an Euler-Bernoulli beam: no rotary inertia, no shear, constant
    bending rigidity and line density along the link (paper Sec. II, assumptions 1-2).

    Fields:
    - bending_rigidity_Nm2: EI in N·m²; assumed (the paper gives none): an aluminium tube
      of 80 mm x 2 mm (E = 70 GPa) has about 2.6e4 N·m².
    - line_density_kg_m: ρ in kg/m; paper Eq. 8; must equal the link's mass over its
      length (:func:`two_link_chain` checks it).
    - n_modes: assumed bending modes of the link, sin(kπu/l), k = 1..n_modes; 0 makes the
      link rigid; assumed: 2 (the issue's target).
    """

    bending_rigidity_Nm2: float
    line_density_kg_m: float
    n_modes: int = 2

    def __post_init__(self) -> None:
        object.__setattr__(self, "bending_rigidity_Nm2", float(self.bending_rigidity_Nm2))
        object.__setattr__(self, "line_density_kg_m", float(self.line_density_kg_m))
        if isinstance(self.n_modes, bool) or int(self.n_modes) != self.n_modes or self.n_modes < 0:
            fail(self, "n_modes", self.n_modes, "must be a whole number >= 0 (0: rigid link)")
        object.__setattr__(self, "n_modes", int(self.n_modes))
        check_finite(self)
        check_positive(self, "bending_rigidity_Nm2", "line_density_kg_m")


@dataclass(frozen=True)
class ChainLink:
    """One link of a planar serial chain on a fixed root joint, all joints revolute
    about the plane's normal, a point mass and a wire at the link's far end.

    Fields:
    - length_m: joint-to-joint length l in m; paper Eq. 3.
    - beam: the link's beam (:class:`FlexibleLinkParams`).
    - rotary_inertia_kg_m2: rotary inertia turning with the link's chord in kg·m², beyond
      the beam's line mass (rod cross-section, motor bodies); assumed: the rigid model's
      (:func:`two_link_chain`), so that stiff links are the rigid model.
    - end_mass_kg: point mass at the far end (a motor or the tip mass) in kg; paper Eq. 8 (m_i).
    """

    length_m: float
    beam: FlexibleLinkParams
    rotary_inertia_kg_m2: float = 0.0
    end_mass_kg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("length_m", "rotary_inertia_kg_m2", "end_mass_kg"):
            object.__setattr__(self, name, float(getattr(self, name)))
        check_finite(self)
        check_positive(self, "length_m")
        check_non_negative(self, "rotary_inertia_kg_m2", "end_mass_kg")

    @property
    def beam_mass_kg(self) -> float:
        """Mass of the beam, line density x length, in kg."""
        return self.beam.line_density_kg_m * self.length_m


def rigid_rotary_inertias_kg_m2(arm: TwoLinkParams) -> tuple[float, float]:
    """The rotary inertias of the rigid 2-link model (:func:`dynamics.robot.two_link_urdf`)
    beyond the line masses, about the joint axis, in kg·m²: link 1 its rod's cross-section
    (m r²/4 of a solid cylinder); link 2 its rod's cross-section and the spheres of the
    joint-2 motor and the tip mass (2/5 m r² each)."""
    r2 = arm.link_radius_m ** 2
    ml1, ml2 = arm.link_masses_kg
    return ml1 * r2 / 4.0, ml2 * r2 / 4.0 + 0.4 * (arm.joint2_mass_kg + arm.tip_mass_kg) * r2


def uniform_beams(arm: TwoLinkParams, bending_rigidity_Nm2: float, n_modes: int = 2
                  ) -> tuple[FlexibleLinkParams, FlexibleLinkParams]:
    """Both links of ``arm`` with the bending rigidity ``bending_rigidity_Nm2`` (N·m²),
    ``n_modes`` modes each and the line densities of the link masses (kg/m)."""
    (m1, m2), (l1, l2) = arm.link_masses_kg, arm.link_lengths_m
    return (FlexibleLinkParams(bending_rigidity_Nm2, m1 / l1, n_modes),
            FlexibleLinkParams(bending_rigidity_Nm2, m2 / l2, n_modes))


def two_link_chain(arm: TwoLinkParams = TwoLinkParams(),
                   beams: Sequence[FlexibleLinkParams] | None = None) -> tuple[ChainLink, ChainLink]:
    """The paper's 2-link arm (Fig. 8) as a chain: link 1 from joint 1 to joint 2 with the
    joint-2 motor (m1) at its end, link 2 to the tip with the tip mass (m2).

    ``beams``: one :class:`FlexibleLinkParams` per link; None: rigid links (``n_modes = 0``).
    Raises ValueError unless each beam's mass (line density x length) is the link mass of ``arm``.
    """
    if beams is None:
        beams = uniform_beams(arm, 1.0, n_modes=0)   # no modes: EI does not enter
    if len(beams) != 2:
        raise ValueError(f"beams has {len(beams)} entries: the 2-link arm needs 2, one per link")
    for i, (beam, mass, length) in enumerate(zip(beams, arm.link_masses_kg, arm.link_lengths_m)):
        if not math.isclose(beam.line_density_kg_m * length, mass, rel_tol=DENSITY_TOLERANCE):
            raise ValueError(f"beams[{i}].line_density_kg_m = {beam.line_density_kg_m!r}: must be the link mass "
                             f"over its length, {mass} kg / {length} m = {mass / length!r} kg/m")
    rotary = rigid_rotary_inertias_kg_m2(arm)
    ends = (arm.joint2_mass_kg, arm.tip_mass_kg)
    return tuple(ChainLink(length, beam, j, m)  # type: ignore[return-value]
                 for length, beam, j, m in zip(arm.link_lengths_m, beams, rotary, ends))
