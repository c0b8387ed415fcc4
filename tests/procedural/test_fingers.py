"""Procedural fingers: closing onto surfaces, and the rest -> grasp -> rest blends."""

import numpy as np
import pytest
import trimesh

from hoigen.body.hand import hand_model, hand_points_from_angles, hand_pose, palm_contact_point
from hoigen.body.skeleton import default_body
from hoigen.procedural.fingers import (
    blend_hand,
    close_fingers,
    finger_track,
    grasp_clearance,
)
from hoigen.procedural.interaction import wrist_rotation, wrist_rotation_thumb
from hoigen.scene.mesh import MeshSDF


@pytest.fixture(scope="module")
def body():
    return default_body()


def _palm_on(body, side, R, point, normal_out, mesh, where):
    """Wrist position that puts the open palm (middle or knuckles) 1.5 mm off the surface."""
    model = hand_model(body, side)
    t = point - R @ palm_contact_point(model, where) + normal_out * 0.0015
    sdf = MeshSDF(mesh)
    for _ in range(3):
        d = sdf(hand_points_from_angles(model, np.zeros(15), R, t))
        t = t + normal_out * (0.0015 - d.min())
    return t, sdf


def test_fingers_wrap_a_pole_and_lie_flat_on_a_face(body):
    pole = trimesh.creation.cylinder(radius=0.016, height=1.0)
    box = trimesh.creation.box((0.4, 0.4, 0.4))
    side = "right"
    # Palm facing the pole (+y), thumb up; palm flat on the box's -y face, fingers along +x.
    R_pole = wrist_rotation_thumb(side, np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    t_pole, sdf_pole = _palm_on(body, side, R_pole, np.array([0.0, -0.016, 0.0]), np.array([0.0, -1.0, 0.0]), pole,
                                "knuckles")
    R_box = wrist_rotation(side, np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0]))
    t_box, sdf_box = _palm_on(body, side, R_box, np.array([0.0, -0.2, 0.05]), np.array([0.0, -1.0, 0.0]), box,
                              "centre")
    pose_pole = close_fingers(body, side, R_pole, t_pole, pole, sdf=sdf_pole)
    pose_box = close_fingers(body, side, R_box, t_box, box, sdf=sdf_box)
    flex = lambda p: np.linalg.norm(p.reshape(15, 3)[:12], axis=1).mean()  # noqa: E731 (not the thumb)
    assert flex(pose_pole) > flex(pose_box) + 0.4  # curled around the pole, nearly flat on the face
    assert flex(pose_box) < np.radians(15)
    for pose, R, t, sdf in ((pose_pole, R_pole, t_pole, sdf_pole), (pose_box, R_box, t_box, sdf_box)):
        pen, gap = grasp_clearance(body, side, pose, R, t, sdf)
        assert pen <= 0.002 and gap <= 0.002
    # The closed fingers touch: some phalanx besides the palm is within 2 mm of the pole.
    model = hand_model(body, side)
    pts = hand_points_from_angles(model, (pose_pole.reshape(15, 3) * model.axes).sum(-1), R_pole, t_pole)
    assert sdf_pole(pts[model.point_joint >= 1]).min() < 0.002


def test_finger_track_rests_closes_holds_and_opens(body):
    rest, grasp = hand_pose(body, "left", "relaxed"), hand_pose(body, "left", "closed")
    track = finger_track(60, rest, grasp, grasp_frame=20, release_frame=40, blend_frames=10)
    np.testing.assert_allclose(track[:10], np.broadcast_to(rest, (10, 45)))
    np.testing.assert_allclose(track[20:41], np.broadcast_to(grasp, (21, 45)))
    np.testing.assert_allclose(track[51:], np.broadcast_to(rest, (9, 45)))
    steps = np.abs(np.diff(track, axis=0)).max()
    assert steps < 0.35  # smooth: no jump between frames
    b = blend_hand(rest, grasp, 5)
    np.testing.assert_allclose(b[0], rest)
    np.testing.assert_allclose(b[-1], grasp)


def test_fingers_round_a_pole_touch_it_with_their_tips(body):
    """Each finger curls all its joints at once and its outer joints go on after the base touches,
    so the distal phalanges end on a 3 cm pole; closing joint by joint from the knuckle stopped a
    straight finger across it with the tips 1-2 cm off."""
    pole = trimesh.creation.cylinder(radius=0.015, height=1.0)
    side = "left"
    R = wrist_rotation_thumb(side, np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    t, sdf = _palm_on(body, side, R, np.array([0.0, -0.015, 0.0]), np.array([0.0, -1.0, 0.0]), pole, "knuckles")
    pose = close_fingers(body, side, R, t, pole, sdf=sdf)
    model = hand_model(body, side)
    pts = hand_points_from_angles(model, (pose.reshape(15, 3) * model.axes).sum(-1), R, t)
    d = sdf(pts)
    for f in range(4):  # every finger but the thumb: its distal phalanx touches, nothing enters
        assert d[model.point_joint == 1 + 3 * f + 2].min() < 0.003
    assert d.min() > -0.002
