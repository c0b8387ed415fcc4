"""Scene-map solver: each relation, their combinations, overlap resolution, room clamping, and the
layout check on real meshes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hoigen.conventions import facing_vector
from hoigen.errors import PlanError
from hoigen.planner.relations import RelationProgram
from hoigen.planner.solver import (
    Pose,
    direction_vector,
    footprint_gap,
    layout_errors,
    room_polygon,
    scene_bodies,
    solve_scene_map,
)
from hoigen.scene import load_scene


def make_scene(tmp_path, objects, room=(6.0, 5.0), human=(0.5, 0.5), name="test"):
    data = {"name": name, "room": {"size": list(room)},
            "human": {"position": list(human), "yaw": 0}, "objects": objects}
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    return load_scene(path)


def program(relations, plan=None):
    movers = list(dict.fromkeys(r["object"] for r in relations))
    plan = plan if plan is not None else movers
    return RelationProgram.model_validate({
        "reasoning": "",
        "relations": relations,
        "plan": [{"object": n, "action": f"lift the {n}, move the {n}, put down the {n}"} for n in plan],
    })


def on(o, r):
    return {"relation": "on", "object": o, "reference": r}


def adj(o, r, d, g):
    return {"relation": "adjacent", "object": o, "reference": r, "direction": d, "distance": g}


def facing(o, r):
    return {"relation": "facing", "object": o, "reference": r}


def footprint(scene, smap, name):
    pose = smap.poses[name]
    return scene_bodies(scene)[name].footprint_at(pose.xy, pose.yaw_rad)


def gap(scene, smap, obj, ref, direction):
    d = direction_vector(direction, smap.poses[ref].yaw_rad)
    return footprint_gap(footprint(scene, smap, ref), footprint(scene, smap, obj), d)


def facing_angle_deg(smap, obj, ref):
    v = smap.poses[ref].xy - smap.poses[obj].xy
    f = facing_vector(smap.poses[obj].yaw_rad)
    return math.degrees(math.acos(np.clip(f @ v / np.linalg.norm(v), -1, 1)))


OFFICE = [
    {"name": "desk", "category": "desk", "size": [1.4, 0.7, 0.75], "position": [1.5, 2.5, 0], "yaw": 0},
    {"name": "monitor", "category": "monitor", "position": [4.5, 1.0, 0], "yaw": 30},
    {"name": "chair", "category": "wood_chair", "position": [4.0, 3.5, 0], "yaw": 90},
    {"name": "box", "category": "small_box", "position": [5.2, 4.2, 0], "yaw": 0},
]


def test_on_puts_object_on_the_top_inside_and_near_the_centre(tmp_path):
    scene = make_scene(tmp_path, OFFICE)
    smap = solve_scene_map(scene, program([on("monitor", "desk")]))
    pose = smap.poses["monitor"]
    assert pose.z == pytest.approx(0.75, abs=1e-6)
    top = scene_bodies(scene)["desk"].support_at(smap.poses["desk"])[1]
    assert top.buffer(1e-6).contains(footprint(scene, smap, "monitor"))
    assert np.linalg.norm(pose.xy - [1.5, 2.5]) < 0.05
    assert layout_errors(scene, smap.poses, objects=["monitor"]) == []


def test_on_avoids_what_already_stands_there(tmp_path):
    objects = OFFICE + [
        {"name": "crate", "category": "small_box", "position": [1.5, 2.5, 0.75], "yaw": 0, "static": True},
    ]
    scene = make_scene(tmp_path, objects)
    smap = solve_scene_map(scene, program([on("monitor", "desk")]))
    assert not footprint(scene, smap, "monitor").intersection(footprint(scene, smap, "crate")).area > 1e-4
    assert smap.poses["monitor"].z == pytest.approx(0.75)
    assert layout_errors(scene, smap.poses, objects=["monitor"]) == []


def test_adjacent_chain_keeps_the_gaps_between_footprints(tmp_path):
    scene = make_scene(tmp_path, OFFICE)
    smap = solve_scene_map(scene, program([
        adj("chair", "desk", "south", 0.2), adj("box", "chair", "east", 0.35),
    ]))
    assert gap(scene, smap, "chair", "desk", "south") == pytest.approx(0.2, abs=0.01)
    assert gap(scene, smap, "box", "chair", "east") == pytest.approx(0.35, abs=0.01)
    # Axis-aligned here, so the gap is also the distance between the footprints.
    assert footprint(scene, smap, "chair").distance(footprint(scene, smap, "desk")) == pytest.approx(0.2, abs=0.01)
    # Centred on the reference laterally, yaw aligned with it.
    assert smap.poses["chair"].xy[0] == pytest.approx(1.5, abs=0.01)
    assert smap.poses["chair"].yaw_rad == pytest.approx(0.0, abs=1e-6)
    assert all(p.z == 0.0 for n, p in smap.poses.items())
    assert layout_errors(scene, smap.poses) == []


def test_object_frame_direction_follows_a_rotated_reference(tmp_path):
    objects = [dict(OFFICE[0], yaw=90, position=[3.0, 2.5, 0])] + OFFICE[1:]
    scene = make_scene(tmp_path, objects)
    smap = solve_scene_map(scene, program([adj("chair", "desk", "front", 0.3)]))
    # The desk faces west (yaw 90): its front is -x.
    assert smap.poses["chair"].xy[0] < 3.0 - 0.35
    assert smap.poses["chair"].xy[1] == pytest.approx(2.5, abs=0.01)
    assert gap(scene, smap, "chair", "desk", "front") == pytest.approx(0.3, abs=0.01)
    assert math.degrees(smap.poses["chair"].yaw_rad) == pytest.approx(90.0, abs=1e-6)


def test_facing_after_moving_points_the_front_at_the_final_reference(tmp_path):
    scene = make_scene(tmp_path, OFFICE)
    rels = [
        on("monitor", "desk"), facing("monitor", "chair"),  # the chair is placed after the monitor
        adj("chair", "desk", "south", 0.25), facing("chair", "desk"),
    ]
    smap = solve_scene_map(scene, program(rels))
    assert facing_angle_deg(smap, "monitor", "chair") < 1.0
    assert facing_angle_deg(smap, "chair", "desk") < 1.0
    assert gap(scene, smap, "chair", "desk", "south") == pytest.approx(0.25, abs=0.01)
    top = scene_bodies(scene)["desk"].support_at(smap.poses["desk"])[1]
    assert top.buffer(1e-6).contains(footprint(scene, smap, "monitor"))
    assert layout_errors(scene, smap.poses, program(rels).relations) == []


def test_facing_only_turns_in_place(tmp_path):
    scene = make_scene(tmp_path, OFFICE)
    smap = solve_scene_map(scene, program([facing("chair", "desk")]))
    assert np.allclose(smap.poses["chair"].position, scene.object("chair").position)
    assert facing_angle_deg(smap, "chair", "desk") < 1.0


def test_stacked_move_carries_the_box_onto_the_moved_desk(tmp_path):
    objects = OFFICE + [{"name": "tv", "category": "tv", "position": [3.0, 4.8, 0], "yaw": 180, "static": True}]
    objects[3] = dict(objects[3], position=[1.5, 2.5, 0.75])  # the box starts on the desk
    scene = make_scene(tmp_path, objects)
    smap = solve_scene_map(scene, program([adj("desk", "tv", "front", 1.0), on("box", "desk")]))
    desk, box = smap.poses["desk"], smap.poses["box"]
    assert desk.xy[1] < 4.0
    assert box.z == pytest.approx(0.75)
    top = scene_bodies(scene)["desk"].support_at(desk)[1]
    assert top.buffer(1e-6).contains(footprint(scene, smap, "box"))
    # Already on the desk: it keeps its spot relative to the new top as best it can.
    assert layout_errors(scene, smap.poses) == []


def test_a_thing_left_on_a_moving_support_is_an_error(tmp_path):
    objects = list(OFFICE)
    objects[3] = dict(objects[3], position=[1.5, 2.5, 0.75])
    scene = make_scene(tmp_path, objects)
    with pytest.raises(PlanError, match="'box' stands on 'desk'"):
        solve_scene_map(scene, program([adj("desk", "chair", "west", 0.5)]))


def test_overlap_is_resolved_by_a_small_move_that_keeps_the_relation(tmp_path):
    objects = OFFICE + [
        {"name": "bin", "category": "trash_can", "position": [1.5, 1.8, 0], "yaw": 0, "static": True},
    ]
    scene = make_scene(tmp_path, objects)
    smap = solve_scene_map(scene, program([adj("chair", "desk", "south", 0.1)]))
    chair = footprint(scene, smap, "chair")
    assert chair.intersection(footprint(scene, smap, "bin")).area < 1e-4
    assert abs(gap(scene, smap, "chair", "desk", "south") - 0.1) <= 0.1 + 1e-6
    # The smallest move: sideways along the desk, not far away.
    assert np.linalg.norm(smap.poses["chair"].xy - [1.5, 1.9]) < 0.8
    assert any("chair" in n and "avoid" in n for n in smap.notes)
    assert layout_errors(scene, smap.poses) == []


def test_targets_stay_inside_the_room(tmp_path):
    objects = [dict(OFFICE[0], position=[1.2, 2.5, 0])] + OFFICE[1:]
    scene = make_scene(tmp_path, objects)
    smap = solve_scene_map(scene, program([adj("box", "desk", "west", 0.1)]))
    assert room_polygon(scene).buffer(1e-6).contains(footprint(scene, smap, "box"))
    assert layout_errors(scene, smap.poses) == []


def test_a_gap_the_room_cannot_hold_is_an_error(tmp_path):
    # West of a desk near the west wall there is far less than 1 m: clamping the box into the
    # room would silently break the gap the relation asks for.
    objects = [dict(OFFICE[0], position=[1.2, 2.5, 0])] + OFFICE[1:]
    scene = make_scene(tmp_path, objects)
    with pytest.raises(PlanError, match="no space for 'box' at 1 m west of 'desk'"):
        solve_scene_map(scene, program([adj("box", "desk", "west", 1.0)]))


def test_a_cycle_is_named(tmp_path):
    scene = make_scene(tmp_path, OFFICE)
    with pytest.raises(PlanError, match="cycle"):
        solve_scene_map(scene, program([adj("chair", "box", "north", 0.2), adj("box", "chair", "north", 0.2)]))


def test_no_room_on_top_is_an_error_sentence(tmp_path):
    objects = OFFICE + [{"name": "table", "category": "small_table", "position": [3.0, 1.0, 0], "yaw": 0}]
    scene = make_scene(tmp_path, objects)
    with pytest.raises(PlanError, match="does not fit on top of 'table'"):
        solve_scene_map(scene, program([on("desk", "table")]))


def test_same_seed_same_map(tmp_path):
    scene = make_scene(tmp_path, OFFICE)
    prog = program([on("monitor", "desk"), on("box", "desk"), adj("chair", "desk", "north", 0.2)])
    a = solve_scene_map(scene, prog, seed=3)
    b = solve_scene_map(scene, prog, seed=3)
    assert a.poses == b.poses
    assert layout_errors(scene, a.poses) == []


def test_layout_errors_find_penetration_floating_and_wrong_facing(tmp_path):
    scene = make_scene(tmp_path, OFFICE)
    poses = {o.name: Pose(tuple(o.position), math.radians(o.yaw)) for o in scene.objects}
    poses["box"] = Pose((1.5, 2.5, 0.0), 0.0)  # inside the desk's legs / top region
    poses["chair"] = Pose((4.0, 3.5, 0.3), 0.0)  # floating
    rel = program([facing("monitor", "desk")]).relations
    errors = layout_errors(scene, poses, rel)
    kinds = {(e.object, e.kind) for e in errors}
    assert ("chair", "height") in kinds
    assert ("monitor", "facing") in kinds
    poses["box"] = Pose((1.0, 2.5, 0.6), 0.0)  # through the desk top
    assert ("box", "penetration") in {(e.object, e.kind) for e in layout_errors(scene, poses)}


# --- same-support clearance, walls and corners ------------------------------------------------------


def _table_and_boxes(tmp_path, box_width):
    return make_scene(tmp_path, [
        {"name": "table", "category": "desk", "size": [1.4, 0.6, 0.75], "position": [3.0, 2.5, 0.0]},
        {"name": "a", "category": "crate", "size": [0.4, 0.3, 0.2], "position": [1.0, 4.0, 0.0]},
        {"name": "b", "category": "crate", "size": [box_width, 0.3, 0.2],
         "position": [5.0, 4.0, 0.0]},
    ])


def test_things_on_one_top_keep_5cm_apart_when_it_has_room(tmp_path):
    # 'a' (0.4 m) lands in the middle of the 1.4 m top; 0.5 m is left on each side of it.
    scene = _table_and_boxes(tmp_path, 0.4)
    smap = solve_scene_map(scene, program([on("a", "table"), on("b", "table")]))
    gap = footprint(scene, smap, "a").distance(footprint(scene, smap, "b"))
    assert 0.05 <= gap < 0.15 and smap.notes == []


def test_things_on_one_top_stand_closer_only_when_it_has_no_room(tmp_path):
    # 0.48 m fits into the 0.5 m left beside 'a', but not with 5 cm to spare.
    scene = _table_and_boxes(tmp_path, 0.48)
    smap = solve_scene_map(scene, program([on("a", "table"), on("b", "table")]))
    gap = footprint(scene, smap, "a").distance(footprint(scene, smap, "b"))
    assert gap < 0.05 and layout_errors(scene, smap.poses, objects=["a", "b"]) == []
    assert any("no room to keep 5 cm" in note for note in smap.notes)


def against(o, d, g):
    return {"relation": "against", "object": o, "reference": "wall", "direction": d, "distance": g}


def test_against_a_wall_and_into_a_corner(tmp_path):
    scene = make_scene(tmp_path, [
        {"name": "box", "category": "crate", "size": [0.6, 0.4, 0.5], "position": [3.0, 2.5, 0.0],
         "yaw": 90},
    ])
    smap = solve_scene_map(scene, program([against("box", "north", 0.1)]))
    x0, y0, x1, y1 = footprint(scene, smap, "box").bounds
    # Turned 90°, its 0.6 m side runs north-south; it keeps its x and yaw.
    assert y1 == pytest.approx(4.9, abs=1e-6) and (x0 + x1) / 2 == pytest.approx(3.0)
    assert smap.poses["box"].yaw_deg() == pytest.approx(90.0)
    smap = solve_scene_map(scene, program([against("box", "south", 0.0), against("box", "west", 0.05)]))
    x0, y0, x1, y1 = footprint(scene, smap, "box").bounds
    assert (x0, y0) == pytest.approx((0.05, 0.0), abs=1e-6)


def test_against_a_wall_of_an_l_shaped_room(tmp_path):
    from hoigen.planner.solver import wall_gaps

    room = room_polygon(make_scene(tmp_path, [], room=(4.0, 4.0)))
    square = np.array([[[1.0, 1.0], [1.5, 1.0], [1.5, 1.5], [1.0, 1.5]]])
    assert wall_gaps(room, square, np.array([0.0, 1.0]))[0] == pytest.approx(2.5)
    # A vertex on the east wall slides along it: its gap is to the south wall, not 0.
    on_wall = np.array([[[3.5, 2.0], [4.0, 2.0], [4.0, 2.5], [3.5, 2.5]]])
    assert wall_gaps(room, on_wall, np.array([0.0, -1.0]))[0] == pytest.approx(2.0)
    from shapely.geometry import Polygon

    ell = Polygon([(0, 0), (4, 0), (4, 2), (2, 2), (2, 4), (0, 4)])
    # From x = 3 the north wall is the inner one at y = 2; from x = 1 it is the outer one at 4.
    assert wall_gaps(ell, square + [2.0, 0.0], np.array([0.0, 1.0]))[0] == pytest.approx(0.5)
    assert wall_gaps(ell, square, np.array([0.0, 1.0]))[0] == pytest.approx(2.5)
    assert wall_gaps(ell, square + [5.0, 0.0], np.array([0.0, 1.0]))[0] == 0.0  # outside


def test_a_monitor_turned_to_its_chair_keeps_clear_of_a_box_on_the_same_desk():
    """The case that was placed 3 cm apart, the box under the monitor's overhang."""
    from pathlib import Path

    from hoigen.planner.llm import make_backend
    from hoigen.planner.pipeline import make_plan

    scene = load_scene(Path(__file__).resolve().parents[2] / "examples" / "office.json")
    result = make_plan(scene, "set up a workspace and put the file box on the desk",
                       make_backend("offline"), with_paths=False)
    monitor, box = (footprint(scene, result.scene_map, n) for n in ("monitor", "file_box"))
    assert monitor.distance(box) >= 0.05


BEDROOM = [
    # A 1.6 x 2.1 m bed, its head against the wall at y = 5 and its left side against x = 0: only
    # its right side (x = 1.8) and its foot (y = 2.9) have floor in front of them.
    {"name": "bed", "category": "bed", "position": [1.0, 3.95, 0], "yaw": 180, "static": True},
    {"name": "desk", "category": "desk", "position": [4.5, 4.65, 0], "yaw": 180, "static": True},
    {"name": "box", "category": "small_box", "position": [4.2, 4.65, 0.75], "yaw": 180},
    {"name": "monitor", "category": "monitor", "position": [4.9, 4.65, 0.75], "yaw": 180},
]


def _to_free_edge_m(scene, smap, name):
    """How far the object's centre is from the bed's right side or its foot, the free edges."""
    xy = smap.poses[name].xy
    return min(1.8 - xy[0], xy[1] - 2.9)


def test_on_a_large_top_puts_the_object_within_reach_of_a_free_edge(tmp_path):
    from hoigen.planner.solver import REACH_ONTO_M

    scene = make_scene(tmp_path, BEDROOM, room=(6.0, 5.0), human=(3.0, 1.0))
    smap = solve_scene_map(scene, program([on("box", "bed")]))
    # The bed's centre is 0.8 m from its right side and 1.05 m from its foot: out of reach.
    assert _to_free_edge_m(scene, smap, "box") <= REACH_ONTO_M + 1e-6
    assert smap.poses["box"].xy[0] > 1.0  # toward the free right side, not the wall side
    assert layout_errors(scene, smap.poses, objects=["box"]) == []
    # A small top is in reach everywhere: the object still goes to its middle.
    smap = solve_scene_map(scene, program([on("box", "desk")]))
    assert np.linalg.norm(smap.poses["box"].xy - [4.5, 4.65]) < 0.35  # the desk's middle, beside the monitor


def test_a_box_turns_to_be_put_down_by_the_side_it_was_picked_up_by(tmp_path):
    scene = make_scene(tmp_path, BEDROOM, room=(6.0, 5.0), human=(3.0, 1.0))
    smap = solve_scene_map(scene, program([on("box", "bed")]))
    # Picked up from the desk's front (its -y face toward the room), put down from the bed's
    # right side (facing -x): turned a quarter turn so that face looks at the person there.
    # The desk's front and left edges are as near to the box; the front faces the person.
    start_front = math.radians(180)
    turn = math.degrees(wrap(smap.poses["box"].yaw_rad - start_front))
    assert turn == pytest.approx(90.0, abs=1e-6)  # the face toward world -y now toward +x
    assert any("turned" in n and "box" in n for n in smap.notes)
    # A monitor keeps its yaw: its screen has a front.
    smap = solve_scene_map(scene, program([on("monitor", "bed")]))
    assert math.degrees(wrap(smap.poses["monitor"].yaw_rad - start_front)) == pytest.approx(0.0, abs=1e-6)


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("shelf_xy, yaw", [((0.2, 2.5), -90), ((5.8, 2.5), 90), ((3.0, 4.8), 180)])
def test_a_box_for_the_middle_of_a_small_table_is_put_down_from_the_side_the_carry_comes_from(
        tmp_path, shelf_xy, yaw):
    # A box taken from a bookcase by a wall (by its face toward the room) goes in the middle of a
    # free-standing small table, every edge of which is free and about as near: it is put down
    # from the edge facing the bookcase, where the carry arrives (that face toward it), not from
    # an edge walked round to. The person starts south of the table, away from every bookcase.
    objects = [
        {"name": "bookcase", "category": "shelf", "position": [*shelf_xy, 0.0], "yaw": yaw, "static": True},
        {"name": "box", "category": "small_box", "position": [*shelf_xy, 1.2], "yaw": yaw},
        {"name": "side_table", "category": "small_table", "position": [3.0, 2.6, 0.0]},
    ]
    scene = make_scene(tmp_path, objects, human=(3.0, 0.6))
    smap = solve_scene_map(scene, program([on("box", "side_table")]))
    pose = smap.poses["box"]
    # The box's front (+y in its frame) faced the room, the side it is picked up by.
    picked_face = facing_vector(pose.yaw_rad)
    toward_shelf = np.asarray(shelf_xy) - pose.xy
    assert picked_face @ toward_shelf / np.linalg.norm(toward_shelf) > 0.95
    assert any("turned" in n and "box" in n for n in smap.notes)


def test_a_table_set_beside_something_is_lined_up_by_the_nearest_quarter_turn(tmp_path):
    # A sideboard at yaw 90 by the east wall: a table at yaw 0 put next to it stays at 0 (lined up
    # with it across, not turned a quarter round to match it); beside an armchair at -120 a table
    # at 10 goes to -30 (of -120 + k 90, the nearest to 10), while a box or a chair takes the
    # armchair's yaw (only tables are lined up so).
    objects = [
        {"name": "sideboard", "category": "shelf", "position": [5.8, 2.5, 0.0], "yaw": 90, "static": True},
        {"name": "table", "category": "large_table", "position": [2.5, 2.5, 0.0], "yaw": 0},
        {"name": "armchair", "category": "white_chair", "position": [1.5, 4.0, 0.0], "yaw": -120},
        {"name": "box", "category": "small_box", "position": [3.5, 0.8, 0.0], "yaw": 10},
        {"name": "side_table", "category": "small_table", "position": [3.0, 4.3, 0.0], "yaw": 10},
        {"name": "chair", "category": "wood_chair", "position": [1.0, 1.0, 0.0], "yaw": 0},
    ]
    scene = make_scene(tmp_path, objects, human=(3.0, 1.5))
    deg = lambda smap, n: math.degrees(wrap(smap.poses[n].yaw_rad))  # noqa: E731
    smap = solve_scene_map(scene, program([adj("table", "sideboard", "left", 0.2)]))
    assert deg(smap, "table") == pytest.approx(0.0, abs=1e-6)
    smap = solve_scene_map(scene, program([adj("side_table", "armchair", "left", 0.2)]))
    assert deg(smap, "side_table") == pytest.approx(-30.0, abs=1e-6)
    smap = solve_scene_map(scene, program([adj("box", "armchair", "left", 0.2)]))
    assert deg(smap, "box") == pytest.approx(-120.0, abs=1e-6)
    smap = solve_scene_map(scene, program([adj("chair", "armchair", "left", 0.2)]))
    assert deg(smap, "chair") == pytest.approx(-120.0, abs=1e-6)
