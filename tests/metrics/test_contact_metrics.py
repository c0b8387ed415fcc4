"""Hand-object and object-scene metrics on known geometry, and the MotionQuality summary."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from hoigen.body.skeleton import default_body
from hoigen.geometry.rotations import rot_z
from hoigen.io.motion import motion_from_params
from hoigen.metrics.contact import (
    contact_labels_from_kinematics,
    contact_precision_recall_f1,
    goal_pose_error,
    hand_object_distances,
    motion_quality,
    object_moves_only_in_contact,
    object_resting_error,
)
from hoigen.procedural.locomotion import walk
from hoigen.procedural.posture import standing_state
from hoigen.scene.objects import object_geometry
from hoigen.scene.schema import Scene

RADIUS = 0.1


@pytest.fixture(scope="module")
def sphere():
    return trimesh.creation.icosphere(subdivisions=4, radius=RADIUS)


def test_sphere_gap_and_penetration(sphere):
    T = 3
    trans = np.array([[1.0, 2.0, 0.5]] * T)
    rot = np.asarray(rot_z(np.array([0.0, 0.7, 2.0])))
    direction = np.array([0.6, 0.0, 0.8])
    # Point 0 (palm) 3 cm outside; point 1 (back of the hand) 2 cm inside at frame 1 only.
    pts = np.zeros((T, 2, 3))
    pts[:, 0] = trans + (RADIUS + 0.03) * direction
    pts[:, 1] = trans + np.array([0.0, 0.0, -0.5])  # far away
    pts[1, 1] = trans[1] + (RADIUS - 0.02) * np.array([0.0, 1.0, 0.0])
    pen, gap = hand_object_distances(pts, np.array([True, False]), sphere, trans, rot)
    np.testing.assert_allclose(gap, 0.03, atol=1e-3)
    np.testing.assert_allclose(pen, [0.0, 0.02, 0.0], atol=1e-3)
    # A palm point inside: no gap; a palm point far away: its gap is at least its box distance.
    pts[2, 0] = trans[2]
    pts[0, 0] = trans[0] + np.array([0.0, 0.0, 0.5])
    pen, gap = hand_object_distances(pts, np.array([True, False]), sphere, trans, rot)
    assert gap[2] == 0.0 and pen[2] == pytest.approx(RADIUS, abs=1e-3)
    assert 0.3 < gap[0] <= 0.4 + 1e-9


def test_contact_labels_follow_the_5cm_rule(sphere):
    T = 4
    trans = np.zeros((T, 3))
    rot = np.broadcast_to(np.eye(3), (T, 3, 3))
    top = np.array([0.0, 0.0, RADIUS])
    left = (top + np.array([0.0, 0.0, 1.0])[None] * np.array([0.04, 0.06, 0.01, 0.5])[:, None])[:, None]
    right = np.full((T, 1, 3), 1.0)
    labels = contact_labels_from_kinematics(left, right, sphere.vertices, trans, rot)
    assert labels.tolist() == [[True, False], [False, False], [True, False], [False, False]]


def test_precision_recall_f1():
    pred = np.array([1, 1, 0, 0, 1, 0])
    gt = np.array([1, 0, 0, 1, 1, 0])
    p, r, f = contact_precision_recall_f1(pred, gt)
    assert (p, r) == (pytest.approx(2 / 3), pytest.approx(2 / 3)) and f == pytest.approx(2 / 3)
    both = np.stack([pred, np.zeros(6)], 1)  # either hand counts
    assert contact_precision_recall_f1(both, gt) == (p, r, f)
    assert contact_precision_recall_f1(np.zeros(6), gt) == (0.0, 0.0, 0.0)


def test_object_moves_only_in_contact():
    T = 10
    trans = np.zeros((T, 3))
    trans[3:6, 0] = [0.1, 0.2, 0.3]  # moves at frames 3, 4, 5, 6 (back to 0 at 6)
    trans[6:, 0] = 0.3
    rot = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
    rot[8:] = rot_z(0.5)  # turns at frame 8
    contacts = np.zeros((T, 2))
    contacts[2:6, 1] = 1  # right hand on it for frames 2-5
    assert object_moves_only_in_contact(trans, rot, contacts).tolist() == [8]
    assert object_moves_only_in_contact(trans, rot, np.zeros(T)).tolist() == [3, 4, 5, 8]


def test_object_resting_error_and_goal_error():
    box = trimesh.creation.box(extents=[0.4, 0.3, 0.2])
    box.apply_translation([0, 0, 0.1])  # object frame: bottom-centre origin
    T = 4
    trans = np.array([[0, 0, 0.0], [0, 0, 0.01], [0, 0, 0.75], [0, 0, 0.74]])
    rot = np.broadcast_to(np.eye(3), (T, 3, 3))
    err = object_resting_error(box, trans, rot, np.array([0.0, 0.0, 0.75, 0.75]))
    np.testing.assert_allclose(err, [0.0, 0.01, 0.0, 0.01], atol=1e-12)
    assert object_resting_error(box, trans, rot, 0.0, rest_mask=np.array([1, 1, 0, 0], bool)).max() == \
        pytest.approx(0.01)
    pos, deg = goal_pose_error(np.array([1.0, 2.0, 0.75]), np.asarray(rot_z(np.radians(170.0))),
                               np.array([1.03, 2.04, 0.75]), np.radians(-175.0))
    assert pos == pytest.approx(0.05) and deg == pytest.approx(15.0)


@pytest.fixture(scope="module")
def body():
    return default_body()


@pytest.fixture(scope="module")
def scene_and_geometry():
    scene = Scene.model_validate({
        "name": "t", "room": {"size": [6, 6]}, "human": {"position": [1, 1], "yaw": 0},
        "objects": [{"name": "table", "category": "small_table", "position": [3.0, 3.0, 0.0], "yaw": 0},
                    {"name": "box", "category": "small_box", "position": [3.0, 3.0, 0.0], "yaw": 0}],
    })
    table = object_geometry(scene, "table")
    geoms = {"table": table, "box": object_geometry(scene, "box")}
    return scene, geoms


def test_motion_quality_of_a_procedural_walk(body, scene_and_geometry):
    _, geoms = scene_and_geometry
    start = standing_state(body, [1.0, 1.0], 0.0)
    clip = walk(body, start, np.array([[1.0, 1.0], [1.0, 2.0], [1.5, 2.4]]))
    T = clip.num_frames
    table_z = geoms["table"].support.z_m
    obj_t = np.stack([np.tile([3.0, 3.0, 0.0], (T, 1)), np.tile([3.0, 3.0, table_z], (T, 1))])
    obj_R = np.broadcast_to(np.eye(3), (2, T, 3, 3))
    motion = motion_from_params(body, clip.trans, clip.root_orient, clip.pose_body, clip.pose_hand, clip.contacts,
                                ["table", "box"], obj_t, obj_R)
    q = motion_quality(motion, body, geoms, goals={"box": (np.array([3.0, 3.0, table_z]), 0.0)})
    assert q.ok, q.problems()
    assert q.foot_slide_m_per_contact_frame < 0.005 and q.min_foot_height_m > -0.005
    assert q.hand_penetration_max_m == 0.0
    assert q.resting_error_max_m < 1e-4  # the box stands on the table top, the table on the floor
    assert q.goal_errors["box"] == pytest.approx((0.0, 0.0), abs=1e-5)
    assert q.unheld_object_motion == {"table": [], "box": []}
    assert np.isnan(q.contact_gap_mean_m) and np.isnan(q.contact_label_f1)
    assert q.as_dict()["joint_speed_violations"] == 0

    # Break it: a pop in the pelvis, a sinking foot, a box that slides away on its own.
    trans = clip.trans.copy()
    trans[40:, 2] -= 0.2
    obj_t = obj_t.copy()
    obj_t[1, 50:, 0] += 1.0
    broken = motion_from_params(body, trans, clip.root_orient, clip.pose_body, clip.pose_hand, clip.contacts,
                                ["table", "box"], obj_t, obj_R)
    q = motion_quality(broken, body, geoms)
    problems = " | ".join(q.problems())
    assert not q.ok
    assert "below the floor" in problems and "joint speeds" in problems and "box moves without a hand" in problems
    assert q.unheld_object_motion["box"] == [50]
    # Slid off the table top, the box floats at the table's height above the floor.
    assert q.resting_error_max_m == pytest.approx(table_z, abs=1e-4)
