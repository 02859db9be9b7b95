"""Flexible links: the paper's Euler-Bernoulli analysis (Sec. II, Eqs. 1-14) of a planar arm.

Each link is an Euler-Bernoulli beam (no rotary inertia, no shear, constant bending
rigidity EI and line density ρ) between its two joints.  Rigid links stay the default of
spacebed; this package is for verification and studies (DESIGN.md §2, "Flexible links").

Discretisation: assumed modes, ``n_modes`` pinned-pinned sines ``sin(kπu/l)`` per link in
the virtual link frame (:mod:`.beam`).  Why not finite elements: the paper's own
coordinates and boundary conditions (Eq. 13c, the deflection zero at both joints) are those
of the pinned-pinned beam, whose eigenfunctions the sines are, so modal mass and stiffness
are diagonal and every integral of Eqs. 8-10 is in closed form; two modes per link resolve a
link's bending frequencies (a pinned-pinned beam exactly; on a free hinge the first to 0.2 %,
the second to 3 %) and the sag under gravity (to 0.4 % with one mode), with 2 coordinates per link where a
Hermite finite-element beam needs 4 (two elements) for the mid-span sag, and whose stiffest
element modes would set a far smaller RK4 step.  The price: the motor torques enter as end
moments (Eqs. 10, 13a-b, natural boundary conditions), which sines converge to slowly (the
static root slope under an end moment is 24 % low with 2 modes, and a link clamped at its
motor, a cantilever, comes out 20 % too stiff in frequency); the chord angles, where the joints
are, converge much faster (tests/test_flexible.py).

Modules: :mod:`.params` (a link's beam, the chain's links, the 2-link arm as a chain),
:mod:`.beam` (the modes and their integrals), :mod:`.model` (Lagrangian and equations of
motion, CasADi), :mod:`.kernel` (compiled RK4 chunks), :mod:`.simulate` (space and ground
runs), :mod:`.replay` (a plan's torques replayed in both, for the verification).
"""

from dynamics.flexible.beam import bending_rigidity_for_frequency, pinned_pinned_frequencies_hz
from dynamics.flexible.model import FlexibleChain
from dynamics.flexible.params import ChainLink, FlexibleLinkParams, two_link_chain, uniform_beams
from dynamics.flexible.replay import FlexibleReplay, replay_flexible
from dynamics.flexible.simulate import ENVIRONMENTS, FlexibleResult, simulate_flexible

__all__ = [
    "ENVIRONMENTS",
    "ChainLink",
    "FlexibleChain",
    "FlexibleLinkParams",
    "FlexibleReplay",
    "FlexibleResult",
    "bending_rigidity_for_frequency",
    "pinned_pinned_frequencies_hz",
    "replay_flexible",
    "simulate_flexible",
    "two_link_chain",
    "uniform_beams",
]
