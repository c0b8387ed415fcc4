"""`plan` end to end: plan.json per DESIGN §3 on the example scenes, a collision-free layout and
paths, atomic all-or-nothing outputs, no overwrite without --force, and the CLI's errors."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely

from hoigen.conventions import facing_vector
from hoigen.errors import OutputExistsError, PlanError
from hoigen.planner.pipeline import check_plan_document, plan_scene
from hoigen.planner.relations import Relation
from hoigen.planner.solver import Pose, layout_errors, scene_bodies, start_poses, standing_on
from hoigen.scene import load_scene

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

CASES = [
    ("office.json", "put the file box on the desk and turn the chair to face the door"),
    ("living_room.json", "I want to do yoga in front of the TV"),
    ("dining_room.json", "set the table for dinner"),
]


def poses_from_plan(scene, doc) -> tuple[dict, list[dict]]:
    """Every object's final pose, and the poses before each step, from a plan.json."""
    poses = start_poses(scene)
    before = []
    for step in doc["steps"]:
        before.append(dict(poses))
        g = step["goal"]
        poses[step["object"]] = Pose(tuple(g["position"]), math.radians(g["yaw"]))
    return poses, before


def floor_obstacles(scene, poses, exclude=()):
    bodies = scene_bodies(scene)
    return {
        n: bodies[n].footprint_at(p.xy, p.yaw_rad)
        for n, p in poses.items()
        if n not in exclude and p.z <= 0.05 and bodies[n].height >= 0.05
    }


@pytest.mark.parametrize("scene_file,instruction", CASES)
def test_plan_on_each_example_scene(tmp_path, scene_file, instruction):
    out = tmp_path / "plan"
    path = plan_scene(EXAMPLES / scene_file, instruction, out_dir=out)
    assert path == out / "plan.json"
    assert (out / "plan.png").stat().st_size > 10_000
    doc = json.loads(path.read_text())
    assert check_plan_document(doc) == []
    assert doc["instruction"] == instruction and doc["llm"]["backend"] == "offline"
    assert doc["llm"]["mode"] == "relations" and len(doc["input_hash"]) == 64
    assert doc["steps"], "the plan moves something"

    scene = load_scene(EXAMPLES / scene_file)
    relations = [Relation.model_validate(r) for r in doc["relations"]]
    poses, before = poses_from_plan(scene, doc)
    moved = [s["object"] for s in doc["steps"]]
    # scene_map agrees with the step goals, yaw in degrees.
    goals = {s["object"]: s["goal"] for s in doc["steps"]}
    for entry in doc["scene_map"]:
        assert entry["position"] == goals[entry["object"]]["position"]
        assert entry["yaw"] == goals[entry["object"]]["yaw"]
    # No interpenetration, right heights, facing within 1°.
    assert layout_errors(scene, poses, relations, objects=moved) == []
    bodies = scene_bodies(scene)
    for name in moved:
        p = poses[name]
        assert p.z == pytest.approx(0.0, abs=0.01) or standing_on(bodies, poses, name, 0.01)
    for rel in relations:
        if rel.relation == "facing":
            v = poses[rel.reference].xy - poses[rel.object].xy
            cos = facing_vector(poses[rel.object].yaw_rad) @ v / np.linalg.norm(v)
            assert math.degrees(math.acos(min(1.0, cos))) < 1.0

    # Paths: start where the human is, stay clear of obstacles, waypoints at most 1 m apart.
    human = np.array(scene.human.position)
    for k, step in enumerate(doc["steps"]):
        approach, carry = np.array(step["approach_path"]), np.array(step["carry_path"])
        for path in (approach, carry):
            assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() <= 1.0 + 1e-6
        if k == 0:
            assert np.allclose(approach[0], human)
        assert np.allclose(carry[0], step["start"]["position"][:2])
        assert np.allclose(carry[-1], step["goal"]["position"][:2])
        walls = scene.room.outline()
        state = before[k]
        for name, fp in floor_obstacles(scene, state).items():
            for a, b in zip(approach[1:], approach[2:]):
                assert not shapely.LineString([a, b]).intersects(fp), (step["object"], name)
        # The carried object may pass over the supports it is lifted from or put onto.
        supports = [standing_on(bodies, state, step["object"], 0.01),
                    standing_on(bodies, poses if k == len(before) - 1 else before[k + 1], step["object"], 0.01)]
        carried = floor_obstacles(scene, state, exclude=[step["object"], *supports])
        for p in carry[1:-1]:
            assert walls.contains(shapely.Point(p))
            for name, fp in carried.items():
                assert fp.distance(shapely.Point(p)) > 0.2, (step["object"], name)
        if k + 1 < len(doc["steps"]):
            # The next walk starts where this step let go: within reach of the placed object.
            nxt = np.array(doc["steps"][k + 1]["approach_path"][0])
            goal = bodies[step["object"]].footprint_at(poses[step["object"]].xy, poses[step["object"]].yaw_rad)
            assert goal.distance(shapely.Point(nxt)) <= 1.0


CYCLIC = {
    "reasoning": "circular",
    "relations": [
        {"relation": "adjacent", "object": "chair", "reference": "moving_box", "direction": "north", "distance": 0.2},
        {"relation": "adjacent", "object": "moving_box", "reference": "chair", "direction": "north", "distance": 0.2},
    ],
    "plan": [{"object": "chair", "action": "lift the chair, move the chair, put down the chair"},
             {"object": "moving_box", "action": "lift the box, move the box, put down the box"}],
}
FILE_BOX_ON_DESK = {
    "reasoning": "the file box goes on the desk",
    "relations": [{"relation": "on", "object": "file_box", "reference": "desk"}],
    "plan": [{"object": "file_box", "action": "lift the box, move the box, put down the box"}],
}


def write(tmp_path, name, data) -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def test_nothing_is_written_on_failure(tmp_path):
    replay = write(tmp_path, "cyclic.json", CYCLIC)
    out = tmp_path / "out"
    with pytest.raises(PlanError, match="cycle"):
        plan_scene(EXAMPLES / "office.json", "go round in circles", llm=f"replay:{replay}", out_dir=out)
    assert not out.exists() or list(out.iterdir()) == []


def test_no_overwrite_without_force_and_resume_when_unchanged(tmp_path):
    replay = write(tmp_path, "box.json", FILE_BOX_ON_DESK)
    out = tmp_path / "out"
    llm = f"replay:{replay}"
    path = plan_scene(EXAMPLES / "office.json", "put the file box on the desk", llm=llm, out_dir=out)
    stamp = path.stat().st_mtime_ns
    # Same inputs: kept as it is.
    assert plan_scene(EXAMPLES / "office.json", "put the file box on the desk", llm=llm, out_dir=out) == path
    assert path.stat().st_mtime_ns == stamp
    with pytest.raises(OutputExistsError, match="--force"):
        plan_scene(EXAMPLES / "office.json", "the file box on the desk, please", llm=llm, out_dir=out)
    assert path.stat().st_mtime_ns == stamp
    plan_scene(EXAMPLES / "office.json", "the file box on the desk, please", llm=llm, out_dir=out, force=True)
    assert json.loads(path.read_text())["instruction"] == "the file box on the desk, please"
    assert sorted(p.name for p in out.iterdir()) == ["plan.json", "plan.png", "scene.json"]


def test_baseline_writes_direct_placements(tmp_path):
    replay = write(tmp_path, "placements.json", {
        "reasoning": "direct",
        "placements": [{"object": "file_box", "position": [1.0, 4.6, 0.75], "yaw": 180}],
        "plan": [{"object": "file_box", "action": "lift the box, move the box, put down the box"}],
    })
    path = plan_scene(EXAMPLES / "office.json", "file box to the desk", llm=f"replay:{replay}",
                      out_dir=tmp_path / "out", baseline=True)
    doc = json.loads(path.read_text())
    assert check_plan_document(doc) == []
    assert doc["llm"]["mode"] == "placements"
    assert doc["scene_map"] == [{"object": "file_box", "position": [1.0, 4.6, 0.75], "yaw": 180.0}]


def run_cli(*args, cwd):
    env = dict(os.environ, COLUMNS="400", NO_COLOR="1")
    return subprocess.run([sys.executable, "-m", "hoigen.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=120)


def test_cli_plan_and_its_one_line_errors(tmp_path):
    replay = write(tmp_path, "box.json", FILE_BOX_ON_DESK)
    ok = run_cli("plan", "--scene", str(EXAMPLES / "office.json"), "--instruction", "file box on desk",
                 "--llm", f"replay:{replay}", "--out", str(tmp_path / "ok"), cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert "1 step moving file_box" in ok.stdout
    assert (tmp_path / "ok" / "plan.json").exists() and (tmp_path / "ok" / "plan.png").exists()

    bad_scene = write(tmp_path, "broken.json", '{"name": "broken", "room": {"size": [4, 4]},')
    res = run_cli("plan", "--scene", str(bad_scene), "--instruction", "tidy up", "--out",
                  str(tmp_path / "a"), cwd=tmp_path)
    assert res.returncode != 0
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "not valid JSON" in lines[0], res.stderr
    assert not (tmp_path / "a").exists()

    cyclic = write(tmp_path, "cyclic.json", CYCLIC)
    res = run_cli("plan", "--scene", str(EXAMPLES / "office.json"), "--instruction", "circles",
                  "--llm", f"replay:{cyclic}", "--out", str(tmp_path / "b"), cwd=tmp_path)
    assert res.returncode != 0
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "cycle" in lines[0], res.stderr
    assert not (tmp_path / "b").exists()
