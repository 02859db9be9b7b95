"""The 3-D replay (studies.view): the page's content, its errors and the still (the page in a browser:
``tests/test_view_browser.py``; the run folders both read: ``tests/conftest.py``)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import matplotlib.image
import numpy as np
import pinocchio as pin
import pytest
from view_pages import orange_pixels, page_data

from dynamics.collision import CollisionScene
from dynamics.geometry import FAMILIES, Box, Capsule
from dynamics.params import TwoLinkParams
from dynamics.robot import dual_arm_urdf
from planner.cli import main as spacebed
from planner.errors import InputError
from studies.view import snapshot, write_view
from studies.view.__main__ import main as view_command
from studies.view.page import dequantise, limit_lines, quantise
from studies.view.run import RunFolder, read_run
from studies.view.scene import COLOURS, continuous_quaternions, sample_indices

PLACE_TOL_M = 1e-3
"""How near a drawn shape's place in W must be to the collision model's (the poses are quantised to 16 bits), m."""
_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)


def _copy_run(run: Path, into: Path) -> Path:
    copy = into / run.name
    shutil.copytree(run, copy)
    return copy


# --- the page's content ---------------------------------------------------------------------------------


def test_the_page_is_one_file_under_a_no_network_policy(two_link_page: Path) -> None:
    text = two_link_page.read_text()
    assert two_link_page == two_link_page.parent / "view.html"
    assert "default-src 'none'" in text.split("</head>")[0]
    assert "<script src" not in text and "<link" not in text
    assert text.count("<script") == 4 and text.count("</script>") == 4
    licences = json.loads(text.split('<script id="third-party-licences" type="application/json">')[1]
                          .split("</script>")[0])
    assert {"three": "MIT"}.items() <= {entry["name"]: entry["license"] for entry in licences}.items()


def test_the_wires_in_the_page_run_from_the_suspension_points_to_the_gimbals(two_link_run: Path,
                                                                            two_link_page: Path) -> None:
    """The FK of the view reproduces the plan's wire ends, to the quantisation step (the gimbals are the ground
    simulation's, within 1e-5 m of the plan's for this run)."""
    data, plan = page_data(two_link_page), np.load(two_link_run / "plan.npz")
    ends = dequantise(data["wires"]["ends"])
    nw = len(data["wires"]["names"])
    step = data["wires"]["ends"]["scale"]
    assert ends.shape == (len(plan["t"]), 2 * nw, 3)
    np.testing.assert_allclose(ends[:, :nw], plan["suspension_point_xyz"], atol=step / 2 + 1e-9)
    np.testing.assert_allclose(ends[:, nw:], plan["gimbal_xyz"], atol=step / 2 + 1e-5)
    assert step < 1e-4
    np.testing.assert_allclose(data["t"], plan["t"], atol=1e-6)


def test_the_page_holds_the_ground_robot_its_space_twin_and_the_rig(two_link_page: Path) -> None:
    """The 2-link arm: a capsule of its collision radius around each link, the rig its beams."""
    data = page_data(two_link_page)
    assert [layer["name"] for layer in data["layers"]] == ["robot", "ghost", "rig"]
    robot, ghost, rig = data["layers"]
    radii = TwoLinkParams().collision_radii_m
    assert sorted(capsule[7] for capsule in robot["capsules"]) == sorted(radii) and robot["boxes"] == []
    assert len(ghost["capsules"]) == len(radii)
    assert ghost["opacity"] < 1.0 == robot["opacity"]
    assert len(rig["capsules"]) == 2 and rig["boxes"] == [], "the two beams of the 2-link's one suspension arm"
    assert data["ghostOffset"][0] < -1.0, "the space twin is drawn beside the robot"
    assert data["limits"][0]["name"] and data["status"] == "ok"
    assert data["collisions"] == [], "one arm on one suspension arm: no pairs, no collision limits in the report"


def _configuration(run: RunFolder) -> np.ndarray:
    """The ground robot's configuration at the first sample as the view draws it (plan base, ground arm joints)."""
    q = run.plan["q"][0].copy()
    q[run.setup.robot.arm_q_indices] = run.verification["q_ground"][0]
    return q


def _solids(frames: list[pin.SE3], capsules: list[list[Any]], boxes: list[list[Any]]
            ) -> list[tuple[str, object, np.ndarray]]:
    """Solids as the page lists them, in ``frames``, as (body, radius or half extents, capsule ends (2, 3) or box
    corners (8, 3) in W, m), by body, each body's capsules first."""
    solids = [(c[9], c[7], np.array([frames[c[0]].act(np.array(end)) for end in (c[1:4], c[4:7])])) for c in capsules]
    for b in boxes:
        box = frames[b[0]] * pin.XYZQUATToSE3(np.array(b[1:8]))
        solids.append((b[12], tuple(b[8:11]), np.array([box.act(c) for c in _CORNERS * b[8:11]])))
    return sorted(solids, key=lambda solid: (solid[0], len(solid[2])))


def _drawn(layer: dict[str, Any], k: int) -> list[tuple[str, object, np.ndarray]]:
    """The layer's solids at sample ``k`` from the page's data, as :func:`_solids` gives them."""
    frames = [pin.XYZQUATToSE3(np.append(p[:3], p[3:] / np.linalg.norm(p[3:]))) for p in dequantise(layer["poses"])[k]]
    return _solids(frames, layer["capsules"], layer["boxes"])


def _model_solids(run: RunFolder, q: np.ndarray) -> list[tuple[str, object, np.ndarray]]:
    """The collision model's link shapes at ``q``, each in its body's frame, as :func:`_solids` gives them."""
    robot, model = run.setup.robot, run.setup.collision
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    frames = [data.oMf[robot.frame_id(body.name)] for body in model.links]
    capsules = [[i, *s.start_m, *s.end_m, s.radius_m, "", body.name]
                for i, body in enumerate(model.links) for s in body.shapes if isinstance(s, Capsule)]
    boxes = [[i, *s.centre_m, *pin.Quaternion(np.array(s.rotation)).coeffs(), *s.half_m, "", body.name]
             for i, body in enumerate(model.links) for s in body.shapes if isinstance(s, Box)]
    return _solids(frames, capsules, boxes)


def test_the_page_draws_the_collision_model_and_its_distances(dual_arm_run: Path, dual_arm_page: Path) -> None:
    """One solid per collision-model shape (links, base box, beams, wires) with the model's radius or half extents
    (exactly) and in place at the first sample, the twin with the same; per collision family the model's pairs,
    coal's distances of the ground robot as drawn (to the quantisation step) and the report's worst and its time."""
    run, data = read_run(dual_arm_run), page_data(dual_arm_page)
    model, (robot, ghost, rig) = run.setup.collision, data["layers"]
    drawn, expected = _drawn(robot, 0), _model_solids(run, _configuration(run))
    assert [(body, size) for body, size, _ in drawn] == [(body, size) for body, size, _ in expected]
    for (_, _, drawn_points), (_, _, model_points) in zip(drawn, expected, strict=True):
        np.testing.assert_allclose(drawn_points, model_points, atol=PLACE_TOL_M)
    assert len(robot["capsules"]) == 6 and len(robot["boxes"]) == 1
    assert [c[7:] for c in ghost["capsules"]] == [[c[7], COLOURS["ghost"], c[9]] for c in robot["capsules"]]
    assert [(c[9], c[7]) for c in rig["capsules"]] == [(beam.name, beam.radius_m) for beam in model.beams]
    for capsule, beam in zip(rig["capsules"], model.beams, strict=True):
        assert np.linalg.norm(np.subtract(capsule[4:7], capsule[1:4])) == pytest.approx(beam.length_m, rel=1e-12)
    assert data["wires"]["radii"] == [wire.radius_m for wire in model.wires]
    assert data["wires"]["bodies"] == [wire.name for wire in model.wires]
    assert [family["family"] for family in data["collisions"]] == list(FAMILIES)
    exact = CollisionScene(run.setup.robot, run.setup.arms, run.setup.rig, model).distances(
        _configuration(run), run.plan["suspension_q"][:1])
    for family in data["collisions"]:
        name, values, limits = family["family"], dequantise(family["distances"]), run.report["limits"]
        assert family["pairs"] == [[pair.first, pair.second] for pair in model.families[name]]
        assert values.shape == (len(data["t"]), len(family["pairs"]))
        np.testing.assert_allclose(values[0], exact[name][0][0], atol=family["distances"]["scale"] / 2 + 1e-9)
        assert isinstance(limits, dict) and family["worst"]["where"] == limits[name]["where"]
        assert family["worst"]["worst"] == limits[name]["worst"] and f"t = {family['worst']['t']:.3f} s" in \
            limits[name]["where"]


def test_a_user_urdf_s_collision_shapes_are_drawn_as_the_model_bounds_them(dual_arm_run: Path, tmp_path: Path) -> None:
    """A box on left/link1 in the user's URDF: the collision model bounds it by a capsule; the page draws that."""
    text = dual_arm_urdf()
    start = text.index("<collision>", text.index('<link name="left/link1">'))
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(text[:start] + '<collision><geometry><box size="0.5 0.2 0.2"/></geometry></collision>'
                    + text[text.index("<visual>", start):])
    run_dir = _copy_run(dual_arm_run, tmp_path)
    report = json.loads((run_dir / "report.json").read_text())
    (run_dir / "report.json").write_text(json.dumps(report | {"scenario": report["scenario"] | {"robot": str(urdf)}}))
    run, page = read_run(run_dir), write_view(run_dir)
    drawn, expected = _drawn(page_data(page)["layers"][0], 0), _model_solids(run, _configuration(run))
    assert [(body, size) for body, size, _ in drawn] == [(body, size) for body, size, _ in expected]
    assert [size for body, size, _ in drawn if body == "left/link1"] == [pytest.approx(np.hypot(0.1, 0.1))]


def test_subsampling_keeps_first_and_last_sample(two_link_run: Path, tmp_path: Path) -> None:
    page = write_view(two_link_run, tmp_path / "small.html", max_frames=50)
    times = page_data(page)["t"]
    plan_t = np.load(two_link_run / "plan.npz")["t"]
    assert len(times) <= 50 and times[0] == pytest.approx(plan_t[0]) and times[-1] == pytest.approx(plan_t[-1])
    for count, most in ((1, 5), (10, 10), (11, 10), (401, 50), (4001, 2000)):
        kept = sample_indices(count, most)
        assert len(kept) <= most and kept[0] == 0 and kept[-1] == count - 1 and np.all(np.diff(kept) > 0)


def test_quaternions_keep_their_hemisphere_from_sample_to_sample() -> None:
    turn = np.array([[[0.0, 0.0, 0.0, 0.0, 0.0, np.sin(a / 2), np.cos(a / 2)]] for a in np.linspace(0, 6, 50)])
    flipped = turn.copy()
    flipped[1::2, :, 3:] *= -1.0
    np.testing.assert_allclose(continuous_quaternions(flipped), turn)
    with pytest.raises(ValueError, match="max_frames = 1"):
        sample_indices(10, 1)


def test_quantised_arrays_come_back_within_half_a_step() -> None:
    values = np.random.default_rng(3).normal(size=(7, 5, 3)) * 2.0
    encoded = quantise(values)
    assert np.max(np.abs(dequantise(encoded) - values)) <= encoded["scale"] / 2 + 1e-12
    assert np.all(dequantise(quantise(np.zeros(4))) == 0.0)


def test_the_tightest_limit_comes_first() -> None:
    report = {"limits": {
        "roomy": {"worst": 1.0, "bound": 10.0, "margin": 9.0, "unit": "N", "ok": True, "where": "J1 at t = 0.5 s"},
        "tight": {"worst": 9.0, "bound": 10.0, "margin": 1.0, "unit": "N", "ok": True, "where": "J2 at t = 1.25 s"},
        "broken": {"worst": 11.0, "bound": 10.0, "margin": -1.0, "unit": "N", "ok": False, "where": ""},
        "odd": {"worst": "x", "bound": 1.0, "margin": 1.0}}}
    lines = limit_lines(report)
    assert [line.name for line in lines] == ["broken", "tight", "roomy"]
    assert lines[1].t == 1.25 and lines[0].t is None


def test_a_script_end_in_the_report_cannot_break_the_page(two_link_run: Path, tmp_path: Path) -> None:
    run = _copy_run(two_link_run, tmp_path)
    report = json.loads((run / "report.json").read_text())
    report["message"] = "</script><script>window.hacked = 1</script><!--"
    (run / "report.json").write_text(json.dumps(report))
    page = write_view(run)
    text = page.read_text()
    assert text.count("</script>") == 4
    assert page_data(page)["message"] == report["message"]


def test_bad_run_folders_are_named(two_link_run: Path, dual_arm_run: Path, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not a folder"):
        write_view(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=r"report\.json: missing"):
        write_view(tmp_path / "empty")
    infeasible = tmp_path / "infeasible"
    infeasible.mkdir()
    (infeasible / "report.json").write_text(json.dumps({"status": "infeasible"}))
    with pytest.raises(InputError, match=r"no plan\.npz or verification\.npz \(report status 'infeasible'\)"):
        write_view(infeasible)
    with pytest.raises(InputError, match=r"missing/view\.html: the page cannot be written there"):
        write_view(two_link_run, tmp_path / "missing" / "view.html")
    mixed = _copy_run(two_link_run, tmp_path)
    shutil.copy(dual_arm_run / "report.json", mixed / "report.json")
    with pytest.raises(InputError, match=r"plan\.npz: 'q' has shape \(301, 2\); the scenario .* needs \(301, 19\)"):
        write_view(mixed)


def test_the_command_writes_the_page_or_exits_2(two_link_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                               ) -> None:
    out = tmp_path / "replay.html"
    assert view_command([str(two_link_run), "--out", str(out)]) == 0
    assert out.is_file() and capsys.readouterr().out.strip() == str(out)
    assert view_command([str(tmp_path / "nowhere")]) == 2
    assert "nowhere': not a folder" in capsys.readouterr().err


def test_the_snapshot_shows_three_moments(dual_arm_run: Path, tmp_path: Path) -> None:
    run = _copy_run(dual_arm_run, tmp_path)
    path = snapshot(run)
    assert path == run / "figures" / "snapshot.png"
    image = matplotlib.image.imread(path)
    orange = orange_pixels(image)
    columns = np.nonzero(orange.any(axis=0))[0]
    thirds = {int(c * 3 // image.shape[1]) for c in columns}
    assert orange.sum() > 300 and thirds == {0, 1, 2}, "links drawn in each of the three panels"


def test_a_retime_output_folder_is_viewed(two_link_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "retimed"
    code = spacebed(["retime", str(two_link_run), "--out", str(out), "--no-plots"])
    assert code == 0, f"spacebed retime exited {code}"
    data = page_data(write_view(out))
    assert data["t"][-1] == pytest.approx(float(np.load(out / "plan.npz")["t"][-1]))
