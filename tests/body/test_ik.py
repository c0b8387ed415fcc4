"""IK: damped least squares to wrist / foot targets, and analytic two-bone IK."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hoigen.body.ik import (
    LIMBS,
    default_free_joints,
    limb_ik,
    solve_ik,
    swivel_arm,
    two_bone_ik,
    two_bone_rotations,
)
from hoigen.body.skeleton import default_body, standing_root_orient, standing_trans
from hoigen.conventions import ANKLE, FOOT, JOINT_INDEX, NUM_JOINTS, WRIST
from hoigen.geometry.rotations import axis_angle_to_matrix

J = JOINT_INDEX
T = 24
ARM_JOINTS = (J["left_shoulder"], J["left_elbow"], J["right_shoulder"], J["right_elbow"])


@pytest.fixture(scope="module")
def body():
    return default_body()


def _standing(body, T=T, yaw=0.4):
    trans = np.tile(standing_trans(np.array([1.0, 2.0]), body), (T, 1))
    root = np.tile(standing_root_orient(yaw), (T, 1))
    return trans, root, np.zeros((T, 63))


def _random_pose(joints, T, seed, scale=0.6):
    rng = np.random.default_rng(seed)
    pose = np.zeros((T, 63))
    for j in joints:
        pose[:, 3 * (j - 1) : 3 * j] = rng.normal(0, scale, (T, 3))
    return pose


def test_default_free_joints_are_the_limb_chains():
    assert default_free_joints([WRIST["left"]]) == [J["left_shoulder"], J["left_elbow"]]
    assert default_free_joints([WRIST["left"]], [WRIST["left"]]) == [
        J["left_shoulder"],
        J["left_elbow"],
        J["left_wrist"],
    ]
    assert default_free_joints([ANKLE["right"]]) == [J["right_hip"], J["right_knee"]]
    assert default_free_joints([FOOT["left"]]) == [J["left_hip"], J["left_knee"], J["left_ankle"]]


def test_ik_reaches_random_wrist_targets_and_keeps_the_rest(body):
    trans, root, pose = _standing(body)
    goal_pose = _random_pose(ARM_JOINTS, T, seed=0)  # reachable by construction
    goal, _ = body.fk(trans, root, goal_pose)
    targets = {WRIST["left"]: goal[:, WRIST["left"]], WRIST["right"]: goal[:, WRIST["right"]]}
    res = solve_ik(body, trans, root, pose, None, targets)
    assert isinstance(res.pose_body, np.ndarray) and res.pose_body.shape == (T, 63)
    joints, _ = body.fk(res.trans, res.root_orient, res.pose_body)
    for side in ("left", "right"):
        err = np.linalg.norm(joints[:, WRIST[side]] - goal[:, WRIST[side]], axis=-1)
        assert err.max() < 0.01
    assert res.position_error_m.shape == (T, 2) and res.position_error_m.max() < 0.01
    before, _ = body.fk(trans, root, pose)
    arm = {J[f"{s}_{n}"] for s in ("left", "right") for n in ("elbow", "wrist")}
    arm |= {j for j in range(25, NUM_JOINTS)}
    keep = [j for j in range(NUM_JOINTS) if j not in arm]
    assert np.abs(joints[:, keep] - before[:, keep]).max() < 1e-6
    assert np.array_equal(res.trans, trans) and np.array_equal(res.root_orient, root)


def test_ik_for_one_wrist_leaves_the_other_arm_and_legs(body):
    trans, root, pose = _standing(body)
    pose = _random_pose(ARM_JOINTS + (J["left_knee"],), T, seed=1, scale=0.3)
    before, _ = body.fk(trans, root, pose)
    shoulder, wrist = before[:, J["right_shoulder"]], before[:, WRIST["right"]]
    target = shoulder + 0.75 * (wrist - shoulder) + np.array([0.05, -0.05, 0.05])  # within reach
    res = solve_ik(body, trans, root, pose, None, {WRIST["right"]: target})
    joints, _ = body.fk(res.trans, res.root_orient, res.pose_body)
    assert np.linalg.norm(joints[:, WRIST["right"]] - target, axis=-1).max() < 0.01
    right_arm = {J["right_elbow"], J["right_wrist"], *range(40, 55)}
    others = [j for j in range(NUM_JOINTS) if j not in right_arm]
    assert np.abs(joints[:, others] - before[:, others]).max() < 1e-3
    untouched = [j for j in range(63) if j // 3 + 1 not in (J["right_shoulder"], J["right_elbow"])]
    assert np.array_equal(res.pose_body[:, untouched], pose[:, untouched])


def test_ik_matches_wrist_orientation_targets(body):
    trans, root, pose = _standing(body, T=8)
    goal_pose = _random_pose(ARM_JOINTS + (J["left_wrist"],), 8, seed=2, scale=0.5)
    goal, goal_R = body.fk(trans, root, goal_pose)
    w = WRIST["left"]
    res = solve_ik(body, trans, root, pose, None, {w: (goal[:, w], goal_R[:, w])})
    joints, R = body.fk(res.trans, res.root_orient, res.pose_body)
    assert np.linalg.norm(joints[:, w] - goal[:, w], axis=-1).max() < 0.01
    cos = (np.trace(R[:, w].swapaxes(-1, -2) @ goal_R[:, w], axis1=-2, axis2=-1) - 1) / 2
    assert np.arccos(np.clip(cos, -1, 1)).max() < 0.03
    assert res.rotation_error_rad.max() < 0.03


def test_ik_moves_feet_and_can_move_the_pelvis(body):
    trans, root, pose = _standing(body, T=6)
    before, _ = body.fk(trans, root, pose)
    ankle = ANKLE["left"]
    step = before[:, ankle] + np.array([0.15, 0.1, 0.12])
    res = solve_ik(body, trans, root, pose, None, {ankle: step})
    joints, _ = body.fk(res.trans, res.root_orient, res.pose_body)
    assert np.linalg.norm(joints[:, ankle] - step, axis=-1).max() < 0.01
    assert np.abs(joints[:, ANKLE["right"]] - before[:, ANKLE["right"]]).max() < 1e-6
    # A wrist target 30 cm beyond reach needs the pelvis to move.
    far = before[:, WRIST["left"]] + np.array([0.0, 0.0, 0.0]) - 0.3 * np.array([1.0, 0.0, 0.0])
    res = solve_ik(
        body, trans, root, pose, None, {WRIST["left"]: far}, free_joints=[], optimize_trans=True
    )
    joints, _ = body.fk(res.trans, res.root_orient, res.pose_body)
    assert np.linalg.norm(joints[:, WRIST["left"]] - far, axis=-1).max() < 0.005
    assert np.abs(res.trans - trans).max() > 0.25


def test_ik_keeps_torch_inputs_as_torch(body):
    trans, root, pose = (torch.tensor(x, dtype=torch.float32) for x in _standing(body, T=3))
    joints, _ = body.fk(trans, root, pose)
    target = joints[:, WRIST["left"]] + torch.tensor([0.0, 0.1, 0.1])
    res = solve_ik(body, trans, root, pose, None, {WRIST["left"]: target}, optimize_root=True)
    assert isinstance(res.pose_body, torch.Tensor) and res.pose_body.dtype == torch.float32
    assert float(res.position_error_m.max()) < 0.01


# --- two-bone IK --------------------------------------------------------------------------------


def test_two_bone_ik_is_exact_for_reachable_targets():
    rng = np.random.default_rng(4)
    root = rng.normal(size=(50, 3))
    direction = rng.normal(size=(50, 3))
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    l1, l2 = 0.40, 0.38
    dist = rng.uniform(abs(l1 - l2) + 0.01, l1 + l2 - 0.01, (50, 1))
    target = root + dist * direction
    pole = rng.normal(size=(50, 3))
    mid, end = two_bone_ik(root, l1, l2, target, pole)
    assert np.allclose(end, target, atol=1e-12)
    assert np.allclose(np.linalg.norm(mid - root, axis=-1), l1)
    assert np.allclose(np.linalg.norm(end - mid, axis=-1), l2)
    # The mid joint bends toward the pole.
    u = direction
    v = pole - (pole * u).sum(-1, keepdims=True) * u
    assert ((mid - root) * v).sum(-1).min() > 0
    # Torch gives the same answer.
    mid_t, end_t = two_bone_ik(torch.tensor(root), l1, l2, torch.tensor(target), torch.tensor(pole))
    assert np.allclose(mid_t.numpy(), mid) and np.allclose(end_t.numpy(), end)


def test_two_bone_ik_clamps_unreachable_targets():
    root = np.zeros(3)
    pole = np.array([0.0, 0.0, 1.0])
    mid, end = two_bone_ik(root, 0.4, 0.3, np.array([0.0, -2.0, 0.0]), pole)
    assert np.allclose(end, [0.0, -0.7, 0.0]) and np.allclose(mid, [0.0, -0.4, 0.0])
    mid, end = two_bone_ik(root, 0.4, 0.3, np.array([0.0, -0.05, 0.0]), pole)  # closer than 0.1
    assert np.allclose(end, [0.0, -0.1, 0.0])
    assert np.linalg.norm(mid) == pytest.approx(0.4) and np.linalg.norm(end - mid) == pytest.approx(
        0.3
    )


def test_two_bone_rotations_reproduce_the_positions(body):
    root_j, mid_j, end_j, rest_pole = LIMBS["right_leg"]
    off = body.rest_offsets.double().numpy()
    parent_R = axis_angle_to_matrix(np.array([0.1, -0.3, 0.2]))
    root_pos = np.array([0.2, 0.1, 0.9])
    target = root_pos + np.array([0.1, 0.2, -0.6])
    pole = np.array([0.0, 1.0, 0.2])
    mid, end = two_bone_ik(
        root_pos, np.linalg.norm(off[mid_j]), np.linalg.norm(off[end_j]), target, pole
    )
    R_root, R_mid = two_bone_rotations(
        parent_R, off[mid_j], off[end_j], rest_pole, root_pos, mid, end, pole
    )
    G_root = parent_R @ R_root
    assert np.allclose(root_pos + G_root @ off[mid_j], mid, atol=1e-9)
    assert np.allclose(mid + G_root @ R_mid @ off[end_j], end, atol=1e-9)


@pytest.mark.parametrize("limb", ["left_leg", "right_arm"])
def test_limb_ik_places_the_end_joint_and_keeps_its_orientation(body, limb):
    trans, root, pose = _standing(body, T=4, yaw=-0.8)
    before, R_before = body.fk(trans, root, pose)
    root_j, mid_j, end_j, _ = LIMBS[limb]
    facing = R_before[:, 0] @ np.array([0.0, 0.0, 1.0])
    if limb == "left_leg":
        target = before[:, end_j] + 0.2 * facing + np.array([0.0, 0.0, 0.15])  # a step up
        pole = facing
    else:
        target = before[:, root_j] + 0.3 * facing - np.array([0.0, 0.0, 0.25])  # reach forward
        pole = -facing
    new_pose = limb_ik(body, limb, trans, root, pose, target, pole)
    joints, R = body.fk(trans, root, new_pose)
    assert np.abs(joints[:, end_j] - target).max() < 1e-5
    assert np.allclose(R[:, end_j], R_before[:, end_j], atol=1e-6)
    # The mid joint bends toward the pole and nothing outside the limb moved.
    line_mid = 0.5 * (joints[:, root_j] + joints[:, end_j])
    assert ((joints[:, mid_j] - line_mid) * pole).sum(-1).min() > 0.02
    limb_joints = {mid_j, end_j}
    if limb == "left_leg":
        limb_joints |= {FOOT["left"]}
    else:
        limb_joints |= set(range(40, 55))
    others = [j for j in range(NUM_JOINTS) if j not in limb_joints]
    assert np.abs(joints[:, others] - before[:, others]).max() < 1e-9


def test_swivel_arm_swings_the_elbow_round_the_shoulder_wrist_line_and_keeps_the_hand(body):
    """An arm bent 90 deg at the elbow, swivelled by 0.5 rad: the hand (wrist and fingertips)
    keeps its world pose exactly, the shoulder, elbow and wrist stay as far apart, the elbow stays
    as far from the shoulder-wrist line and turns about it by exactly 0.5 rad (right-handed,
    shoulder to wrist); nothing but the right arm's shoulder and wrist joints change."""
    pose = np.zeros((2, 63))
    pose[:, (J["right_elbow"] - 1) * 3 + 1] = np.pi / 2
    pose[:, (J["right_shoulder"] - 1) * 3 + 2] = 0.4
    tr, ro = np.zeros((2, 3)), np.array([[0.0, 0.0, 0.3], [0.2, 0.1, -0.5]])
    out = swivel_arm(body, tr, ro, pose, "right", np.array([0.5, -0.5]))
    j0, G0 = (np.asarray(x, float) for x in body.fk(tr, ro, pose, None))
    j1, G1 = (np.asarray(x, float) for x in body.fk(tr, ro, out, None))
    sh, el, wr, tip = J["right_shoulder"], J["right_elbow"], J["right_wrist"], J["right_middle3"]
    np.testing.assert_allclose(j1[:, [wr, tip]], j0[:, [wr, tip]], atol=1e-9)
    np.testing.assert_allclose(G1[:, wr], G0[:, wr], atol=1e-9)
    np.testing.assert_allclose(j1[:, sh], j0[:, sh], atol=1e-12)
    axis = (j0[:, wr] - j0[:, sh]) / np.linalg.norm(j0[:, wr] - j0[:, sh], axis=-1, keepdims=True)
    for t, want in enumerate((0.5, -0.5)):
        a, b = j0[t, el] - j0[t, sh], j1[t, el] - j1[t, sh]
        a, b = a - axis[t] * (a @ axis[t]), b - axis[t] * (b @ axis[t])  # off the line
        assert np.linalg.norm(a) > 0.05 and abs(np.linalg.norm(a) - np.linalg.norm(b)) < 1e-9
        got = np.arctan2(np.cross(a, b) @ axis[t], a @ b)
        assert abs(got - want) < 1e-9, (got, want)
    changed = np.flatnonzero(np.abs(out - pose).reshape(2, 21, 3).max(axis=(0, 2)) > 1e-12) + 1
    assert set(changed) <= {sh, wr}
