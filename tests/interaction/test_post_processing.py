"""The diffusion generator's post-processing pieces on hand-built inputs with known answers: the
trunk bend, the arm's reach range, standing back up after a release, the object's boundary
offsets and the pelvis floor."""

import numpy as np
import pytest

from hoigen.body.skeleton import default_body
from hoigen.clip import Clip
from hoigen.conventions import JOINT_INDEX
from hoigen.geometry.rotations import axis_angle_to_matrix, rot_z
from hoigen.interaction.motion import stand_up
from hoigen.interaction.pipeline import (
    ARM_MAX_REACH,
    ARM_MIN_REACH,
    BOUNDARY_BLEND_FRAMES,
    HINGE_SHARE,
    PELVIS_GRID_M,
    _at_least,
    _eased_off,
    _out_of_range,
    hinge_trunk,
    knee_safe_pelvis_z,
    lean_trunk,
    object_path,
)


@pytest.fixture(scope="module")
def body():
    return default_body()


def _arm(body) -> float:
    off = np.asarray(body.rest_offsets, float)
    return float(np.linalg.norm(off[JOINT_INDEX["right_elbow"]]) + np.linalg.norm(off[JOINT_INDEX["right_wrist"]]))


def _clip(T: int, pose_body=None, z=0.95) -> Clip:
    trans = np.zeros((T, 3))
    trans[:, 2] = z
    return Clip(trans=trans, root_orient=np.zeros((T, 3)), pose_body=np.zeros((T, 63)) if pose_body is None else pose_body,
                pose_hand=np.zeros((T, 90)), contacts=np.zeros((T, 4)))


def test_lean_trunk_bends_the_chain_above_the_spine_by_the_lean(body):
    lean = np.array([0.0, 0.5, 1.2])
    pb = lean_trunk(np.zeros((3, 63)), lean)
    z = np.zeros((3, 3))
    joints, _ = body.fk(z, z, pb, np.zeros((3, 90)))
    rest, _ = body.fk(z, z, np.zeros((3, 63)), np.zeros((3, 90)))
    s1, neck = JOINT_INDEX["spine3"], JOINT_INDEX["neck"]
    u, v = rest[:, neck] - rest[:, s1], joints[:, neck] - joints[:, s1]
    angle = np.arccos(np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1))
    # spine3 -> neck has turned by all three spine joints' shares: the whole lean
    np.testing.assert_allclose(angle, lean, atol=1e-6)
    assert joints[2, neck, 2] > joints[1, neck, 2] > joints[0, neck, 2] - 1e-9  # forward: the body frame's +z
    np.testing.assert_allclose(joints[:, JOINT_INDEX["left_hip"]], rest[:, JOINT_INDEX["left_hip"]], atol=1e-9)


def _trunk_tilt(body, root, pb) -> np.ndarray:
    """(T,) radians between the pelvis-to-neck line and the vertical."""
    T = len(root)
    joints, _ = body.fk(np.zeros((T, 3)), root, pb, np.zeros((T, 90)))
    v = joints[:, JOINT_INDEX["neck"]] - joints[:, 0]
    return np.arccos(v[:, 2] / np.linalg.norm(v, axis=-1))


def test_hinge_trunk_tips_the_pelvis_by_its_share_and_bends_the_trunk_further_than_the_spine_alone(body):
    from hoigen.body.skeleton import standing_root_orient

    T = 3
    lean = np.array([0.0, 0.8, 1.6])
    up = standing_root_orient(np.zeros(T))
    root, pb = hinge_trunk(up, np.zeros((T, 63)), lean)
    R = axis_angle_to_matrix(root)
    # the pelvis' up axis (body +y) tipped forward by exactly its share, about its own lateral axis
    tip = np.arccos(np.clip(R[:, 2, 1], -1.0, 1.0))
    np.testing.assert_allclose(tip, HINGE_SHARE * lean, atol=1e-9)
    np.testing.assert_allclose(R[:, :, 0], axis_angle_to_matrix(up)[:, :, 0], atol=1e-9)  # lateral axis kept
    np.testing.assert_allclose(pb, lean_trunk(np.zeros((T, 63)), (1.0 - HINGE_SHARE) * lean), atol=1e-12)
    hinged = _trunk_tilt(body, root, pb)
    spine_only = _trunk_tilt(body, up, lean_trunk(np.zeros((T, 63)), lean))
    assert hinged[0] == pytest.approx(spine_only[0], abs=1e-9)
    assert np.all(hinged[1:] > spine_only[1:] + 0.2)  # the spine alone tips the trunk far less than its lean


def test_the_knee_safe_pelvis_height_is_the_lowest_that_keeps_both_knees_out_of_the_floor(body):
    from hoigen.body.skeleton import standing_root_orient
    from hoigen.procedural.posture import flat_ankle_position, leg_geometry, leg_ik

    g = leg_geometry(body)
    root = standing_root_orient(np.zeros(2))  # facing +y
    trans = np.zeros((2, 3))
    hip = abs(float(g.hip["left"][0]))
    # frame 0: feet beside each other under the hips; frame 1: the left foot 0.3 m behind.
    ankles = {"left": np.array([[hip, 0.0], [hip, -0.3]]), "right": np.array([[-hip, 0.0], [-hip, 0.0]])}
    low = 0.2
    z = knee_safe_pelvis_z(body, trans, root, ankles, low)
    assert z[1] > z[0] + 0.05  # a foot set back keeps the pelvis higher

    caps = body.capsules
    clear = float(max(caps.radius[caps.index("left_thigh")], caps.radius[caps.index("left_shank")]))
    Rp = axis_angle_to_matrix(root)

    def lowest_knee(frame: int, pelvis_z: float) -> float:
        P = np.array([[0.0, 0.0, pelvis_z]])
        out = []
        for side, xy in ankles.items():
            A = flat_ankle_position(body, xy[frame:frame + 1])
            R_hip, _, _ = leg_ik(body, P, Rp[frame:frame + 1], side, A, Rp[frame:frame + 1])
            knee = P + Rp[frame] @ g.hip[side] + (Rp[frame] @ R_hip[0]) @ g.knee[side]
            out.append(float(knee[0, 2]))
        return min(out)

    for k in (0, 1):
        assert lowest_knee(k, z[k]) - clear >= 0.0  # clear at the height given ...
        if z[k] - PELVIS_GRID_M >= low:  # ... and not one step lower
            assert lowest_knee(k, z[k] - PELVIS_GRID_M) - clear < 0.0


def test_eased_off_lets_go_no_faster_than_its_step_after_the_release():
    x = np.zeros(12)
    x[4:8] = 1.0  # held over [4, 8), let go at once on both sides
    out = _eased_off(x, 8, 0.25)
    np.testing.assert_allclose(out[:8], x[:8])  # up to the release as it was (the first frame is given)
    np.testing.assert_allclose(out[8:], [0.75, 0.5, 0.25, 0.0])  # then let go a step a frame
    slow = np.linspace(1.0, 0.0, 12)  # already slower than the step: kept as it is
    np.testing.assert_allclose(_eased_off(slow, 0, 0.25), slow)


def test_out_of_range_moves_the_shoulder_into_the_arms_range(body):
    arm = _arm(body)
    x = np.array([1.0, 0.0, 0.0])
    d = np.stack([0.3 * arm * x, 0.8 * arm * x, 1.0 * arm * x, 1.3 * arm * x])
    move = _out_of_range(body, d)
    np.testing.assert_allclose(move[0], -(ARM_MIN_REACH - 0.3) * arm * x, atol=1e-12)  # away: it would fold shut
    np.testing.assert_allclose(move[1], 0.0, atol=1e-12)  # in range
    np.testing.assert_allclose(move[2], (1.0 - ARM_MAX_REACH) * arm * x, atol=1e-12)  # toward: keep a bend
    # beyond the arm's length only the bend is asked for here (the rest is the wrist's own miss)
    np.testing.assert_allclose(move[3], (1.0 - ARM_MAX_REACH) * arm * x, atol=1e-12)


def test_stand_up_ends_in_the_first_frames_posture_and_keeps_what_comes_before(body):
    T, start = 40, 25
    pb = np.zeros((T, 63))
    k = JOINT_INDEX["left_knee"]
    pb[:, 3 * (k - 1)] = np.linspace(0.0, 1.5, T)  # bending the knee more and more
    clip = _clip(T, pb)
    clip.trans[:, 2] = np.linspace(0.95, 0.5, T)  # and crouching
    clip.trans[:, 0] = np.linspace(0.0, 1.0, T)  # while walking along x
    clip.root_orient[:] = np.array([0.0, 0.0, 0.7])  # turned
    out = stand_up(clip, start)
    np.testing.assert_allclose(out.pose_body[:start + 1], clip.pose_body[:start + 1], atol=1e-9)
    np.testing.assert_allclose(out.trans[:start + 1], clip.trans[:start + 1], atol=1e-12)
    np.testing.assert_allclose(out.pose_body[-1], clip.pose_body[0], atol=1e-9)
    assert out.trans[-1, 2] == pytest.approx(clip.trans[0, 2])
    np.testing.assert_allclose(out.trans[:, :2], clip.trans[:, :2])  # the floor path is its own
    np.testing.assert_allclose(axis_angle_to_matrix(out.root_orient[-1]), axis_angle_to_matrix(clip.root_orient[-1]),
                               atol=1e-9)


def test_object_path_meets_start_and_goal_and_keeps_the_middle():
    n, span = 200, (40, 160)
    t = np.zeros((n, 3))
    t[:, 0] = np.linspace(0.0, 2.0, n)
    t[:, 2] = 0.8
    R = np.repeat(np.eye(3)[None], n, 0)
    start = (np.array([t[40, 0] + 0.05, 0.0, 0.75]), rot_z(0.1))
    goal = (np.array([t[159, 0] - 0.04, 0.02, 0.78]), rot_z(-0.1))
    pt, pR = object_path(t, R, span, start, goal, mesh=None)
    np.testing.assert_allclose(pt[:40], np.broadcast_to(start[0], (40, 3)))
    np.testing.assert_allclose(pt[160:], np.broadcast_to(goal[0], (40, 3)))
    np.testing.assert_allclose(pt[40], start[0], atol=1e-9)  # no jump where the hands close ...
    np.testing.assert_allclose(pt[159], goal[0], atol=1e-9)  # ... nor where they open
    np.testing.assert_allclose(pR[40], start[1], atol=1e-9)
    np.testing.assert_allclose(pR[159], goal[1], atol=1e-9)
    mid = slice(40 + BOUNDARY_BLEND_FRAMES + 1, 160 - BOUNDARY_BLEND_FRAMES - 1)
    np.testing.assert_allclose(pt[mid], t[mid], atol=1e-6)  # the offsets do not tilt the carry
    np.testing.assert_allclose(pR[mid], R[mid], atol=1e-6)


def test_object_path_is_held_up_to_the_carry_height_away_from_the_ends():
    n, span = 200, (40, 160)
    t = np.zeros((n, 3))  # dragged along the floor
    t[:, 0] = np.linspace(0.0, 2.0, n)
    R = np.repeat(np.eye(3)[None], n, 0)
    prior = np.full(n, 0.5)
    pt, _ = object_path(t, R, span, (t[40], np.eye(3)), (t[159], np.eye(3)), mesh=None, prior_z=prior)
    assert pt[100, 2] == pytest.approx(0.4, abs=1e-6)  # the script's height less CARRY_SLACK_M
    assert pt[40, 2] == pytest.approx(0.0) and pt[159, 2] == pytest.approx(0.0)  # on its support at the ends


def test_at_least_raises_only_what_is_below_the_floor():
    f = np.arange(120)
    z = 0.9 - 0.8 * np.exp(-(((f - 60) / 12.0) ** 2))  # a crouch down to 0.1 m and back
    out = _at_least(z, 0.3)
    assert out.min() >= 0.3
    np.testing.assert_allclose(out[:20], z[:20], atol=1e-6)  # well above the floor: as it was
    assert np.all(out >= z - 1e-12)
    assert np.abs(np.diff(out)).max() <= np.abs(np.diff(z)).max() + 1e-9  # no faster than the crouch itself
