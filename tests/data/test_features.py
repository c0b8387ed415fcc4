"""Feature vectors: layouts, exact inverses (features -> params/positions -> features to 1e-5),
known values, and the normalization statistics files."""

import numpy as np
import pytest

from hoigen.data.features import (
    LAYOUTS,
    compute_stats,
    decode_finger,
    decode_interaction,
    decode_navigation,
    decode_refine,
    feature_size,
    finger_features,
    global_rotations,
    interaction_features,
    load_stats,
    local_from_global,
    navigation_condition,
    navigation_features,
    refine_features,
)
from hoigen.data.sequence import DataError
from hoigen.data.windows import windows
from hoigen.geometry.rotations import axis_angle_to_matrix

TOL = 1e-5


@pytest.fixture(scope="module")
def interaction_window(corpus_sequences):
    seq = next(s for s in corpus_sequences if s.kind == "interaction")
    return windows(seq)[2].seq


@pytest.fixture(scope="module")
def walk_window(corpus_sequences):
    seq = next(s for s in corpus_sequences if s.kind == "locomotion")
    return windows(seq)[0].seq


def test_sizes_follow_the_layouts():
    assert feature_size("interaction") == 12 + 66 + 132 + 4 == 214
    assert feature_size("refine") == 214 + 18 + 4
    assert feature_size("finger") == 90 and feature_size("navigation") == 205
    assert [n for n, _ in LAYOUTS["refine"][:5]] == [n for n, _ in LAYOUTS["interaction"]]


def test_interaction_round_trip(interaction_window):
    x = interaction_features(interaction_window)
    assert x.shape == (120, 214)
    back = decode_interaction(x)
    np.testing.assert_allclose(interaction_features(back), x, atol=TOL)
    # the decoded parameters are the window's own (rotations compared as matrices)
    np.testing.assert_allclose(back.trans, interaction_window.trans, atol=TOL)
    np.testing.assert_allclose(axis_angle_to_matrix(back.pose_body.reshape(120, 21, 3)),
                               axis_angle_to_matrix(interaction_window.pose_body.reshape(120, 21, 3)), atol=TOL)


def test_a_predicted_reflection_decodes_to_the_nearest_rotation(interaction_window):
    """A predicted 3x3 block whose nearest orthogonal matrix is a reflection (det -1) decodes to
    a proper rotation: the object track must never mirror the mesh."""
    from hoigen.diffusion.models import block

    x = interaction_features(interaction_window)
    sl = block("interaction", "object_rotation")
    x[:, sl] *= -1.0  # -R: det -1 for every frame
    R = decode_interaction(x).object_rot
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-6)


def test_decoded_parameters_reproduce_the_joints_by_fk():
    from hoigen.body.skeleton import default_body
    from hoigen.data.sequence import Sequence
    from hoigen.io.motion import motion_from_params

    rng = np.random.default_rng(0)
    body = default_body()
    T = 10
    m = motion_from_params(body, rng.normal(size=(T, 3)), rng.normal(size=(T, 3)), 0.3 * rng.normal(size=(T, 63)),
                           None, object_names=["o"], object_trans=np.zeros((1, T, 3)),
                           object_rot=np.broadcast_to(np.eye(3), (1, T, 3, 3)))
    seq = Sequence("fk", m.trans, m.root_orient, m.pose_body, m.pose_hand, m.joints, m.contacts,
                   object_trans=m.object_trans[0], object_rot=m.object_rot[0])
    back = decode_interaction(interaction_features(seq))
    joints, _ = body.fk(back.trans, back.root_orient, back.pose_body, back.pose_hand)
    np.testing.assert_allclose(np.asarray(joints)[:, :22], back.joints, atol=TOL)
    np.testing.assert_allclose(back.object_rot, np.broadcast_to(np.eye(3), (T, 3, 3)), atol=1e-12)


def test_refine_round_trip_and_wrist_in_object_frame(interaction_window):
    x = refine_features(interaction_window)
    assert x.shape == (120, 236)
    np.testing.assert_allclose(refine_features(decode_refine(x)), x, atol=TOL)
    w = interaction_window
    R, t = w.object_rot[7], w.object_trans[7]
    np.testing.assert_allclose(R @ x[7, 214:217] + t, w.joints[7, 20], atol=1e-9)  # left wrist
    np.testing.assert_allclose(x[:, 232:234], w.trans[:, :2])


def test_finger_round_trip_and_mirroring(interaction_window):
    from hoigen.body.hand import mirror_hand_pose

    ph = interaction_window.pose_hand
    for side, cols in (("left", slice(0, 45)), ("right", slice(45, 90))):
        x = finger_features(ph, side)
        assert x.shape == (120, 90)
        pose = decode_finger(x, side)
        np.testing.assert_allclose(axis_angle_to_matrix(pose.reshape(120, 15, 3)),
                                   axis_angle_to_matrix(ph[:, cols].reshape(120, 15, 3)), atol=TOL)
        back = np.zeros_like(ph)
        back[:, cols] = pose
        np.testing.assert_allclose(finger_features(back, side), x, atol=TOL)
    # a left hand's features are those of its mirror image as a right hand
    mirrored = np.zeros_like(ph)
    mirrored[:, 45:] = mirror_hand_pose(ph[:, :45])
    np.testing.assert_allclose(finger_features(ph, "left"), finger_features(mirrored, "right"), atol=1e-12)


def test_navigation_round_trip_and_waypoints(walk_window):
    x = navigation_features(walk_window)
    assert x.shape == (120, 205)
    np.testing.assert_allclose(navigation_features(decode_navigation(x)), x, atol=TOL)
    c = navigation_condition(walk_window)
    assert c.shape == (4, 4)
    np.testing.assert_allclose(c[:, :2], walk_window.trans[[29, 59, 89, 119], :2])
    np.testing.assert_allclose(np.hypot(c[:, 2], c[:, 3]), 1.0)
    # the canonical window faces +y at frame 0: heading (cos 0, sin 0)
    np.testing.assert_allclose(x[0, 3:5], [1.0, 0.0], atol=1e-9)


def test_rest_pose_has_identity_rotations():
    G = global_rotations(np.zeros((2, 3)), np.zeros((2, 63)))
    np.testing.assert_allclose(G, np.broadcast_to(np.eye(3), G.shape), atol=1e-12)
    ro, pb = local_from_global(G)
    assert np.abs(ro).max() < 1e-12 and np.abs(pb).max() < 1e-12


def test_object_features_need_an_object(walk_window):
    with pytest.raises(DataError, match="has no object; interaction features need one"):
        interaction_features(walk_window)


def test_stats_use_masked_frames_and_round_trip_through_files(tmp_path):
    x = np.stack([np.full((4, 3), 1.0), np.full((4, 3), 3.0)])
    x[1, 2:] = 100.0  # padding, masked out
    mask = np.array([[1, 1, 1, 1], [1, 1, 0, 0]])
    s = compute_stats("navigation", x, mask)
    np.testing.assert_allclose(s.mean, [5 / 3] * 3)
    np.testing.assert_allclose(s.std, [np.std([1, 1, 1, 1, 3, 3])] * 3)
    s.save(tmp_path)
    t = load_stats(tmp_path, "navigation")
    np.testing.assert_array_equal(t.mean, s.mean)
    np.testing.assert_allclose(t.denormalize(t.normalize(x)), x)
    with pytest.raises(DataError, match="refine_stats.npz is missing"):
        load_stats(tmp_path, "refine")
    (tmp_path / "navigation_stats.npz").write_bytes(b"bad")
    with pytest.raises(DataError, match="navigation_stats.npz or .* is unreadable"):
        load_stats(tmp_path, "navigation")
