"""The default body: rest skeleton, forward kinematics, standing, capsules, SMPL-X fallback."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest
import torch

from hoigen.body.skeleton import (
    CAPSULE_TABLE,
    BodyModel,
    default_body,
    foot_points,
    forward_kinematics,
    local_points_world,
    params_to_local_rotmats,
    standing_root_orient,
    standing_trans,
)
from hoigen.body.smplx_body import SMPLX_DIR_ENV, load_body, smplx_body_from_model
from hoigen.conventions import BODY_TO_WORLD, JOINT_INDEX, MIRROR, NUM_JOINTS, PARENTS
from hoigen.errors import HoigenError
from hoigen.geometry.rotations import axis_angle_to_matrix, rot_z

J = JOINT_INDEX


@pytest.fixture(scope="module")
def body() -> BodyModel:
    return default_body()


def _pose_body_with(joint: int, axis_angle) -> np.ndarray:
    pose = np.zeros(63)
    pose[3 * (joint - 1) : 3 * joint] = axis_angle
    return pose


def _capsule_extent_z(body, joints, global_R):
    start, end = body.capsules.world(joints, global_R)
    r = body.capsules.radius.double()
    top = torch.maximum(start[..., 2], end[..., 2]) + r
    bottom = torch.minimum(start[..., 2], end[..., 2]) - r
    return float(bottom.min()), float(top.max())


# --- rest skeleton ------------------------------------------------------------------------------


def test_rest_pose_fk_is_the_cumulative_offsets(body):
    off = body.rest_offsets.double().numpy()
    joints, global_R = body.fk(np.zeros(3), np.zeros(3), np.zeros(63))
    chain = [
        J[n]
        for n in (
            "spine1",
            "spine2",
            "spine3",
            "left_collar",
            "left_shoulder",
            "left_elbow",
            "left_wrist",
        )
    ]
    assert np.allclose(joints[J["left_wrist"]], off[chain].sum(0), atol=1e-9)
    leg = [J[n] for n in ("right_hip", "right_knee", "right_ankle", "right_foot")]
    assert np.allclose(joints[J["right_foot"]], off[leg].sum(0), atol=1e-9)
    assert np.allclose(joints[0], 0.0)
    assert np.allclose(global_R, np.eye(3), atol=1e-12)
    assert np.allclose(body.rest_joints.double().numpy(), joints, atol=1e-6)


def test_rest_offsets_look_like_smplx(body):
    off = body.rest_offsets.double().numpy()
    hip = off[J["left_hip"]]
    assert 0.06 <= hip[0] <= 0.09 and -0.10 < hip[1] < -0.03
    assert off[J["right_hip"]][0] == pytest.approx(-hip[0])
    assert off[J["left_knee"]][1] == pytest.approx(-0.40, abs=0.03)
    assert off[J["left_ankle"]][1] == pytest.approx(-0.40, abs=0.03)
    foot = off[J["left_foot"]]
    assert foot[2] == pytest.approx(0.12, abs=0.02) and foot[1] == pytest.approx(-0.05, abs=0.01)
    for name in ("spine1", "spine2", "spine3", "neck", "head"):
        assert off[J[name]][1] > 0.04
    # T-pose: arms along +-x, elbow ~0.26 and wrist ~0.25 from their parents.
    assert off[J["left_elbow"]][0] == pytest.approx(0.26, abs=0.02)
    assert off[J["left_wrist"]][0] == pytest.approx(0.25, abs=0.02)
    assert off[J["right_elbow"]][0] < -0.2
    # Fingers: roots across the palm in front of the wrist, thumb forward and down.
    roots_z = [off[J[f"left_{f}1"]][2] for f in ("index", "middle", "ring", "pinky")]
    assert roots_z == sorted(roots_z, reverse=True)
    assert all(0.06 < off[J[f"left_{f}1"]][0] < 0.11 for f in ("index", "middle", "ring", "pinky"))
    thumb = off[J["left_thumb1"]]
    assert thumb[2] > 0.01 and thumb[1] < 0
    # Left and right are mirror images.
    for j in range(NUM_JOINTS):
        assert np.allclose(off[MIRROR[j]], off[j] * [-1, 1, 1])


def test_parents_and_numpy_torch_agree(body):
    assert body.parents.tolist() == list(PARENTS)
    rng = np.random.default_rng(0)
    pose = rng.normal(0, 0.3, (4, 63))
    hand = rng.normal(0, 0.3, (4, 90))
    trans = rng.normal(size=(4, 3))
    root = rng.normal(size=(4, 3))
    j_np, g_np = body.fk(trans, root, pose, hand)
    b64 = body.to(dtype=torch.float64)
    j_t, g_t = b64.fk(*(torch.tensor(x) for x in (trans, root, pose, hand)))
    assert isinstance(j_np, np.ndarray) and isinstance(j_t, torch.Tensor)
    assert np.allclose(j_np, j_t.numpy(), atol=1e-9) and np.allclose(g_np, g_t.numpy(), atol=1e-9)


# --- forward kinematics against hand-computed poses ---------------------------------------------


def test_elbow_bend_of_90_degrees_puts_the_wrist_at_the_rotated_offset(body):
    off = body.rest_offsets.double().numpy()
    # R_y(90 deg) maps (x, y, z) -> (z, y, -x).
    pose = _pose_body_with(J["left_elbow"], [0.0, np.pi / 2, 0.0])
    joints, global_R = body.fk(np.zeros(3), np.zeros(3), pose)
    rest = body.rest_joints.double().numpy()
    elbow = rest[J["left_elbow"]]
    assert np.allclose(joints[J["left_elbow"]], elbow, atol=1e-9)
    wx, wy, wz = off[J["left_wrist"]]
    assert np.allclose(joints[J["left_wrist"]], elbow + [wz, wy, -wx], atol=1e-9)
    ix, iy, iz = off[J["left_index1"]]
    assert np.allclose(joints[J["left_index1"]], joints[J["left_wrist"]] + [iz, iy, -ix], atol=1e-9)
    # The other arm and the legs did not move.
    for name in ("right_wrist", "left_ankle", "head"):
        assert np.allclose(joints[J[name]], rest[J[name]], atol=1e-9)
    assert np.allclose(global_R[J["left_wrist"]], [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-9)


def test_root_yaw_turns_the_whole_body_about_the_pelvis(body):
    hx, hy, hz = body.rest_offsets.double().numpy()[J["left_hip"]]
    trans = np.array([1.0, 2.0, 0.9])
    # yaw 90 deg: rot_z(90) @ BODY_TO_WORLD maps (x, y, z) -> (-z, -x, y).
    joints, global_R = body.fk(trans, standing_root_orient(np.pi / 2), np.zeros(63))
    assert np.allclose(joints[0], trans)
    assert np.allclose(joints[J["left_hip"]], trans + [-hz, -hx, hy], atol=1e-9)
    assert np.allclose(global_R[0], [[0, 0, -1], [-1, 0, 0], [0, 1, 0]], atol=1e-9)


def test_forward_kinematics_follows_the_recursion_and_is_differentiable(body):
    rng = np.random.default_rng(1)
    local = torch.tensor(
        axis_angle_to_matrix(rng.normal(0, 0.5, (2, NUM_JOINTS, 3))), requires_grad=True
    )
    off = body.rest_offsets.double()
    trans = torch.zeros(2, 3, dtype=torch.float64)
    joints, global_R = forward_kinematics(local, off, trans)
    for j in (7, 20, 39, 54):
        p = PARENTS[j]
        assert torch.allclose(joints[:, j], joints[:, p] + (global_R[:, p] @ off[j]))
        assert torch.allclose(global_R[:, j], global_R[:, p] @ local[:, j])
    joints[:, J["right_index3"]].sum().backward()
    assert torch.isfinite(local.grad).all() and local.grad.abs().sum() > 0


def test_params_to_local_rotmats_uses_the_smplx_joint_order():
    hand = np.zeros(90)
    hand[0:3] = [0.3, 0.0, 0.0]  # left_index1
    hand[87:90] = [0.0, 0.0, 0.4]  # right_thumb3
    body_pose = _pose_body_with(J["right_wrist"], [0.0, 0.2, 0.0])
    R = params_to_local_rotmats(np.array([0.1, 0.0, 0.0]), body_pose, hand)
    assert R.shape == (NUM_JOINTS, 3, 3)
    assert np.allclose(R[0], axis_angle_to_matrix(np.array([0.1, 0.0, 0.0])))
    assert np.allclose(R[J["right_wrist"]], axis_angle_to_matrix(np.array([0.0, 0.2, 0.0])))
    assert np.allclose(R[J["left_index1"]], axis_angle_to_matrix(np.array([0.3, 0.0, 0.0])))
    assert np.allclose(R[J["right_thumb3"]], axis_angle_to_matrix(np.array([0.0, 0.0, 0.4])))
    for face in ("jaw", "left_eye_smplhf", "right_eye_smplhf", "left_thumb3", "right_index1"):
        assert np.allclose(R[J[face]], np.eye(3))


# --- standing -----------------------------------------------------------------------------------


def test_standing_root_orient_is_yaw_times_body_to_world():
    for yaw in (0.0, 0.7, -2.0):
        R = axis_angle_to_matrix(standing_root_orient(yaw))
        assert np.allclose(R, rot_z(yaw) @ BODY_TO_WORLD, atol=1e-9)
    batch = standing_root_orient(torch.tensor([0.0, 1.0], dtype=torch.float64))
    assert isinstance(batch, torch.Tensor) and batch.shape == (2, 3)


def test_standing_body_is_on_the_floor_faces_plus_y_and_is_1_70_tall(body):
    trans = standing_trans(np.array([0.5, -1.0]), body)
    assert trans[:2].tolist() == [0.5, -1.0]
    joints, global_R = body.fk(trans, standing_root_orient(0.0), np.zeros(63))
    joints_t, R_t = torch.tensor(joints), torch.tensor(global_R)
    bottom, top = _capsule_extent_z(body, joints_t, R_t)
    assert bottom == pytest.approx(0.0, abs=1e-6)
    assert top == pytest.approx(1.70, abs=0.03)
    assert body.height_m == pytest.approx(top, abs=1e-5)
    # Facing +y: toes and eyes in front; the body's left is -x in the world.
    for side in ("left", "right"):
        assert joints[J[f"{side}_foot"], 1] > joints[J[f"{side}_ankle"], 1] + 0.08
    assert joints[J["left_eye_smplhf"], 1] > joints[J["head"], 1]
    assert joints[J["left_hip"], 0] < trans[0] < joints[J["right_hip"], 0]
    assert joints[J["left_wrist"], 0] < -0.5 + trans[0]
    assert joints[J["head"], 2] > 1.45
    # Foot contact points touch the floor.
    fp = foot_points(body)
    pts = local_points_world(fp.points.double(), fp.joint, joints_t, R_t)
    assert torch.allclose(pts[:, 2], torch.zeros(4, dtype=torch.float64), atol=1e-6)
    assert fp.names == ("left_heel", "left_toe", "right_heel", "right_toe")


def test_proportions_vary_and_the_stature_stays(body):
    tall = default_body(1.85, shoulder_width=0.44, leg_ratio=0.55, arm_ratio=0.32, hand_scale=1.2)
    joints, R = tall.fk(*tall.standing_pose((0.0, 0.0), 0.0))
    bottom, top = _capsule_extent_z(tall, joints.double(), R.double())
    assert bottom == pytest.approx(0.0, abs=1e-5) and top == pytest.approx(1.85, abs=1e-4)
    rest = tall.rest_joints.double()
    hip_height = tall.standing_pelvis_height_m + float(rest[J["left_hip"], 1])
    assert hip_height == pytest.approx(0.55 * 1.85, abs=1e-5)
    arm = tall.bone_length(J["left_elbow"]) + tall.bone_length(J["left_wrist"])
    assert arm == pytest.approx(0.32 * 1.85, abs=1e-5)
    assert float(rest[J["left_shoulder"], 0] - rest[J["right_shoulder"], 0]) == pytest.approx(
        0.44, abs=1e-5
    )
    hand = float(rest[J["left_middle1"], 0] - rest[J["left_wrist"], 0])
    ref = float(body.rest_joints[J["left_middle1"], 0] - body.rest_joints[J["left_wrist"], 0])
    assert hand == pytest.approx(ref * 1.2 * 1.85 / 1.70, rel=1e-5)
    with pytest.raises(ValueError, match="leg_ratio"):
        default_body(leg_ratio=0.9)


# --- capsules and tensors -----------------------------------------------------------------------


def test_capsules_cover_every_link_in_joint_frames(body):
    caps = body.capsules
    n_mirrored = sum(row[0].startswith("left_") for row in CAPSULE_TABLE)
    assert len(caps) == len(CAPSULE_TABLE) + n_mirrored
    assert caps.parent_idx.shape == caps.child_idx.shape == caps.radius.shape == (len(caps),)
    assert caps.start.shape == caps.end.shape == (len(caps), 3)
    assert (caps.radius > 0.005).all() and (caps.radius < 0.11).all()
    off = body.rest_offsets
    for i in range(len(caps)):
        c = int(caps.child[i])
        if c >= 0:
            assert PARENTS[c] == int(caps.joint[i]) or caps.names[i].endswith("sole")
            if PARENTS[c] == int(caps.joint[i]):
                assert torch.allclose(caps.end[i], off[c])
    # Every bone of the limbs and fingers has a capsule.
    linked = {(int(p), int(c)) for p, c in zip(caps.parent_idx, caps.child_idx) if c >= 0}
    for name in ("left_knee", "right_elbow", "left_index2", "right_thumb3", "left_wrist", "head"):
        assert (PARENTS[J[name]], J[name]) in linked
    # Fingertips, heels and the head top are fixed extra segments.
    for name in ("left_index3", "right_heel", "head"):
        assert int(caps.child[caps.index(name)]) == -1


def test_rest_pose_and_device_copies(body):
    params = body.rest_pose((5,))
    assert [tuple(p.shape) for p in params] == [(5, 3), (5, 3), (5, 63), (5, 90)]
    assert all(float(p.abs().sum()) == 0.0 for p in params)
    joints, R = body.fk(*params)
    assert joints.shape == (5, NUM_JOINTS, 3) and R.shape == (5, NUM_JOINTS, 3, 3)
    moved = body.to("cpu", torch.float64)
    assert (
        moved.rest_offsets.dtype == torch.float64 and moved.capsules.radius.dtype == torch.float64
    )
    assert body.rest_offsets.dtype == torch.float32  # the original is untouched


# --- SMPL-X or default --------------------------------------------------------------------------


def test_load_body_without_smplx_dir_is_the_default_body(monkeypatch):
    monkeypatch.delenv(SMPLX_DIR_ENV, raising=False)
    b = load_body()
    assert b.name == "default" and b.height_m == pytest.approx(1.70)


def test_load_body_with_smplx_dir_but_no_package_names_the_install(monkeypatch, tmp_path):
    monkeypatch.setenv(SMPLX_DIR_ENV, str(tmp_path))
    monkeypatch.setitem(sys.modules, "smplx", None)  # import smplx -> ImportError
    with pytest.raises(HoigenError, match=r"pip install 'hoigen\[smplx\]'"):
        load_body()


def test_load_body_with_smplx_dir_without_model_files_says_so(monkeypatch, tmp_path):
    monkeypatch.setenv(SMPLX_DIR_ENV, str(tmp_path))
    monkeypatch.setitem(sys.modules, "smplx", types.ModuleType("smplx"))
    with pytest.raises(HoigenError, match="SMPLX_NEUTRAL"):
        load_body()


def test_an_smplx_model_becomes_a_body_with_its_own_joints(body):
    """The SMPL-X path without model files: a stand-in exposing smplx.SMPLX's buffers."""
    rest = body.rest_joints.double() + torch.tensor([0.0, -0.35, 0.01], dtype=torch.float64)
    floor_and_top = torch.tensor([[0.0, rest[0, 1] - 0.952, 0.0], [0.0, rest[0, 1] + 0.748, 0.0]])
    vertices = torch.cat([rest, floor_and_top.double()]).float()
    fake = types.SimpleNamespace(
        v_template=vertices,
        shapedirs=torch.zeros(len(vertices), 3, 10),
        J_regressor=torch.eye(len(vertices))[:NUM_JOINTS],
        parents=torch.tensor(PARENTS),
    )
    smplx_body = smplx_body_from_model(fake)
    assert smplx_body.name == "smplx" and smplx_body.height_m == pytest.approx(1.70, abs=1e-5)
    assert torch.allclose(smplx_body.rest_offsets, body.rest_offsets, atol=1e-5)
    assert torch.allclose(smplx_body.pelvis_rest, rest[0].float(), atol=1e-6)
    params = smplx_body.standing_pose((0.0, 0.0), 0.3)
    joints, _ = smplx_body.fk(*params)
    reference, _ = body.fk(*body.standing_pose((0.0, 0.0), 0.3))
    assert torch.allclose(joints, reference, atol=1e-4)


def test_derived_data_is_built_once_per_body_and_not_shared_with_copies():
    import copy

    body = default_body()
    calls = []
    first = body.derived("thing", lambda: calls.append(1) or ["built"])
    assert body.derived("thing", lambda: calls.append(1) or ["again"]) is first and len(calls) == 1
    for other in (body.to(dtype=torch.float64), copy.copy(body), copy.deepcopy(body)):
        assert other.derived("thing", lambda: ["fresh"]) == ["fresh"]
    assert body.derived("thing", lambda: ["later"]) is first
