"""Relation programs: schema strictness, lenient parsing, and one test per validation error."""

from __future__ import annotations

import json

import pytest

from hoigen.errors import PlanError
from hoigen.planner.relations import (
    PlacementProgram,
    Relation,
    RelationProgram,
    parse_program,
    placement_program_schema,
    relation_program_schema,
    validate_placements,
    validate_program,
)
from hoigen.scene import parse_scene

SCENE = {
    "name": "office",
    "room": {"size": [6.0, 5.0]},
    "human": {"position": [0.8, 0.8], "yaw": 90},
    "objects": [
        {"name": "tv", "category": "tv", "position": [3.0, 4.8, 0.0], "yaw": 180, "static": True},
        {"name": "desk", "category": "desk", "position": [1.5, 2.0, 0.0], "yaw": 0},
        {"name": "monitor", "category": "monitor", "position": [4.5, 1.0, 0.0], "yaw": 30},
        {"name": "chair", "category": "wood_chair", "position": [4.0, 3.0, 0.0], "yaw": 0},
        {"name": "lamp", "category": "floor_lamp", "position": [5.3, 4.0, 0.0], "yaw": 0},
        {"name": "box", "category": "small_box", "position": [1.5, 2.0, 0.75], "yaw": 0},
    ],
}


@pytest.fixture(scope="module")
def scene():
    return parse_scene(json.loads(json.dumps(SCENE)))


def on(obj, ref):
    return {"relation": "on", "object": obj, "reference": ref, "direction": None, "distance": None}


def adjacent(obj, ref, direction="north", distance=0.2):
    return {
        "relation": "adjacent",
        "object": obj,
        "reference": ref,
        "direction": direction,
        "distance": distance,
    }


def facing(obj, ref):
    return {
        "relation": "facing",
        "object": obj,
        "reference": ref,
        "direction": None,
        "distance": None,
    }


def step(obj, word=None):
    word = word or obj
    return {"object": obj, "action": f"lift the {word}, move the {word}, put down the {word}"}


def program(relations, plan):
    return RelationProgram.model_validate({"reasoning": "", "relations": relations, "plan": plan})


def errors_of(scene, relations, plan):
    return validate_program(program(relations, plan), scene)


def only(errors):
    assert len(errors) == 1, errors
    return errors[0]


# --- a valid program ---------------------------------------------------------------------------


def test_workspace_program_is_valid(scene):
    relations = [
        on("monitor", "desk"),
        adjacent("chair", "desk", "front", 0.1),
        facing("chair", "desk"),
        facing("monitor", "chair"),
    ]
    assert errors_of(scene, relations, [step("monitor"), step("chair")]) == []


def test_adjacent_distance_defaults_to_touching():
    rel = Relation.model_validate(
        {"relation": "adjacent", "object": "a", "reference": "b", "direction": "east"}
    )
    assert rel.distance == 0.0


# --- one test per error --------------------------------------------------------------------------


def test_unknown_object_suggests_close_name(scene):
    msg = only(errors_of(scene, [on("moniter", "desk")], []))
    assert "'moniter'" in msg and "'monitor'" in msg


def test_unknown_object_without_close_name_lists_objects(scene):
    msg = only(errors_of(scene, [adjacent("chair", "piano")], [step("chair")]))
    assert "'piano'" in msg and "desk" in msg and "lamp" in msg


def test_static_object_cannot_be_placed(scene):
    msg = only(errors_of(scene, [adjacent("tv", "desk")], []))
    assert "'tv' is static" in msg and "moved" in msg


def test_static_object_cannot_face(scene):
    msg = only(errors_of(scene, [facing("tv", "chair")], []))
    assert "'tv' is static" in msg and "turned" in msg


def test_self_relation(scene):
    msg = only(errors_of(scene, [adjacent("chair", "chair")], [step("chair")]))
    assert "'chair'" in msg and "itself" in msg


def test_cycle_is_named(scene):
    relations = [adjacent("chair", "lamp", "north"), adjacent("lamp", "chair", "south")]
    msg = only(errors_of(scene, relations, [step("chair"), step("lamp")]))
    assert "chair → lamp → chair" in msg


def test_two_supports(scene):
    msg = only(errors_of(scene, [on("box", "desk"), on("box", "chair")], [step("box")]))
    assert "'box'" in msg and "'desk'" in msg and "'chair'" in msg and "one 'on'" in msg


def test_two_facings(scene):
    msg = only(errors_of(scene, [facing("chair", "desk"), facing("chair", "tv")], [step("chair")]))
    assert "'chair' faces 'desk' and 'tv'" in msg


def test_on_and_adjacent_to_the_same_object(scene):
    msg = only(errors_of(scene, [on("box", "desk"), adjacent("box", "desk")], [step("box")]))
    assert "'box' is both on 'desk' and adjacent to it" in msg


def test_on_something_without_a_top(scene):
    msg = only(errors_of(scene, [on("box", "monitor")], [step("box")]))
    assert "'monitor'" in msg and "no top surface" in msg and "desk" in msg


def test_adjacent_twice_to_one_reference(scene):
    relations = [adjacent("chair", "desk", "north"), adjacent("chair", "desk", "south")]
    msg = only(errors_of(scene, relations, [step("chair")]))
    assert "'chair' is adjacent to 'desk' 2 times" in msg and "north" in msg and "south" in msg


def test_mover_missing_from_plan(scene):
    msg = only(errors_of(scene, [adjacent("lamp", "desk", "west")], []))
    assert "'lamp'" in msg and "missing from the plan" in msg


def test_plan_names_unknown_object(scene):
    msg = only(errors_of(scene, [on("monitor", "desk")], [step("monitor"), step("sofa")]))
    assert "Plan step 2" in msg and "'sofa'" in msg


def test_plan_duplicates_an_object(scene):
    msg = only(errors_of(scene, [on("monitor", "desk")], [step("monitor"), step("monitor")]))
    assert "'monitor' again" in msg


def test_plan_moves_static_object(scene):
    msg = only(errors_of(scene, [on("monitor", "desk")], [step("monitor"), step("tv")]))
    assert "'tv'" in msg and "static" in msg


def test_plan_object_without_relation(scene):
    msg = only(errors_of(scene, [on("monitor", "desk")], [step("monitor"), step("lamp")]))
    assert "'lamp' is in the plan but no relation" in msg


def test_empty_program(scene):
    msg = only(errors_of(scene, [], []))
    assert "no relations" in msg


# --- baseline placements -------------------------------------------------------------------------


def test_placements_validation(scene):
    prog = PlacementProgram.model_validate(
        {
            "placements": [
                {"object": "monitor", "position": [1.5, 2.0, 0.75], "yaw": 180},
                {"object": "tv", "position": [1.0, 1.0, 0.0], "yaw": 0},
                {"object": "lampp", "position": [1.0, 1.0, 0.0], "yaw": 0},
            ],
            "plan": [step("chair")],
        }
    )
    errors = validate_placements(prog, scene)
    text = " ".join(errors)
    assert "'tv' is static" in text
    assert "'lampp'" in text and "'lamp'" in text
    assert "'monitor' is moved by the relations but is missing from the plan" in text
    assert "'chair' is in the plan but has no placement" in text


# --- parsing ---------------------------------------------------------------------------------------

VALID = {"reasoning": "r", "relations": [on("monitor", "desk")], "plan": [step("monitor")]}


def test_parse_fenced_json_with_prose():
    text = "Sure! Here is the plan:\n```json\n" + json.dumps(VALID, indent=2) + "\n```\nEnjoy {:)"
    prog = parse_program(text)
    assert prog.relations[0].reference == "desk"


def test_parse_json_inside_prose_without_fences():
    text = 'My answer is {"relations": [], "plan": [], "reasoning": "a {brace} in text"} ok?'
    assert parse_program(text).reasoning == "a {brace} in text"


def test_parse_malformed_json_gives_position():
    with pytest.raises(PlanError, match=r"not valid JSON .*line 1 column \d+"):
        parse_program('{"relations": [}')


def test_parse_wrong_fields():
    bad = {
        "relations": [{"relation": "adjacent", "object": "chair", "reference": "desk"}],
        "plan": [],
        "extra": 1,
    }
    with pytest.raises(PlanError) as err:
        parse_program(bad)
    msg = str(err.value)
    assert "relations[0]" in msg and "needs a direction" in msg
    assert "extra" in msg and "not a field" in msg


def test_parse_rejects_direction_on_on():
    bad = {"relations": [{**on("box", "desk"), "direction": "north"}], "plan": []}
    with pytest.raises(PlanError, match="takes no direction"):
        parse_program(bad)


def test_parse_placements_kind():
    text = json.dumps(
        {"placements": [{"object": "box", "position": [1, 2, 0], "yaw": 90}], "plan": [step("box")]}
    )
    prog = parse_program(text, "placements")
    assert isinstance(prog, PlacementProgram) and prog.placements[0].position == (1.0, 2.0, 0.0)
    with pytest.raises(PlanError, match="position"):
        parse_program(
            {"placements": [{"object": "box", "position": [1, 2], "yaw": 0}], "plan": []},
            "placements",
        )


# --- schemas --------------------------------------------------------------------------------------


def _assert_strict(node, path="$"):
    if isinstance(node, dict):
        if node.get("type") == "object" or "properties" in node:
            assert node.get("additionalProperties") is False, path
            assert sorted(node["required"]) == sorted(node["properties"]), path
        assert "default" not in node, path
        for key, value in node.items():
            _assert_strict(value, f"{path}.{key}")
    elif isinstance(node, list):
        for i, value in enumerate(node):
            _assert_strict(value, f"{path}[{i}]")


@pytest.mark.parametrize(
    "schema, model, item_key, item_model",
    [
        (relation_program_schema(), RelationProgram, "relations", Relation),
        (placement_program_schema(), PlacementProgram, "placements", None),
    ],
)
def test_schemas_are_strict_and_match_models(schema, model, item_key, item_model):
    _assert_strict(schema)
    assert set(schema["properties"]) == set(model.model_fields)
    if item_model is not None:
        assert set(schema["properties"][item_key]["items"]["properties"]) == set(
            item_model.model_fields
        )
    json.dumps(schema)  # serializable for response_format


def test_gap_larger_than_the_room(scene):
    msg = only(errors_of(scene, [adjacent("chair", "desk", "north", 25.0)], [step("chair")]))
    assert "25 m is larger than the room" in msg and "adjacent(chair, desk, north, 25)" in msg
