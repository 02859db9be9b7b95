"""Flexible links (dynamics.flexible) against Euler-Bernoulli theory, the rigid model and itself.

Analytic references: beam frequencies (pinned-pinned, hinged-free, clamped-free), the
simply supported beam's sag 5 q L⁴ / (384 EI) and end slope q L³ / (24 EI); invariants:
energy in 0 g and on the ground without torque, the static sag as an equilibrium of the
full equations; twins: rigid links (no modes) against Pinocchio's rigid simulations, stiff
links against the rigid limit, compiled against NumPy RK4, the closed-form energies against
quadrature of paper Eqs. 8-9.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from dynamics.flexible import (
    ChainLink,
    FlexibleChain,
    FlexibleLinkParams,
    replay_flexible,
    simulate_flexible,
    two_link_chain,
    uniform_beams,
)
from dynamics.flexible.beam import deflection
from dynamics.params import RigParams, TwoLinkParams
from dynamics.robot import two_link_arm
from dynamics.simulate import simulate_ground, simulate_space
from dynamics.testbed import suspension_for
from studies import flexible_links
from studies._common import FIG09_DURATION_S, FIG09_TORQUE

ARM = TwoLinkParams()
G = RigParams().gravity_m_s2

TOL = {
    "frequency_rel": 0.01,
    "exact_rel": 1e-9,
    "rigid_twin_rad": 1e-12,
    "rigid_limit_rad": 1e-6,
    "backend_twin": 1e-11,
    "quadrature_rel": 1e-9,
    "sag_two_modes_rel": 5e-3,
    "sag_five_modes_rel": 2e-4,
    "end_slope_rel": 0.02,
    "equilibrium_m": 1e-12,
    "energy_rel": 1e-6,
    "energy_order": 16.0,
    "crossing_rel": 0.01,
}
"""Named tolerances of this file."""

STIFF_NM2 = 1e7
"""EI (N·m²) of the rigid-limit links: the ground's gravity moment of the sag falls as 1/EI
(4e-6 rad at 1e6, 4e-7 rad at 1e7 over Fig. 9)."""


def single_beam(n_modes: int, length_m: float = 1.0, ei: float = 1.0, rho: float = 1.0) -> FlexibleChain:
    return FlexibleChain([ChainLink(length_m, FlexibleLinkParams(ei, rho, n_modes))])


def beam_roots(equation, guesses):
    return [scipy.optimize.brentq(equation, g - 0.5, g + 0.5) for g in guesses]


def fig09_torques() -> np.ndarray:
    return flexible_links.fig09_torques_Nm()


@pytest.fixture(scope="module")
def rigid_runs():
    robot = two_link_arm(ARM)
    rig = RigParams()
    span, zero = (0.0, FIG09_DURATION_S), np.zeros(2)
    space = simulate_space(robot, FIG09_TORQUE, span, zero, zero, backend="numeric")
    ground = simulate_ground(robot, rig, suspension_for(robot, rig), FIG09_TORQUE, span, zero, zero, ideal=True,
                             backend="numeric")
    assert space.ok and ground.ok
    return space, ground


# --- modal frequencies ---------------------------------------------------------------------

def test_pinned_pinned_frequencies_are_the_analytic_values():
    """Chord held (θ locked): the sines are the pinned-pinned eigenfunctions, f_k = (kπ/l)²√(EI/ρ)/2π."""
    length, ei, rho = 0.72, 250.0, 5.5
    chain = single_beam(4, length, ei, rho)
    found = chain.natural_frequencies_hz(np.zeros(chain.nq), locked=[0])
    analytic = [(k * math.pi / length) ** 2 * math.sqrt(ei / rho) / (2 * math.pi) for k in range(1, 5)]
    assert found == pytest.approx(analytic, rel=TOL["exact_rel"])


def test_hinged_free_frequencies_converge_from_above_to_the_analytic_values():
    """Joint free (no torque): a hinged-free beam, βl from tan βl = tanh βl, f = (βl)²/l² √(EI/ρ)/2π."""
    exact = np.array(beam_roots(lambda b: math.tan(b) - math.tanh(b), (3.93, 7.07))) ** 2 / (2 * math.pi)
    two = single_beam(2).natural_frequencies_hz(np.zeros(3))
    four = single_beam(4).natural_frequencies_hz(np.zeros(5))
    assert two[0] == pytest.approx(exact[0], rel=TOL["frequency_rel"])
    assert four[:2] == pytest.approx(exact, rel=TOL["frequency_rel"])
    assert np.all(four[:2] > exact) and np.all(two[:2] > four[:2])


def test_a_clamped_root_converges_slowly_as_documented():
    """Motor angle held (φ = θ + v'(0) = 0): a cantilever, βl from cos βl cosh βl = -1.  Sines
    cannot bend at a clamp: with 2 modes the first frequency is 20 % high (dynamics.flexible),
    converging from above about as 1/n (1.3 % at 32 modes)."""
    exact = beam_roots(lambda b: math.cos(b) * math.cosh(b) + 1.0, (1.88,))[0] ** 2 / (2 * math.pi)
    ratios = []
    for n_modes in (2, 8, 32):
        chain = single_beam(n_modes)
        mass = np.array(chain.functions.mass_matrix(np.zeros(chain.nq), chain.parameters(0.0)))
        basis = scipy.linalg.null_space(chain.motor_matrix)
        squared = scipy.linalg.eigh(basis.T @ chain.stiffness_matrix() @ basis, basis.T @ mass @ basis,
                                    eigvals_only=True)
        ratios.append(math.sqrt(squared[0]) / (2 * math.pi) / exact)
    assert ratios[0] == pytest.approx(1.20, abs=0.01)
    assert ratios[0] > ratios[1] > ratios[2] > 1.0
    assert ratios[2] < 1.0 + 2 * TOL["frequency_rel"]


# --- statics on the ground -----------------------------------------------------------------

@pytest.mark.parametrize(("n_modes", "tolerance"), [(2, "sag_two_modes_rel"), (5, "sag_five_modes_rel")])
def test_static_sag_is_the_simply_supported_beam_formula(n_modes, tolerance):
    """Joints held by the wires, links horizontal: mid-span sag 5 q L⁴ / (384 EI), q = ρ g."""
    ei = 500.0
    chain = FlexibleChain(two_link_chain(ARM, uniform_beams(ARM, ei, n_modes)))
    sag = chain.midspan_deflection_m(chain.static_modes(np.zeros(2), G))
    formula = [5 * (m / length) * G * length ** 4 / (384 * ei)
               for m, length in zip(ARM.link_masses_kg, ARM.link_lengths_m)]
    assert sag == pytest.approx(formula, rel=TOL[tolerance])


def test_the_sagged_arm_is_at_rest_on_the_ground_and_springs_back_in_space():
    """The static sag is an equilibrium of the full equations with the Eq. 30 tensions; in
    0 g the same shape is not (the test can fail)."""
    chain = FlexibleChain(two_link_chain(ARM, uniform_beams(ARM, 500.0)))
    sag = chain.static_modes(np.zeros(2), G)
    runs = {env: simulate_flexible(chain, np.zeros((500, 2)), np.zeros(2), np.zeros(2), env, sag, gravity_m_s2=G)
            for env in ("ground", "space")}
    moved = {env: float(np.max(np.abs(np.hstack([r.theta, r.modes]) - np.hstack([r.theta[0], r.modes[0]]))))
             for env, r in runs.items()}
    assert moved["ground"] < TOL["equilibrium_m"]
    assert moved["space"] > 0.5 * float(np.max(sag))


def test_sag_end_slopes_are_the_motor_and_tip_offsets():
    """The sag turns the links' end tangents by q L³ / (24 EI): the motor angles read
    φ1 = s1, φ2 = s1 + s2 at chord angles 0, and the encoders put the tip below the true tip
    by l1 φ1 + l2 (φ1 + φ2)."""
    ei = 2000.0
    chain = FlexibleChain(two_link_chain(ARM, uniform_beams(ARM, ei)))
    replay = replay_flexible(np.zeros((1, 2)), (0.0, 0.0), (0.0, 0.0), uniform_beams(ARM, ei), ARM, G)
    slopes = np.array([(m / length) * G * length ** 3 / (24 * ei)
                       for m, length in zip(ARM.link_masses_kg, ARM.link_lengths_m)])
    motor = replay.ground.motor_angle[0]
    assert motor == pytest.approx([slopes[0], slopes[0] + slopes[1]], rel=TOL["end_slope_rel"])
    l1, l2 = ARM.link_lengths_m
    assert replay.ground.tip_deflection_m[0, 1] == pytest.approx(l1 * motor[0] + l2 * motor.sum(), rel=1e-3)
    assert np.all(replay.space.motor_angle[0] == 0.0) and replay.static_sag_m[1] > 0.0
    assert chain.gravity_cancelling_tensions_N(G) == pytest.approx(ARM.constant_tensions_N(G), rel=1e-15)


# --- energy ----------------------------------------------------------------------------------

def quadrature_energy(chain: FlexibleChain, x: np.ndarray, gravity: float, tensions: np.ndarray):
    """Kinetic and potential energy (J) by Gauss-Legendre quadrature of paper Eqs. 8-9 on the
    point positions and velocities of the deflected beams (finite differences in time)."""
    nq, n = chain.nq, chain.n_links
    u_ref, w_ref = np.polynomial.legendre.leggauss(40)

    def points(q: np.ndarray):
        alpha, start, out = 0.0, np.zeros(2), []
        for i, link in enumerate(chain.links):
            alpha += q[i]
            e_u, e_v = np.array([np.cos(alpha), -np.sin(alpha)]), np.array([-np.sin(alpha), -np.cos(alpha)])
            u = (u_ref + 1.0) * link.length_m / 2
            v = deflection(q[n:][chain.mode_slices[i]], u, link.length_m)
            out.append((start + u[:, None] * e_u + v[:, None] * e_v, alpha, start + link.length_m * e_u))
            start = start + link.length_m * e_u
        return out

    eps = 1e-6
    ahead, behind = points(x[:nq] + eps * x[nq:]), points(x[:nq] - eps * x[nq:])
    kinetic = potential = 0.0
    elastic = 0.5 * x[:nq] @ chain.stiffness_matrix() @ x[:nq]
    for link, here, a, b, t in zip(chain.links, points(x[:nq]), ahead, behind, tensions):
        weights = w_ref * link.length_m / 2
        rho = link.beam.line_density_kg_m
        velocity = (a[0] - b[0]) / (2 * eps)
        end_velocity = (a[2] - b[2]) / (2 * eps)
        kinetic += 0.5 * rho * weights @ np.sum(velocity ** 2, axis=1)
        kinetic += 0.5 * link.end_mass_kg * end_velocity @ end_velocity
        kinetic += 0.5 * link.rotary_inertia_kg_m2 * ((a[1] - b[1]) / (2 * eps)) ** 2
        potential += rho * gravity * weights @ here[0][:, 1] + (link.end_mass_kg * gravity - t) * here[2][1]
    return kinetic, potential + elastic


def test_closed_form_energies_equal_quadrature_of_the_paper_integrals():
    chain = FlexibleChain(two_link_chain(ARM, uniform_beams(ARM, 300.0, 3)))
    tensions = chain.gravity_cancelling_tensions_N(G)
    p = chain.parameters(G, tensions)
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = np.concatenate([rng.uniform(-1.5, 1.5, 2), rng.uniform(-0.02, 0.02, 6), rng.uniform(-1, 1, 2),
                            rng.uniform(-0.1, 0.1, 6)])
        kinetic, potential = (float(e) for e in chain.functions.energy(x, p))
        expected = quadrature_energy(chain, x, G, tensions)
        assert kinetic == pytest.approx(expected[0], rel=TOL["quadrature_rel"])
        assert potential == pytest.approx(expected[1], rel=TOL["quadrature_rel"], abs=1e-9)


@pytest.mark.parametrize("environment", ["space", "ground"])
def test_energy_is_conserved_without_torque(environment):
    """No torque, no damping: the energy drift falls at RK4's order (x 32 a halving) to below 1e-6."""
    chain = FlexibleChain(two_link_chain(ARM, uniform_beams(ARM, 100.0)))
    start = (np.array([0.3, -0.5]), np.array([0.5, -0.3]), np.array([0.01, -0.004, 0.006, 0.002]))
    drift = []
    for max_omega_dt in (0.1, 0.05):
        run = simulate_flexible(chain, np.zeros((2000, 2)), start[0], start[1], environment, start[2],
                                gravity_m_s2=G, max_omega_dt=max_omega_dt)
        drift.append(float(np.max(np.abs(run.energy_J - run.energy_J[0]))))
        scale = float(np.max(np.abs(run.energy_J)))
    assert drift[1] < TOL["energy_rel"] * scale
    assert drift[0] > TOL["energy_order"] * drift[1]


# --- the rigid model ---------------------------------------------------------------------------

def test_rigid_links_are_the_pinocchio_model(rigid_runs):
    space, ground = rigid_runs
    chain = FlexibleChain(two_link_chain(ARM))
    for rigid, environment in ((space, "space"), (ground, "ground")):
        run = simulate_flexible(chain, rigid.tau[:-1], np.zeros(2), np.zeros(2), environment, gravity_m_s2=G)
        assert np.max(np.abs(run.theta - rigid.q)) < TOL["rigid_twin_rad"]


def test_stiff_links_reach_the_rigid_model_over_fig09(rigid_runs):
    space, ground = rigid_runs
    replay = replay_flexible(fig09_torques(), (0.0, 0.0), (0.0, 0.0), uniform_beams(ARM, STIFF_NM2), ARM, G)
    assert replay.ok
    assert np.max(np.abs(replay.space.theta - space.q)) < TOL["rigid_limit_rad"]
    assert np.max(np.abs(replay.ground.theta - ground.q)) < TOL["rigid_limit_rad"]
    assert np.max(np.abs(replay.ground.motor_angle - ground.q)) < TOL["rigid_limit_rad"]


def test_compiled_kernel_equals_numpy_rk4():
    chain = FlexibleChain(two_link_chain(ARM, uniform_beams(ARM, 100.0)))
    tau = fig09_torques()[:60] + 0.3
    runs = [simulate_flexible(chain, tau, np.array([0.2, -0.4]), np.array([0.1, 0.2]), "ground",
                              chain.static_modes(np.array([0.2, -0.4]), G), gravity_m_s2=G, backend=b)
            for b in ("compiled", "numeric")]
    assert np.max(np.abs(runs[0].theta - runs[1].theta)) < TOL["backend_twin"]
    assert np.max(np.abs(runs[0].modes - runs[1].modes)) < TOL["backend_twin"]


# --- inputs ------------------------------------------------------------------------------------

def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match=r"FlexibleLinkParams.n_modes = -1: must be a whole number >= 0"):
        FlexibleLinkParams(100.0, 5.0, -1)
    with pytest.raises(ValueError, match=r"FlexibleLinkParams.bending_rigidity_Nm2 = 0.0: must be > 0"):
        FlexibleLinkParams(0.0, 5.0)
    with pytest.raises(ValueError, match=r"beams\[1\].line_density_kg_m = 5.0: must be the link mass"):
        two_link_chain(ARM, (uniform_beams(ARM, 100.0)[0], FlexibleLinkParams(100.0, 5.0)))
    beams = uniform_beams(ARM, 100.0)
    with pytest.raises(ValueError, match=r"tau has shape \(10, 3\): expected \(K - 1, 2\)"):
        replay_flexible(np.zeros((10, 3)), (0.0, 0.0), (0.0, 0.0), beams)
    with pytest.raises(ValueError, match=r"q0_rad has shape \(3,\): expected \(2,\)"):
        replay_flexible(np.zeros((10, 2)), (0.0, 0.0, 0.0), (0.0, 0.0), beams)
    with pytest.raises(ValueError, match=r"environment = 'moon': allowed 'space', 'ground'"):
        simulate_flexible(FlexibleChain(two_link_chain(ARM, beams)), np.zeros((10, 2)), np.zeros(2), np.zeros(2),
                          "moon")


# --- the study ---------------------------------------------------------------------------------

def test_flexible_links_study(tmp_path):
    """Errors fall as 1/EI; the stated stiffness is where the joint error crosses 0.006 rad."""
    figures = flexible_links.study(tmp_path)
    joint = figures["max_joint_diff_rad"]
    rigidities = sorted(joint, key=float)
    errors = [joint[k] for k in rigidities]
    assert all(a > b for a, b in zip(errors, errors[1:]))
    scaled = [joint[k] * float(k) for k in rigidities[1:]]
    assert max(scaled) < 1.1 * min(scaled)
    crossing = figures["stiffness_within_0_006_rad_Nm2"]
    at_crossing = flexible_links.replay(ARM, crossing, G).max_joint_diff_rad
    assert at_crossing == pytest.approx(flexible_links.JOINT_LIMIT_RAD, rel=TOL["crossing_rel"])
    assert at_crossing <= flexible_links.JOINT_LIMIT_RAD
    assert figures["first_mode_hz"][rigidities[0]] == pytest.approx(RigParams().tension_loop.natural_frequency_hz)
    json.dumps(figures)
    for png in ("flexible_links_sweep", "flexible_links_histories"):
        assert (tmp_path / f"{png}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_verify_flexible_reports_the_flexible_rig_and_refuses_other_robots(tmp_path, capsys):
    """`spacebed verify RUN_DIR --flexible EI`: stiff links stay within the fidelity limit, soft
    ones do not (exit 1); the 3-D arm or a rigidity that is not a number > 0 are bad input."""
    from planner.cli import main
    run = tmp_path / "run"
    assert main(["plan", "two-link-point-to-point", "--out", str(run), "--no-plots"]) == 0
    capsys.readouterr()
    assert main(["verify", str(run), "--flexible", "1e5"]) == 0
    assert "within 0.006 rad" in capsys.readouterr().out
    assert main(["verify", str(run), "--flexible", "30"]) == 1
    assert "ground_fidelity missed" in capsys.readouterr().out
    assert main(["verify", str(run), "--flexible", "-1"]) == 2
    assert "allowed a number in [1, 1e+08]" in capsys.readouterr().err


def test_substeps_refuse_links_without_finite_natural_frequencies():
    from types import SimpleNamespace

    from dynamics.flexible.simulate import substeps_for
    chain = SimpleNamespace(nq=4, n_links=2, natural_frequencies_hz=lambda q0: np.array([np.nan, 3.0]))
    with pytest.raises(ValueError, match="no finite natural frequencies"):
        substeps_for(chain, np.zeros(4), 1e-3, 0.25)
