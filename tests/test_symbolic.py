"""Physics checks of the CasADi twin against numeric Pinocchio."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from dynamics.errors import FrameNotFoundError, UnsupportedJointError
from dynamics.params import RigParams
from dynamics.robot import fixed_base_robot, single_arm, space_robot, two_link_arm
from dynamics.suspension import suspension_arms
from dynamics.symbolic import SymbolicModel

TOLERANCE = 1e-9
"""Absolute agreement required with numeric Pinocchio."""

STATES_PER_MODEL = 50
ARM_AXES = ("RZ", "RY", "RX", "RevoluteUnaligned", "RY", "PZ")
SECOND_ARM_AXES = ("RX", "RZ", "RY", "RZ", "RX", "RY")


def _random_placement(rng: np.random.Generator, scale: float = 0.3) -> pin.SE3:
    rotation = pin.exp3(rng.uniform(-np.pi, np.pi, 3) * 0.5)
    return pin.SE3(rotation, rng.uniform(-scale, scale, 3))


def _random_inertia(rng: np.random.Generator) -> pin.Inertia:
    mass = rng.uniform(0.5, 5.0)
    lever = rng.uniform(-0.1, 0.1, 3)
    root = rng.normal(size=(3, 3))
    about_com = root @ root.T * 0.02 + np.eye(3) * 0.01
    return pin.Inertia(mass, lever, about_com)


def _joint_model(kind: str, rng: np.random.Generator) -> pin.JointModel:
    if kind == "RevoluteUnaligned":
        axis = rng.normal(size=3)
        return pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis))
    if kind == "PrismaticUnaligned":
        axis = rng.normal(size=3)
        return pin.JointModelPrismaticUnaligned(axis / np.linalg.norm(axis))
    return getattr(pin, f"JointModel{kind}")()


def _add_arm(model: pin.Model, parent: int, prefix: str, kinds: tuple[str, ...], rng: np.random.Generator) -> None:
    for index, kind in enumerate(kinds):
        name = f"{prefix}_joint{index + 1}"
        parent = model.addJoint(parent, _joint_model(kind, rng), _random_placement(rng), name)
        model.appendBodyToJoint(parent, _random_inertia(rng), pin.SE3.Identity())
        model.addFrame(pin.Frame(f"{prefix}_link{index + 1}", parent, _random_placement(rng), pin.FrameType.BODY))
    model.addFrame(pin.Frame(f"{prefix}_tool", parent, _random_placement(rng), pin.FrameType.OP_FRAME))


def build_dual_arm(free_flyer: bool) -> pin.Model:
    """Base body (free-flying or fixed) carrying two 6-joint arms with mixed joint types."""
    rng = np.random.default_rng(7)
    model = pin.Model()
    base = 0
    if free_flyer:
        base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base_joint")
        base_inertia = pin.Inertia(40.0, np.array([0.02, -0.01, 0.03]), np.diag([2.0, 2.5, 3.0]))
        model.appendBodyToJoint(base, base_inertia, pin.SE3.Identity())
    _add_arm(model, base, "left", ARM_AXES, rng)
    _add_arm(model, base, "right", SECOND_ARM_AXES, rng)
    return model


def build_planar_two_link() -> pin.Model:
    model = pin.Model()
    shoulder = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "shoulder")
    upper_arm = pin.Inertia(1.2, np.array([0.25, 0.0, 0.0]), np.diag([1e-3, 0.02, 0.02]))
    model.appendBodyToJoint(shoulder, upper_arm, pin.SE3.Identity())
    elbow = model.addJoint(shoulder, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.0])), "elbow")
    forearm = pin.Inertia(0.8, np.array([0.2, 0.0, 0.0]), np.diag([1e-3, 0.01, 0.01]))
    model.appendBodyToJoint(elbow, forearm, pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", elbow, pin.SE3(np.eye(3), np.array([0.4, 0.0, 0.0])), pin.FrameType.OP_FRAME))
    model.gravity.linear = np.array([0.0, -9.81, 0.0])
    return model


def build_unbounded_chain() -> pin.Model:
    rng = np.random.default_rng(3)
    model = pin.Model()
    parent = 0
    for index, kind in enumerate(("RUBZ", "RUBX", "PrismaticUnaligned", "RUBY")):
        parent = model.addJoint(parent, _joint_model(kind, rng), _random_placement(rng), f"joint{index}")
        model.appendBodyToJoint(parent, _random_inertia(rng), pin.SE3.Identity())
    return model


MODEL_BUILDERS = {
    "dual_arm_free_flyer": lambda: build_dual_arm(free_flyer=True),
    "dual_arm_fixed": lambda: build_dual_arm(free_flyer=False),
    "sample_manipulator": pin.buildSampleModelManipulator,
    "planar_two_link": build_planar_two_link,
    "unbounded_chain": build_unbounded_chain,
    "spacebed_space_robot": lambda: space_robot().model,
    "spacebed_fixed_base_robot": lambda: fixed_base_robot().model,
    "spacebed_single_arm": lambda: single_arm().model,
    "spacebed_two_link_arm": lambda: two_link_arm().model,
    "spacebed_suspension_arm": lambda: suspension_arms(RigParams())["left"].model,
}


@dataclass(frozen=True)
class State:
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    fext: np.ndarray


def _random_configuration(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    q = np.zeros(model.nq)
    for joint in model.joints[1:]:
        block = slice(joint.idx_q, joint.idx_q + joint.nq)
        kind = joint.shortname()
        if kind == "JointModelFreeFlyer":
            quaternion = rng.normal(size=4)
            q[block] = np.concatenate([rng.uniform(-1.0, 1.0, 3), quaternion / np.linalg.norm(quaternion)])
        elif kind.startswith("JointModelRUB"):
            angle = rng.uniform(-np.pi, np.pi)
            q[block] = [np.cos(angle), np.sin(angle)]
        else:
            q[block] = rng.uniform(-np.pi, np.pi, joint.nq)
    return q


def _random_states(model: pin.Model) -> list[State]:
    rng = np.random.default_rng(2024)
    return [
        State(
            q=_random_configuration(model, rng),
            v=rng.uniform(-2.0, 2.0, model.nv),
            a=rng.uniform(-3.0, 3.0, model.nv),
            tau=rng.uniform(-10.0, 10.0, model.nv),
            fext=rng.uniform(-5.0, 5.0, (6, model.njoints - 1)),
        )
        for _ in range(STATES_PER_MODEL)
    ]


def _forces(fext: np.ndarray) -> list[pin.Force]:
    return [pin.Force.Zero()] + [pin.Force(fext[:, k]) for k in range(fext.shape[1])]


@dataclass(frozen=True)
class Case:
    model: pin.Model
    symbolic: SymbolicModel
    states: list[State]


@pytest.fixture(scope="module", params=sorted(MODEL_BUILDERS))
def case(request: pytest.FixtureRequest) -> Case:
    model = MODEL_BUILDERS[request.param]()
    return Case(model, SymbolicModel(model), _random_states(model))


def _assert_close(actual: np.ndarray, expected: np.ndarray) -> None:
    actual_array = np.asarray(actual, dtype=float).reshape(np.shape(expected))
    np.testing.assert_allclose(actual_array, expected, rtol=0.0, atol=TOLERANCE)


def test_rnea_matches_pinocchio(case: Case) -> None:
    data = case.model.createData()
    rnea = case.symbolic.rnea()
    for s in case.states:
        _assert_close(rnea(s.q, s.v, s.a), pin.rnea(case.model, data, s.q, s.v, s.a))


def test_rnea_with_external_forces_matches_pinocchio(case: Case) -> None:
    data = case.model.createData()
    rnea = case.symbolic.rnea_fext()
    for s in case.states:
        expected = pin.rnea(case.model, data, s.q, s.v, s.a, _forces(s.fext))
        _assert_close(rnea(s.q, s.v, s.a, s.fext), expected)


def test_aba_matches_pinocchio(case: Case) -> None:
    data = case.model.createData()
    aba = case.symbolic.aba()
    for s in case.states:
        _assert_close(aba(s.q, s.v, s.tau), pin.aba(case.model, data, s.q, s.v, s.tau))


def test_aba_with_external_forces_matches_pinocchio(case: Case) -> None:
    data = case.model.createData()
    aba = case.symbolic.aba_fext()
    for s in case.states:
        expected = pin.aba(case.model, data, s.q, s.v, s.tau, _forces(s.fext))
        _assert_close(aba(s.q, s.v, s.tau, s.fext), expected)


def test_aba_inverts_rnea(case: Case) -> None:
    rnea, aba = case.symbolic.rnea(), case.symbolic.aba()
    for s in case.states:
        _assert_close(aba(s.q, s.v, rnea(s.q, s.v, s.a)), s.a)


def test_crba_matches_symmetrised_pinocchio(case: Case) -> None:
    data = case.model.createData()
    crba = case.symbolic.crba()
    for s in case.states:
        upper = np.triu(pin.crba(case.model, data, s.q))
        expected = upper + np.triu(upper, 1).T
        _assert_close(crba(s.q), expected)


def test_gravity_and_nonlinear_effects_match_pinocchio(case: Case) -> None:
    data = case.model.createData()
    gravity, effects = case.symbolic.gravity(), case.symbolic.nonlinear_effects()
    for s in case.states:
        _assert_close(gravity(s.q), pin.computeGeneralizedGravity(case.model, data, s.q))
        _assert_close(effects(s.q, s.v), pin.nonLinearEffects(case.model, data, s.q, s.v))


def test_frame_placements_match_pinocchio(case: Case) -> None:
    data = case.model.createData()
    placements = {frame.name: case.symbolic.frame_placement(frame.name) for frame in case.model.frames}
    positions = {frame.name: case.symbolic.frame_position(frame.name) for frame in case.model.frames}
    for s in case.states[:10]:
        pin.framesForwardKinematics(case.model, data, s.q)
        for frame_id, frame in enumerate(case.model.frames):
            rotation, translation = placements[frame.name](s.q)
            _assert_close(rotation, data.oMf[frame_id].rotation)
            _assert_close(translation, data.oMf[frame_id].translation)
            _assert_close(positions[frame.name](s.q), data.oMf[frame_id].translation)


def test_integrate_matches_pinocchio(case: Case) -> None:
    integrate = case.symbolic.integrate()
    for s in case.states:
        for step in (s.v * 0.7, s.v * 1e-6, np.zeros(case.model.nv)):
            _assert_close(integrate(s.q, step), pin.integrate(case.model, s.q, step))


def test_center_of_mass_matches_pinocchio(case: Case) -> None:
    data = case.model.createData()
    com = case.symbolic.com()
    for s in case.states:
        _assert_close(com(s.q), pin.centerOfMass(case.model, data, s.q))


def test_centroidal_momentum_matches_pinocchio(case: Case) -> None:
    data = case.model.createData()
    momentum = case.symbolic.centroidal_momentum()
    for s in case.states:
        expected = pin.computeCentroidalMomentum(case.model, data, s.q, s.v)
        _assert_close(momentum(s.q, s.v), expected.vector)


def test_functions_are_built_once(case: Case) -> None:
    last_frame = case.model.frames[-1].name
    assert case.symbolic.aba() is case.symbolic.aba()
    assert case.symbolic.frame_position(last_frame) is case.symbolic.frame_position(last_frame)


def test_unknown_frame_error_lists_valid_frames() -> None:
    model = build_planar_two_link()
    with pytest.raises(FrameNotFoundError) as error:
        SymbolicModel(model).frame_position("no_such_frame")
    message = str(error.value)
    assert "no_such_frame" in message
    assert all(frame.name in message for frame in model.frames)


def test_unsupported_joint_is_rejected_with_its_name_and_type() -> None:
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(UnsupportedJointError, match=r"ball.*JointModelSpherical.*JointModelRX"):
        SymbolicModel(model)
