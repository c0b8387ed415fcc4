"""Body-scene clearance of the procedural generator, on scenes built so that the naive way fails:
a box in the middle of a wide table (the naive reach puts the belly into the tabletop and the
naive walk goes through the table), and a walk whose straight line crosses an object that an
earlier step put there. Depths are checked
with trimesh's own signed distance on the capsules, not with the generator's clearance code."""

import numpy as np
import pytest
import trimesh

from hoigen.body.skeleton import default_body
from hoigen.procedural.clearance import Furniture, Obstacle
from hoigen.procedural.interaction import POSTURES, choose_posture
from hoigen.procedural.posture import clip_fk, standing_state
from hoigen.procedural.sequence import ObjectInfo, interaction_sequence
from hoigen.scene import object_geometry
from hoigen.scene.schema import parse_scene


@pytest.fixture(scope="module")
def body():
    return default_body()


TABLE_SCENE = {
    "name": "wide table",
    "room": {"size": [5.0, 5.0]},
    "human": {"position": [2.5, 0.6], "yaw": 0},
    "objects": [
        {"name": "table", "category": "large_table", "position": [2.5, 2.5, 0.0], "yaw": 0},
        {"name": "box", "category": "small_box", "position": [2.5, 2.5, 0.75], "yaw": 0},
    ],
}


def _capsule_depth(body, clip, mesh_world: trimesh.Trimesh, skip_joints=()) -> float:
    """Deepest point of the capsules' axes + radius inside the mesh, by trimesh (metres)."""
    joints, G = clip_fk(body, clip)
    start, end = body.capsules.world(joints, G)
    radius = body.capsules.radius.numpy().astype(float)
    keep = ~np.isin(body.capsules.joint.numpy(), list(skip_joints))
    w = np.linspace(0.0, 1.0, 7)[:, None]
    worst = -np.inf
    for t in range(0, clip.num_frames, 3):
        pts = (start[t, keep][:, None] + (end[t, keep] - start[t, keep])[:, None] * w[None]).reshape(-1, 3)
        r = np.repeat(radius[keep], len(w))
        lo, hi = mesh_world.bounds
        near = np.all((pts > lo - 0.12) & (pts < hi + 0.12), axis=1)
        if near.any():
            d = trimesh.proximity.signed_distance(mesh_world, pts[near]) + r[near]  # > 0: inside
            worst = max(worst, float(d.max()))
    return worst


def test_furniture_depth_of_spheres_against_a_box_has_the_known_answer():
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    box.apply_translation((0.0, 0.0, 0.5))  # bottom-centre origin, like scene objects
    geom = type("G", (), {"name": "cube", "mesh": box, "sdf": None})()
    from hoigen.scene.mesh import MeshSDF

    geom.sdf = MeshSDF(box)
    f = Furniture((Obstacle.of(geom, np.array([2.0, 0.0, 0.0]), 0.0),))
    pts = np.array([[2.0, 0.0, 1.05], [2.0, 0.0, 0.9], [2.0, 0.0, 3.0], [-5.0, 0.0, 0.5]])
    d = f.depth(pts, 0.1)
    assert d[0] == pytest.approx(0.05, abs=1e-6)  # 5 cm above the top, radius 10 cm
    assert d[1] == pytest.approx(0.2, abs=1e-6)  # 10 cm inside
    assert d[2] == -np.inf  # 2 m above: pruned by the box, nothing to touch
    assert d[3] == -np.inf  # pruned: far from every obstacle
    assert not Furniture() and (Furniture().depth(pts) == -np.inf).all()


def test_posture_follows_the_height_and_varies_across_seeds(body):
    H = body.height_m
    assert choose_posture(body, 0.95 * 0.47 * H) in ("stoop", "half_squat")
    floor = {choose_posture(body, 0.05, 2.0, np.random.default_rng(s)) for s in range(40)}
    assert floor == {"squat", "half_squat"}  # nobody reaches the floor with straight legs
    low = {choose_posture(body, 0.2 * H, 2.0, np.random.default_rng(s)) for s in range(60)}
    assert low == set(POSTURES)
    heavy = {choose_posture(body, 0.05, 25.0, np.random.default_rng(s)) for s in range(40)}
    assert heavy <= {"squat", "half_squat"}  # nobody stoops for a heavy thing on the floor


def test_box_in_the_middle_of_a_wide_table_is_reached_without_entering_it(body, tmp_path):
    scene = parse_scene(TABLE_SCENE, tmp_path)
    table = object_geometry(scene, "table")
    box = object_geometry(scene, "box")
    t_table = np.array([2.5, 2.5, 0.0])
    furniture = Furniture((Obstacle.of(table, t_table, 0.0),))
    start = standing_state(body, np.array([2.5, 0.6]), 0.0)
    goal = np.array([1.0, 1.0, 0.0])
    res = interaction_sequence(body, start, ObjectInfo.from_geometry(box), np.array([2.5, 2.5, 0.75]), 0.0,
                               goal, 0.0, rng=np.random.default_rng(0), furniture=furniture,
                               start_keep_out=table.footprint(t_table, 0.0), goal_keep_out=None,
                               room=scene.room.outline())
    # Hands reach the box (the grasp holds it) while the trunk, legs and head stay out of the table.
    hands = tuple(j for j in range(16, 55) if j not in (16, 17))  # shoulders down the arms: may touch
    depth = _capsule_depth(body, res.clip, table.posed_mesh(t_table, 0.0), skip_joints=hands)
    assert depth <= 0.02, depth
    # The object really moved to its goal.
    t_end = res.clip.objects["box"][0][-1]
    assert np.linalg.norm(t_end[:2] - goal[:2]) < 0.01


def test_walk_is_replanned_around_an_object_an_earlier_step_moved(tmp_path):
    from shapely.geometry import LineString

    from hoigen.planner.paths import HUMAN_RADIUS_M, walk_path
    from hoigen.planner.solver import Pose

    scene = parse_scene({"name": "hall", "room": {"size": [6.0, 3.0]}, "human": {"position": [0.5, 1.5], "yaw": -90},
                         "objects": [{"name": "bin", "category": "trash_can", "position": [5.5, 0.4, 0.0]}]},
                        tmp_path)
    # An earlier step put the bin right on the straight line from (0.5, 1.5) to (5.5, 1.5).
    poses = {"bin": Pose((3.0, 1.5, 0.0), 0.0)}
    path = walk_path(scene, poses, (0.5, 1.5), (5.5, 1.5))
    assert path is not None and np.allclose(path[0], (0.5, 1.5)) and np.allclose(path[-1], (5.5, 1.5))
    fp = object_geometry(scene, "bin").footprint((3.0, 1.5, 0.0), 0.0)
    assert LineString(path).distance(fp) >= HUMAN_RADIUS_M - 0.05
    # At the bin's old place the straight line would have been fine.
    straight = walk_path(scene, {"bin": Pose((5.5, 0.4, 0.0), 0.0)}, (0.5, 1.5), (5.5, 1.5))
    assert len(straight) >= 2 and LineString(straight).length < 5.2


def test_a_turn_within_the_walk_that_would_swing_into_a_box_keeps_closer_to_its_path(body):
    """Standing facing +y with a box ahead on the left, a walk to a point 2 m to the left (-x):
    the walk's usual arc (radius 0.45 m) swings the body into the box; with the box given as
    furniture it turns tighter and stays out (depth measured by trimesh)."""
    from hoigen.procedural.sequence import Approach, navigate

    box = trimesh.creation.box((0.4, 0.4, 0.5))
    box.apply_translation((0.0, 0.0, 0.25))
    where = np.array([-0.35, 0.7, 0.0])
    from hoigen.scene.mesh import MeshSDF

    furniture = Furniture((Obstacle.posed("box", box, MeshSDF(box), where, 0.0),))
    world = box.copy()
    world.apply_translation(where)
    start = standing_state(body, np.zeros(2), 0.0)
    approach = Approach(grasp=None, stand_xy=np.array([-2.0, 0.0]), stand_yaw=np.pi / 2)
    path = np.array([[0.0, 0.0], [-1.0, 0.0], [-2.0, 0.0]])
    naive = navigate(body, start, approach, path, rng=np.random.default_rng(0))
    kept = navigate(body, start, approach, path, rng=np.random.default_rng(0), furniture=furniture)
    assert _capsule_depth(body, naive, world) > 0.03  # the naive way fails
    assert _capsule_depth(body, kept, world) <= 0.02
    assert np.allclose(kept.trans[-1, :2], [-2.0, 0.0], atol=0.03)


def test_a_put_down_no_side_can_reach_does_not_make_the_pick_up_worse(body, tmp_path):
    """A box near the end of a desk against the wall, to go to the middle of a bed that no side
    reaches without the legs in the bed (the put-down stand is as deep for every side): the
    pick-up is still made from a side where the body stands clear of the desk (outside its
    footprint), not from the first side tried of those tied."""
    from shapely.geometry import Point

    from hoigen.procedural.sequence import choose_approach

    scene = parse_scene({
        "name": "bedroom", "room": {"size": [5.0, 4.5]}, "human": {"position": [3.0, 0.9], "yaw": 0},
        "objects": [{"name": "bed", "category": "bed", "position": [1.0, 3.4, 0.0], "yaw": 180},
                    {"name": "desk", "category": "desk", "position": [3.7, 4.15, 0.0], "yaw": 180},
                    {"name": "box", "category": "small_box", "position": [3.4, 4.15, 0.75], "yaw": 180}]}, tmp_path)
    geo = {n: object_geometry(scene, n) for n in ("bed", "desk", "box")}
    furniture = Furniture(tuple(Obstacle.of(geo[n], np.asarray(scene.object(n).position, float),
                                            scene.object(n).yaw_rad) for n in ("bed", "desk")))
    pi = np.pi
    approach = choose_approach(body, ObjectInfo.from_geometry(geo["box"]), np.array([3.4, 4.15, 0.75]), pi,
                               np.array([1.0, 3.385, 0.58]), pi, np.array([3.0, 0.9]),
                               room=scene.room.outline(), furniture=furniture, rng=np.random.default_rng(0))
    desk = geo["desk"].footprint(np.array([3.7, 4.15, 0.0]), pi)
    assert not desk.contains(Point(*approach.stand_xy)), approach.stand_xy
