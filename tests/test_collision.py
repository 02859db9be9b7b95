"""Collision geometry and distances: smooth CasADi distances against coal's, analytic cases,
the pairs of each family, a user's URDF geometry, and the dual-arm-cross goal postures."""

import math

import casadi as ca
import coal
import numpy as np
import pinocchio as pin
import pytest

from dynamics.collision import BOX_UNDERSHOOT_M, CollisionScene, collision_distances_symbolic, exact_distances
from dynamics.geometry import FAMILIES, Capsule, collision_model
from dynamics.params import RigParams, RobotParams
from dynamics.robot import dual_arm_urdf, load_urdf, space_robot, two_link_arm
from dynamics.smooth_distance import segment_box_distance, segment_distance, segment_smoothing_bound_m
from dynamics.symbolic import SymbolicModel
from dynamics.testbed import suspension_for
from planner.pipeline import make_setup
from planner.problem import load_scenario

EXACT_TOL_M = 1e-9
"""Agreement of two exact computations (coal against an analytic distance), m."""

SMOOTH_EXACT_TOL_M = 2e-4
"""Agreement of the smooth model with an analytic distance where no soft clamp acts, m (the
smooth norm's η and soft-clamp tails)."""

RIG = RigParams()
ROBOT = space_robot()
ARMS = suspension_for(ROBOT, RIG)
CLEARANCE_M = RIG.clearance_m


def _capsule_transform(a: np.ndarray, b: np.ndarray) -> tuple[float, coal.Transform3s]:
    """Length and coal placement of a capsule (coal: along z, centred) from a to b."""
    axis = (b - a) / np.linalg.norm(b - a)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, axis)
    x /= np.linalg.norm(x)
    return float(np.linalg.norm(b - a)), coal.Transform3s(np.column_stack([x, np.cross(axis, x), axis]), (a + b) / 2)


def _coal_distance(shape_a, pose_a, shape_b, pose_b) -> float:
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    return coal.distance(shape_a, pose_a, shape_b, pose_b, request, result)


@pytest.fixture(scope="module")
def smooth_segments():
    p0, p1, q0, q1, half = (ca.SX.sym(name, 3) for name in ("p0", "p1", "q0", "q1", "half"))
    return (ca.Function("segments", [p0, p1, q0, q1], [segment_distance(p0, p1, q0, q1)]),
            ca.Function("segment_box", [p0, p1, half], [segment_box_distance(p0, p1, half)]))


def test_smooth_segment_distance_is_coal_s_within_its_bound(smooth_segments):
    segments, _ = smooth_segments
    rng = np.random.default_rng(7)
    radius = 0.01
    for trial in range(600):
        a, b, c, d = rng.uniform(-0.5, 0.5, (4, 3))
        if trial % 3 == 0:
            d = c + (b - a) * rng.uniform(0.3, 2.0) + rng.normal(0.0, 1e-3, 3)  # nearly parallel
        length_1, pose_1 = _capsule_transform(a, b)
        length_2, pose_2 = _capsule_transform(c, d)
        exact = _coal_distance(coal.Capsule(radius, length_1), pose_1, coal.Capsule(radius, length_2), pose_2) \
            + 2 * radius
        excess = float(segments(a, b, c, d)) - exact
        assert -EXACT_TOL_M <= excess <= segment_smoothing_bound_m(exact), (trial, exact, excess)


def test_smooth_segment_box_distance_is_coal_s_where_apart_and_negative_where_it_pierces(smooth_segments):
    _, segment_box = smooth_segments
    rng = np.random.default_rng(8)
    half = np.array([0.4, 0.5, 0.4])
    radius = 0.03
    pierced = 0
    for trial in range(400):
        a, b = rng.uniform(-1.0, 1.0, (2, 3))
        if trial % 4 == 0:
            b[1] = a[1]  # parallel to two faces: a zero extent along y
        length, pose = _capsule_transform(a, b)
        exact = _coal_distance(coal.Capsule(radius, length), pose, coal.Box(*(2 * half)), coal.Transform3s()) + radius
        smooth = float(segment_box(a, b, half))
        if exact > 0.0:
            assert -BOX_UNDERSHOOT_M <= smooth - exact <= segment_smoothing_bound_m(exact), (trial, exact, smooth)
        elif exact < -1e-3:
            pierced += 1
            assert smooth < 0.0, (trial, exact, smooth)
    assert pierced > 50


@pytest.fixture(scope="module")
def symbolic_distances():
    q = ca.SX.sym("q", ROBOT.model.nq)
    families = collision_distances_symbolic(SymbolicModel(ROBOT.model), ROBOT, ARMS, RIG, q)
    return {family: (ca.Function(family, [q], [values]), labels) for family, (values, labels) in families.items()}


def _gimbals(q: np.ndarray) -> np.ndarray:
    data = ROBOT.model.createData()
    pin.framesForwardKinematics(ROBOT.model, data, q)
    return np.array([data.oMf[ROBOT.frame_id(f)].translation.copy() for f in ROBOT.gimbal_frames])


def _suspension_q(q: np.ndarray) -> np.ndarray:
    g = _gimbals(q)
    return np.hstack([arm.inverse_kinematics(g[2 * i:2 * i + 2]) for i, arm in enumerate(ARMS)])


def _random_configurations(count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random configurations (base near identity) whose gimbals the suspension arms reach."""
    rng = np.random.default_rng(seed)
    model = ROBOT.model
    lower, upper = model.lowerPositionLimit[ROBOT.arm_q_indices], model.upperPositionLimit[ROBOT.arm_q_indices]
    qs: list[np.ndarray] = []
    sigmas: list[np.ndarray] = []
    while len(qs) < count:
        rotation = pin.Quaternion(pin.exp3(rng.normal(0.0, 0.1, 3))).coeffs().copy()
        base = [*rng.normal(0.0, 0.05, 3), *rotation]
        q = ROBOT.configuration(0.6 * rng.uniform(lower, upper), base)
        try:
            sigmas.append(_suspension_q(q))
        except ValueError:
            continue
        qs.append(q)
    return np.array(qs), np.array(sigmas)


def test_smooth_distances_are_coal_s_within_the_smoothing_on_random_configurations(symbolic_distances):
    q, sigma = _random_configurations(60, seed=3)
    exact = exact_distances(ROBOT, ARMS, RIG, q, sigma)
    bound = np.vectorize(segment_smoothing_bound_m)
    for family in FAMILIES:
        function, labels = symbolic_distances[family]
        assert labels == exact[family][1]
        smooth = np.array([np.asarray(function(qk)).ravel() for qk in q])
        values = exact[family][0]
        box = np.array(["base" in label for label in labels])
        lower = np.where(box, -BOX_UNDERSHOOT_M, -EXACT_TOL_M)
        apart = values > 0.0
        excess = smooth - values
        assert apart.sum() > 0.5 * apart.size
        assert np.all((excess >= lower) | ~apart), family
        assert np.all((excess <= bound(np.maximum(values, 0.0) + 0.004)) | ~apart), family
        assert np.all((smooth < 0.0) | (values > -1e-3)), family


def _neutral_with(left: list[float], right: list[float]) -> np.ndarray:
    return ROBOT.configuration(left + right)


def test_the_outstretched_arms_are_their_shoulders_apart_less_two_radii(symbolic_distances):
    q = _neutral_with([0.0] * 6, [0.0] * 6)
    radius = RobotParams().arm.collision_radii_m[0]
    wire = RIG.wires.radius_m
    exact = exact_distances(ROBOT, ARMS, RIG, q[None], _suspension_q(q)[None])
    self_values, self_labels = exact["self_collision"]
    wire_values, wire_labels = exact["wire_interference"]
    expected = {("self_collision", "left/link1 vs right/link1"): 0.6 - 2 * radius,
                ("self_collision", "left/link3 vs right/link3"): 0.6 - 2 * radius,
                ("wire_interference", "left/gimbal_J3/wire vs right/link2"): 0.6 - radius - wire}
    for (family, label), distance in expected.items():
        values, labels = exact[family]
        assert values[0, labels.index(label)] == pytest.approx(distance, abs=EXACT_TOL_M)
        function, labels = symbolic_distances[family]
        assert float(function(q)[labels.index(label)]) == pytest.approx(distance, abs=SMOOTH_EXACT_TOL_M)
    assert self_values.shape == (1, len(self_labels)) and wire_values.shape == (1, len(wire_labels))


def test_an_arm_hanging_down_the_front_of_the_base_touches_it(symbolic_distances):
    pitch = 1.57
    q = _neutral_with([0.0, pitch, 0.0, 0.0, 0.0, 0.0], [0.0] * 6)
    base = RobotParams().base
    front_m = base.com_m[0] + base.size_m[0] / 2
    shoulder_m = base.shoulder_left_m[0]
    distance = shoulder_m + 0.5 * math.cos(pitch) - front_m - RobotParams().arm.collision_radii_m[1]
    exact = exact_distances(ROBOT, ARMS, RIG, q[None], _suspension_q(q)[None])
    values, labels = exact["self_collision"]
    assert values[0, labels.index("left/link2 vs base")] == pytest.approx(distance, abs=EXACT_TOL_M)
    assert distance < 0.0
    function, labels = symbolic_distances["self_collision"]
    smooth = float(function(q)[labels.index("left/link2 vs base")])
    assert distance - BOX_UNDERSHOOT_M <= smooth <= distance + SMOOTH_EXACT_TOL_M


def test_suspension_beams_along_x_are_their_mounts_apart_and_cross_when_turned():
    q = _neutral_with([0.0] * 6, [0.0] * 6)
    radius = RIG.suspension_arm.beam_radii_m[0]
    apart = np.array([0.0, 1.0, 0.0, 0.5, 0.0, 1.0, 0.0, 0.5])
    crossing = apart.copy()
    crossing[0] = -0.6  # the left beam 1 turns about W +z across the right one at y = -0.3, x = 0.88 m
    sym = SymbolicModel(ROBOT.model)
    x, sigma = ca.SX.sym("q", ROBOT.model.nq), ca.SX.sym("sigma", 8)
    values, labels = collision_distances_symbolic(sym, ROBOT, ARMS, RIG, x, sigma=sigma)["suspension_collision"]
    smooth = ca.Function("suspension", [x, sigma], [values])
    column = labels.index("left/suspension_beam_1 vs right/suspension_beam_1")
    mount_gap = RIG.mount_left.y_m - RIG.mount_right.y_m
    for joints, expected in ((apart, mount_gap - 2 * radius), (crossing, -2 * radius)):
        exact, _ = exact_distances(ROBOT, ARMS, RIG, q[None], joints[None])["suspension_collision"]
        assert exact[0, column] == pytest.approx(expected, abs=EXACT_TOL_M)
        assert float(smooth(q, joints)[column]) == pytest.approx(expected, abs=SMOOTH_EXACT_TOL_M)


def _segment_gap(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray, samples: int = 4001) -> float:
    """Distance in m of two segments by dense sampling of the first (error ~1e-7 m here)."""
    points = p0 + np.linspace(0.0, 1.0, samples)[:, None] * (p1 - p0)
    v = q1 - q0
    t = np.clip((points - q0) @ v / (v @ v), 0.0, 1.0)
    return float(np.linalg.norm(points - q0 - t[:, None] * v, axis=1).min())


def test_a_wire_hangs_from_its_suspension_point_to_its_gimbal(symbolic_distances):
    q = _neutral_with([0.0] * 6, [0.0] * 6)
    sigma = _suspension_q(q)
    scene = CollisionScene(ROBOT, ARMS, RIG)
    upright, labels = scene.distances(q[None], sigma[None])["wire_interference"]
    column = labels.index("right/gimbal_J5/wire vs left/link3")
    function, _ = symbolic_distances["wire_interference"]
    assert float(function(q)[column]) == pytest.approx(upright[0, column], abs=SMOOTH_EXACT_TOL_M)
    data = ROBOT.model.createData()
    pin.framesForwardKinematics(ROBOT.model, data, q)
    link3 = data.oMf[ROBOT.frame_id("left/link3")]
    start, end = (link3.act(np.array([x, 0.0, 0.0])) for x in (-RobotParams().arm.counterbalance_offset_m, 0.4))
    radius = RobotParams().arm.collision_radii_m[2]
    gimbal = _gimbals(q)[3]
    changes = []
    for turn in (-0.3, 0.3):
        moved = sigma.copy()
        moved[4] += turn  # the right suspension arm's φ_L1: its wires lean
        arm_data = ARMS[1].model.createData()
        pin.framesForwardKinematics(ARMS[1].model, arm_data, moved[4:])
        top = arm_data.oMf[ARMS[1].model.getFrameId(ARMS[1].frame_names[1])].translation
        leaning, _ = scene.distances(q[None], moved[None])["wire_interference"]
        expected = _segment_gap(top, gimbal, start, end) - radius - RIG.wires.radius_m
        assert leaning[0, column] == pytest.approx(expected, abs=1e-6)
        changes.append(abs(leaning[0, column] - upright[0, column]))
    assert max(changes) > 0.01


def test_families_pair_what_can_touch_and_leave_out_what_is_joined():
    families = collision_model(ROBOT, ARMS, RIG).families
    labels = {family: {pair.label for pair in pairs} for family, pairs in families.items()}
    assert len(labels["self_collision"]) == 9 + 4
    assert "left/link2 vs base" in labels["self_collision"]
    assert "left/link1 vs base" not in labels["self_collision"]  # hangs on the base through J1
    assert not any(label.startswith("left/") and " vs left/" in label for label in labels["self_collision"])
    own = {label for label in labels["wire_interference"] if label.startswith("left/") and " vs left/" in label}
    assert own == {"left/gimbal_J3/wire vs left/link3", "left/gimbal_J5/wire vs left/link1"}
    assert len(labels["wire_interference"]) == 4 * 3 + 4
    assert "left/suspension_beam_2 vs right/gimbal_J5/wire" in labels["suspension_collision"]
    assert "left/suspension_beam_2 vs left/gimbal_J5/wire" not in labels["suspension_collision"]
    assert len(labels["suspension_collision"]) == 4 + 8


def test_a_robot_without_geometry_has_no_pairs():
    robot = two_link_arm()
    arms = suspension_for(robot, RIG)
    q = robot.neutral()[None]
    exact = exact_distances(robot, arms, RIG, q, np.zeros((1, 4)))
    assert all(values.shape == (1, 0) for values, _ in exact.values())
    x = ca.SX.sym("q", robot.model.nq)
    assert all(values.numel() == 0 for values, _ in collision_distances_symbolic(
        SymbolicModel(robot.model), robot, arms, RIG, x).values())


def _with_link1_collision(shape_xml: str) -> str:
    """The default URDF with left/link1's collision shapes replaced by ``shape_xml``."""
    text = dual_arm_urdf()
    start = text.index("<collision>", text.index('<link name="left/link1">'))
    end = text.index("<visual>", start)
    return text[:start] + f"<collision><geometry>{shape_xml}</geometry></collision>" + text[end:]


def test_a_user_urdf_s_collision_shapes_are_used():
    half_width = 0.1
    robot = load_urdf(_with_link1_collision(f'<box size="0.5 {2 * half_width} {2 * half_width}"/>'), floating=True)
    arms = suspension_for(robot, RIG)
    body = next(b for b in collision_model(robot, arms, RIG).links if b.name == "left/link1")
    assert not body.exact and len(body.shapes) == 1 and isinstance(body.shapes[0], Capsule)
    q = robot.configuration([0.0] * 12)
    g = _gimbals(q)
    sigma = np.hstack([arm.inverse_kinematics(g[2 * i:2 * i + 2]) for i, arm in enumerate(arms)])
    values, labels = exact_distances(robot, arms, RIG, q[None], sigma[None])["self_collision"]
    radius = RobotParams().arm.collision_radii_m[0]
    assert values[0, labels.index("left/link1 vs right/link1")] == pytest.approx(0.6 - half_width - radius,
                                                                                abs=EXACT_TOL_M)
    x = ca.SX.sym("q", robot.model.nq)
    smooth, _ = collision_distances_symbolic(SymbolicModel(robot.model), robot, arms, RIG, x)["self_collision"]
    bounded = float(ca.Function("d", [x], [smooth])(q)[labels.index("left/link1 vs right/link1")])
    assert bounded == pytest.approx(0.6 - math.hypot(half_width, half_width) - radius, abs=SMOOTH_EXACT_TOL_M)


def test_series_of_the_wrong_shape_are_refused():
    scene = CollisionScene(ROBOT, ARMS, RIG)
    with pytest.raises(ValueError, match=r"suspension_q \(2, 4\): expected \(K, 19\) and \(K, 8\)"):
        scene.distances(np.zeros((2, 19)), np.zeros((2, 4)))


DUAL_ARM_CROSS_CLEAR = (-0.126676, -0.368717, 1.024939, 0.763716, -1.199811, 0.0,
                        0.129974, -0.030421, 0.869923, -0.825317, -1.043993, 0.0)
"""A goal posture of dual-arm-cross that keeps every pair over the clearance (found by IK with
the smooth distances as constraints, rounded to 1e-6 rad): the wrists bend the tip arms across."""

ROUNDED_TARGET_TOL_M = 1e-5
"""End-effector error in m of joint angles rounded to 1e-6 rad on a 1.4 m arm."""


def test_dual_arm_cross_collides_at_its_ik_goal_and_has_a_clear_one():
    setup = make_setup(load_scenario("dual-arm-cross"))
    robot = setup.robot
    least = {}
    for name, q in (("start", setup.targets.start_q), ("ik goal", setup.targets.goal_q),
                    ("clear goal", robot.configuration(DUAL_ARM_CROSS_CLEAR))):
        g = _gimbals(q)
        sigma = np.hstack([arm.inverse_kinematics(g[2 * i:2 * i + 2]) for i, arm in enumerate(setup.arms)])
        least[name] = {family: float(values.min())
                       for family, (values, _) in exact_distances(robot, setup.arms, setup.rig, q[None],
                                                                  sigma[None]).items()}
    assert min(least["start"].values()) > CLEARANCE_M
    assert least["ik goal"]["suspension_collision"] < 0.0
    assert min(least["clear goal"].values()) > CLEARANCE_M
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(DUAL_ARM_CROSS_CLEAR))
    for arm, goal in setup.scenario.goal.items():
        np.testing.assert_allclose(data.oMf[robot.frame_id(f"{arm}/ee")].translation, goal.position_m,
                                   atol=ROUNDED_TARGET_TOL_M)


PLATE_STL = """solid plate
facet normal 0 0 -1
outer loop
vertex 0 -0.05 -0.05
vertex 0.5 0.05 -0.05
vertex 0.5 -0.05 -0.05
endloop
endfacet
facet normal 0 0 -1
outer loop
vertex 0 -0.05 -0.05
vertex 0 0.05 -0.05
vertex 0.5 0.05 -0.05
endloop
endfacet
endsolid plate
"""
"""A 0.5 x 0.1 m plate 5 cm below link 1's axis, as two triangles."""


def test_a_user_urdf_s_mesh_is_found_next_to_it_and_bounded_by_a_capsule(tmp_path):
    (tmp_path / "plate.stl").write_text(PLATE_STL)
    path = tmp_path / "robot.urdf"
    path.write_text(_with_link1_collision('<mesh filename="plate.stl"/>'))
    robot = load_urdf(path, floating=True)
    arms = suspension_for(robot, RIG)
    q = robot.configuration([0.0] * 12)
    g = _gimbals(q)
    sigma = np.hstack([arm.inverse_kinematics(g[2 * i:2 * i + 2]) for i, arm in enumerate(arms)])
    values, labels = exact_distances(robot, arms, RIG, q[None], sigma[None])["self_collision"]
    radius = RobotParams().arm.collision_radii_m[0]
    column = labels.index("left/link1 vs right/link1")
    edge_to_axis = math.hypot(0.6 - 0.05, 0.05)  # the plate's inner edge to the right link 1's axis
    assert values[0, column] == pytest.approx(edge_to_axis - radius, abs=1e-6)
    x = ca.SX.sym("q", robot.model.nq)
    smooth, _ = collision_distances_symbolic(SymbolicModel(robot.model), robot, arms, RIG, x)["self_collision"]
    bounded = float(ca.Function("d", [x], [smooth])(q)[column])
    assert bounded == pytest.approx(math.hypot(0.6, 0.05) - 0.05 - radius, abs=SMOOTH_EXACT_TOL_M)
    assert bounded < values[0, column]


def test_a_missing_mesh_is_named():
    robot = load_urdf(_with_link1_collision('<mesh filename="package://nowhere/link.stl"/>'), floating=True)
    with pytest.raises(ValueError, match="collision geometry could not be loaded: Mesh package://nowhere/link.stl"):
        collision_model(robot, suspension_for(robot, RIG), RIG)
