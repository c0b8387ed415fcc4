"""Procedural locomotion and standing posture: walks that follow the path and stop where asked,
with planted feet that do not slide, feet above the floor, human joint speeds and no flight."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hoigen.body.skeleton import default_body, params_to_local_rotmats
from hoigen.clip import Clip, concat
from hoigen.conventions import ANKLE, WRIST, facing_vector
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    heading_rotation,
    heading_yaw_from_root,
    wrap_angle,
)
from hoigen.metrics.motion import (
    angular_speed_violations,
    foot_slide_per_contact_frame,
    joint_speed_violations,
)
from hoigen.procedural.locomotion import gait_params, stand_still, turn_in_place, walk
from hoigen.procedural.posture import (
    clip_fk,
    flat_ankle_position,
    foot_world_points,
    leg_geometry,
    place_feet,
    standing_state,
)

END_POSITION_TOL_M = 0.10
END_YAW_TOL_RAD = np.radians(10.0)
MAX_SLIDE_M = 0.005
MIN_FOOT_Z_M = -0.005


@pytest.fixture(scope="module")
def body():
    return default_body()


def final_yaw(clip: Clip) -> float:
    return float(heading_yaw_from_root(axis_angle_to_matrix(clip.root_orient[-1])))


def swing_onsets(contacts: np.ndarray) -> list[tuple[int, str]]:
    """(frame, foot) of every lift-off, in time order."""
    out = []
    for col, side in ((2, "left"), (3, "right")):
        c = contacts[:, col] > 0.5
        out += [(int(f) + 1, side) for f in np.flatnonzero(c[:-1] & ~c[1:])]
    return sorted(out)


def assert_quality(body, clip: Clip, start: Clip) -> None:
    """Frame 0 is the start; no sliding, no foot below the floor, human speeds, no flight."""
    s = start.frame(-1)
    for key in ("trans", "root_orient", "pose_body", "pose_hand"):
        np.testing.assert_array_equal(getattr(clip, key)[0], getattr(s, key)[0])
    joints, G = clip_fk(body, clip)
    slide = foot_slide_per_contact_frame(joints, clip.contacts)
    assert slide < MAX_SLIDE_M, f"feet slide {slide * 100:.3f} cm per contact frame"
    low = foot_world_points(body, joints, G)[..., 2].min()
    assert low > MIN_FOOT_Z_M, f"a foot goes {low * 1000:.1f} mm below the floor"
    speed = joint_speed_violations(joints)
    assert not speed, [str(v) for v in speed[:5]]
    local = params_to_local_rotmats(clip.root_orient, clip.pose_body, clip.pose_hand)
    turn = angular_speed_violations(local)
    assert not turn, [str(v) for v in turn[:5]]
    assert ((clip.contacts[:, 2] + clip.contacts[:, 3]) > 0).all(), "a frame with both feet in the air"
    onsets = swing_onsets(clip.contacts)
    assert all(a[1] != b[1] for a, b in itertools.pairwise(onsets)), f"steps do not alternate: {onsets}"
    # Ends standing: both feet down for the last frames, side by side.
    assert (clip.contacts[-5:, 2:] == 1).all()
    ankle_gap = np.linalg.norm(joints[-1, ANKLE["left"], :2] - joints[-1, ANKLE["right"], :2])
    assert 0.08 < ankle_gap < 0.25
    rel = joints[-1, ANKLE["left"], :2] - joints[-1, ANKLE["right"], :2]
    forward = facing_vector(final_yaw(clip))
    assert abs(rel @ forward) < 0.05, "the feet end staggered"


def straight(n=6):
    return np.stack([np.zeros(n), np.linspace(0.0, n - 1.0, n)], 1)


CASES = {
    # name: (path, kwargs, expected end yaw)
    "straight": (straight(), {}, 0.0),
    "l_shape": (np.array([[0, 0], [0, 1], [0, 2], [1, 2], [2, 2]], float), {}, -np.pi / 2),
    "u_turn": (np.array([[0, 0], [0, 1], [0, 2], [0.5, 2.6], [1.2, 2.6], [1.6, 2], [1.6, 1], [1.6, 0]], float),
               {}, np.pi),
    "side_step": (np.array([[0.0, 0.0], [-0.4, 0.0]]), {}, 0.0),
    "back_step": (np.array([[0.0, 0.0], [0.0, -0.45]]), {}, 0.0),
    "path_behind_with_end_yaw": (np.array([[0, 0], [0, -1], [0, -2], [0.5, -2.8]], float),
                                 {"end_yaw_rad": np.pi / 2}, np.pi / 2),
}


@pytest.mark.parametrize("name", list(CASES))
def test_walk_reaches_the_end_with_good_feet(body, name):
    path, kwargs, end_yaw = CASES[name]
    start = standing_state(body, path[0], 0.0)
    clip = walk(body, start, path, rng=np.random.default_rng(7), **kwargs)
    assert np.linalg.norm(clip.trans[-1, :2] - path[-1]) < END_POSITION_TOL_M
    assert abs(wrap_angle(final_yaw(clip) - end_yaw)) < END_YAW_TOL_RAD
    assert_quality(body, clip, start)
    if name.endswith("_step"):  # a short sideways / backward move keeps facing forward
        yaws = heading_yaw_from_root(axis_angle_to_matrix(clip.root_orient))
        assert np.abs(wrap_angle(yaws)).max() < np.radians(10.0)


def test_turn_in_place_180(body):
    start = standing_state(body, [1.0, 2.0], 0.3)
    clip = turn_in_place(body, start, 0.3 + np.pi)
    assert abs(wrap_angle(final_yaw(clip) - 0.3 - np.pi)) < END_YAW_TOL_RAD
    assert np.linalg.norm(clip.trans[:, :2] - [1.0, 2.0], axis=1).max() < 0.1  # on the spot
    assert_quality(body, clip, start)
    assert any(p["name"] == "turn_in_place" for p in clip.phases)


def test_walk_straight_moves_at_the_asked_speed_with_alternating_steps(body):
    start = standing_state(body, [0.0, 0.0], 0.0)
    clip = walk(body, start, straight(11), speed_mps=1.2)
    v = np.linalg.norm(np.diff(clip.trans[:, :2], axis=0), axis=1) * 30
    assert 1.0 < np.percentile(v, 75) < 1.45
    assert v[:3].max() < 0.3 and v[-3:].max() < 0.1  # starts and stops from rest
    onsets = swing_onsets(clip.contacts)
    assert len(onsets) > 12
    # Pelvis bobs (lowest at double support) and sways toward the stance foot.
    z = clip.trans[30:-30, 2]
    assert 0.015 < z.max() - z.min() < 0.10
    assert 0.005 < np.abs(clip.trans[30:-30, 0]).max() < 0.05


def test_arms_swing_opposite_to_the_legs(body):
    start = standing_state(body, [0.0, 0.0], 0.0)
    clip = walk(body, start, straight(6))
    joints, _ = clip_fk(body, clip)
    mid = slice(40, clip.num_frames - 40)
    legs = joints[mid, ANKLE["right"], 1] - joints[mid, ANKLE["left"], 1]  # right foot ahead > 0
    arms = joints[mid, WRIST["left"], 1] - joints[mid, WRIST["right"], 1]  # left hand ahead > 0
    assert np.corrcoef(legs, arms)[0, 1] > 0.7
    assert np.ptp(arms) > 0.15


@pytest.mark.parametrize("speed", [0.6, 1.6])
def test_slow_and_fast_walks_keep_the_bounds(body, speed):
    start = standing_state(body, [0.0, 0.0], 0.0)
    clip = walk(body, start, np.array([[0, 0], [1, 1], [2, 1.5], [3, 3]], float), speed_mps=speed, rng=3)
    assert np.linalg.norm(clip.trans[-1, :2] - [3, 3]) < END_POSITION_TOL_M
    assert_quality(body, clip, start)


@pytest.mark.parametrize("height", [1.5, 1.95])
def test_gait_scales_with_body_size(height):
    body = default_body(height)
    ref = gait_params(default_body(), 1.1)
    g = gait_params(body, 1.1)
    assert g.step_length_m / ref.step_length_m == pytest.approx(height / 1.70, rel=1e-6)
    start = standing_state(body, [0.0, 0.0], 0.0)
    clip = walk(body, start, np.array([[0, 0], [0, 1.5], [1.5, 2]], float))
    assert np.linalg.norm(clip.trans[-1, :2] - [1.5, 2]) < END_POSITION_TOL_M
    assert_quality(body, clip, start)


def test_rng_varies_the_gait_and_is_reproducible(body):
    start = standing_state(body, [0.0, 0.0], 0.0)
    a = walk(body, start, straight(5), rng=1)
    b = walk(body, start, straight(5), rng=1)
    c = walk(body, start, straight(5), rng=2)
    np.testing.assert_array_equal(a.pose_body, b.pose_body)
    assert a.num_frames != c.num_frames or not np.allclose(a.pose_body, c.pose_body)


def test_upper_body_hold_keeps_the_hands_rigid_and_carries_objects(body):
    start = standing_state(body, [0.0, 0.0], 0.4)
    pose = start.pose_body.reshape(21, 3).copy()
    pose[15] = [0.0, -1.1, -0.3]  # left shoulder forward
    pose[16] = [0.0, 1.1, 0.3]
    pose[17] = [0.0, -0.7, 0.0]  # elbows bent
    pose[18] = [0.0, 0.7, 0.0]
    box_t, box_R = np.array([[-0.25, 0.45, 1.0]]), heading_rotation(0.4)[None] @ np.eye(3)
    holding = Clip(start.trans, start.root_orient, pose.reshape(1, 63), start.pose_hand,
                   np.array([[1.0, 1.0, 1.0, 1.0]]), {"box": (box_t, box_R)})
    clip = walk(body, holding, np.array([[0, 0], [-0.8, 1.0], [-1.0, 2.5]]), upper_body_hold=True,
                carry=["box"], rng=5)
    joints, G = clip_fk(body, clip)
    L, R = WRIST["left"], WRIST["right"]
    rel_R = np.einsum("tji,tjk->tik", G[:, L], G[:, R])
    rel_t = np.einsum("tji,tj->ti", G[:, L], joints[:, R] - joints[:, L])
    assert np.abs(rel_R - rel_R[0]).max() < 1e-6
    assert np.abs(rel_t - rel_t[0]).max() < 1e-6
    obj_t, _obj_R = clip.objects["box"]
    in_wrist = np.einsum("tji,tj->ti", G[:, L], obj_t - joints[:, L])
    assert np.abs(in_wrist - in_wrist[0]).max() < 1e-6
    assert np.linalg.norm(obj_t[-1, :2] - obj_t[0, :2]) > 2.0
    assert (clip.contacts[:, :2] == 1).all()  # still holding
    assert_quality(body, clip, holding)


def test_walk_from_a_reaching_pose_relaxes_without_pops(body):
    start = standing_state(body, [0.0, 0.0], 0.0)
    pose = start.pose_body.reshape(21, 3).copy()
    pose[8] = [0.35, 0.0, 0.0]  # spine3 bent forward
    pose[15] = [0.0, -1.2, 0.0]
    bent = Clip(start.trans, start.root_orient, pose.reshape(1, 63), start.pose_hand, start.contacts)
    clip = walk(body, bent, np.array([[0.0, 0.0], [1.5, 1.5]]))
    assert_quality(body, clip, bent)
    assert np.abs(clip.pose_body[-1, 24:27]).max() < 0.05  # spine3 back upright


def test_blocks_chain_without_pops(body):
    start = standing_state(body, [0.0, 0.0], 0.0)
    a = walk(body, start, np.array([[0.0, 0.0], [0.0, 1.5]]))
    b = turn_in_place(body, a, np.pi)
    c = walk(body, b, np.array([[0.0, 1.5], [1.0, 1.5], [1.0, 0.5]]), end_yaw_rad=0.0)
    full = concat([a, b, c, stand_still(c, 10)])
    assert full.num_frames == a.num_frames + b.num_frames + c.num_frames + 10 - 3
    joints, _ = clip_fk(body, full)
    assert not joint_speed_violations(joints)
    local = params_to_local_rotmats(full.root_orient, full.pose_body, full.pose_hand)
    assert not angular_speed_violations(local)
    assert foot_slide_per_contact_frame(joints, full.contacts) < MAX_SLIDE_M
    assert abs(wrap_angle(final_yaw(full))) < END_YAW_TOL_RAD


def test_trivial_requests_return_the_start(body):
    start = standing_state(body, [1.0, 1.0], 0.2)
    for clip in (turn_in_place(body, start, 0.2 + 1e-3), walk(body, start, np.array([[1.0, 1.0]]))):
        assert clip.num_frames == 1
        np.testing.assert_array_equal(clip.pose_body, start.pose_body)
    still = stand_still(start, 7)
    assert still.num_frames == 7 and (still.pose_body == start.pose_body).all()


def test_standing_state_is_relaxed_with_feet_flat(body):
    clip = standing_state(body, [2.0, -1.0], 1.0)
    assert clip.num_frames == 1 and (clip.contacts[0, 2:] == 1).all()
    joints, G = clip_fk(body, clip)
    feet = foot_world_points(body, joints, G)[0]
    np.testing.assert_allclose(feet[:, 2], 0.0, atol=1e-6)  # heels, balls and toes on the floor
    np.testing.assert_allclose(joints[0, 0, :2], [2.0, -1.0])
    assert abs(wrap_angle(final_yaw(clip) - 1.0)) < 1e-9
    for side in ("left", "right"):
        shoulder = joints[0, 16 if side == "left" else 17]
        elbow = joints[0, 18 if side == "left" else 19]
        wrist = joints[0, WRIST[side]]
        assert shoulder[2] - wrist[2] > 0.4  # arms hang down, not a T-pose
        upper, fore = elbow - shoulder, wrist - elbow
        bend = np.degrees(np.arccos(upper @ fore / np.linalg.norm(upper) / np.linalg.norm(fore)))
        assert 5.0 < bend < 30.0  # elbows slightly bent
        assert (wrist - joints[0, 0])[:2] @ facing_vector(1.0) > 0.0  # hands a little forward


def test_place_feet_reaches_targets_exactly(body):
    rng = np.random.default_rng(0)
    base = standing_state(body, [0.0, 0.0], 0.0)
    T = 20
    clip = Clip(np.repeat(base.trans, T, 0), np.repeat(base.root_orient, T, 0), np.repeat(base.pose_body, T, 0),
                np.repeat(base.pose_hand, T, 0), np.repeat(base.contacts, T, 0))
    clip.trans[:, 2] -= rng.uniform(0.06, 0.25, T)  # crouch (every target within reach)
    g = leg_geometry(body)
    left = flat_ankle_position(body, rng.uniform([-0.15, -0.2], [0.0, 0.2], (T, 2)))
    right = flat_ankle_position(body, rng.uniform([0.0, -0.2], [0.15, 0.2], (T, 2)))
    yaw = rng.uniform(-0.3, 0.3, T)
    out = place_feet(body, clip, left, right, heading_rotation(yaw), heading_rotation(-yaw))
    joints, G = clip_fk(body, out)
    np.testing.assert_allclose(joints[:, ANKLE["left"]], left, atol=1e-9)
    np.testing.assert_allclose(joints[:, ANKLE["right"]], right, atol=1e-9)
    np.testing.assert_allclose(G[:, ANKLE["left"]], heading_rotation(yaw), atol=1e-9)
    # Knees bend forward (toward the facing, +y), never backward.
    for side, knee in (("left", 4), ("right", 5)):
        hip, ank = joints[:, 1 if side == "left" else 2], joints[:, ANKLE[side]]
        assert ((joints[:, knee, 1] - 0.5 * (hip[:, 1] + ank[:, 1])) > -1e-3).all()
    assert g.flat_ankle_height > 0.05
