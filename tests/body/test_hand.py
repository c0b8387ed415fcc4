"""Hand surface points, palm side, mirroring, fingertips and reference finger poses."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hoigen.body.hand import (
    HAND_POSE_NAMES,
    finger_tips,
    hand_normals_world,
    hand_points,
    hand_points_world,
    hand_pose,
    mirror_hand_pose,
    mirror_pose_hand,
    reference_pose_hand,
)
from hoigen.body.skeleton import default_body, standing_root_orient, standing_trans
from hoigen.conventions import FINGER_CHAINS, JOINT_INDEX, WRIST
from hoigen.geometry.rotations import axis_angle_to_matrix

J = JOINT_INDEX


@pytest.fixture(scope="module")
def body():
    return default_body(dtype=torch.float64)


@pytest.fixture(scope="module")
def left(body):
    return hand_points(body, "left")


def _hand_joints(side):
    return {WRIST[side], *(j for chain in FINGER_CHAINS[side].values() for j in chain)}


def _rest_fk(body, pose_hand=None):
    return body.fk(torch.zeros(3, dtype=torch.float64), torch.zeros(3, dtype=torch.float64),
                   torch.zeros(63, dtype=torch.float64), pose_hand)  # fmt: skip


def _dist_to_segments(p, a, b):
    ab = b - a
    t = (((p[:, None] - a[None]) * ab[None]).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(
        0, 1
    )
    return (p[:, None] - (a[None] + t[..., None] * ab[None])).norm(dim=-1)


def test_hand_points_lie_on_the_outer_surface_of_the_hand(body, left):
    n = len(left.points)
    assert 300 <= n <= 600
    assert left.points.shape == left.normals.shape == (
        n,
        3,
    ) and left.joint.shape == left.palm.shape == (n,)
    assert set(left.joint.tolist()) <= _hand_joints("left")
    assert len(set(left.joint.tolist())) == 16  # the wrist (palm) and all 15 finger joints
    joints, R = _rest_fk(body)
    world = hand_points_world(left, joints, R)
    start, end = body.capsules.world(joints, R)
    hand_caps = [i for i, j in enumerate(body.capsules.joint.tolist()) if j in _hand_joints("left")]
    signed = (
        _dist_to_segments(world, start[hand_caps], end[hand_caps]) - body.capsules.radius[hand_caps]
    )
    # On one capsule's surface (signed distance 0) and inside none (beyond a 0.1 mm tolerance).
    assert (signed.min(1).values <= 1e-9).all()
    assert (signed >= -1e-4 - 1e-9).all()
    assert torch.allclose(left.normals.norm(dim=-1), torch.ones(n, dtype=torch.float64))


def test_palm_points_face_the_palm_side(body, left):
    """Convention: at rest both palms face -y (down in the T-pose)."""
    palm = left.palm
    assert 80 <= int(palm.sum()) <= len(palm) - 80
    assert (left.normals[palm, 1] < -0.49).all()
    assert (left.normals[~palm, 1] > -0.51).all()
    # Standing facing +y the body's -y is the world's -z: the palms face the floor.
    trans = torch.tensor(standing_trans(np.zeros(2), body))
    root = torch.tensor(standing_root_orient(0.0))
    joints, R = body.fk(trans, root, torch.zeros(63, dtype=torch.float64))
    n_world = hand_normals_world(left, R)
    assert (n_world[palm, 2] < -0.49).all()
    # Turning the forearm over (180 deg about the arm's x axis) turns the palm up.
    pose = torch.zeros(63, dtype=torch.float64)
    pose[3 * (J["left_wrist"] - 1)] = np.pi
    joints, R = body.fk(trans, root, pose)
    assert (hand_normals_world(left, R)[palm, 2] > 0.49).all()
    # Palm points sit on the palm side of the wrist's own capsules.
    wrist = J["left_wrist"]
    joints, R = _rest_fk(body)
    on_palm = (left.joint == wrist) & palm
    assert (hand_points_world(left, joints, R)[on_palm, 1] < joints[wrist, 1]).all()


def test_hand_points_move_rigidly_with_their_joints(body, left):
    rng = np.random.default_rng(0)
    pose_hand = torch.tensor(rng.normal(0, 0.4, 90))
    joints0, R0 = _rest_fk(body)
    joints1, R1 = _rest_fk(body, pose_hand)
    p0 = hand_points_world(left, joints0, R0)
    p1 = hand_points_world(left, joints1, R1)
    d0 = (p0 - joints0[left.joint]).norm(dim=-1)
    d1 = (p1 - joints1[left.joint]).norm(dim=-1)
    assert torch.allclose(d0, d1)
    assert not torch.allclose(p0, p1)
    # Numpy in, numpy out.
    p_np = hand_points_world(left, joints1.numpy(), R1.numpy())
    assert isinstance(p_np, np.ndarray) and np.allclose(p_np, p1.numpy())


def test_right_hand_points_mirror_the_left(body, left):
    right = hand_points(body, "right")
    assert torch.allclose(
        right.points, left.points * torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)
    )
    assert torch.equal(right.palm, left.palm)
    # Wrist 20 -> 21, finger joints 25..39 -> 40..54.
    expected = torch.where(left.joint == WRIST["left"], WRIST["right"], left.joint + 15)
    assert torch.equal(right.joint, expected)


def test_mirrored_hand_pose_gives_mirrored_fingers(body):
    rng = np.random.default_rng(3)
    left_pose = rng.normal(0, 0.5, 45)
    right_pose = mirror_hand_pose(left_pose)
    assert np.allclose(right_pose.reshape(15, 3), left_pose.reshape(15, 3) * [1, -1, -1])
    assert np.allclose(mirror_hand_pose(right_pose), left_pose)
    joints, _ = _rest_fk(body, torch.tensor(np.concatenate([left_pose, right_pose])))
    for f, chain in FINGER_CHAINS["left"].items():
        for jl, jr in zip(chain, FINGER_CHAINS["right"][f]):
            rel_l = (joints[jl] - joints[WRIST["left"]]).numpy()
            rel_r = (joints[jr] - joints[WRIST["right"]]).numpy()
            assert np.allclose(rel_r, rel_l * [-1, 1, 1], atol=1e-9)
    tips = finger_tips(body, *_rest_fk(body, torch.tensor(np.concatenate([left_pose, right_pose]))))
    rel_l = tips[:5] - joints[WRIST["left"]]
    rel_r = tips[5:] - joints[WRIST["right"]]
    assert torch.allclose(rel_r, rel_l * torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64))
    # Both hands: sides swap, torch keeps torch.
    both = torch.tensor(np.concatenate([left_pose, np.zeros(45)]))
    swapped = mirror_pose_hand(both)
    assert isinstance(swapped, torch.Tensor)
    assert (
        torch.allclose(swapped[45:], torch.tensor(right_pose))
        and float(swapped[:45].abs().sum()) == 0.0
    )


def test_fingertips_sit_beyond_the_distal_joints(body):
    joints, R = _rest_fk(body)
    tips = finger_tips(body, joints, R, side="left")
    assert tips.shape == (5, 3)
    index3, tip_offset = J["left_index3"], body.extra_points["left_index_tip"][1]
    assert torch.allclose(tips[0], joints[index3] + tip_offset)
    wrist = joints[WRIST["left"]]
    middle_length = float((tips[1] - wrist).norm())
    assert 0.17 < middle_length < 0.20  # wrist to middle fingertip of a 1.70 m adult
    assert (tips[:4, 0] > joints[J["left_middle1"], 0]).all()


def test_reference_poses_curl_the_fingers_toward_the_palm(body):
    assert HAND_POSE_NAMES == ("open", "relaxed", "closed")
    assert np.allclose(hand_pose(body, "left", "open"), 0.0)
    for side in ("left", "right"):
        other = "right" if side == "left" else "left"
        assert np.allclose(
            hand_pose(body, side, "closed"), mirror_hand_pose(hand_pose(body, other, "closed"))
        )
    palm_centre = {}
    spread = {}
    for name in HAND_POSE_NAMES:
        pose = torch.tensor(reference_pose_hand(body, name))
        joints, R = _rest_fk(body, pose)
        tips = finger_tips(body, joints, R, side="left")
        centre = 0.5 * (joints[WRIST["left"]] + joints[J["left_middle1"]])
        palm_centre[name] = float((tips[:4] - centre).norm(dim=-1).mean())
        spread[name] = float(tips[:4, 1].mean() - joints[WRIST["left"], 1])
    assert palm_centre["closed"] < palm_centre["relaxed"] < palm_centre["open"]
    assert spread["closed"] < -0.02  # curled fingers end below (palm side of) the wrist


def test_closed_fingers_bend_about_their_flexion_axes(body):
    pose = hand_pose(body, "left", "closed").reshape(15, 3)
    R = axis_angle_to_matrix(pose)
    bone = np.array([1.0, 0.0, 0.0])  # a left finger at rest
    bent = R[3] @ bone  # middle1
    assert bent[1] < -0.9  # 85 deg toward -y


def test_the_hand_model_is_kept_on_the_body_and_poses_like_the_full_fk(body):
    from hoigen.body.hand import hand_model, hand_points_from_angles

    model = hand_model(body, "left")
    assert hand_model(body, "left") is model and hand_points(body, "left") is hand_points(body, "left")
    assert hand_model(body.to(dtype=torch.float32), "left") is not model
    # The wrist-posed hand at the closed pose puts its points where the whole-body FK does.
    pose = hand_pose(body, "left", "closed")
    angles = (pose.reshape(15, 3) * model.axes).sum(-1)
    pose_hand = torch.zeros(90, dtype=torch.float64)
    pose_hand[:45] = torch.tensor(pose)
    joints, R = _rest_fk(body, pose_hand)
    full = hand_points_world(hand_points(body, "left"), joints, R).numpy()
    w = WRIST["left"]
    local = hand_points_from_angles(model, angles, R[w].numpy(), joints[w].numpy())
    np.testing.assert_allclose(local, full, atol=1e-9)
    # ... and in torch, differentiably.
    a = torch.tensor(angles, requires_grad=True)
    pts = hand_points_from_angles(model, a, R[w], joints[w])
    np.testing.assert_allclose(pts.detach().numpy(), local, atol=1e-12)
    pts[:, 1].sum().backward()
    assert a.grad is not None and torch.isfinite(a.grad).all()
