"""Execution-plan order: things on top first, supports before what goes on them, LLM order kept
when valid, repairs noted."""

from __future__ import annotations

import json

from hoigen.planner.ordering import order_steps, unchanged_error, unchanged_objects
from hoigen.planner.relations import RelationProgram
from hoigen.planner.solver import solve_scene_map
from hoigen.scene import load_scene


def make_scene(tmp_path, objects):
    data = {"name": "order", "room": {"size": [6.0, 5.0]}, "human": {"position": [0.5, 0.5], "yaw": 0},
            "objects": objects}
    path = tmp_path / "order.json"
    path.write_text(json.dumps(data))
    return load_scene(path)


def program(relations, plan):
    return RelationProgram.model_validate({
        "reasoning": "",
        "relations": relations,
        "plan": [{"object": n, "action": f"lift the {n}, move the {n}, put down the {n}"} for n in plan],
    })


TABLE_AND_BOX = [
    {"name": "table", "category": "large_table", "position": [2.0, 2.5, 0], "yaw": 0},
    {"name": "box", "category": "small_box", "position": [2.0, 2.5, 0.75], "yaw": 0},
    {"name": "shelf", "category": "shelf", "position": [5.0, 4.7, 0], "yaw": 180, "static": True},
    {"name": "door", "category": "door", "position": [0.8, 4.9, 0], "yaw": 180, "static": True},
]


def test_box_on_a_moving_table_moves_first(tmp_path):
    scene = make_scene(tmp_path, TABLE_AND_BOX)
    prog = program(
        [
            {"relation": "adjacent", "object": "table", "reference": "door", "direction": "east", "distance": 1.5},
            {"relation": "adjacent", "object": "box", "reference": "shelf", "direction": "front", "distance": 0.3},
        ],
        plan=["table", "box"],
    )
    smap = solve_scene_map(scene, prog)
    steps, notes = order_steps(scene, prog, smap)
    assert [s.object for s in steps] == ["box", "table"]
    assert any("reordered" in n and "box stands on table" in n for n in notes)


def test_monitor_goes_onto_the_desk_after_the_desk_has_moved(tmp_path):
    objects = [
        {"name": "desk", "category": "desk", "position": [1.5, 1.5, 0], "yaw": 0},
        {"name": "monitor", "category": "monitor", "position": [4.5, 1.0, 0], "yaw": 0},
        {"name": "door", "category": "door", "position": [3.0, 4.9, 0], "yaw": 180, "static": True},
    ]
    scene = make_scene(tmp_path, objects)
    prog = program(
        [
            {"relation": "on", "object": "monitor", "reference": "desk"},
            {"relation": "adjacent", "object": "desk", "reference": "door", "direction": "front", "distance": 1.0},
        ],
        plan=["monitor", "desk"],
    )
    smap = solve_scene_map(scene, prog)
    steps, notes = order_steps(scene, prog, smap)
    assert [s.object for s in steps] == ["desk", "monitor"]
    assert any("monitor goes onto desk" in n for n in notes)


def test_a_valid_llm_order_is_kept_without_notes(tmp_path):
    scene = make_scene(tmp_path, TABLE_AND_BOX)
    prog = program(
        [
            {"relation": "adjacent", "object": "box", "reference": "shelf", "direction": "front", "distance": 0.3},
            {"relation": "adjacent", "object": "table", "reference": "door", "direction": "east", "distance": 1.5},
        ],
        plan=["box", "table"],
    )
    steps, notes = order_steps(scene, prog, solve_scene_map(scene, prog))
    assert [s.object for s in steps] == ["box", "table"]
    assert notes == []


def test_unchanged_plan_objects_are_reported(tmp_path):
    scene = make_scene(tmp_path, TABLE_AND_BOX)
    # The box is asked to stay on the table where it already is.
    prog = program([{"relation": "on", "object": "box", "reference": "table"}], plan=["box"])
    smap = solve_scene_map(scene, prog)
    assert unchanged_objects(list(prog.plan), smap) == ["box"]
    assert "'box'" in unchanged_error(["box"])


def test_a_mover_missing_from_the_plan_is_added(tmp_path):
    scene = make_scene(tmp_path, TABLE_AND_BOX)
    prog = program(
        [{"relation": "adjacent", "object": "box", "reference": "shelf", "direction": "front", "distance": 0.3}],
        plan=[],
    )
    steps, notes = order_steps(scene, prog, solve_scene_map(scene, prog))
    assert [s.object for s in steps] == ["box"]
    assert steps[0].action == "lift the box, move the box, put down the box"
    assert any("added" in n for n in notes)
