"""Plan-driven synthesis: plan.json + scene -> motion.npz that follows the steps and meets the
quality bounds; objects not being moved stay exactly where the last step left them."""

import hashlib
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from hoigen.body.hand import hand_points, hand_points_world
from hoigen.data.stats import fast_signed_distance
from hoigen.errors import OutputExistsError
from hoigen.io.motion import load_motion
from hoigen.io.rundir import body_for_motion
from hoigen.metrics.contact import hand_object_distances, motion_quality
from hoigen.scene import load_scene, object_geometry
from hoigen.synthesis import synthesize

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

SCENE = {
    "name": "tiny",
    "room": {"size": [5.0, 4.0]},
    "human": {"position": [0.7, 0.7], "yaw": 0},
    "objects": [
        {"name": "table", "category": "small_table", "position": [3.6, 2.6, 0.0], "yaw": 0},
        {"name": "box", "category": "small_box", "position": [1.5, 2.9, 0.0], "yaw": 10},
        {"name": "lamp", "category": "floor_lamp", "position": [4.3, 0.8, 0.0], "yaw": 0},
    ],
}
PLAN = {
    "instruction": "put the box on the table and the lamp by the door", "scene": "tiny", "relations": [],
    "scene_map": [{"object": "box", "position": [3.6, 2.6, 0.5], "yaw": 90.0},
                  {"object": "lamp", "position": [2.4, 0.9, 0.0], "yaw": 45.0}],
    "steps": [
        {"object": "box", "action": "lift the box, move the box, put down the box",
         "start": {"position": [1.5, 2.9, 0.0], "yaw": 10.0}, "goal": {"position": [3.6, 2.6, 0.5], "yaw": 90.0},
         "approach_path": [[0.7, 0.7], [1.1, 1.4], [1.4, 2.1]],
         "carry_path": [[1.5, 2.9], [2.3, 2.8], [3.0, 2.7], [3.6, 2.6]]},
        {"object": "lamp", "action": "lift the lamp, move the lamp, put down the lamp",
         "start": {"position": [4.3, 0.8, 0.0], "yaw": 0.0}, "goal": {"position": [2.4, 0.9, 0.0], "yaw": 45.0},
         "approach_path": [[3.0, 1.9], [3.6, 1.2], [3.9, 0.9]],
         "carry_path": [[4.3, 0.8], [3.4, 0.85], [2.4, 0.9]]},
    ],
    "llm": {"backend": "offline", "model": None, "attempts": 1},
}


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    (d / "scene.json").write_text(json.dumps(SCENE))
    (d / "plan.json").write_text(json.dumps(PLAN))
    return d


@pytest.fixture(scope="module")
def motion(plan_dir):
    return load_motion(synthesize(plan_dir, seed=3))


def _goals(plan):
    return {s["object"]: (np.array(s["goal"]["position"]), math.radians(s["goal"]["yaw"])) for s in plan["steps"]}


def assert_meets_bounds(motion, scene, plan):
    """Every quality bound of the issue, with the metrics module's figures."""
    body = body_for_motion(motion)
    geoms = {n: object_geometry(scene, n) for n in motion.object_names}
    q = motion_quality(motion, body, geoms, goals=_goals(plan), signed_distance_fn=fast_signed_distance)
    assert q.problems() == []  # feet, speeds and pops, objects moving only while held
    assert q.foot_slide_m_per_contact_frame < 0.005
    assert q.min_foot_height_m > -0.005
    assert not q.joint_speed_violations and not q.angular_speed_violations
    assert all(not frames for frames in q.unheld_object_motion.values())
    assert q.contact_gap_max_m <= 0.01
    assert q.resting_error_max_m <= 0.005
    for name, (pos_err, yaw_err) in q.goal_errors.items():
        assert pos_err <= 0.05 and yaw_err <= 10.0, name
    # penetration during contact (the palm-side points touch, but do not sink in)
    joints, G = body.fk(motion.trans.astype(float), motion.root_orient.astype(float), motion.pose_body.astype(float),
                        motion.pose_hand.astype(float))
    for k, side in enumerate(("left", "right")):
        held = np.flatnonzero(motion.contacts[:, k] > 0.5)
        if not len(held):
            continue
        hp = hand_points(body, side)
        pts = hand_points_world(hp, joints[held], G[held])
        for seg in motion.segments:
            if seg["kind"] != "interaction":
                continue
            i = motion.object_names.index(seg["object"])
            lo, hi = seg["frames"]
            sel = (held >= lo) & (held < hi)
            if sel.any():
                pen, _ = hand_object_distances(pts[sel], hp.palm.numpy(), geoms[seg["object"]].mesh,
                                               motion.object_trans[i, held[sel]].astype(float),
                                               motion.object_rot[i, held[sel]].astype(float), fast_signed_distance)
                assert pen.max() <= 0.005


def test_synthesis_follows_the_plan_and_meets_the_bounds(plan_dir, motion):
    scene = load_scene(plan_dir / "scene.json")
    assert motion.object_names == ["table", "box", "lamp"]
    kinds = [s["kind"] for s in motion.segments]
    assert kinds == ["navigation", "interaction", "navigation", "interaction"]
    assert [s["object"] for s in motion.segments] == ["box", "box", "lamp", "lamp"]
    # the segments tile the motion
    assert motion.segments[0]["frames"][0] == 0 and motion.segments[-1]["frames"][1] == motion.num_frames
    for a, b in zip(motion.segments, motion.segments[1:]):
        assert a["frames"][1] == b["frames"][0]
    box_seg = motion.segments[1]
    assert box_seg["action"] == PLAN["steps"][0]["action"]
    phases = box_seg["contact_phases"]
    assert phases["left"]["contact"][0] > box_seg["frames"][0]
    c0, c1 = phases["right"]["contact"]
    assert (motion.contacts[c0:c1, 1] == 1).all() and motion.contacts[c1:box_seg["frames"][1], 1].max() == 0
    assert_meets_bounds(motion, scene, PLAN)


def test_objects_not_moved_stay_exactly_where_they_are(motion):
    t = motion.object_trans
    table, box, lamp = 0, 1, 2
    np.testing.assert_array_equal(t[table], np.broadcast_to(np.float32([3.6, 2.6, 0.0]), t[table].shape))
    lamp_start = motion.segments[3]["frames"][0]
    np.testing.assert_array_equal(t[lamp, :lamp_start], np.broadcast_to(np.float32([4.3, 0.8, 0.0]), (lamp_start, 3)))
    box_done = motion.segments[1]["frames"][1]
    np.testing.assert_array_equal(t[box, box_done:], np.broadcast_to(t[box, -1], t[box, box_done:].shape))
    np.testing.assert_allclose(t[box, -1], [3.6, 2.6, 0.5], atol=1e-5)  # on the table top
    np.testing.assert_allclose(t[lamp, -1], [2.4, 0.9, 0.0], atol=1e-5)


def test_meta_records_generator_seed_planner_and_input_hashes(plan_dir, motion):
    meta = motion.meta
    assert meta["version"] == 1 and meta["generator"] == "procedural" and meta["seed"] == 3
    assert meta["planner"]["backend"] == "offline"
    assert meta["input_hashes"]["plan.json"] == hashlib.sha256((plan_dir / "plan.json").read_bytes()).hexdigest()
    assert meta["timings"]["total_s"] > 0 and len(meta["timings"]["steps_s"]) == 2
    assert meta["body"]["name"] == "default"


def test_same_seed_same_motion_and_no_silent_overwrite(plan_dir, motion, tmp_path):
    again = load_motion(synthesize(plan_dir, seed=3, out=tmp_path / "again.npz"))
    for key in ("trans", "root_orient", "pose_body", "pose_hand", "joints", "contacts", "object_trans", "object_rot"):
        np.testing.assert_array_equal(getattr(again, key), getattr(motion, key), err_msg=key)
    with pytest.raises(OutputExistsError):
        synthesize(plan_dir, seed=3)
    with pytest.raises(Exception, match="not available"):
        synthesize(plan_dir, generator="nope", out=tmp_path / "x.npz")


def test_cli_synthesize(plan_dir, tmp_path):
    from typer.testing import CliRunner

    from hoigen.cli import app

    d = tmp_path / "run"
    shutil.copytree(plan_dir, d)
    (d / "motion.npz").unlink(missing_ok=True)
    result = CliRunner().invoke(app, ["synthesize", str(d), "--generator", "procedural", "--seed", "1"])
    assert result.exit_code == 0, result.output
    assert "wrote" in result.output and (d / "motion.npz").is_file()


def test_office_example_planned_then_synthesized(tmp_path):
    from hoigen.planner.pipeline import plan_scene

    shutil.copy(EXAMPLES / "office.json", tmp_path / "scene.json")
    plan_path = plan_scene(tmp_path / "scene.json", "set up a workspace", out_dir=tmp_path)
    plan = json.loads(plan_path.read_text())
    assert len(plan["steps"]) >= 2
    motion = load_motion(synthesize(tmp_path))
    assert sum(s["kind"] == "interaction" for s in motion.segments) == len(plan["steps"])
    assert_meets_bounds(motion, load_scene(tmp_path / "scene.json"), plan)
