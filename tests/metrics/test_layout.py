"""The layout metric on plain boxes whose answers are known: heights, 3D overlap volumes, the room,
expected facing / on / adjacent relations, movers and objects that must stay, and failed plans."""

from __future__ import annotations

import math

import pytest
import trimesh

from hoigen.errors import HoigenError
from hoigen.metrics.layout import (
    OVERLAP_VOLUME_CM3,
    Expectation,
    intersection_volume_m3,
    score_layout,
)
from hoigen.scene import parse_scene

CUBE_M = 0.2


@pytest.fixture(scope="module")
def scene():
    """A 4 x 4 m room: two 0.2 m cubes, a 1 x 0.6 x 0.7 m block with a top, a static pillar."""
    return parse_scene({
        "name": "boxes",
        "room": {"size": [4.0, 4.0]},
        "human": {"position": [0.3, 0.3]},
        "objects": [
            {"name": "a", "category": "crate", "size": [CUBE_M] * 3, "position": [1.0, 1.0, 0.0]},
            {"name": "b", "category": "crate", "size": [CUBE_M] * 3, "position": [3.0, 1.0, 0.0]},
            {"name": "block", "category": "crate", "size": [1.0, 0.6, 0.7],
             "position": [2.0, 3.0, 0.0], "yaw": 90},
            {"name": "pillar", "category": "crate", "size": [0.3, 0.3, 2.0],
             "position": [3.5, 3.5, 0.0], "static": True},
        ],
    })


def plan(*moves: tuple[str, float, float, float, float]) -> dict:
    """A plan.json with a scene_map entry per (name, x, y, z, yaw_deg)."""
    return {"scene_map": [
        {"object": n, "position": [x, y, z], "yaw": yaw} for n, x, y, z, yaw in moves
    ]}


def expect(**data) -> Expectation:
    return Expectation.from_json(data)


def test_overlap_volume_of_two_boxes_is_measured_in_3d(scene):
    # a pushed 5 cm into b: 0.05 x 0.2 x 0.2 m = 2000 cm³.
    score = score_layout(scene, plan(("a", 2.85, 1.0, 0.0, 0.0)), expect())
    assert score.object_errors == {"a": ["'a' overlaps 'b' by 2000 cm³."]}
    assert score.position_errors == 1 and score.scored == 1
    # Touching, and a 0.2 mm overlap (0.2 x 0.2 x 0.0002 m = 8 cm³), are fine; 0.5 mm (20 cm³) is not.
    for x, bad in ((2.8, False), (2.8002, False), (2.8005, True)):
        score = score_layout(scene, plan(("a", x, 1.0, 0.0, 0.0)), expect())
        assert bool(score.position_errors) == bad, x
    assert 8.0 < OVERLAP_VOLUME_CM3 < 20.0


def test_stacked_boxes_overlap_in_footprint_but_not_in_volume(scene):
    on_b = plan(("a", 3.05, 1.0, CUBE_M, 0.0))
    assert score_layout(scene, on_b, expect()).object_errors == {"a": []}
    # a cube under the block's 0.7 m top, beside it in plan view, is no overlap either
    beside = plan(("a", 2.0, 3.0 + 0.5 + 0.1 + 0.02, 0.0, 0.0))
    assert score_layout(scene, beside, expect()).position_errors == 0


def test_heights_floor_support_and_floating(scene):
    cases = {
        (3.0, 1.0, CUBE_M + 0.008): [],  # 8 mm above b's top: resting
        (3.0, 1.0, CUBE_M + 0.02): ["height"],  # 2 cm above it: floating
        (3.3, 1.0, CUBE_M): ["height"],  # centre beyond b's top
        (1.5, 1.0, 0.005): [],  # 5 mm above the floor
        (1.5, 1.0, 0.3): ["height"],
    }
    for (x, y, z), kinds in cases.items():
        problems = score_layout(scene, plan(("a", x, y, z, 0.0)), expect()).object_errors["a"]
        assert [("height" if "height" in p else p) for p in problems] == kinds, (x, y, z)


def test_outside_the_room(scene):
    assert score_layout(scene, plan(("a", 0.105, 1.0, 0.0, 0.0)), expect()).position_errors == 0
    past_by_5mm = plan(("a", 0.095, 1.0, 0.0, 0.0))
    assert score_layout(scene, past_by_5mm, expect()).position_errors == 0
    out = score_layout(scene, plan(("a", 0.05, 1.0, 0.0, 0.0)), expect())
    assert out.object_errors["a"] == ["'a' sticks out of the room."]


def test_expected_facing_within_30_degrees(scene):
    want = expect(relations=[{"relation": "facing", "object": "a", "reference": "b"}])
    # b is due east of a; yaw -90° faces east. 25° off is fine, 35° is not.
    for yaw, ok in ((-90.0, True), (-65.0, True), (-125.0, False), (90.0, False)):
        score = score_layout(scene, plan(("a", 1.0, 1.0, 0.0, yaw)), want)
        assert score.facing_total == 1 and (score.facing_errors == []) == ok, yaw


def test_expected_on_and_adjacent(scene):
    on = expect(relations=[{"relation": "on", "object": "a", "reference": "block"}])
    assert score_layout(scene, plan(("a", 2.0, 3.0, 0.7, 0.0)), on).relation_misses == []
    missed = score_layout(scene, plan(("a", 2.0, 2.0, 0.0, 0.0)), on)
    assert missed.relations_total == 1 and "does not rest on 'block'" in missed.relation_misses[0]

    # The block (yaw 90, so 0.6 m east-west) spans x 1.7..2.3; a at x = 1.2 is 0.4 m west of it.
    def adjacent(direction=None):
        rel = {"relation": "adjacent", "object": "a", "reference": "block"}
        return expect(relations=[rel | ({"direction": direction} if direction else {})])

    west = plan(("a", 1.2, 3.0, 0.0, 0.0))
    assert score_layout(scene, west, adjacent()).relation_misses == []
    assert score_layout(scene, west, adjacent("west")).relation_misses == []
    assert score_layout(scene, west, adjacent("front")).relation_misses == []  # yaw 90 faces west
    assert score_layout(scene, west, adjacent("north")).relation_misses != []
    far = score_layout(scene, plan(("a", 1.0, 3.0, 0.0, 0.0)), adjacent())
    assert "0.60 m from 'block'" in far.relation_misses[0]
    # 40° off west (inside the 90° sector) holds; 50° off does not.
    for degrees, ok in ((40.0, True), (50.0, False)):
        r = 0.75
        x, y = 2.0 - r * math.cos(math.radians(degrees)), 3.0 + r * math.sin(math.radians(degrees))
        score = score_layout(scene, plan(("a", x, y, 0.0, 0.0)), adjacent("west"))
        assert (score.relation_misses == []) == ok, degrees


def test_alternatives_movers_and_stay(scene):
    want = expect(move=[["a", "b"], "block"], stay=["pillar", "b"],
                  relations=[{"relation": "adjacent", "object": ["a", "b"], "reference": "block"}])
    score = score_layout(scene, plan(("b", 2.0, 2.4, 0.0, 0.0)), want)
    # b satisfies the choice and the relation; the block should have moved; b should have stayed.
    assert score.object_errors == {
        "block": ["'block' should move, but the plan leaves it in place."], "b": []
    }
    assert score.position_errors == 1 and score.scored == 2
    assert score.relation_misses == [] and score.stay_moved == ["b"]
    nothing = score_layout(scene, plan(), want)
    assert set(nothing.object_errors) == {"a/b", "block"} and nothing.position_errors == 2


def test_a_failed_plan_is_an_error_of_everything_it_should_have_done(scene):
    want = expect(move=["a", ["b", "block"]], relations=[
        {"relation": "facing", "object": "a", "reference": "b"},
        {"relation": "on", "object": "a", "reference": "block"},
    ])
    score = score_layout(scene, None, want)
    assert score.failed and score.scored == 2 and score.position_errors == 2
    assert score.facing_total == 1 and len(score.facing_errors) == 1
    assert score.relations_total == 1 and len(score.relation_misses) == 1
    # A failed plan without expectations scores nothing (it is still counted as a failure).
    assert score_layout(scene, None, expect()).scored == 0


def test_unknown_names_and_malformed_expectations_are_user_errors(scene):
    with pytest.raises(HoigenError, match="'chiar', not in scene 'boxes'"):
        score_layout(scene, plan(), expect(move=["chiar"]))
    with pytest.raises(HoigenError, match="not an object of scene 'boxes'"):
        score_layout(scene, plan(("ghost", 1.0, 1.0, 0.0, 0.0)), expect())
    with pytest.raises(HoigenError, match=r"steps\[0\].goal needs a position"):
        score_layout(scene, {"steps": [{"object": "a", "goal": {"position": [1, 2]}}]}, expect())
    for bad in ({"move": "a"}, {"relations": [{"relation": "near", "object": "a"}]},
                {"relations": [{"relation": "on", "object": "a", "reference": "b",
                                "direction": "north"}]},
                {"move": [[]]}, {"moves": []}):
        with pytest.raises(ValueError):
            Expectation.from_json(bad)


def test_steps_goals_count_when_the_scene_map_is_missing(scene):
    doc = {"steps": [{"object": "a", "goal": {"position": [2.85, 1.0, 0.0], "yaw": 0.0}}]}
    assert score_layout(scene, doc, expect()).moved == ["a"]


def test_intersection_volume_of_unit_cubes():
    a = trimesh.creation.box(extents=[1, 1, 1])
    b = trimesh.creation.box(extents=[1, 1, 1])
    b.apply_translation([0.5, 0.25, 0.0])
    assert intersection_volume_m3(a, b) == pytest.approx(0.5 * 0.75 * 1.0)
