"""Body-motion metrics on hand-built arrays with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from hoigen.conventions import ANKLE, FOOT, FPS, HAND_JOINTS, JOINT_INDEX, NUM_JOINTS
from hoigen.geometry.rotations import axis_angle_to_matrix
from hoigen.metrics.motion import (
    HUMAN_JOINT_SPEED_LIMITS_MPS,
    JOINT_SPEED_LIMIT_GROUPS_MPS,
    angular_speed_violations,
    angular_speeds,
    estimate_floor_height,
    foot_skating_chois,
    foot_slide_per_contact_frame,
    h_feet,
    joint_speed_violations,
    joint_speeds,
    min_foot_height,
    mpjpe,
    root_xy_error_at_waypoints,
    waypoint_frames,
)

T = 11


def still_body(height: float = 1.0) -> np.ndarray:
    """(T, 55, 3): every joint still, `height` above the floor."""
    j = np.zeros((T, NUM_JOINTS, 3))
    j[..., 2] = height
    return j


def test_foot_moving_1cm_per_frame_in_contact_slides_1cm():
    joints = still_body()
    joints[:, [ANKLE["left"], FOOT["left"]], 1] = 0.01 * np.arange(T)[:, None]
    contacts = np.zeros((T, 4))
    contacts[:, 2] = 1  # left foot in contact throughout, right foot never
    assert foot_slide_per_contact_frame(joints, contacts) == pytest.approx(0.01)
    # The same motion while the foot is in the air is no sliding.
    contacts[:, 2] = 0
    assert foot_slide_per_contact_frame(joints, contacts) == 0.0
    # Only steps between two contact frames count: in contact at frames 0-4 and 8-10 only.
    contacts[:5, 2] = 1
    contacts[8:, 2] = 1
    assert foot_slide_per_contact_frame(joints, contacts) == pytest.approx(0.01)


def test_a_planted_foot_does_not_slide_while_the_other_swings():
    joints = still_body()
    joints[:, ANKLE["right"], 1] = 0.05 * np.arange(T)
    contacts = np.zeros((T, 4))
    contacts[:, 2] = 1
    assert foot_slide_per_contact_frame(joints, contacts) == 0.0


def test_foot_skating_chois_known_answer():
    joints = still_body(1.0)  # every foot joint above the thresholds: no weight
    joints[:, ANKLE["left"], 2] = 0.0  # on the floor: weight 2 - 2^0 = 1
    joints[:, ANKLE["left"], 0] = 0.01 * np.arange(T)
    expected = (0.01 * (T - 1) / T * 1000) / 4  # one of four joints slides
    assert foot_skating_chois(joints, FPS) == pytest.approx(expected)
    # Half way up to H_ankle = 0.08 the weight is 2 - sqrt(2).
    joints[:, ANKLE["left"], 2] = 0.04
    assert foot_skating_chois(joints, FPS) == pytest.approx(expected * (2 - np.sqrt(2)))
    # The same motion sampled at 60 fps scores the same.
    fine = still_body(1.0)
    fine = np.repeat(fine, 2, axis=0)[: 2 * T - 1]
    fine[:, ANKLE["left"], 2] = 0.04
    fine[:, ANKLE["left"], 0] = 0.005 * np.arange(2 * T - 1)
    assert foot_skating_chois(fine, 2 * FPS) == pytest.approx(expected * (2 - np.sqrt(2)), rel=0.1)


def test_floor_estimate_and_foot_heights():
    joints = still_body(0.5)
    joints[:, [FOOT["left"], FOOT["right"]], 2] = 0.02
    joints[:, [ANKLE["left"], ANKLE["right"]], 2] = 0.07
    assert estimate_floor_height(joints) == pytest.approx(0.02)
    assert h_feet(joints) == pytest.approx(0.02)
    joints[5, FOOT["right"], 2] = -0.004
    assert min_foot_height(joints) == pytest.approx(-0.004)
    assert min_foot_height(joints[:, [FOOT["right"]]]) == pytest.approx(-0.004)


def test_joint_speeds_and_violations():
    joints = still_body()
    joints[:, 0, 0] = 0.05 * np.arange(T)  # pelvis at 1.5 m/s
    speeds = joint_speeds(joints, FPS)
    assert speeds.shape == (T - 1, NUM_JOINTS)
    assert speeds[:, 0] == pytest.approx(np.full(T - 1, 1.5))
    assert not joint_speed_violations(joints, FPS)
    joints[6:, 0, 0] += 0.3  # a pop: 0.35 m in one frame = 10.5 m/s
    v = joint_speed_violations(joints, FPS)
    assert len(v) == 1 and v[0].frame == 5 and v[0].joint == "pelvis"
    assert v[0].value == pytest.approx(10.5) and v[0].limit == 3.0
    # Fingers may move faster than the pelvis.
    finger = still_body()
    finger[:, HAND_JOINTS[0], 1] = 0.2 * np.arange(T)  # 6 m/s
    assert not joint_speed_violations(finger, FPS)


def test_every_joint_has_a_named_speed_limit():
    assert HUMAN_JOINT_SPEED_LIMITS_MPS.shape == (NUM_JOINTS,)
    assert np.isfinite(HUMAN_JOINT_SPEED_LIMITS_MPS).all()
    assert JOINT_SPEED_LIMIT_GROUPS_MPS["pelvis"][0] <= 3.0
    assert HUMAN_JOINT_SPEED_LIMITS_MPS[JOINT_INDEX["left_wrist"]] == 6.0
    assert HUMAN_JOINT_SPEED_LIMITS_MPS[HAND_JOINTS[-1]] == 8.0


def test_angular_speed_violations_catch_pops():
    aa = np.zeros((T, NUM_JOINTS, 3))
    aa[:, JOINT_INDEX["left_knee"], 0] = 0.1 * np.arange(T)  # 3 rad/s
    R = axis_angle_to_matrix(aa)
    assert angular_speeds(R, FPS)[:, JOINT_INDEX["left_knee"]] == pytest.approx(np.full(T - 1, 3.0))
    assert not angular_speed_violations(R, FPS)
    aa[7:, JOINT_INDEX["left_elbow"], 2] = 1.0  # snaps by 1 rad in one frame: 30 rad/s
    aa[:, HAND_JOINTS[3], 2] = 0.8 * np.arange(T)  # a finger closing at 24 rad/s is fine
    v = angular_speed_violations(axis_angle_to_matrix(aa), FPS)
    assert [(x.frame, x.joint) for x in v] == [(6, "left_elbow")]
    # Flattened axis-angle (e.g. pose_body (T, 63)) works as well.
    flat = aa[:, 1:22].reshape(T, 63)
    v = angular_speed_violations(flat, FPS, joint_ids=list(range(1, 22)))
    assert [(x.frame, x.joint) for x in v] == [(6, "left_elbow")]


def test_mpjpe_and_waypoint_error():
    a = np.random.default_rng(0).normal(size=(T, 22, 3))
    b = a + np.array([0.03, 0.0, 0.04])
    assert mpjpe(a, b) == pytest.approx(0.05)
    assert mpjpe(a, b, root_relative=True) == pytest.approx(0.0)
    assert list(waypoint_frames(120)) == [29, 59, 89, 119]
    assert list(waypoint_frames(250)) == [29, 59, 89, 119, 149, 179, 209, 239]
    trans = np.zeros((120, 3))
    trans[:, 0] = np.arange(120) * 0.01
    waypoints = trans[[29, 59, 89, 119], :2] + [0.0, 0.02]
    assert root_xy_error_at_waypoints(trans, waypoints) == pytest.approx(0.02)
    with pytest.raises(ValueError):
        root_xy_error_at_waypoints(trans, waypoints[:2])
