"""Naturalness figures (metrics.naturalness) on synthetic motions with known answers, and on one real
procedural run: the figures are finite and say where the worst case is."""

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from hoigen.body.hand import finger_tips
from hoigen.body.skeleton import default_body, standing_root_orient, standing_trans
from hoigen.conventions import FINGER_NAMES, FPS, JOINT_INDEX, JOINT_NAMES
from hoigen.io.motion import motion_from_params
from hoigen.metrics.bounds import NATURALNESS_BOUNDS, QUALITY_BOUNDS, meets_bound
from hoigen.metrics.naturalness import (
    FREEZE_JOINT_SPEED_MPS,
    Turn,
    body_spheres,
    closest_fingertips_gap,
    fingertip_gaps,
    freezes,
    heading_yaw,
    motion_naturalness,
    pelvis_vertical_accel_walking,
    points_world,
    turn_in_place_fraction,
    turns,
)
from hoigen.scene import parse_scene
from hoigen.scene.mesh import MeshSDF

REF_PLANS = Path(__file__).resolve().parents[1] / "reference" / "plans"


@pytest.fixture(scope="module")
def body():
    return default_body()


def _standing(body, T=10, xy=(1.0, 1.0), yaw=0.0):
    """A motion of the default body standing still at `xy` facing `yaw` (T-pose arms)."""
    trans = standing_trans(np.repeat(np.array([xy], float), T, 0), body)
    root = standing_root_orient(np.full(T, yaw))
    return trans, root, np.zeros((T, 63)), np.zeros((T, 90))


def _scene(objects):
    return parse_scene({"name": "t", "room": {"size": [6.0, 6.0]}, "human": {"position": [1.0, 1.0], "yaw": 0},
                        "objects": objects}, check_geometry=False)


def _body_extent_x(body, trans, root, pb, ph):
    """Largest world x of the body's capsule surfaces at frame 0 (from the capsule spheres' FK)."""
    joints, G = body.fk(trans.astype(float), root.astype(float), pb, ph)
    sph = body_spheres(body)
    c = points_world(sph.centres, sph.joint, joints, G)[0]
    return float((c[:, 0] + sph.radius).max())


# --- body into furniture --------------------------------------------------------------------------


def test_body_five_centimetres_inside_a_box_is_five_centimetres_deep(body):
    trans, root, pb, ph = _standing(body)
    x_max = _body_extent_x(body, trans, root, pb, ph)
    depth = 0.05
    # A tall box whose west face is 5 cm inside the body's easternmost capsule (an arm tip).
    size = [1.0, 3.0, 2.5]
    centre_x = x_max - depth + size[0] / 2
    scene = _scene([{"name": "crate", "category": "box", "size": size, "position": [centre_x, 1.0, 0.0],
                     "yaw": 0, "static": True}])
    motion = motion_from_params(body, trans, root, pb, ph)
    nat = motion_naturalness(motion, body, scene)
    assert nat.body_furniture_depth_max_m == pytest.approx(depth, abs=1e-6)
    where = nat.where["body_furniture_depth_max_m"]
    assert where["object"] == "crate" and where["part"] in body.capsules.names and 0 <= where["frame"] < 10
    assert where["part"].startswith("left_") or where["part"].startswith("right_")
    assert np.allclose(nat.per_frame["body_furniture_depth_m"], depth, atol=1e-6)  # every frame alike
    assert not meets_bound("body_furniture_depth_max_m", nat.body_furniture_depth_max_m)


def test_body_far_from_furniture_has_no_depth(body):
    trans, root, pb, ph = _standing(body)
    scene = _scene([{"name": "crate", "category": "box", "size": [0.5, 0.5, 0.5], "position": [4.5, 4.5, 0.0],
                     "yaw": 30, "static": True}])
    nat = motion_naturalness(motion_from_params(body, trans, root, pb, ph), body, scene)
    assert nat.body_furniture_depth_max_m == 0.0
    assert "body_furniture_depth_max_m" not in nat.where
    assert meets_bound("body_furniture_depth_max_m", nat.body_furniture_depth_max_m)


def test_a_body_sunk_into_the_floor_is_as_deep_as_it_sank_below_its_lowest_leg_part(body):
    trans, root, pb, ph = _standing(body)
    standing = motion_naturalness(motion_from_params(body, trans, root, pb, ph), body)
    assert standing.body_floor_depth_max_m == 0.0 and "body_floor_depth_max_m" not in standing.where
    depths = []
    for sink in (0.2, 0.3):  # the feet go under too, but they are quality's (min_foot_height_m)
        low = trans.copy()
        low[:, 2] -= sink
        nat = motion_naturalness(motion_from_params(body, low, root, pb, ph), body)
        depths.append(nat.body_floor_depth_max_m)
        assert nat.where["body_floor_depth_max_m"]["part"] in ("left_shank", "right_shank")
    assert depths[0] > 0.05 and not meets_bound("body_floor_depth_max_m", depths[0])
    assert depths[1] - depths[0] == pytest.approx(0.1, abs=1e-6)  # every centimetre it sinks further (float32 motion)


def test_capsule_spheres_agree_with_trimesh_signed_distance(body):
    """The exact MeshSDF the depths use gives trimesh's signed distance (opposite sign)."""
    mesh = trimesh.creation.box(extents=[0.4, 0.3, 0.2])
    pts = np.random.default_rng(0).uniform(-0.3, 0.3, (300, 3))
    assert np.allclose(MeshSDF(mesh)(pts), -trimesh.proximity.signed_distance(mesh, pts), atol=1e-9)


# --- held objects: not furniture; a carried object into furniture; fingertips ----------------------


def _held_box_motion(body, box_size, gap_m, held=True):
    """The standing body with a big flat box under its right hand whose top lies `gap_m` below the
    lowest right fingertip skin; the right hand holds it over all frames when `held`. Returns
    (motion, scene, the expected closest-3 fingertip gap)."""
    T = 6
    trans, root, pb, ph = _standing(body, T)
    joints, G = body.fk(trans.astype(float), root.astype(float), pb, ph)
    tips = np.asarray(finger_tips(body, joints, G, "right"))[0]  # (5, 3)
    radius = np.array([float(body.capsules.radius[body.capsules.index(f"right_{f}3")]) for f in FINGER_NAMES])
    skin_bottom = tips[:, 2] - radius
    top = skin_bottom.min() - gap_m
    centre = tips[:, :2].mean(axis=0)
    box_pos = np.array([centre[0], centre[1], top - box_size[2]])
    expected = np.sort(skin_bottom - top)[:3].mean()
    scene = _scene([{"name": "tray", "category": "box", "size": list(box_size), "position": box_pos.tolist(),
                     "yaw": 0}])
    contacts = np.zeros((T, 4))
    segments = []
    if held:
        contacts[:, 1] = 1
        segments = [{"kind": "interaction", "frames": [0, T], "object": "tray",
                     "contact_phases": {"left": {"none": [0, T]},
                                        "right": {"pre_contact": [0, 0], "contact": [0, T], "post_contact": [T, T]}}}]
    motion = motion_from_params(body, trans, root, pb, ph, contacts=contacts, object_names=["tray"],
                                object_trans=np.repeat(box_pos[None, None], T, 1), segments=segments)
    return motion, scene, float(expected)


def test_fingertip_gap_is_the_known_offset_of_the_closest_fingertips(body):
    motion, scene, expected = _held_box_motion(body, (0.6, 0.6, 0.3), 0.02)
    nat = motion_naturalness(motion, body, scene)
    assert expected >= 0.02
    assert nat.fingertip_gap_holding_m == pytest.approx(expected, abs=1e-6)
    assert nat.fingertip_gap_mean_m >= nat.fingertip_gap_holding_m
    assert not meets_bound("fingertip_gap_holding_m", nat.fingertip_gap_holding_m)


def test_fingertip_gaps_pure_function():
    box = trimesh.creation.box(extents=[1.0, 1.0, 1.0])  # faces at +-0.5
    sdf = MeshSDF(box)
    offsets = np.array([0.0, 0.01, 0.02, 0.04, 0.08])  # skin gaps above the top face
    r = np.full(5, 0.008)
    tips = np.stack([np.zeros(5), np.zeros(5), 0.5 + offsets + r], -1)[None]  # (1, 5, 3)
    gaps = fingertip_gaps(tips, r, sdf, np.zeros((1, 3)), np.eye(3)[None])
    assert np.allclose(gaps, offsets[None], atol=1e-12)
    assert closest_fingertips_gap(gaps)[0] == pytest.approx(0.01)
    inside = fingertip_gaps(tips - [0, 0, 0.2], r, sdf, np.zeros((1, 3)), np.eye(3)[None])
    assert inside.min() == 0.0  # touching or inside counts as no gap


def test_a_held_object_is_not_furniture_but_a_free_one_is(body):
    # The box top 5 mm above the lowest fingertip skin: the hand is inside it.
    held, scene, _ = _held_box_motion(body, (0.6, 0.6, 0.3), -0.005)
    free, _, _ = _held_box_motion(body, (0.6, 0.6, 0.3), -0.005, held=False)
    assert motion_naturalness(held, body, scene).body_furniture_depth_max_m == 0.0
    nat = motion_naturalness(free, body, scene)
    assert nat.body_furniture_depth_max_m == pytest.approx(0.005, abs=1e-6)
    assert nat.where["body_furniture_depth_max_m"]["part"].startswith("right_")
    assert math.isnan(nat.fingertip_gap_holding_m)  # nothing held: not measured


def test_carried_object_three_centimetres_into_a_table_top(body):
    T = 5
    trans, root, pb, ph = _standing(body, T, xy=(0.5, 0.5))
    table_top = 0.7
    box_pos = np.array([3.0, 3.0, table_top - 0.03])  # a held box sunk 3 cm into the block below
    scene = _scene([
        {"name": "block", "category": "box", "size": [1.0, 1.0, table_top], "position": [3.0, 3.0, 0.0],
         "yaw": 0, "static": True},
        {"name": "parcel", "category": "box", "size": [0.3, 0.3, 0.2], "position": box_pos.tolist(), "yaw": 0},
    ])
    contacts = np.zeros((T, 4))
    contacts[:, :2] = 1
    phase = {"pre_contact": [0, 0], "contact": [0, T], "post_contact": [T, T]}
    seg = [{"kind": "interaction", "frames": [0, T], "object": "parcel",
            "contact_phases": {"left": phase, "right": phase}}]
    motion = motion_from_params(body, trans, root, pb, ph, contacts=contacts, object_names=["parcel"],
                                object_trans=np.repeat(box_pos[None, None], T, 1), segments=seg)
    nat = motion_naturalness(motion, body, scene)
    assert nat.carried_object_furniture_depth_max_m == pytest.approx(0.03, abs=1e-6)
    assert nat.where["carried_object_furniture_depth_max_m"]["part"] == "parcel"
    assert nat.where["carried_object_furniture_depth_max_m"]["object"] == "block"


# --- turning --------------------------------------------------------------------------------------


def _heading_profile(*pieces):
    """Unwrapped heading (T,) radians from (degrees to turn, seconds) pieces, turning at a constant
    rate within each piece (0 degrees: hold)."""
    out = [0.0]
    for deg, seconds in pieces:
        n = round(seconds * FPS)
        out.extend(out[-1] + np.radians(deg) * np.arange(1, n + 1) / n)
    return np.asarray(out)


def test_a_270_degree_turn_where_90_the_other_way_would_do_is_180_too_many():
    h = _heading_profile((0, 1.0), (-270, 3.0), (0, 1.0))
    found = turns(h, FPS)
    assert len(found) == 1
    assert found[0].rotation_deg == pytest.approx(-270.0, abs=1e-6)
    assert found[0].excess_deg == pytest.approx(180.0, abs=1e-6)


def test_a_90_degree_turn_has_no_excess_and_a_loop_has_360():
    assert max(t.excess_deg for t in turns(_heading_profile((0, 1), (90, 1.5), (0, 1)), FPS)) == 0.0
    loop = turns(_heading_profile((0, 1), (360, 6.0), (0, 1)), FPS)
    assert max(t.excess_deg for t in loop) == pytest.approx(360.0, abs=1e-6)
    assert Turn(0, 1, 200.0).excess_deg == pytest.approx(40.0)


def test_two_turns_with_a_walk_between_are_two_turns_and_sway_is_not_a_turn():
    h = _heading_profile((0, 0.5), (180, 2.0), (0, 2.0), (180, 2.0), (0, 0.5))
    found = [t for t in turns(h, FPS) if abs(t.rotation_deg) > 20]
    assert [round(t.rotation_deg) for t in found] == [180, 180]
    assert max(t.excess_deg for t in found) == 0.0
    t = np.arange(300) / FPS
    sway = np.radians(90.0) * np.clip(t - 4, 0, 1.5) / 1.5 + np.radians(6.0) * np.sin(2 * np.pi * 1.0 * t)
    assert max((tr.excess_deg for tr in turns(sway, FPS)), default=0.0) == 0.0
    assert max(abs(tr.rotation_deg) for tr in turns(sway, FPS)) < 120.0


def test_heading_comes_from_the_root_and_turning_on_the_spot_is_a_share_of_frames(body):
    yaw = np.concatenate([np.zeros(30), np.linspace(0, np.pi / 2, 31)[1:], np.full(60, np.pi / 2)])  # (120,)
    h = heading_yaw(standing_root_orient(yaw))
    assert np.allclose(h, yaw, atol=1e-9)
    still = np.zeros((120, 3))
    frac = turn_in_place_fraction(h, still, FPS)  # 90 deg/s for 1 s of 4 s
    assert frac == pytest.approx(30 / 120, abs=2 / 120)
    walking = np.stack([np.arange(120) / FPS * 1.0, np.zeros(120), np.zeros(120)], -1)
    assert turn_in_place_fraction(h, walking, FPS) == 0.0  # turning while walking is not on the spot


# --- pelvis, freezes ------------------------------------------------------------------------------


def test_pelvis_vertical_acceleration_of_a_sinusoid():
    amp, freq = 0.02, 1.7  # 2 cm at 1.7 Hz: peak acceleration amp * (2 pi f)^2 = 2.28 m/s^2
    t = np.arange(int(20 * FPS)) / FPS
    pelvis = np.stack([1.2 * t, np.zeros_like(t), 0.9 + amp * np.sin(2 * np.pi * freq * t)], -1)
    acc = pelvis_vertical_accel_walking(pelvis, FPS)
    # 95th percentile of |sin| over uniform phase is sin(0.95 pi / 2).
    expected = amp * (2 * np.pi * freq) ** 2 * np.sin(0.95 * np.pi / 2)
    assert np.percentile(acc, 95) == pytest.approx(expected, rel=0.02)
    # Standing frames do not count, however the pelvis bobs there.
    pelvis[:, 0] = 0.0
    assert len(pelvis_vertical_accel_walking(pelvis, FPS)) == 0


def test_a_one_second_freeze_is_one_freeze_of_one_second():
    rng = np.random.default_rng(0)
    T = 120
    joints = np.cumsum(rng.normal(0, 0.01, (T, len(JOINT_NAMES), 3)), axis=0)  # always moving
    joints[40:71] = joints[40]  # frames 40..70 still: 30 steps = 1.0 s
    joints[90:102] = joints[90] + 0.2 * FREEZE_JOINT_SPEED_MPS / FPS  # 11 steps = 0.37 s: too short
    found = freezes(joints, FPS)
    assert found == [(40, 70)]
    assert (found[0][1] - found[0][0]) / FPS == pytest.approx(1.0)


# --- bounds and a real run ------------------------------------------------------------------------


def test_meets_bound_reads_both_tables():
    assert set(NATURALNESS_BOUNDS).isdisjoint(QUALITY_BOUNDS)
    assert meets_bound("turn_in_place_frame_fraction", 0.09) and not meets_bound("turn_in_place_frame_fraction", 0.10)
    assert meets_bound("foot_slide_m_per_contact_frame", 0.001)
    assert not meets_bound("pelvis_vertical_accel_p95_walking_mps2", float("nan"))


def test_figures_of_a_procedural_run_are_finite_and_point_at_real_things(tmp_path):
    from hoigen.io.motion import load_motion
    from hoigen.io.rundir import body_for_motion
    from hoigen.scene import load_scene
    from hoigen.synthesis import synthesize

    motion = load_motion(synthesize(REF_PLANS / "office", out=tmp_path / "motion.npz", seed=0))
    scene = load_scene(REF_PLANS / "office" / "scene.json")
    body = body_for_motion(motion)
    nat = motion_naturalness(motion, body, scene)
    figures = nat.figures()
    assert set(NATURALNESS_BOUNDS) <= set(figures)
    assert all(math.isfinite(v) for v in figures.values()), figures
    names = {o.name for o in scene.objects}
    for key in ("body_furniture_depth_max_m", "carried_object_furniture_depth_max_m"):
        if figures[key] > 0:
            w = nat.where[key]
            assert w["object"] in names and 0 <= w["frame"] < motion.num_frames
    w = nat.where.get("body_furniture_depth_max_m")
    if w:
        assert w["part"] in body.capsules.names
    w = nat.where.get("carried_object_furniture_depth_max_m")
    if w:
        assert w["part"] in motion.object_names
    assert 0.0 <= nat.turn_in_place_frame_fraction <= 1.0
    assert 0.0 < nat.carry_object_height_mean_frac <= nat.carry_object_height_max_frac < 1.0


# --- the command ------------------------------------------------------------------------------------


def _crate_run(folder, body, depth_m):
    """A run folder: the standing body with a crate whose face is `depth_m` into it (negative:
    that far away)."""
    import json

    from hoigen.io.motion import save_motion

    folder.mkdir()
    trans, root, pb, ph = _standing(body)
    size = [1.0, 1.5, 2.5]
    x = _body_extent_x(body, trans, root, pb, ph) - depth_m + size[0] / 2
    scene = {"name": "t", "room": {"size": [6.0, 6.0]}, "human": {"position": [1.0, 1.0], "yaw": 0},
             "objects": [{"name": "crate", "category": "box", "size": size, "position": [x, 1.0, 0.0],
                          "yaw": 0, "static": True}]}
    (folder / "scene.json").write_text(json.dumps(scene))
    save_motion(folder / "motion.npz", motion_from_params(body, trans, root, pb, ph))
    return folder


def test_eval_motion_json_reports_the_naturalness_figures_and_the_exit_code(body, tmp_path):
    import json

    from typer.testing import CliRunner

    from hoigen.cli import app

    inside = _crate_run(tmp_path / "inside", body, 0.05)
    res = CliRunner().invoke(app, ["eval", "motion", str(inside), "--json", "--bounds", "naturalness"])
    assert res.exit_code == 1, res.output
    report = json.loads(res.output)
    depth = report["naturalness"]["body_furniture_depth_max_m"]
    assert depth["value"] == pytest.approx(0.05, abs=1e-6) and depth["bound"] == "<= 0.02" and not depth["ok"]
    assert depth["where"]["object"] == "crate" and depth["where"]["part"] in body.capsules.names
    assert report["naturalness"]["fingertip_gap_holding_m"]["value"] is None  # nothing held
    assert set(report["quality"]) >= {"foot_slide_m_per_contact_frame", "contact_gap_max_m"}
    clear = _crate_run(tmp_path / "clear", body, -0.5)
    res = CliRunner().invoke(app, ["eval", "motion", str(clear), "--bounds", "naturalness"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    assert "naturalness" in res.output and "body_furniture_depth_max_m" in res.output


def test_eval_motion_unknown_bound_set_is_one_clear_error(body, tmp_path):
    import os
    import subprocess
    import sys

    run = _crate_run(tmp_path / "run", body, 0.0)
    src = str(Path(__file__).resolve().parents[2] / "src")
    res = subprocess.run([sys.executable, "-m", "hoigen.cli", "eval", "motion", str(run), "--bounds", "style"],
                         capture_output=True, text=True, check=False, env={**os.environ, "PYTHONPATH": src})
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and "--bounds 'style'" in res.stderr and "naturalness" in res.stderr


def _walking_right_wrist(body, T=10):
    """The standing body walking at 1 m/s along +x (a carry where it holds something): its
    parameters (trans, root, pose_body, pose_hand) and the right wrist's world position (T, 3)."""
    trans, root, pb, ph = _standing(body, T, xy=(1.0, 1.0))
    trans[:, 0] += np.arange(T) / 30.0  # 1 m/s along +x
    joints, _ = body.fk(trans.astype(float), root.astype(float), pb, ph)
    return (trans, root, pb, ph), np.asarray(joints)[:, JOINT_INDEX["right_wrist"]]


def _right_hand_carry(body, params, size, mass_kg, box_pos, box_rot=None):
    """motion_naturalness of `params` (trans, root, pose_body, pose_hand) holding a box of `size`
    and `mass_kg` in the right hand over every frame, the box at `box_pos` (T, 3) (its origin, the
    bottom centre) turned by `box_rot` (T, 3, 3) (default: not turned)."""
    trans, root, pb, ph = params
    T = len(trans)
    scene = _scene([{"name": "weight", "category": "box", "size": list(map(float, size)),
                     "position": box_pos[0].tolist(), "yaw": 0, "mass_kg": float(mass_kg)}])
    contacts = np.zeros((T, 4))
    contacts[:, 1] = 1
    seg = [{"kind": "interaction", "frames": [0, T], "object": "weight",
            "contact_phases": {"left": {"none": [0, T]},
                               "right": {"pre_contact": [0, 0], "contact": [0, T], "post_contact": [T, T]}}}]
    motion = motion_from_params(body, trans, root, pb, ph, contacts=contacts, object_names=["weight"],
                                object_trans=box_pos[None], object_rot=None if box_rot is None else box_rot[None],
                                segments=seg)
    return motion_naturalness(motion, body, scene)


def test_carry_hand_torque_is_the_weights_moment_about_the_grip(body):
    """Walking at 1 m/s with a 2 kg box held in the right hand, its centre 0.5 m level from the
    wrist and 0.2 m below it: the weight's moment about the grip is 2 x 9.81 x 0.5 N m (the
    height difference gives no moment) and the hand carries all its weight, 2 x 9.81 N (nothing
    of it rests on the floor); standing still, it is not a carry and is not measured."""
    T = 10
    params, wrist = _walking_right_wrist(body, T)
    size = np.array([0.2, 0.2, 0.2])
    centre = wrist + np.array([0.0, 0.5, -0.2])  # level offset 0.5 m
    box_pos = centre - np.array([0.0, 0.0, size[2] / 2])  # the box's origin at its bottom centre

    nat = _right_hand_carry(body, params, size, 2.0, box_pos)
    assert nat.carry_hand_torque_max_nm == pytest.approx(2.0 * 9.81 * 0.5, rel=1e-3)
    assert nat.carry_hand_torque_mean_nm == pytest.approx(2.0 * 9.81 * 0.5, rel=1e-3)
    assert nat.carry_hand_force_max_n == pytest.approx(2.0 * 9.81, rel=1e-3)
    assert nat.carry_hand_force_mean_n == pytest.approx(2.0 * 9.81, rel=1e-3)
    still = tuple(np.repeat(x[:1], T, 0) for x in params)
    nat = _right_hand_carry(body, still, size, 2.0, np.repeat(box_pos[:1], T, 0))
    assert math.isnan(nat.carry_hand_torque_max_nm) and math.isnan(nat.carry_hand_force_max_n)


def test_carry_hand_load_of_a_box_tipped_onto_its_far_edge_is_shared_with_the_floor(body):
    """A 10 kg box 1.0 x 0.4 x 0.1 m tipped 10 deg about y, its far bottom edge (+x) on the floor,
    held in the right hand with the wrist right above the middle of its raised near top edge,
    walking at 1 m/s: the floor line under the far edge takes the rest of the weight and leaves the
    hand no moment; the hand's force is W x (level pivot -> centre of mass) / (level pivot -> grip)
    (here W / 2: the centre of mass is the middle of the diagonal from the near top edge to the far
    bottom edge). Lifted 5 cm off the floor, the hand carries it all: W, and W x the level distance
    from the grip to the centre of mass."""
    from hoigen.conventions import FLOOR_Z

    T = 10
    params, wrist = _walking_right_wrist(body, T)
    length, width, height, mass = 1.0, 0.4, 0.1, 10.0
    theta = np.radians(10.0)
    c, s = np.cos(theta), np.sin(theta)
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # +x end down, -x end up
    # Object frame: origin at the bottom centre; the far bottom edge at x = +length / 2, z = 0,
    # the near top edge's middle at (-length / 2, 0, height), the centre of mass at (0, 0, height / 2).
    near_top = R @ np.array([-length / 2, 0.0, height])
    far_bottom = R @ np.array([length / 2, 0.0, 0.0])
    com = R @ np.array([0.0, 0.0, height / 2])
    box_pos = np.empty((T, 3))
    box_pos[:, :2] = wrist[:, :2] - near_top[:2]  # the near top edge's middle right under the wrist
    box_pos[:, 2] = FLOOR_Z - far_bottom[2]  # the far bottom edge on the floor
    box_rot = np.repeat(R[None], T, 0)

    weight = mass * 9.81
    grip_to_pivot = float(np.linalg.norm((far_bottom - near_top)[:2]))  # the same every frame
    pivot_to_com = float(np.linalg.norm((far_bottom - com)[:2]))
    grip_to_com = float(np.linalg.norm((com - near_top)[:2]))
    assert pivot_to_com / grip_to_pivot == pytest.approx(0.5)

    nat = _right_hand_carry(body, params, (length, width, height), mass, box_pos, box_rot)
    expected = weight * pivot_to_com / grip_to_pivot
    assert nat.carry_hand_force_max_n == pytest.approx(expected, rel=0.01)
    assert nat.carry_hand_force_mean_n == pytest.approx(expected, rel=0.01)
    assert nat.carry_hand_torque_max_nm < 0.5 and nat.carry_hand_torque_mean_nm < 0.5

    lifted = box_pos + np.array([0.0, 0.0, 0.05])
    nat = _right_hand_carry(body, params, (length, width, height), mass, lifted, box_rot)
    assert nat.carry_hand_force_max_n == pytest.approx(weight, rel=1e-3)
    assert nat.carry_hand_force_mean_n == pytest.approx(weight, rel=1e-3)
    assert nat.carry_hand_torque_max_nm == pytest.approx(weight * grip_to_com, rel=1e-3)
    assert nat.carry_hand_torque_mean_nm == pytest.approx(weight * grip_to_com, rel=1e-3)


def test_a_body_through_the_wall_is_as_deep_as_it_reaches_beyond_it(body):
    """The 6 m room's east wall is x = 6: a standing body (arms out) whose furthest capsule
    surface reaches 5 cm beyond it is 5 cm deep; standing in the middle, 0."""
    from hoigen.metrics.naturalness import wall_depths

    scene = _scene([])
    trans, root, pb, ph = _standing(body, xy=(3.0, 3.0))
    middle = motion_naturalness(motion_from_params(body, trans, root, pb, ph), body, scene)
    assert middle.body_wall_depth_max_m == 0.0 and "body_wall_depth_max_m" not in middle.where
    reach = _body_extent_x(body, trans, root, pb, ph) - 3.0
    x = 6.0 - reach + 0.05
    trans, root, pb, ph = _standing(body, xy=(x, 3.0))
    nat = motion_naturalness(motion_from_params(body, trans, root, pb, ph), body, scene)
    assert nat.body_wall_depth_max_m == pytest.approx(0.05, abs=2e-4)  # (float32 motion)
    assert not meets_bound("body_wall_depth_max_m", nat.body_wall_depth_max_m)
    # a sphere whose centre is outside counts its radius plus how far out it is
    room = scene.room.outline()
    d = wall_depths(room, np.array([[[6.1, 3.0, 1.0], [5.9, 3.0, 1.0]]]), np.array([0.05, 0.05]))
    assert d[0, 0] == pytest.approx(0.15) and d[0, 1] == 0.0


def test_a_moved_object_through_the_wall_is_as_deep_as_it_reaches_beyond_it(body):
    """A 0.4 m box slid east in the 6 m room until its east face is 7 cm beyond the wall (x = 6):
    its deepest surface point is 7 cm out; the same box standing still where it ends (never
    moved by the motion) is not counted, nor one slid only up to 1 cm short of the wall."""
    T = 10
    params = _standing(body, T=T, xy=(3.0, 3.0))
    x = np.linspace(5.0, 6.07 - 0.2, T)

    def nat_of(xs):
        box_pos = np.stack([xs, np.full(T, 3.0), np.zeros(T)], axis=1)
        return _right_hand_carry(body, params, (0.4, 0.4, 0.4), 1.0, box_pos)

    nat = nat_of(x)
    assert nat.object_wall_depth_max_m == pytest.approx(0.07, abs=2e-4)
    assert nat.where["object_wall_depth_max_m"] == {"part": "weight", "frame": T - 1}
    assert not meets_bound("object_wall_depth_max_m", nat.object_wall_depth_max_m)
    assert nat_of(np.full(T, 6.07 - 0.2)).object_wall_depth_max_m == 0.0
    short = nat_of(np.linspace(5.0, 5.99 - 0.2, T))
    assert short.object_wall_depth_max_m == 0.0 and meets_bound("object_wall_depth_max_m", 0.0)


def test_the_walls_as_obstacles_are_what_lies_beyond_the_room():
    """clearance.wall_obstacles: a point 10 cm beyond a wall is 10 cm deep, one inside the room
    is clear (the same for a room given clockwise)."""
    from shapely.geometry import Polygon

    from hoigen.procedural.clearance import Furniture, wall_obstacles

    pts = np.array([[3.5, -0.1, 1.0], [7.05, 2.5, 1.0], [3.5, 0.2, 1.0], [3.5, 2.5, 1.0]])
    for ring in ([(0, 0), (7, 0), (7, 5), (0, 5)], [(0, 0), (0, 5), (7, 5), (7, 0)]):
        d = Furniture(wall_obstacles(Polygon(ring))).depth(pts, 0.0)
        assert d[0] == pytest.approx(0.1) and d[1] == pytest.approx(0.05)
        assert d[2] < 0.0 and d[3] < 0.0
        # however far out: a tipped table's end swung 1.2 m through the wall is 1.2 m deep
        far = Furniture(wall_obstacles(Polygon(ring))).depth(np.array([[3.5, -1.2, 0.5]]), 0.0)
        assert far[0] == pytest.approx(1.2)
    # An L-shaped room (its corner at (4, 3) points in): beside that corner inside the room is
    # clear, a point outside it is as deep as its distance to the nearest wall; above the walls nothing is.
    walls = Furniture(wall_obstacles(Polygon([(0, 0), (7, 0), (7, 3), (4, 3), (4, 5), (0, 5)])))
    d = walls.depth(np.array([[3.9, 3.5, 1.0], [4.3, 3.4, 1.0], [5.5, 4.0, 1.0], [5.5, 4.0, 3.2]]), 0.0)
    assert d[0] == pytest.approx(-0.1) and d[1] == pytest.approx(0.3) and d[2] == pytest.approx(1.0)
    assert d[3] < 0.0
