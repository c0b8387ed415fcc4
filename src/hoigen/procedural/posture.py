"""Standing and posture helpers shared by the procedural blocks: a relaxed standing state, the
standing pelvis height, analytic leg IK that puts the ankles (and foot orientations) at world
targets, foot sole points, and the numpy rotation helpers the blocks use.

All functions are numpy (float64); a `Clip` holds SMPL-X-style parameters (hoigen.clip).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hoigen.body.hand import reference_pose_hand
from hoigen.body.skeleton import BodyModel, standing_root_orient
from hoigen.clip import Clip
from hoigen.conventions import (
    ANKLE,
    FLOOR_Z,
    FOOT,
    JOINT_INDEX,
    NUM_BODY_JOINTS,
    SIDES,
    facing_vector,
)
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    heading_rotation,
    heading_yaw_from_root,
    matrix_to_axis_angle,
)

# Relaxed standing: knees this much short of straight (pelvis lowered by it), so the legs are
# never at the singular, fully stretched IK configuration.
STANDING_KNEE_SOFTNESS_M = 0.004
# Relaxed arms (from the T-pose): the upper arm turned down by ARM_HANG_DEG about the body's
# forward axis, a little forward, elbows slightly bent; the palms then face the thighs.
ARM_HANG_DEG = 82.0
ARM_FORWARD_DEG = 4.0
ELBOW_BEND_DEG = 14.0
# Standing stance: ankle centres this far apart, as a fraction of the hip-joint separation.
STANCE_WIDTH_OF_HIPS = 1.0
# Leg IK never stretches a leg beyond this fraction of its full reach (keeps the knee solvable).
MAX_LEG_REACH_FRACTION = 0.999

# Joint groups (SMPL-X indices).
LEG_JOINTS = {s: (JOINT_INDEX[f"{s}_hip"], JOINT_INDEX[f"{s}_knee"], ANKLE[s], FOOT[s]) for s in SIDES}
ARM_JOINTS = {s: tuple(JOINT_INDEX[f"{s}_{n}"] for n in ("collar", "shoulder", "elbow", "wrist")) for s in SIDES}
# Everything that upper_body_hold keeps rigid: spine3 and every joint above it.
UPPER_BODY_JOINTS = tuple(
    JOINT_INDEX[n] for n in ("spine3", "neck", "head", "left_collar", "right_collar", "left_shoulder",
                             "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")
)
_AA_MIRROR = np.array([1.0, -1.0, -1.0])  # axis-angle of the mirror image across the body's x = 0


# --- numpy rotation helpers ---------------------------------------------------------------------


def _axis_rot(angle, i: int, j: int) -> np.ndarray:
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    k = 3 - i - j
    R[..., k, k] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def rx(angle) -> np.ndarray:
    """Rotations (..., 3, 3) about +x by `angle` (...) radians."""
    return _axis_rot(angle, 1, 2)


def ry(angle) -> np.ndarray:
    """Rotations (..., 3, 3) about +y."""
    return _axis_rot(angle, 2, 0)


def rz(angle) -> np.ndarray:
    """Rotations (..., 3, 3) about +z."""
    return _axis_rot(angle, 0, 1)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


# --- body geometry ------------------------------------------------------------------------------


@dataclass(frozen=True)
class LegGeometry:
    """Rest geometry of the legs and feet of a body (metres, rest frame = joint-local frames).

    hip[s]: hip joint offset from the pelvis; knee, ankle: thigh and shank offsets (same both
    sides up to the x mirror); ball: toe-ball (foot joint) offset from the ankle; heel: centre of
    the heel sphere in the ankle frame; toe_tip: centre of the toe-tip sphere in the ball frame;
    foot_radius: radius of the foot capsules; flat_ankle_height: ankle height when the foot is
    flat on the floor.
    """

    hip: dict[str, np.ndarray]
    knee: dict[str, np.ndarray]
    ankle: dict[str, np.ndarray]
    ball: dict[str, np.ndarray]
    heel: dict[str, np.ndarray]
    toe_tip: dict[str, np.ndarray]
    foot_radius: float
    flat_ankle_height: float
    standing_pelvis_height: float
    leg_length: float


def leg_geometry(body: BodyModel) -> LegGeometry:
    """The body's LegGeometry (built once, kept on the body)."""
    return body.derived("leg_geometry", lambda: _build_leg_geometry(body))


def _build_leg_geometry(body: BodyModel) -> LegGeometry:
    off = body.rest_offsets.detach().cpu().double().numpy()
    caps = body.capsules
    radius = float(caps.radius[caps.index("left_heel")])
    d = {k: {} for k in ("hip", "knee", "ankle", "ball", "heel", "toe_tip")}
    for s in SIDES:
        hip, knee, ankle, ball = LEG_JOINTS[s]
        d["hip"][s], d["knee"][s], d["ankle"][s], d["ball"][s] = off[hip], off[knee], off[ankle], off[ball]
        d["heel"][s] = body.extra_points[f"{s}_heel"][1].detach().cpu().double().numpy()
        d["toe_tip"][s] = body.extra_points[f"{s}_toe_tip"][1].detach().cpu().double().numpy()
    s = "left"
    lowest = min(d["heel"][s][1], d["ball"][s][1], d["ball"][s][1] + d["toe_tip"][s][1]) - radius
    flat_ankle = FLOOR_Z - lowest
    return LegGeometry(**d, foot_radius=radius, flat_ankle_height=float(flat_ankle),
                       standing_pelvis_height=float(body.standing_pelvis_height_m),
                       leg_length=float(np.linalg.norm(d["knee"][s]) + np.linalg.norm(d["ankle"][s])))


def standing_pelvis_height(body: BodyModel) -> float:
    """Pelvis height (metres) of the relaxed standing state: feet flat, knees just short of straight."""
    return leg_geometry(body).standing_pelvis_height - STANDING_KNEE_SOFTNESS_M


def flat_ankle_position(body: BodyModel, ankle_xy) -> np.ndarray:
    """Ankle position (..., 3) of a foot standing flat on the floor with its ankle above `ankle_xy` (..., 2)."""
    xy = np.asarray(ankle_xy, dtype=float)
    return np.concatenate([xy, np.full(xy.shape[:-1] + (1,), leg_geometry(body).flat_ankle_height)], -1)


def stance_ankles_xy(body: BodyModel, pelvis_xy, yaw_rad, width_m: float | None = None) -> dict[str, np.ndarray]:
    """Ankle xy of both feet of a body standing with its pelvis over `pelvis_xy`, facing `yaw_rad`.

    The ankles sit `width_m` apart (default: the hip-joint separation) and as far behind the
    pelvis as in the rest pose.
    """
    g = leg_geometry(body)
    if width_m is None:
        width_m = STANCE_WIDTH_OF_HIPS * 2 * abs(g.hip["left"][0])
    back = g.hip["left"][2] + g.knee["left"][2] + g.ankle["left"][2]  # rest forward offset (<0: behind)
    fwd = facing_vector(yaw_rad)
    left = facing_vector(np.asarray(yaw_rad) + np.pi / 2)
    p = np.asarray(pelvis_xy, dtype=float)
    return {"left": p + fwd * back + left * width_m / 2, "right": p + fwd * back - left * width_m / 2}


def relaxed_arm_pose(side: str) -> dict[int, np.ndarray]:
    """Local rotations (3, 3) of one arm hanging relaxed at the side: joint index -> rotation."""
    sh = rx(-np.radians(ARM_FORWARD_DEG)) @ rz(-np.radians(ARM_HANG_DEG))
    el = ry(-np.radians(ELBOW_BEND_DEG))
    collar, shoulder, elbow, wrist = ARM_JOINTS[side]
    out = {collar: np.eye(3), shoulder: sh, elbow: el, wrist: np.eye(3)}
    if side == "right":
        out = {j: axis_angle_to_matrix(matrix_to_axis_angle(R) * _AA_MIRROR) for j, R in out.items()}
    return out


def relaxed_pose_body() -> np.ndarray:
    """pose_body (63,): spine and head at rest, arms hanging relaxed, legs straight."""
    pose = np.zeros((NUM_BODY_JOINTS, 3))
    for s in SIDES:
        for j, R in relaxed_arm_pose(s).items():
            pose[j - 1] = matrix_to_axis_angle(R)
    return pose.reshape(-1)


# --- leg IK -------------------------------------------------------------------------------------


def leg_ik(body: BodyModel, pelvis_pos: np.ndarray, pelvis_R: np.ndarray, side: str,
           ankle_target: np.ndarray, ankle_R: np.ndarray, knee_lateral: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Analytic two-bone IK of one leg: local rotations (T, 3, 3) of hip, knee and ankle.

    pelvis_pos (T, 3), pelvis_R (T, 3, 3) world; ankle_target (T, 3) world ankle position;
    ankle_R (T, 3, 3) world orientation of the ankle (foot) frame. The knee is a hinge about the
    thigh's lateral axis (it bends forward); `knee_lateral` (T, 3) world is the axis the knee hinge
    should line up with (default: the pelvis' lateral axis plus the foot's as far as the two
    agree, so the knee points where the foot points). The ankle reaches the target exactly
    unless it is beyond MAX_LEG_REACH_FRACTION of the leg's reach (then the leg stretches
    toward it).
    """
    g = leg_geometry(body)
    P = np.asarray(pelvis_pos, dtype=float)
    Rp = np.asarray(pelvis_R, dtype=float)
    A = np.asarray(ankle_target, dtype=float)
    Ra = np.asarray(ankle_R, dtype=float)
    ok, oa = g.knee[side], g.ankle[side]
    H = P + Rp @ g.hip[side]
    v = np.einsum("tji,tj->ti", Rp, A - H)  # target hip->ankle in the pelvis frame
    D = np.linalg.norm(v, axis=-1)
    # |ok + Rx(th) oa|^2 = |ok|^2 + |oa|^2 + 2 (p cos th + q sin th)
    p = ok[1] * oa[1] + ok[2] * oa[2]
    q = ok[2] * oa[1] - ok[1] * oa[2]
    M = np.hypot(p, q)
    phi = np.arctan2(q, p)
    d_max = np.sqrt(ok @ ok + oa @ oa + 2 * M) * MAX_LEG_REACH_FRACTION
    d_min = np.sqrt(max(ok @ ok + oa @ oa - 2 * M, 0.0)) * 1.05
    D = np.clip(D, d_min, d_max)
    c = np.clip((D**2 - ok @ ok - oa @ oa) / (2 * M), -1.0, 1.0)
    theta = phi + np.arccos(c)  # the flexion branch: theta = 0 is the rest (straight) leg
    R_knee = rx(theta)
    v_rest = ok + np.einsum("tij,j->ti", R_knee, oa)
    e_r = _unit(v_rest)
    x_axis = np.array([1.0, 0.0, 0.0])  # the knee hinge (the leg's bend plane is the rest y-z plane)
    n_r = _unit(x_axis - np.sum(x_axis * e_r, -1, keepdims=True) * e_r)
    e_t = _unit(v)
    if knee_lateral is None:  # the foot's lateral axis counts as far as it agrees with the pelvis'
        agree = np.clip(np.sum(Ra[..., :, 0] * Rp[..., :, 0], -1, keepdims=True), 0.0, 1.0)
        knee_lateral = _unit(Rp[..., :, 0] + agree * Ra[..., :, 0])
    L = np.einsum("tji,tj->ti", Rp, np.asarray(knee_lateral, dtype=float))
    n_t = _unit(L - np.sum(L * e_t, -1, keepdims=True) * e_t)
    F_r = np.stack([e_r, n_r, np.cross(e_r, n_r)], -1)
    F_t = np.stack([e_t, n_t, np.cross(e_t, n_t)], -1)
    R_hip = F_t @ np.swapaxes(F_r, -1, -2)
    G_knee = Rp @ R_hip @ R_knee
    R_ankle = np.swapaxes(G_knee, -1, -2) @ Ra
    return R_hip, R_knee, R_ankle


def place_feet(body: BodyModel, clip: Clip, left_target: np.ndarray, right_target: np.ndarray,
               left_rot: np.ndarray | None = None, right_rot: np.ndarray | None = None,
               toe_bend_rad: np.ndarray | None = None) -> Clip:
    """A copy of `clip` with both legs bent so that the ankles are at world targets.

    left_target, right_target: (T, 3) or (3,) ankle positions (flat_ankle_position gives the
    ankle of a foot flat on the floor); left_rot, right_rot: (T, 3, 3) world foot (ankle frame)
    orientations, default flat on the floor facing the pelvis heading (heading_rotation);
    toe_bend_rad: (T, 2) rotation of the toes about the foot's lateral axis (positive lifts the
    toes), default 0. Only the hip, knee, ankle and foot joints change.
    """
    T = clip.num_frames
    Rp = axis_angle_to_matrix(clip.root_orient)
    targets = {"left": left_target, "right": right_target}
    rots = {"left": left_rot, "right": right_rot}
    pose = clip.pose_body.reshape(T, NUM_BODY_JOINTS, 3).copy()
    for k, s in enumerate(SIDES):
        A = np.broadcast_to(np.asarray(targets[s], dtype=float), (T, 3))
        Ra = rots[s]
        Ra = heading_rotation(heading_yaw_from_root(Rp)) if Ra is None else np.broadcast_to(np.asarray(Ra, float), (T, 3, 3))
        R_hip, R_knee, R_ankle = leg_ik(body, clip.trans, Rp, s, A, Ra)
        hip, knee, ankle, ball = LEG_JOINTS[s]
        bend = np.zeros(T) if toe_bend_rad is None else np.broadcast_to(np.asarray(toe_bend_rad, float), (T, 2))[:, k]
        for j, R in ((hip, R_hip), (knee, R_knee), (ankle, R_ankle), (ball, rx(-bend))):
            pose[:, j - 1] = matrix_to_axis_angle(R)
    return replace(clip, pose_body=pose.reshape(T, -1), objects=dict(clip.objects), phases=list(clip.phases))


def standing_state(body: BodyModel, xy, yaw_rad: float, stance_width_m: float | None = None) -> Clip:
    """A one-frame clip of `body` standing relaxed with its pelvis over `xy` (2,), facing scene yaw
    `yaw_rad`: feet flat on the floor at hip width, knees soft, arms hanging at the sides with
    the elbows slightly bent, hands relaxed; both feet labelled in contact."""
    xy = np.asarray(xy, dtype=float)
    trans = np.array([[xy[0], xy[1], standing_pelvis_height(body)]])
    root = np.asarray(standing_root_orient(float(yaw_rad)), dtype=float)[None]
    clip = Clip(trans, root, relaxed_pose_body()[None], reference_pose_hand(body, "relaxed")[None],
                np.array([[0.0, 0.0, 1.0, 1.0]]))
    ankles = stance_ankles_xy(body, xy, yaw_rad, stance_width_m)
    R = heading_rotation(yaw_rad)[None]
    return place_feet(body, clip, flat_ankle_position(body, ankles["left"])[None],
                      flat_ankle_position(body, ankles["right"])[None], R, R)


# --- feet -----------------------------------------------------------------------------------------

FOOT_POINT_NAMES = ("left_heel", "left_ball", "left_toe", "right_heel", "right_ball", "right_toe")


def foot_world_points(body: BodyModel, joints: np.ndarray, global_R: np.ndarray) -> np.ndarray:
    """Lowest points (..., 6, 3) of the foot capsules' end spheres, FOOT_POINT_NAMES order.

    joints (..., 55, 3), global_R (..., 55, 3, 3) from FK. Each point is a sphere centre (heel,
    toe-ball joint, toe tip) minus the foot radius along world z: the capsules' lowest points
    whatever the foot's orientation, so `min z` of these is the foot's lowest point.
    """
    g = leg_geometry(body)
    joints = np.asarray(joints, dtype=float)
    global_R = np.asarray(global_R, dtype=float)
    pts = []
    for s in SIDES:
        a, b = ANKLE[s], FOOT[s]
        heel = joints[..., a, :] + global_R[..., a, :, :] @ g.heel[s]
        ball = joints[..., b, :]
        toe = joints[..., b, :] + global_R[..., b, :, :] @ g.toe_tip[s]
        pts += [heel, ball, toe]
    out = np.stack(pts, axis=-2)
    out[..., 2] -= g.foot_radius
    return out


def clip_fk(body: BodyModel, clip: Clip) -> tuple[np.ndarray, np.ndarray]:
    """FK of a clip: joints (T, 55, 3) and global rotations (T, 55, 3, 3), numpy float64."""
    return body.fk(clip.trans, clip.root_orient, clip.pose_body, clip.pose_hand)
