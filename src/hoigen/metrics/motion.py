"""Body-motion metrics: foot sliding, foot height, human speed limits, pose and waypoint errors.

Pure functions on numpy arrays. Joint arrays are `joints: (T, J, 3) metres, world frame (z up)`
in SMPL-X order (conventions.JOINT_NAMES); `contacts: (T, 4)` columns as conventions.CONTACT_NAMES.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoigen.conventions import (
    ANKLE,
    FACE_JOINTS,
    FLOOR_Z,
    FOOT,
    FOOT_CONTACT_HEIGHT_ANKLE_M,
    FOOT_CONTACT_HEIGHT_TOE_M,
    FPS,
    HAND_JOINTS,
    JOINT_INDEX,
    JOINT_NAMES,
    WAYPOINT_EVERY_FRAMES,
    WINDOW_FRAMES,
)

# Contact columns of the feet in `contacts` (conventions.CONTACT_NAMES).
FOOT_CONTACT_COLUMN = {"left": 2, "right": 3}

# --- human speed limits -------------------------------------------------------------------------
# Upper bounds on the linear speed (m/s) of each joint group in everyday motion (walking at up to
# ~1.8 m/s, reaching, lifting, carrying). They are generous on purpose: their job is to catch
# pops (a joint jumping between frames), not to judge style. Assumptions behind the numbers:
# - pelvis / trunk: brisk walking 1.3-1.8 m/s, jogging ~3 m/s (gait literature, e.g. Winter,
#   "Biomechanics and Motor Control of Human Movement"); the trunk moves with the pelvis.
# - feet: the swing foot peaks at ~2.5-3x walking speed, ~4-5 m/s at 1.5 m/s (Winter 1992,
#   "Foot trajectory in human gait"), so 7 m/s leaves margin for fast steps.
# - knees: the thigh swings at up to ~8 rad/s in fast walking (0.4 m lever) on top of the
#   body's speed; 6 m/s.
# - hands: point-to-point reaches peak at ~1.9x their mean speed (minimum-jerk profile,
#   Flash & Hogan 1985), 1.5-3 m/s in everyday manipulation; a brisk arm swing ~2.5 m/s.
#   6 m/s for the wrists only rejects jumps.
# - fingers: move with the wrist plus their own flexion (tips travel ~10 cm in ~0.1 s).
# - face joints (jaw, eyes) move with the head.
JOINT_SPEED_LIMIT_GROUPS_MPS: dict[str, tuple[float, tuple[str, ...]]] = {
    "pelvis": (3.0, ("pelvis", "left_hip", "right_hip")),
    "trunk": (3.5, ("spine1", "spine2", "spine3", "neck", "head", "left_collar", "right_collar")),
    "knees": (6.0, ("left_knee", "right_knee")),
    "feet": (7.0, ("left_ankle", "right_ankle", "left_foot", "right_foot")),
    "shoulders": (4.0, ("left_shoulder", "right_shoulder")),
    "elbows": (5.0, ("left_elbow", "right_elbow")),
    "wrists": (6.0, ("left_wrist", "right_wrist")),
    "face": (4.0, tuple(JOINT_NAMES[i] for i in FACE_JOINTS)),
    "fingers": (8.0, tuple(JOINT_NAMES[i] for i in HAND_JOINTS)),
}


def _speed_limit_table() -> np.ndarray:
    limits = np.full(len(JOINT_NAMES), np.nan)
    for limit, names in JOINT_SPEED_LIMIT_GROUPS_MPS.values():
        for name in names:
            limits[JOINT_INDEX[name]] = limit
    assert not np.isnan(limits).any(), "every joint needs a speed limit"
    return limits


# HUMAN_JOINT_SPEED_LIMITS_MPS[j]: the speed limit (m/s) of joint j in SMPL-X order.
HUMAN_JOINT_SPEED_LIMITS_MPS: np.ndarray = _speed_limit_table()

# A pop also shows as a huge per-frame change of a joint's local rotation. Fast everyday joint
# rotations stay well under ~10 rad/s (arm swing ~3 rad/s, a quick head turn ~6 rad/s); fingers
# close faster (a quick grasp ~15-20 rad/s).
ANGULAR_SPEED_LIMIT_RAD_S = 15.0
FINGER_ANGULAR_SPEED_LIMIT_RAD_S = 30.0


@dataclass(frozen=True)
class Violation:
    """One frame-to-frame step where a joint exceeds its limit: between `frame` and `frame + 1`."""

    frame: int
    joint: str
    value: float  # m/s or rad/s
    limit: float

    def __str__(self) -> str:
        return f"{self.joint} at frame {self.frame}: {self.value:.2f} > {self.limit:.2f}"


# --- feet ---------------------------------------------------------------------------------------


def foot_slide_per_contact_frame(
    joints: np.ndarray,
    contacts: np.ndarray,
    foot_joints: dict[str, tuple[int, ...]] | None = None,
) -> float:
    """Mean horizontal displacement (metres) of a planted foot per contact frame.

    joints: (T, J, 3) metres; contacts: (T, 4) with the feet in columns 2 (left) and 3 (right).
    For every foot and every pair of consecutive frames both labelled in contact, the xy
    displacement of each of the foot's joints (default: ankle and toe-ball joint) is taken; the
    result is the mean over all of them. 0.0 when no foot is ever in contact on two consecutive
    frames. A foot moving 1 cm per frame while in contact gives 0.01.
    """
    joints = np.asarray(joints, dtype=float)
    contacts = np.asarray(contacts) > 0.5
    if foot_joints is None:
        foot_joints = {side: (ANKLE[side], FOOT[side]) for side in ("left", "right")}
    displacements = []
    for side, idx in foot_joints.items():
        both = contacts[1:, FOOT_CONTACT_COLUMN[side]] & contacts[:-1, FOOT_CONTACT_COLUMN[side]]
        if not both.any():
            continue
        xy = joints[:, list(idx), :2]
        step = np.linalg.norm(xy[1:] - xy[:-1], axis=-1)  # (T-1, len(idx))
        displacements.append(step[both].ravel())
    if not displacements:
        return 0.0
    return float(np.concatenate(displacements).mean())


def estimate_floor_height(joints: np.ndarray, static_step_m: float = 0.005, eps_m: float = 0.005,
                          min_samples: int = 3) -> float:
    """Floor height (metres) from the heights of the toe joints while they stand still.

    As CHOIS: toe heights at frames where the toe moves under `static_step_m` per frame are
    clustered (1D density clustering, neighbours within `eps_m`, clusters of >= `min_samples`)
    and the lowest cluster's median is the floor. FLOOR_Z when no toe ever stands still.
    """
    joints = np.asarray(joints, dtype=float)
    heights = []
    for side in ("left", "right"):
        toe = joints[:, FOOT[side]]
        step = np.linalg.norm(np.diff(toe, axis=0), axis=-1)
        step = np.append(step, step[-1:]) if len(step) else np.zeros(len(toe))
        heights.append(toe[step < static_step_m, 2])
    h = np.sort(np.concatenate(heights))
    if len(h) == 0:
        return FLOOR_Z
    # Split the sorted heights where neighbours are further apart than eps: 1D single linkage.
    breaks = np.flatnonzero(np.diff(h) > eps_m) + 1
    clusters = [c for c in np.split(h, breaks) if len(c) >= min_samples]
    if not clusters:
        return FLOOR_Z
    return float(min(np.median(c) for c in clusters))


def foot_skating_chois(joints: np.ndarray, fps: float = FPS,
                       floor_height_m: float | None = FLOOR_Z) -> float:
    """The FS foot-sliding score of CHOIS / the paper's tables (REFERENCE.md), lower is better.

    joints: (T, J, 3) metres. For each of the 4 foot joints (ankles, toe-balls) and each frame t,
    the xy displacement to frame t+1 is weighted by (2 - 2^(h/H)) where its height h above the
    floor is under H (0.08 m ankles, 0.04 m toes), summed, divided by T and multiplied by 1000
    (the CHOIS scaling the tables report); the 4 joints are averaged. Displacements are taken per
    1/30 s so a clip at another `fps` scores the same motion alike. `floor_height_m=None`
    estimates the floor as CHOIS does (estimate_floor_height); the default is hoigen's floor z=0.
    """
    joints = np.asarray(joints, dtype=float)
    T = joints.shape[0]
    if T < 2:
        return 0.0
    floor = estimate_floor_height(joints) if floor_height_m is None else float(floor_height_m)
    scores = []
    for idx, limit in ((ANKLE["left"], FOOT_CONTACT_HEIGHT_ANKLE_M), (FOOT["left"], FOOT_CONTACT_HEIGHT_TOE_M),
                       (ANKLE["right"], FOOT_CONTACT_HEIGHT_ANKLE_M), (FOOT["right"], FOOT_CONTACT_HEIGHT_TOE_M)):
        p = joints[:, idx]
        disp = np.linalg.norm(p[1:, :2] - p[:-1, :2], axis=-1) * (fps / FPS)
        h = p[:-1, 2] - floor
        low = h < limit
        scores.append(np.sum(np.abs(disp * (2.0 - 2.0 ** (h / limit)))[low]) / T * 1000.0)
    return float(np.mean(scores))


def min_foot_height(points: np.ndarray, floor_height_m: float = FLOOR_Z) -> float:
    """Lowest height (metres, negative = below the floor) of any foot point at any frame.

    points: (T, N, 3) metres, either the whole `joints` array's foot joints, or foot surface
    points (heels and toes, posture.foot_world_points). A full (T, 55, 3) joints array is reduced
    to conventions.FOOT_JOINTS first.
    """
    points = np.asarray(points, dtype=float)
    if points.ndim == 3 and points.shape[1] == len(JOINT_NAMES):
        points = points[:, [ANKLE["left"], ANKLE["right"], FOOT["left"], FOOT["right"]]]
    return float(points[..., 2].min() - floor_height_m)


def h_feet(joints: np.ndarray, floor_height_m: float = FLOOR_Z) -> float:
    """H_feet (metres): mean over frames of the height of the lowest foot joint above the floor.

    joints: (T, J, 3) metres; foot joints are the ankles and toe-balls (conventions.FOOT_JOINTS).
    """
    joints = np.asarray(joints, dtype=float)
    feet = joints[:, [ANKLE["left"], ANKLE["right"], FOOT["left"], FOOT["right"]], 2]
    return float(np.mean(feet.min(axis=1) - floor_height_m))


# --- speeds ---------------------------------------------------------------------------------------


def joint_speeds(joints: np.ndarray, fps: float = FPS) -> np.ndarray:
    """Linear speed (T-1, J) in m/s of every joint between consecutive frames."""
    joints = np.asarray(joints, dtype=float)
    return np.linalg.norm(np.diff(joints, axis=0), axis=-1) * fps


def joint_speed_violations(joints: np.ndarray, fps: float = FPS,
                           limits_mps: np.ndarray | None = None) -> list[Violation]:
    """Every (frame, joint) whose speed exceeds its human limit, worst first.

    joints: (T, J, 3) metres; limits_mps: (J,) m/s, default HUMAN_JOINT_SPEED_LIMITS_MPS.
    """
    speeds = joint_speeds(joints, fps)
    limits = HUMAN_JOINT_SPEED_LIMITS_MPS if limits_mps is None else np.asarray(limits_mps, dtype=float)
    limits = limits[: speeds.shape[1]]
    frames, js = np.nonzero(speeds > limits[None])
    out = [Violation(int(f), JOINT_NAMES[j] if j < len(JOINT_NAMES) else str(j), float(speeds[f, j]),
                     float(limits[j])) for f, j in zip(frames, js)]
    return sorted(out, key=lambda v: v.limit - v.value)


def _as_rotmats(rotations: np.ndarray) -> np.ndarray:
    r = np.asarray(rotations, dtype=float)
    if r.shape[-2:] == (3, 3):
        return r
    if r.shape[-1] % 3 == 0 and r.shape[-1] != 3:  # flattened axis-angle (T, 3J)
        r = r.reshape(*r.shape[:-1], -1, 3)
    from hoigen.geometry.rotations import axis_angle_to_matrix
    return axis_angle_to_matrix(r)


def angular_speeds(rotations: np.ndarray, fps: float = FPS) -> np.ndarray:
    """Angular speed (T-1, J) in rad/s of rotations between consecutive frames.

    rotations: (T, J, 3, 3) matrices, (T, J, 3) axis-angle, or flattened (T, 3J) axis-angle
    (e.g. `pose_body`). The angle of R_t^T R_{t+1} times fps.
    """
    R = _as_rotmats(rotations)
    return rotation_angle(np.einsum("tjba,tjbc->tjac", R[:-1], R[1:])) * fps


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle (...) in radians of rotations (..., 3, 3), accurate near 0 (unlike acos of the trace)."""
    from hoigen.geometry.rotations import matrix_to_axis_angle
    return np.linalg.norm(matrix_to_axis_angle(np.asarray(R, dtype=float)), axis=-1)


def angular_speed_violations(rotations: np.ndarray, fps: float = FPS, joint_ids: list[int] | None = None,
                             limit_rad_s: float = ANGULAR_SPEED_LIMIT_RAD_S,
                             finger_limit_rad_s: float = FINGER_ANGULAR_SPEED_LIMIT_RAD_S) -> list[Violation]:
    """Every (frame, joint) whose local rotation turns faster than the limit, worst first.

    rotations: local rotations in any layout angular_speeds accepts; joint_ids: (J,) the SMPL-X
    index of each column (default 0..J-1, i.e. all 55 local rotations with the root first).
    Finger joints use `finger_limit_rad_s`. A discontinuity at a segment boundary shows up here
    as a single frame with an enormous angular speed.
    """
    speeds = angular_speeds(rotations, fps)
    ids = list(range(speeds.shape[1])) if joint_ids is None else list(joint_ids)
    hand = set(HAND_JOINTS)
    limits = np.array([finger_limit_rad_s if j in hand else limit_rad_s for j in ids])
    frames, cols = np.nonzero(speeds > limits[None])
    out = [Violation(int(f), JOINT_NAMES[ids[c]], float(speeds[f, c]), float(limits[c]))
           for f, c in zip(frames, cols)]
    return sorted(out, key=lambda v: v.limit - v.value)


# --- errors against references --------------------------------------------------------------------


def mpjpe(joints: np.ndarray, reference: np.ndarray, root_relative: bool = False) -> float:
    """Mean per-joint position error (metres) between (T, J, 3) arrays.

    root_relative=True subtracts each frame's root (joint 0) first, as CHOIS does.
    """
    a = np.asarray(joints, dtype=float)
    b = np.asarray(reference, dtype=float)
    if root_relative:
        a = a - a[:, :1]
        b = b - b[:, :1]
    return float(np.linalg.norm(a - b, axis=-1).mean())


def waypoint_frames(num_frames: int, every: int = WAYPOINT_EVERY_FRAMES, window: int = WINDOW_FRAMES) -> np.ndarray:
    """Frames (W,) that carry a waypoint: 29, 59, 89, 119 of each 120-frame window that fits."""
    frames = np.arange(every - 1, num_frames, every)
    return frames[frames < (num_frames // window) * window] if num_frames >= window else frames


def root_xy_error_at_waypoints(trans: np.ndarray, waypoints_xy: np.ndarray,
                               frames: np.ndarray | None = None) -> float:
    """T_xy (metres): mean xy distance between the root and each waypoint at its frame.

    trans: (T, 3) pelvis positions; waypoints_xy: (W, 2) targets; frames: (W,) frame of each
    waypoint (default waypoint_frames(T), which then must match W).
    """
    trans = np.asarray(trans, dtype=float)
    waypoints_xy = np.asarray(waypoints_xy, dtype=float)
    frames = waypoint_frames(len(trans)) if frames is None else np.asarray(frames, dtype=int)
    if len(frames) != len(waypoints_xy):
        raise ValueError(f"{len(waypoints_xy)} waypoints but {len(frames)} waypoint frames")
    return float(np.linalg.norm(trans[frames, :2] - waypoints_xy, axis=-1).mean())
