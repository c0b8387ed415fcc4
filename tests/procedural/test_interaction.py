"""Interaction blocks: grasp choice per kind of object, and reach / lift / put down / release on
the default body meeting the quality bounds (metrics.contact, metrics.motion)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hoigen.body.hand import hand_points, hand_points_world
from hoigen.body.skeleton import default_body
from hoigen.geometry.rotations import rot_z
from hoigen.io.motion import motion_from_params
from hoigen.metrics.contact import hand_object_distances, motion_quality, object_moves_only_in_contact
from hoigen.clip import concat
from hoigen.procedural.interaction import Manipulation, grasp_style, plan_grasp, standing_pose
from hoigen.procedural.posture import clip_fk, standing_state
from hoigen.scene.catalog import CATEGORIES, catalog_mesh, support_top


@pytest.fixture(scope="module")
def body():
    return default_body()


def _grasp(body, category, toward=(0.0, -1.0), **kw):
    size = np.array(CATEGORIES[category].default_size)
    top = support_top(category)
    return plan_grasp(body, catalog_mesh(category), size, category, np.array(toward),
                      support_z_m=None if top is None else top.height_m, **kw)


def test_boxes_take_two_hands_on_opposite_faces_poles_one(body):
    assert grasp_style("large_box", CATEGORIES["large_box"].default_size) == "two_hand"
    assert grasp_style("floor_lamp", CATEGORIES["floor_lamp"].default_size) == "one_hand"
    assert grasp_style("box", (0.1, 0.1, 1.2)) == "one_hand"  # tall and thin by shape
    g = _grasp(body, "large_box")
    assert g.sides == ("left", "right")
    nl, nr = g.hand("left").normal, g.hand("right").normal
    assert nl @ nr < -0.95  # opposite faces
    # Standing on the -y side (where the person comes from), facing +y: left hand on the -x face.
    assert abs(g.facing_rad) < 1e-6 and nl[0] < -0.9
    for h in g.hands:
        assert h.penetration_m <= 0.0025 and h.gap_m <= 0.005
        palm_in = h.wrist_R @ np.array([0.0, -1.0, 0.0])  # palms face into the object
        assert palm_in @ h.normal < -0.9
    lamp = _grasp(body, "floor_lamp", side="left")
    assert lamp.sides == ("left",) and lamp.style == "one_hand"
    # The wide table is taken by its narrow ends' long faces (hands 0.9 m apart, not 1.6 m).
    table = _grasp(body, "large_table", toward=(-1.0, 0.0))
    spread = abs(table.hand("left").wrist_t - table.hand("right").wrist_t)
    assert spread[1] > 0.8 and spread[0] < 0.1


def test_low_objects_are_reached_by_bending_high_ones_by_the_arms(body):
    g = _grasp(body, "small_box")
    _, _, bend_floor = standing_pose(g, body, np.zeros(3), 0.0)
    _, _, bend_table = standing_pose(g, body, np.array([0.0, 0.0, 0.75]), 0.0)
    assert bend_floor >= 0.7 and bend_table <= 0.1


def _run(body, category, start_t, goal_t, goal_yaw):
    mesh = catalog_mesh(category)
    g = _grasp(body, category)
    xy, yaw, _ = standing_pose(g, body, start_t, 0.0)
    start = standing_state(body, xy, yaw)
    m = Manipulation(body, category, mesh, g, np.asarray(start_t, float), np.eye(3))
    c1 = m.reach(start)
    c2 = m.lift(c1)
    # Put down in place (a short shift and turn) so that no walk is needed here.
    c3 = m.put_down(c2, goal_t, rot_z(goal_yaw))
    c4 = m.release(c3)
    return concat([start, c1, c2, c3, c4]), mesh, m


@pytest.mark.parametrize("category,start_z,goal", [
    ("large_box", 0.0, ([0.0, 0.06, 0.0], 0.15)),  # from the floor back to the floor
    ("small_box", 0.0, ([0.05, 0.0, 0.45], -0.1)),  # from the floor onto a low table top
    ("floor_lamp", 0.0, ([0.0, 0.05, 0.0], 0.3)),  # one hand
])
def test_manipulation_meets_the_quality_bounds(body, category, start_z, goal):
    goal_t, goal_yaw = np.array(goal[0]), goal[1]
    clip, mesh, m = _run(body, category, np.array([0.0, 0.0, start_z]), goal_t, goal_yaw)
    joints, G = clip_fk(body, clip)
    ot, oR = clip.objects[category]
    held = clip.contacts[:, :2] > 0.5
    assert held.any(axis=1).sum() > 30
    # during contact the palm touches the object: penetration <= 5 mm, gap <= 1 cm
    for k, side in enumerate(("left", "right")):
        if not held[:, k].any():
            continue
        hp = hand_points(body, side)
        f = held[:, k]
        pen, gap = hand_object_distances(hand_points_world(hp, joints[f], G[f]), hp.palm.numpy(), mesh, ot[f], oR[f])
        assert pen.max() <= 0.005 and gap.max() <= 0.01
    # the object moves only while held, and ends exactly at the goal, resting on its support
    assert len(object_moves_only_in_contact(ot, oR, held)) == 0
    assert np.linalg.norm(ot[-1] - goal_t) < 1e-6
    assert abs(math.remainder(math.atan2(oR[-1][1, 0], oR[-1][0, 0]) - goal_yaw, 2 * math.pi)) < 1e-6
    assert abs(float((mesh.vertices @ oR[-1].T + ot[-1])[:, 2].min()) - goal_t[2]) < 0.005
    # feet planted and above the floor, joint speeds human, no pops (metrics.motion_quality)
    motion = motion_from_params(body, clip.trans, clip.root_orient, clip.pose_body, clip.pose_hand, clip.contacts,
                                [category], ot[None], oR[None])
    geom = SimpleNamespace(mesh=mesh, support=None)
    q = motion_quality(motion, body, {category: geom}, goals={category: (goal_t, goal_yaw)})
    assert q.problems() == []
    assert q.foot_slide_m_per_contact_frame < 0.005 and q.min_foot_height_m > -0.005
    assert q.goal_errors[category][0] <= 0.05 and q.goal_errors[category][1] <= 10.0


def test_fingers_close_before_contact_and_open_after_release(body):
    clip, _, m = _run(body, "large_box", np.zeros(3), np.array([0.0, 0.05, 0.0]), 0.0)
    held = np.flatnonzero(clip.contacts[:, 1] > 0.5)
    g, r = held[0], held[-1]
    grasp_pose = m.grasp.hand("right").pose
    right = clip.pose_hand[:, 45:]
    np.testing.assert_allclose(right[g:r + 1], np.broadcast_to(grasp_pose, (r - g + 1, 45)), atol=1e-9)
    rest = right[0]
    assert np.abs(right[g - 20] - rest).max() < 1e-9  # still at rest 0.67 s before the grasp
    assert np.abs(right[-1] - rest).max() < 1e-9  # open again at the end


def test_a_grasp_planned_on_the_objects_kept_sdf_is_the_same(body):
    from hoigen.procedural.sequence import ObjectInfo
    from hoigen.scene import object_geometry, parse_scene

    scene = parse_scene({"name": "t", "room": {"size": [6.0, 5.0]}, "human": {"position": [0.5, 0.5], "yaw": 0},
                         "objects": [{"name": "t", "category": "small_table", "position": [3.0, 2.5, 0.0]}]})
    geo = object_geometry(scene, "t")
    info = ObjectInfo.from_geometry(geo)
    assert info.sdf is geo.sdf
    kept = _grasp(body, "small_table", sdf=info.sdf)
    own = _grasp(body, "small_table")
    for side in own.sides:
        a, b = kept.hand(side), own.hand(side)
        assert np.array_equal(a.wrist_R, b.wrist_R) and np.array_equal(a.wrist_t, b.wrist_t)
        assert np.array_equal(a.pose, b.pose)
