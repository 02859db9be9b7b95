"""The Pinocchio models: masses, lengths, counterbalance, URDF round trip and geometry, DD limits in 1 g."""

import coal
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dynamics.params import ArmParams, RobotParams, TwoLinkParams
from dynamics.robot import (
    ARM_JOINTS,
    FrameNotFoundError,
    arm_link_inertias,
    dual_arm_urdf,
    fixed_base_robot,
    load_urdf,
    single_arm,
    space_robot,
    two_link_arm,
)
from planner.cli import main

MASS_TOL_KG = 1e-9
LENGTH_TOL_M = 1e-12
COM_TOL_M = 1e-12
INERTIA_TOL_KG_M2 = 1e-12

ARM_BODIES = ("shoulder_yaw", "link1", "link2", "wrist", "link3", "tool")


def _body_mass(model: pin.Model, joint: str) -> float:
    return model.inertias[model.getJointId(joint)].mass


@pytest.mark.parametrize("arm", ["left", "right"])
def test_each_arm_weighs_25_kg_and_is_1_4_m_long(arm):
    robot = space_robot()
    model, data = robot.model, robot.model.createData()
    mass = sum(_body_mass(model, f"{arm}/{j}") for j in ARM_JOINTS)
    assert mass == pytest.approx(25.0, abs=MASS_TOL_KG)
    pin.framesForwardKinematics(model, data, robot.neutral())
    shoulder = data.oMf[robot.frame_id(f"{arm}/J2")].translation
    tip = data.oMf[robot.frame_id(f"{arm}/ee")].translation
    assert np.linalg.norm(tip - shoulder) == pytest.approx(1.4, abs=LENGTH_TOL_M)


@given(st.lists(st.floats(-3.0, 3.0), min_size=12, max_size=12))
def test_tip_arm_centre_of_mass_is_on_j5(angles):
    robot = fixed_base_robot()
    model, data = robot.model, robot.model.createData()
    q = robot.configuration(angles)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    for arm in ("left", "right"):
        tip_arm = [model.getJointId(f"{arm}/J5"), model.getJointId(f"{arm}/J6")]
        mass = sum(model.inertias[j].mass for j in tip_arm)
        com = sum(model.inertias[j].mass * (data.oMi[j].act(model.inertias[j].lever)) for j in tip_arm) / mass
        j5 = data.oMf[robot.frame_id(f"{arm}/gimbal_J5")].translation
        np.testing.assert_allclose(com, j5, atol=COM_TOL_M)


def test_urdf_round_trips_through_a_file(tmp_path):
    out = tmp_path / "robot.urdf"
    assert main(["export-urdf", "--out", str(out)]) == 0
    reloaded = load_urdf(out, floating=True)
    original = space_robot()
    assert reloaded.model.nq == original.model.nq and reloaded.model.nv == original.model.nv
    assert [f.name for f in reloaded.model.frames] == [f.name for f in original.model.frames]
    for a, b in zip(reloaded.model.inertias, original.model.inertias):
        np.testing.assert_allclose(a.matrix(), b.matrix(), atol=1e-12)
    for a, b in zip(reloaded.model.jointPlacements, original.model.jointPlacements):
        np.testing.assert_allclose(a.homogeneous, b.homogeneous, atol=1e-15)
    np.testing.assert_array_equal(reloaded.model.effortLimit, original.model.effortLimit)


def test_dd_limits_are_in_the_urdf_limit_tags():
    robot = fixed_base_robot()
    arm = ArmParams()
    np.testing.assert_array_equal(robot.model.effortLimit[robot.arm_v_indices], arm.torque_limits_Nm * 2)
    np.testing.assert_array_equal(robot.model.velocityLimit[robot.arm_v_indices], arm.speed_limits_rad_s * 2)
    np.testing.assert_array_equal(robot.model.upperPositionLimit[robot.arm_q_indices],
                                  arm.position_upper_rad * 2)


def test_dd_motors_cannot_hold_the_outstretched_arm_in_1g():
    robot = single_arm()
    model, data = robot.model, robot.model.createData()
    gravity = pin.computeGeneralizedGravity(model, data, robot.neutral())
    j2 = model.joints[model.getJointId("left/J2")].idx_v
    assert abs(gravity[j2]) > model.effortLimit[j2]


def test_all_models_load_with_their_frames():
    sizes = {space_robot: (19, 18), fixed_base_robot: (12, 12), single_arm: (6, 6), two_link_arm: (2, 2)}
    for make, (nq, nv) in sizes.items():
        robot = make()
        assert (robot.model.nq, robot.model.nv) == (nq, nv)
        for frame in robot.gimbal_frames + robot.ee_frames:
            robot.frame_id(frame)


def test_two_link_arm_mass_follows_its_parameters():
    p = TwoLinkParams()
    robot = two_link_arm(p)
    mass = sum(i.mass for i in robot.model.inertias)
    assert mass == pytest.approx(sum(p.link_masses_kg) + p.joint2_mass_kg + p.tip_mass_kg, abs=MASS_TOL_KG)


def test_unknown_frame_lists_the_valid_frames():
    with pytest.raises(FrameNotFoundError, match=r"'left/elbow' not in the model; valid frames: .*left/gimbal_J3"):
        single_arm().frame_id("left/elbow")


def test_a_urdf_without_the_gimbal_frames_is_refused():
    text = dual_arm_urdf(RobotParams()).replace("left/gimbal_J5", "left/g5")
    with pytest.raises(FrameNotFoundError, match="left/gimbal_J5"):
        load_urdf(text, floating=False)


def test_configuration_places_the_arm_angles_in_pinocchio_layout():
    robot = space_robot()
    angles = np.arange(12) * 0.1
    q = robot.configuration(angles, base_q=[1, 2, 3, 0, 0, 0, 1])
    assert q.shape == (19,)
    np.testing.assert_array_equal(q[7:], angles)
    with pytest.raises(ValueError, match=r"arm_q has shape \(3,\); expected \(12,\)"):
        robot.configuration([0, 0, 0])



@pytest.mark.parametrize("g", [0.0, 9.81])
def test_with_gravity_gives_the_weight_of_the_arm_without_touching_the_model(g):
    robot = single_arm()
    original = robot.model.gravity.vector.copy()
    model = robot.with_gravity(g)
    np.testing.assert_array_equal(model.gravity.linear, [0.0, 0.0, -g])
    np.testing.assert_array_equal(model.gravity.angular, np.zeros(3))
    np.testing.assert_array_equal(robot.model.gravity.vector, original)
    if g == 0.0:
        assert model.gravity.vector.tobytes() == pin.Motion.Zero().vector.tobytes()
    data = model.createData()
    q = robot.neutral()
    gravity = pin.computeGeneralizedGravity(model, data, q)
    pin.forwardKinematics(model, data, q)
    shoulder = model.getJointId("left/J2")
    bodies = model.subtrees[shoulder]
    mass = sum(model.inertias[j].mass for j in bodies)
    com = sum(model.inertias[j].mass * data.oMi[j].act(model.inertias[j].lever) for j in bodies) / mass
    lever_m = (com - data.oMi[shoulder].translation)[0]
    # Outstretched along W +x, the weight -m g z at the lever x turns the arm by +m g x about
    # the J2 axis +y; holding it takes -m g x (zero in space).
    assert lever_m > 0.5
    assert gravity[model.joints[shoulder].idx_v] == pytest.approx(-mass * g * lever_m, rel=1e-12, abs=1e-12)


def _about_origin(inertia: pin.Inertia) -> np.ndarray:
    """Rotational inertia about the body frame origin (parallel axes), kg·m²."""
    c = inertia.lever
    return inertia.inertia + inertia.mass * (c @ c * np.eye(3) - np.outer(c, c))


def test_link_and_base_inertias_are_those_of_their_solid_shapes():
    arm = ArmParams()
    m_motor, m_rod = arm.motor_masses_kg[1], arm.link_masses_kg[0]
    r_motor, r_rod, length = arm.motor_radius_m, arm.link_radius_m, arm.link_lengths_m[0]
    sphere = 0.4 * m_motor * r_motor**2
    axial = sphere + 0.5 * m_rod * r_rod**2
    transverse = sphere + m_rod * (3.0 * r_rod**2 + length**2) / 12.0 + m_rod * (length / 2.0) ** 2
    link1 = arm_link_inertias(arm)["link1"]
    assert link1.mass == pytest.approx(m_motor + m_rod, abs=MASS_TOL_KG)
    np.testing.assert_allclose(_about_origin(link1), np.diag([axial, transverse, transverse]),
                               atol=INERTIA_TOL_KG_M2)
    base_params = RobotParams().base
    base = fixed_base_robot().model.inertias[0]
    x, y, z = base_params.size_m
    np.testing.assert_allclose(base.lever, base_params.com_m, atol=COM_TOL_M)
    np.testing.assert_allclose(base.inertia, np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
                               * base_params.mass_kg / 12.0, atol=INERTIA_TOL_KG_M2)


@pytest.mark.parametrize("kind", [pin.GeometryType.COLLISION, pin.GeometryType.VISUAL])
def test_the_urdf_has_a_capsule_per_link_and_the_base_box_as_geometry(kind: pin.GeometryType) -> None:
    robot = space_robot()
    arm, base = ArmParams(), RobotParams().base
    geometry = pin.buildGeomFromUrdfString(robot.model, robot.urdf, kind)
    by_link: dict[str, list[pin.GeometryObject]] = {}
    for obj in geometry.geometryObjects:
        by_link.setdefault(robot.model.frames[obj.parentFrame].name, []).append(obj)
    l1, l2, l3 = arm.link_lengths_m
    expected = {"link1": (0.0, l1), "link2": (0.0, l2), "link3": (-arm.counterbalance_offset_m, l3)}
    assert set(by_link) == {"base"} | {f"{side}/{link}" for side in ("left", "right") for link in expected}
    for side in ("left", "right"):
        for (link, ends), radius in zip(expected.items(), arm.collision_radii_m):
            objects = by_link[f"{side}/{link}"]
            cylinders = [o for o in objects if isinstance(o.geometry, coal.Cylinder)]
            spheres = [o for o in objects if isinstance(o.geometry, coal.Sphere)]
            assert len(cylinders) == 1 and len(spheres) == 2
            cylinder = cylinders[0]
            tips = [cylinder.placement.act(np.array([0.0, 0.0, s * cylinder.geometry.halfLength])) for s in (-1, 1)]
            np.testing.assert_allclose(sorted(tips, key=lambda p: p[0]), [[x, 0.0, 0.0] for x in ends], atol=1e-15)
            np.testing.assert_allclose(sorted(o.placement.translation[0] for o in spheres), ends, atol=0.0)
            assert {cylinder.geometry.radius} | {o.geometry.radius for o in spheres} == {radius}
    (box,) = by_link["base"]
    np.testing.assert_array_equal(box.geometry.halfSide, np.array(base.size_m) / 2)
    np.testing.assert_array_equal(box.placement.translation, base.com_m)


def test_a_urdf_file_keeps_its_folder_for_meshes(tmp_path):
    path = tmp_path / "robot.urdf"
    path.write_text(dual_arm_urdf())
    robot = load_urdf(path, floating=False)
    assert robot.urdf_folder == tmp_path
    assert len(robot.collision_geometry().geometryObjects) == 1 + 2 * 3 * 3
    assert load_urdf(dual_arm_urdf(), floating=False).urdf_folder is None
