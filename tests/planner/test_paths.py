"""Occupancy grid + A*: detours around obstacles, spacing, snapping, blocked goals, and the grid
following the plan."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely

from hoigen.errors import PlanError
from hoigen.planner.paths import (
    astar,
    build_grid,
    carry_path,
    line_of_sight,
    path_length,
    plan_paths,
)
from hoigen.planner.relations import RelationProgram
from hoigen.planner.solver import scene_bodies, solve_scene_map, start_poses
from hoigen.scene import load_scene


def make_scene(tmp_path, objects, room=(10.0, 10.0), human=(1.0, 1.0)):
    data = {"name": "paths", "room": {"size": list(room)},
            "human": {"position": list(human), "yaw": 0}, "objects": objects}
    path = tmp_path / "paths.json"
    path.write_text(json.dumps(data))
    return load_scene(path)


WALL = {"name": "wall", "category": "box", "size": [0.3, 6.0, 1.0], "position": [5.0, 5.0, 0], "yaw": 0,
        "static": True}


def assert_good_path(grid, path, start, goal):
    path = np.asarray(path)
    assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert steps.max() <= 1.0 + 1e-9
    for a, b in zip(path, path[1:]):
        assert line_of_sight(grid, a, b)


def test_astar_goes_around_an_obstacle(tmp_path):
    scene = make_scene(tmp_path, [WALL])
    grid = build_grid(scene, start_poses(scene), clearance_m=0.3)
    path = carry_path(grid, (2.0, 5.0), (8.0, 5.0), snap_radius_m=0.5)
    assert_good_path(grid, path, (2.0, 5.0), (8.0, 5.0))
    # The wall spans y 2..8 (inflated 1.7..8.3): the detour is much longer than 6 m ...
    length = path_length(path)
    assert length > 2 * math.hypot(3.0, 3.3) - 0.1
    # ... but close to the shortest one around an end of the wall.
    assert length < 2 * math.hypot(3.15, 3.35) + 0.3
    inflated = scene_bodies(scene)["wall"].footprint_at((5.0, 5.0), 0.0).buffer(0.3)
    assert not any(inflated.contains(shapely.Point(p)) for p in path)


def test_straight_line_in_an_empty_room(tmp_path):
    scene = make_scene(tmp_path, [WALL])
    grid = build_grid(scene, start_poses(scene), clearance_m=0.3)
    path = carry_path(grid, (1.0, 9.0), (9.0, 9.0), snap_radius_m=0.5)
    assert path_length(path) == pytest.approx(8.0, abs=1e-6)
    assert len(path) == 9  # resampled every metre


def test_astar_is_optimal_on_an_open_grid():
    blocked = np.zeros((40, 60), dtype=bool)
    cells = astar(blocked, (5, 5), goal=(30, 50))
    moves = np.abs(np.diff(np.array(cells), axis=0)).sum(axis=1)
    cost = np.where(moves == 2, math.sqrt(2), 1.0).sum()
    assert cost == pytest.approx(25 * math.sqrt(2) + 20)  # octile distance
    blocked[:, 30] = True
    assert astar(blocked, (5, 5), goal=(30, 50)) is None


def test_a_start_inside_an_inflated_obstacle_is_snapped(tmp_path):
    scene = make_scene(tmp_path, [WALL])
    grid = build_grid(scene, start_poses(scene), clearance_m=0.3)
    start = (5.3, 5.0)  # 0.15 m from the wall: inside its clearance
    path = carry_path(grid, start, (8.0, 5.0), snap_radius_m=0.5)
    assert np.allclose(path[0], start)
    assert all(grid.is_free_xy(p) for p in path[1:])


def test_an_enclosed_object_is_a_plan_error_naming_step_and_object(tmp_path):
    pen = [
        {"name": "north", "category": "box", "size": [2.0, 0.3, 1.0], "position": [5.0, 6.15, 0], "static": True},
        {"name": "south", "category": "box", "size": [2.0, 0.3, 1.0], "position": [5.0, 3.85, 0], "static": True},
        {"name": "east", "category": "box", "size": [0.3, 2.0, 1.0], "position": [6.15, 5.0, 0], "static": True},
        {"name": "west", "category": "box", "size": [0.3, 2.0, 1.0], "position": [3.85, 5.0, 0], "static": True},
        {"name": "chair", "category": "wood_chair", "position": [5.0, 5.0, 0], "yaw": 0},
        {"name": "door", "category": "door", "position": [1.0, 9.9, 0], "yaw": 180, "static": True},
    ]
    scene = make_scene(tmp_path, pen)
    prog = RelationProgram.model_validate({
        "relations": [{"relation": "adjacent", "object": "chair", "reference": "door",
                       "direction": "front", "distance": 1.0}],
        "plan": [{"object": "chair", "action": "lift the chair, move the chair, put down the chair"}],
    })
    smap = solve_scene_map(scene, prog)
    with pytest.raises(PlanError, match=r"Step 1 \(chair\): no collision-free .* enclosed by") as err:
        plan_paths(scene, smap, list(prog.plan))
    assert "north" in str(err.value) and "west" in str(err.value)


def test_the_grid_follows_the_plan(tmp_path):
    objects = [
        {"name": "box", "category": "large_box", "position": [8.0, 2.0, 0], "yaw": 0},
        {"name": "chair", "category": "wood_chair", "position": [8.0, 8.0, 0], "yaw": 0},
        {"name": "shelf", "category": "shelf", "position": [5.0, 9.8, 0], "yaw": 180, "static": True},
    ]
    scene = make_scene(tmp_path, objects, human=(1.0, 5.0))
    prog = RelationProgram.model_validate({
        "relations": [
            # The box goes right between the human and the chair.
            {"relation": "adjacent", "object": "box", "reference": "shelf", "direction": "front", "distance": 4.3},
            {"relation": "adjacent", "object": "chair", "reference": "shelf", "direction": "front", "distance": 0.5},
        ],
        "plan": [{"object": "box", "action": "a"}, {"object": "chair", "action": "b"}],
    })
    smap = solve_scene_map(scene, prog)
    paths = plan_paths(scene, smap, list(prog.plan))
    assert np.allclose(paths[1].approach_path[0], paths[0].stand_end)
    box_goal = scene_bodies(scene)["box"].footprint_at(smap.poses["box"].xy, smap.poses["box"].yaw_rad)
    for a, b in zip(paths[1].approach_path, paths[1].approach_path[1:]):
        assert not shapely.LineString([a, b]).intersects(box_goal)
    for sp in paths:
        for path in (sp.approach_path, sp.carry_path):
            assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() <= 1.0 + 1e-9
    # Approach ends within reach of the object's start footprint.
    chair_start = scene_bodies(scene)["chair"].footprint_at((8.0, 8.0), 0.0)
    assert 0.3 <= chair_start.distance(shapely.Point(paths[1].stand_start)) <= 0.6
