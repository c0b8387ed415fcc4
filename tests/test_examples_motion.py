"""Every example scene, planned (offline) from a multi-object instruction and synthesized, gives
motion that meets the issue's quality bounds (metrics.motion_quality finds no problem)."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from hoigen.body.hand import hand_points, hand_points_world
from hoigen.data.stats import fast_signed_distance
from hoigen.io.motion import load_motion
from hoigen.io.rundir import body_for_motion
from hoigen.metrics.contact import hand_object_distances, motion_quality
from hoigen.scene import load_scene, object_geometry
from hoigen.synthesis import synthesize

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

INSTRUCTIONS = {
    "office.json": "put the monitor on the desk and the chair in front of the desk",
    "living_room.json": "I want to do yoga in front of the TV and put the storage bin next to the side table",
    "dining_room.json": "put the plate box on the sideboard and the trash can next to the sideboard",
}


def test_instructions_are_listed_in_examples():
    listed = {(e["scene"], e["instruction"]) for e in map(json.loads, (EXAMPLES / "instructions.jsonl").read_text().splitlines())
              if e}
    assert set(INSTRUCTIONS.items()) <= listed


@pytest.mark.parametrize("scene_file", sorted(INSTRUCTIONS))
def test_example_scene_multi_object_motion_meets_the_bounds(scene_file, tmp_path):
    from hoigen.planner.pipeline import plan_scene

    shutil.copy(EXAMPLES / scene_file, tmp_path / "scene.json")
    plan = json.loads(plan_scene(tmp_path / "scene.json", INSTRUCTIONS[scene_file], out_dir=tmp_path).read_text())
    assert len({s["object"] for s in plan["steps"]}) >= 2
    motion = load_motion(synthesize(tmp_path))
    scene = load_scene(tmp_path / "scene.json")
    geoms = {n: object_geometry(scene, n) for n in motion.object_names}
    goals = {s["object"]: (np.array(s["goal"]["position"]), math.radians(s["goal"]["yaw"])) for s in plan["steps"]}
    q = motion_quality(motion, body_for_motion(motion), geoms, goals=goals, signed_distance_fn=fast_signed_distance)
    assert q.problems() == []
    assert q.contact_gap_max_m <= 0.01 and q.resting_error_max_m <= 0.005
    assert all(p <= 0.05 and y <= 10.0 for p, y in q.goal_errors.values()), q.goal_errors
    # palm-side points touch the held object without sinking in
    body = body_for_motion(motion)
    joints, G = body.fk(motion.trans.astype(float), motion.root_orient.astype(float),
                        motion.pose_body.astype(float), motion.pose_hand.astype(float))
    for k, side in enumerate(("left", "right")):
        hp = hand_points(body, side)
        for seg in motion.segments:
            held = np.flatnonzero(motion.contacts[seg["frames"][0]:seg["frames"][1], k] > 0.5) + seg["frames"][0]
            if seg["kind"] != "interaction" or not len(held):
                continue
            i = motion.object_names.index(seg["object"])
            pen, _ = hand_object_distances(hand_points_world(hp, joints[held], G[held]), hp.palm.numpy(),
                                           geoms[seg["object"]].mesh, motion.object_trans[i, held].astype(float),
                                           motion.object_rot[i, held].astype(float), fast_signed_distance)
            assert pen.max() <= 0.005, (seg["object"], side, float(pen.max()))
    moved = [n for i, n in enumerate(motion.object_names)
             if np.abs(motion.object_trans[i, -1] - motion.object_trans[i, 0]).max() > 0.05]
    assert len(moved) >= 2, moved
