"""The default body: SMPL-X joint topology with anthropometric rest offsets, forward kinematics,
one capsule per link (for physics, rendering and contact), and standing helpers.

Rest frame = SMPL-X canonical: y up, facing +z, the body's left on +x, T-pose with the palms
down; the pelvis rests at the origin, so `trans` is the pelvis world position.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from hoigen.conventions import (
    BODY_TO_WORLD,
    FLOOR_Z,
    JOINT_INDEX,
    JOINT_NAMES,
    MIRROR,
    NUM_BODY_JOINTS,
    NUM_HAND_JOINTS,
    NUM_JOINTS,
    PARENTS,
    REFERENCE_HEIGHT_M,
)
from hoigen.derived import Derived
from hoigen.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle, rot_z

# The tables below describe an adult of conventions.REFERENCE_HEIGHT_M.

# Joint-centre heights, lengths and widths as fractions of stature for a standing adult, after
# the segment-length ratios of Drillis & Contini (1966) as tabulated by Winter ("Biomechanics and
# Motor Control of Human Movement", fig. 4.1), moved from the bony landmarks to joint centres
# and balanced so that floor-to-head-top is exactly the stature.
STATURE_RATIOS: dict[str, float] = {
    # legs (heights above the floor, standing)
    "ankle_joint_height": 0.044,  # Winter 0.039 at the malleolus; the joint centre is higher
    "hip_joint_height": 0.515,  # greater trochanter 0.530; `leg_ratio` overrides this
    "thigh_share": 0.499,  # thigh / (hip - ankle height); Winter thigh 0.245, shank 0.246
    "hip_joint_separation": 0.090,  # between the hip joint centres (hip breadth 0.191)
    "pelvis_above_hips": 0.045,
    # torso (segment lengths along y); spine1..neck stretch when the legs change length
    "spine1_above_pelvis": 0.068,
    "spine2_above_spine1": 0.076,
    "spine3_above_spine2": 0.032,
    "neck_above_spine3": 0.118,
    "head_above_neck": 0.050,
    "head_top_above_head": 0.049,  # centre of the head capsule's top sphere
    "head_radius": 0.047,  # head breadth ~0.09 of stature
    "collar_above_spine3": 0.060,
    "shoulder_above_collar": 0.022,  # shoulder joints at 0.818 (Winter's shoulder height)
    "collar_lateral": 0.042,
    "shoulder_joint_separation": 0.226,  # biacromial breadth 0.259, joint centres inside it
    # arms (T-pose, along +-x)
    "arm_length": 0.303,  # upper arm + forearm bone lengths; `arm_ratio` overrides this
    "upper_arm_share": 0.512,  # upper arm / arm; Winter upper arm 0.186, forearm 0.146
    # feet
    "ball_forward_of_ankle": 0.071,  # the foot (toe-ball) joint; foot length 0.152
    "heel_behind_ankle": 0.024,  # centre of the heel sphere
    "toe_forward_of_ball": 0.029,  # centre of the toe-tip sphere
    "foot_radius": 0.0147,
    # face (relative to the head joint)
    "jaw_below_head": 0.010,
    "jaw_forward_of_head": 0.012,
    "eye_above_head": 0.036,
    "eye_forward_of_head": 0.050,
    "eye_lateral": 0.019,
}

# Small forward (+z) offsets of the rest joints, fractions of stature: the spine's S-curve,
# shoulders slightly behind the chest, ankles behind the knees.
SAGITTAL_RATIOS: dict[str, float] = {
    "left_hip": -0.003,
    "left_knee": 0.0035,
    "left_ankle": -0.018,
    "spine1": -0.006,
    "spine2": 0.007,
    "spine3": 0.0,
    "neck": -0.012,
    "head": 0.015,
    "left_collar": -0.007,
    "left_shoulder": -0.006,
    "left_elbow": -0.007,
    "left_wrist": 0.0,
}

# Capsule radii, fractions of stature (a ~1.70 m adult: thigh 7 cm, upper arm 4.4 cm, ...).
RADIUS_RATIOS: dict[str, float] = {
    "pelvis": 0.053,
    "abdomen": 0.050,
    "chest": 0.058,
    "upper_chest": 0.050,
    "neck": 0.030,
    "collar": 0.028,
    "upper_arm": 0.026,
    "forearm": 0.021,
    "thigh": 0.041,
    "shank": 0.029,
    # "foot" and "head" come from STATURE_RATIOS
}
# Lateral half-lengths (x) and heights (y) of the across-the-body torso capsules, fractions of
# stature, in the frame of the joint that holds them.
TORSO_WIDTH_RATIOS: dict[str, tuple[float, float, float]] = {
    # name: (half length along x, y, z)
    "pelvis": (0.044, -0.012, -0.003),
    "chest": (0.035, 0.035, 0.0),
    "upper_chest": (0.041, 0.035, -0.006),
}

# The left hand of a 1.70 m adult in metres (scaled by stature / 1.70 and `hand_scale`; the
# right hand mirrors it). Fingers point along +x, the palm faces -y, the thumb points to +z.
# Hand length wrist-to-middle-tip ~0.19 m (Winter: 0.108 of stature).
HAND_ROOTS_M: dict[str, tuple[float, float, float]] = {  # finger root joint, wrist frame
    "index": (0.088, -0.004, 0.025),
    "middle": (0.094, -0.002, 0.003),
    "ring": (0.088, -0.004, -0.017),
    "pinky": (0.078, -0.007, -0.036),
    "thumb": (0.026, -0.012, 0.024),
}
HAND_DIRECTIONS: dict[str, tuple[float, float, float]] = {  # rest direction of the phalanges
    "index": (1.0, 0.0, 0.08),
    "middle": (1.0, 0.0, 0.0),
    "ring": (1.0, 0.0, -0.06),
    "pinky": (1.0, 0.0, -0.12),
    "thumb": (0.72, -0.18, 0.67),
}
PHALANX_LENGTHS_M: dict[str, tuple[float, float, float]] = {  # joint1->2, 2->3, 3->tip centre
    "index": (0.040, 0.024, 0.020),
    "middle": (0.044, 0.027, 0.021),
    "ring": (0.041, 0.026, 0.020),
    "pinky": (0.032, 0.019, 0.018),
    "thumb": (0.036, 0.030, 0.024),
}
PHALANX_RADII_M: dict[str, tuple[float, float, float]] = {
    "index": (0.0095, 0.0085, 0.0078),
    "middle": (0.0098, 0.0088, 0.0080),
    "ring": (0.0092, 0.0083, 0.0076),
    "pinky": (0.0082, 0.0074, 0.0068),
    "thumb": (0.0125, 0.0105, 0.0092),
}
PALM_RADIUS_M = 0.0130  # wrist -> finger-root capsules (palm thickness ~2.6 cm)
THUMB_BASE_RADIUS_M = 0.0150  # wrist -> thumb1 (the thenar eminence)
PALM_BASE_M = ((0.022, -0.003, 0.020), (0.022, -0.003, -0.024))  # across the heel of the hand
PALM_BASE_RADIUS_M = 0.0140
HAND_FINGERS = ("index", "middle", "pinky", "ring", "thumb")  # conventions.FINGER_NAMES order

# Allowed ranges of the proportion arguments (beyond them the skeleton stops looking human).
PROPORTION_RANGES: dict[str, tuple[float, float]] = {
    "height_m": (1.0, 2.3),
    "leg_ratio": (0.42, 0.58),
    "arm_ratio": (0.25, 0.36),
    "shoulder_width_ratio": (0.17, 0.29),
    "hand_scale": (0.7, 1.4),
}

# Capsule table. Each row: (name, frame joint, start, end, radius key). An end point is either
# "@joint" (that joint's rest position, relative to the frame joint) or the name of an extra point
# (a fixed point in the frame joint's local frame, `BodyModel.extra_points`). Rows whose names
# start with "left_" are mirrored to "right_" rows.
CAPSULE_TABLE: tuple[tuple[str, str, str, str, str], ...] = (
    ("pelvis", "pelvis", "pelvis_side_left", "pelvis_side_right", "pelvis"),
    ("abdomen", "spine1", "@spine1", "@spine2", "abdomen"),
    ("chest", "spine2", "chest_side_left", "chest_side_right", "chest"),
    ("upper_chest", "spine3", "upper_chest_side_left", "upper_chest_side_right", "upper_chest"),
    ("neck", "neck", "@neck", "@head", "neck"),
    ("head", "head", "head_base", "head_top", "head"),
    ("left_thigh", "left_hip", "@left_hip", "@left_knee", "thigh"),
    ("left_shank", "left_knee", "@left_knee", "@left_ankle", "shank"),
    ("left_heel", "left_ankle", "@left_ankle", "left_heel", "foot"),
    ("left_sole", "left_ankle", "left_heel", "@left_foot", "foot"),
    ("left_toes", "left_foot", "@left_foot", "left_toe_tip", "foot"),
    ("left_collar", "left_collar", "@left_collar", "@left_shoulder", "collar"),
    ("left_upper_arm", "left_shoulder", "@left_shoulder", "@left_elbow", "upper_arm"),
    ("left_forearm", "left_elbow", "@left_elbow", "@left_wrist", "forearm"),
    ("left_palm_base", "left_wrist", "left_palm_base_front", "left_palm_base_back", "palm_base"),
    ("left_palm_index", "left_wrist", "@left_wrist", "@left_index1", "palm"),
    ("left_palm_middle", "left_wrist", "@left_wrist", "@left_middle1", "palm"),
    ("left_palm_ring", "left_wrist", "@left_wrist", "@left_ring1", "palm"),
    ("left_palm_pinky", "left_wrist", "@left_wrist", "@left_pinky1", "palm"),
    ("left_thumb0", "left_wrist", "@left_wrist", "@left_thumb1", "thumb0"),
    *(
        (f"left_{f}{k}", f"left_{f}{k}", f"@left_{f}{k}",
         f"@left_{f}{k + 1}" if k < 3 else f"left_{f}_tip", f"{f}{k}")
        for f in HAND_FINGERS
        for k in (1, 2, 3)
    ),
)  # fmt: skip

_X_MIRROR = np.array([-1.0, 1.0, 1.0])


class BodyParams(NamedTuple):
    """SMPL-X-style pose parameters: trans (..., 3), root_orient (..., 3), pose_body (..., 63),
    pose_hand (..., 90) (axis-angle, radians)."""

    trans: torch.Tensor
    root_orient: torch.Tensor
    pose_body: torch.Tensor
    pose_hand: torch.Tensor


@dataclass(eq=False)
class Capsules:
    """One capsule per link, each fixed in the local frame of one joint.

    names: L names; joint (L,) long: the joint whose frame holds the capsule (the MuJoCo body it
    belongs to; `parent_idx`); child (L,) long: the joint the segment ends at, or -1 for a fixed
    extra segment (heel, fingertip, head top, across-the-torso capsules); start, end (L, 3):
    segment end points in that joint's local frame (metres; equal to the rest frame's axes);
    radius (L,) metres. A geom is `fromto=start,end, size=radius` in body `joint`.
    """

    names: tuple[str, ...]
    joint: torch.Tensor
    child: torch.Tensor
    start: torch.Tensor
    end: torch.Tensor
    radius: torch.Tensor

    @property
    def parent_idx(self) -> torch.Tensor:
        return self.joint

    @property
    def child_idx(self) -> torch.Tensor:
        return self.child

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def to(self, device=None, dtype=None) -> Capsules:
        return Capsules(
            self.names,
            self.joint.to(device),
            self.child.to(device),
            self.start.to(device=device, dtype=dtype),
            self.end.to(device=device, dtype=dtype),
            self.radius.to(device=device, dtype=dtype),
        )

    def world(self, joints, global_R):
        """Segment end points (..., L, 3) in the world for FK output joints/global_R."""
        start = local_points_world(self.start, self.joint, joints, global_R)
        end = local_points_world(self.end, self.joint, joints, global_R)
        return start, end


class FootPoints(NamedTuple):
    """Sole points for floor contact: points (4, 3) in the local frames of `joint` (4,), order
    left heel, left toe, right heel, right toe; each is the bottom of its capsule at rest."""

    points: torch.Tensor
    joint: torch.Tensor
    names: tuple[str, ...]




class BodyModel(Derived):
    """A skeleton's parameters: rest offsets, parents, capsules, stature; math is in functions.

    rest_offsets: (55, 3) child minus parent in the rest frame, metres; parents: (55,) long;
    capsules: `Capsules`; extra_points: name -> (joint index, (3,) local point); height_m: floor
    to head top when standing. What other modules compute from it once is kept on it (`derived`).
    """

    def __init__(
        self,
        rest_offsets: torch.Tensor,
        capsules: Capsules,
        extra_points: dict[str, tuple[int, torch.Tensor]],
        height_m: float,
        parents: Sequence[int] = PARENTS,
        name: str = "default",
        proportions: dict[str, float] | None = None,
    ):
        self.rest_offsets = rest_offsets
        self.parents = torch.as_tensor(parents, dtype=torch.long, device=rest_offsets.device)
        self.capsules = capsules
        self.extra_points = extra_points
        self.height_m = float(height_m)
        self.name = name
        self.proportions = dict(proportions or {})

    # --- tensors -------------------------------------------------------------------------------
    @property
    def device(self) -> torch.device:
        return self.rest_offsets.device

    @property
    def dtype(self) -> torch.dtype:
        return self.rest_offsets.dtype

    # --- data derived from the body (Derived.derived: hand points, the hand model, leg geometry,
    # the reach table); copies (`to()`, copy.copy, pickling) start without it.
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state.pop("_derived", None)
        return state

    def to(self, device=None, dtype=None) -> BodyModel:
        """A copy with all tensors on `device` (and of `dtype` if given)."""
        out = copy.copy(self)
        out.rest_offsets = self.rest_offsets.to(device=device, dtype=dtype)
        out.parents = self.parents.to(device)
        out.capsules = self.capsules.to(device, dtype)
        out.extra_points = {
            k: (j, p.to(device=device, dtype=dtype)) for k, (j, p) in self.extra_points.items()
        }
        return out

    @property
    def rest_joints(self) -> torch.Tensor:
        """(55, 3) rest joint positions (pelvis at the origin)."""
        out = [self.rest_offsets[0] * 0]
        for j in range(1, NUM_JOINTS):
            out.append(out[PARENTS[j]] + self.rest_offsets[j])
        return torch.stack(out)

    def bone_length(self, joint: int) -> float:
        """Distance (metres) from `joint`'s parent to `joint`."""
        return float(self.rest_offsets[joint].norm())

    # --- kinematics ----------------------------------------------------------------------------
    def fk(self, trans, root_orient, pose_body, pose_hand=None):
        """Joints (..., 55, 3) world and global rotations (..., 55, 3, 3) for SMPL-X params.

        trans (..., 3) pelvis position; root_orient (..., 3); pose_body (..., 63); pose_hand
        (..., 90) or None (flat hands). Numpy inputs give numpy outputs.
        """
        is_np = not isinstance(pose_body, torch.Tensor)
        tensors = [
            _to_tensor(x, self.device, self.dtype if not is_np else torch.float64)
            for x in (trans, root_orient, pose_body)
        ]
        hand = None if pose_hand is None else _to_tensor(pose_hand, self.device, tensors[0].dtype)
        local_R = params_to_local_rotmats(tensors[1], tensors[2], hand)
        joints, global_R = forward_kinematics(
            local_R, self.rest_offsets.to(tensors[0].dtype), tensors[0], self.parents.tolist()
        )
        if is_np:
            return joints.cpu().numpy(), global_R.cpu().numpy()
        return joints, global_R

    def rest_pose(self, batch_shape: tuple[int, ...] = ()) -> BodyParams:
        """Zero parameters (rest pose at the origin, in the body's rest frame)."""

        def z(n: int) -> torch.Tensor:
            return torch.zeros(*batch_shape, n, dtype=self.dtype, device=self.device)

        return BodyParams(z(3), z(3), z(3 * NUM_BODY_JOINTS), z(6 * NUM_HAND_JOINTS))

    def standing_pose(self, xy=(0.0, 0.0), yaw_rad: float = 0.0) -> BodyParams:
        """Rest pose standing on the floor at `xy` facing scene yaw `yaw_rad` (tensors)."""
        zero = self.rest_pose()
        trans = torch.as_tensor(standing_trans(np.asarray(xy, float), self), dtype=self.dtype)
        root = torch.as_tensor(standing_root_orient(float(yaw_rad)), dtype=self.dtype)
        return BodyParams(
            trans.to(self.device), root.to(self.device), zero.pose_body, zero.pose_hand
        )

    @property
    def standing_pelvis_height_m(self) -> float:
        """Pelvis height at which the rest skeleton's lowest foot point touches the floor."""
        return FLOOR_Z - _lowest_foot_point_rest(self)

    def foot_points(self) -> FootPoints:
        return foot_points(self)

    def __repr__(self) -> str:
        return (
            f"BodyModel({self.name!r}, height_m={self.height_m:.3f}, capsules={len(self.capsules)})"
        )


# --- forward kinematics -------------------------------------------------------------------------


def forward_kinematics(local_R, offsets, trans, parents: Sequence[int] = PARENTS):
    """World joints (..., J, 3) and global rotations (..., J, 3, 3) of a kinematic tree.

    local_R (..., J, 3, 3) rotations of each joint relative to its parent (joint 0: the root
    orientation); offsets (J, 3) or (..., J, 3) child minus parent in the rest frame; trans
    (..., 3) root position. joint[0] = trans, global_R[0] = local_R[0], and
    child = parent + global_R[parent] @ offset[child]. Torch and differentiable; numpy inputs are
    converted (float64) and give numpy outputs.
    """
    is_np = not isinstance(local_R, torch.Tensor)
    if is_np:
        local_R = torch.as_tensor(np.asarray(local_R, dtype=np.float64))
    offsets = _to_tensor(offsets, local_R.device, local_R.dtype)
    trans = _to_tensor(trans, local_R.device, local_R.dtype)
    batch = torch.broadcast_shapes(local_R.shape[:-3], trans.shape[:-1], offsets.shape[:-2])
    local_R = local_R.expand(*batch, *local_R.shape[-3:])
    offsets = offsets.expand(*batch, *offsets.shape[-2:])
    g = [local_R[..., 0, :, :]]
    p = [trans.expand(*batch, 3)]
    for j in range(1, len(parents)):
        par = parents[j]
        g.append(g[par] @ local_R[..., j, :, :])
        p.append(p[par] + (g[par] @ offsets[..., j, :, None])[..., 0])
    joints, global_R = torch.stack(p, -2), torch.stack(g, -3)
    if is_np:
        return joints.numpy(), global_R.numpy()
    return joints, global_R


def params_to_local_rotmats(root_orient, pose_body, pose_hand=None):
    """Local rotations (..., 55, 3, 3) from root_orient (..., 3), pose_body (..., 63) (joints
    1-21) and pose_hand (..., 90) (conventions.HAND_JOINTS: left 25-39 then right 40-54) or None
    (flat hands); jaw and eyes stay at rest. Numpy in, numpy out."""
    is_np = not isinstance(pose_body, torch.Tensor)
    if is_np:
        cat, zeros = np.concatenate, np.zeros
        root_orient, pose_body = np.asarray(root_orient, float), np.asarray(pose_body, float)
        batch = np.broadcast_shapes(root_orient.shape[:-1], pose_body.shape[:-1])
        root_orient = np.broadcast_to(root_orient, batch + (3,))
        pose_body = np.broadcast_to(pose_body, batch + (pose_body.shape[-1],))
        face = zeros(batch + (9,))
        hand = (
            zeros(batch + (90,))
            if pose_hand is None
            else np.broadcast_to(np.asarray(pose_hand, float), batch + (90,))
        )
    else:
        ref = pose_body
        root_orient = _to_tensor(root_orient, ref.device, ref.dtype)
        batch = torch.broadcast_shapes(root_orient.shape[:-1], ref.shape[:-1])
        root_orient = root_orient.expand(*batch, 3)
        pose_body = pose_body.expand(*batch, pose_body.shape[-1])

        def cat(xs, axis):
            return torch.cat(xs, axis)

        face = torch.zeros(*batch, 9, dtype=ref.dtype, device=ref.device)
        if pose_hand is None:
            hand = torch.zeros(*batch, 90, dtype=ref.dtype, device=ref.device)
        else:
            hand = _to_tensor(pose_hand, ref.device, ref.dtype).expand(*batch, 90)
    if pose_body.shape[-1] != 3 * NUM_BODY_JOINTS:
        raise ValueError(f"pose_body has {pose_body.shape[-1]} values per frame, expected 63")
    if hand.shape[-1] != 6 * NUM_HAND_JOINTS:
        raise ValueError(f"pose_hand has {hand.shape[-1]} values per frame, expected 90")
    aa = cat([root_orient, pose_body, face, hand], -1)
    aa = aa.reshape(*batch, NUM_JOINTS, 3)
    return axis_angle_to_matrix(aa)


def local_points_world(points, joint, joints, global_R):
    """Points fixed in joint frames, in the world: (..., N, 3).

    points (N, 3) local coordinates; joint (N,) joint index per point; joints (..., 55, 3) and
    global_R (..., 55, 3, 3) from FK. Torch or numpy (the kind of `joints`).
    """
    if isinstance(joints, torch.Tensor):
        points = _to_tensor(points, joints.device, joints.dtype)
        idx = torch.as_tensor(joint, dtype=torch.long, device=joints.device)
    else:
        points = np.asarray(points.cpu() if isinstance(points, torch.Tensor) else points)
        idx = np.asarray(joint.cpu() if isinstance(joint, torch.Tensor) else joint)
    R = global_R[..., idx, :, :]
    return joints[..., idx, :] + (R @ points[..., None])[..., 0]


# --- standing -----------------------------------------------------------------------------------


def standing_root_orient(yaw_rad):
    """Axis-angle (..., 3) of rot_z(yaw) @ BODY_TO_WORLD: upright, facing scene yaw `yaw_rad`.

    Float/numpy in, numpy out; tensor in, tensor out.
    """
    if isinstance(yaw_rad, torch.Tensor):
        b2w = torch.as_tensor(BODY_TO_WORLD, dtype=yaw_rad.dtype, device=yaw_rad.device)
        if not yaw_rad.is_floating_point():
            yaw_rad = yaw_rad.to(torch.get_default_dtype())
            b2w = b2w.to(yaw_rad.dtype)
    else:
        yaw_rad = np.asarray(yaw_rad, dtype=float)
        b2w = BODY_TO_WORLD
    return matrix_to_axis_angle(rot_z(yaw_rad) @ b2w)


def standing_trans(xy, body: BodyModel):
    """Pelvis position (..., 3) of `body` standing upright at floor point `xy` (..., 2), so that
    its lowest foot point is on the floor. Numpy in, numpy out; tensor in, tensor out."""
    h = body.standing_pelvis_height_m
    if isinstance(xy, torch.Tensor):
        return torch.cat([xy, torch.full_like(xy[..., :1], h)], -1)
    xy = np.asarray(xy, dtype=float)
    return np.concatenate([xy, np.full(xy.shape[:-1] + (1,), h)], -1)


_FOOT_CAPSULES = ("heel", "sole", "toes")


def _lowest_foot_point_rest(body: BodyModel) -> float:
    """Lowest y (rest frame, pelvis at origin) of the foot capsules' surfaces."""
    caps = body.capsules
    rest = body.rest_joints
    low = np.inf
    for side in ("left", "right"):
        for part in _FOOT_CAPSULES:
            c = caps.index(f"{side}_{part}")
            base = rest[caps.joint[c]]
            for pt in (caps.start[c], caps.end[c]):
                low = min(low, float(base[1] + pt[1] - caps.radius[c]))
    return low


def foot_points(body: BodyModel) -> FootPoints:
    """Heel and toe sole points per foot in the ankle / foot (toe-ball) joint frames."""
    pts, joints, names = [], [], []
    caps = body.capsules
    for side in ("left", "right"):
        for label, cap_name, which in (
            ("heel", f"{side}_heel", "end"),
            ("toe", f"{side}_toes", "end"),
        ):
            c = caps.index(cap_name)
            p = getattr(caps, which)[c].clone()
            p[1] = p[1] - caps.radius[c]
            pts.append(p)
            joints.append(int(caps.joint[c]))
            names.append(f"{side}_{label}")
    return FootPoints(torch.stack(pts), torch.tensor(joints, device=body.device), tuple(names))


# --- the default body ---------------------------------------------------------------------------


def _check_range(name: str, value: float) -> None:
    lo, hi = PROPORTION_RANGES[name]
    if not lo <= value <= hi:
        raise ValueError(f"default_body: {name}={value} is outside [{lo}, {hi}]")


def default_body(
    height_m: float = REFERENCE_HEIGHT_M,
    shoulder_width: float | None = None,
    leg_ratio: float | None = None,
    arm_ratio: float | None = None,
    hand_scale: float = 1.0,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> BodyModel:
    """The default adult body of stature `height_m` (floor to head top), SMPL-X topology.

    shoulder_width: metres between the shoulder joints (default 0.226 x stature);
    leg_ratio: hip-joint height / stature (default 0.515);
    arm_ratio: (upper arm + forearm bone length) / stature (default 0.303);
    hand_scale: hand size relative to the default hand of this stature.
    The spine stretches or shrinks so that the stature stays `height_m` whatever the leg ratio.
    """
    r = STATURE_RATIOS
    H = float(height_m)
    leg = r["hip_joint_height"] if leg_ratio is None else float(leg_ratio)
    arm = r["arm_length"] if arm_ratio is None else float(arm_ratio)
    sw = r["shoulder_joint_separation"] * H if shoulder_width is None else float(shoulder_width)
    _check_range("height_m", H)
    _check_range("leg_ratio", leg)
    _check_range("arm_ratio", arm)
    _check_range("shoulder_width_ratio", sw / H)
    _check_range("hand_scale", hand_scale)

    off = np.zeros((NUM_JOINTS, 3))
    J = JOINT_INDEX

    def z(name: str) -> float:
        return SAGITTAL_RATIOS.get(name, 0.0) * H

    # Legs.
    ankle_h = r["ankle_joint_height"] * H
    hip_h = leg * H
    thigh = r["thigh_share"] * (hip_h - ankle_h)
    shank = hip_h - ankle_h - thigh
    foot_r = r["foot_radius"] * H
    off[J["left_hip"]] = (
        r["hip_joint_separation"] * H / 2,
        -r["pelvis_above_hips"] * H,
        z("left_hip"),
    )
    off[J["left_knee"]] = (0.0, -thigh, z("left_knee"))
    off[J["left_ankle"]] = (0.0, -shank, z("left_ankle"))
    off[J["left_foot"]] = (0.0, -(ankle_h - foot_r), r["ball_forward_of_ankle"] * H)

    # Torso: the spine fills what the legs and head leave of the stature.
    head_items = r["head_above_neck"] + r["head_top_above_head"] + r["head_radius"]
    spine_keys = (
        "spine1_above_pelvis",
        "spine2_above_spine1",
        "spine3_above_spine2",
        "neck_above_spine3",
    )
    spine_default = sum(r[k] for k in spine_keys)
    spine_scale = (1.0 - leg - r["pelvis_above_hips"] - head_items) / spine_default
    for name, key in zip(("spine1", "spine2", "spine3", "neck"), spine_keys):
        off[J[name]] = (0.0, r[key] * H * spine_scale, z(name))
    off[J["head"]] = (0.0, r["head_above_neck"] * H, z("head"))
    off[J["jaw"]] = (0.0, -r["jaw_below_head"] * H, r["jaw_forward_of_head"] * H)
    off[J["left_eye_smplhf"]] = (
        r["eye_lateral"] * H,
        r["eye_above_head"] * H,
        r["eye_forward_of_head"] * H,
    )

    # Arms (T-pose along +x for the left side).
    collar_x = r["collar_lateral"] * H
    off[J["left_collar"]] = (collar_x, r["collar_above_spine3"] * H * spine_scale, z("left_collar"))
    off[J["left_shoulder"]] = (
        sw / 2 - collar_x,
        r["shoulder_above_collar"] * H * spine_scale,
        z("left_shoulder"),
    )
    upper = r["upper_arm_share"] * arm * H
    off[J["left_elbow"]] = (np.sqrt(upper**2 - z("left_elbow") ** 2), 0.0, z("left_elbow"))
    off[J["left_wrist"]] = (arm * H - upper, 0.0, z("left_wrist"))

    # Left hand (the fingertips and palm base are dressed on below).
    hs = H / REFERENCE_HEIGHT_M * hand_scale
    for f in HAND_FINGERS:
        d = np.asarray(HAND_DIRECTIONS[f]) / np.linalg.norm(HAND_DIRECTIONS[f])
        lengths = PHALANX_LENGTHS_M[f]
        off[J[f"left_{f}1"]] = np.asarray(HAND_ROOTS_M[f]) * hs
        off[J[f"left_{f}2"]] = d * lengths[0] * hs
        off[J[f"left_{f}3"]] = d * lengths[1] * hs

    # Mirror the left side to the right.
    for j, name in enumerate(JOINT_NAMES):
        if name.startswith("left_"):
            off[MIRROR[j]] = off[j] * _X_MIRROR
    extras, radii = dress_skeleton(
        off, H, ankle_h, r["head_top_above_head"] * H + r["head_radius"] * H
    )

    proportions = {
        "height_m": H,
        "shoulder_width": sw,
        "leg_ratio": leg,
        "arm_ratio": arm,
        "hand_scale": float(hand_scale),
    }
    return build_body(
        off, extras, radii, H, name="default", proportions=proportions, dtype=dtype, device=device
    )


def dress_skeleton(
    rest_offsets: np.ndarray, height_m: float, ankle_height_m: float, head_top_m: float
) -> tuple[dict[str, tuple[str, np.ndarray]], dict[str, float]]:
    """Extra capsule end points and radii for a skeleton (CAPSULE_TABLE's names).

    rest_offsets (55, 3); height_m stature; ankle_height_m: ankle joint above the floor;
    head_top_m: top of the head above the head joint. Torso and limb radii scale with stature,
    the hand's with its palm length; the soles lie ankle_height_m below the ankles.
    Returns (extras: name -> (frame joint name, local point (3,)), radii: key -> metres).
    """
    r, H = STATURE_RATIOS, float(height_m)
    off = np.asarray(rest_offsets, dtype=float)
    J = JOINT_INDEX
    foot_r = r["foot_radius"] * H
    head_r = r["head_radius"] * H
    extras: dict[str, tuple[str, np.ndarray]] = {}
    hand_scale = {}
    for side, sign in (("left", np.ones(3)), ("right", _X_MIRROR)):
        palm = np.linalg.norm(off[J[f"{side}_middle1"]]) / np.linalg.norm(HAND_ROOTS_M["middle"])
        hand_scale[side] = palm
        for f in HAND_FINGERS:
            distal = off[J[f"{side}_{f}3"]]
            ratio = PHALANX_LENGTHS_M[f][2] / PHALANX_LENGTHS_M[f][1]
            extras[f"{side}_{f}_tip"] = (f"{side}_{f}3", distal * ratio)
        extras[f"{side}_palm_base_front"] = (
            f"{side}_wrist",
            np.asarray(PALM_BASE_M[0]) * palm * sign,
        )
        extras[f"{side}_palm_base_back"] = (
            f"{side}_wrist",
            np.asarray(PALM_BASE_M[1]) * palm * sign,
        )
        extras[f"{side}_heel"] = (
            f"{side}_ankle",
            np.array([0.0, -(ankle_height_m - foot_r), -r["heel_behind_ankle"] * H]),
        )
        extras[f"{side}_toe_tip"] = (
            f"{side}_foot",
            np.array([0.0, 0.0, r["toe_forward_of_ball"] * H]),
        )
    frames = {"pelvis": "pelvis", "chest": "spine2", "upper_chest": "spine3"}
    for key, frame in frames.items():
        half, y, z = (v * H for v in TORSO_WIDTH_RATIOS[key])
        extras[f"{key}_side_left"] = (frame, np.array([half, y, z]))
        extras[f"{key}_side_right"] = (frame, np.array([-half, y, z]))
    head_z = 0.3 * SAGITTAL_RATIOS["head"] * H  # the skull sits slightly in front of the neck
    extras["head_base"] = ("head", np.array([0.0, 0.0, head_z]))
    extras["head_top"] = ("head", np.array([0.0, head_top_m - head_r, head_z]))

    radii = {k: v * H for k, v in RADIUS_RATIOS.items()}
    radii["foot"] = foot_r
    radii["head"] = head_r
    hs = 0.5 * (hand_scale["left"] + hand_scale["right"])
    radii["palm"] = PALM_RADIUS_M * hs
    radii["palm_base"] = PALM_BASE_RADIUS_M * hs
    radii["thumb0"] = THUMB_BASE_RADIUS_M * hs
    for f in HAND_FINGERS:
        for k in range(3):
            radii[f"{f}{k + 1}"] = PHALANX_RADII_M[f][k] * hs
    return extras, radii


def build_body(
    rest_offsets: np.ndarray,
    extras: dict[str, tuple[str, np.ndarray]],
    radii: dict[str, float],
    height_m: float,
    name: str,
    proportions: dict[str, float] | None = None,
    dtype: torch.dtype = torch.float32,
    device=None,
) -> BodyModel:
    """A BodyModel from rest offsets (55, 3), extra points (name -> (frame joint name, local
    point)), radii per CAPSULE_TABLE radius key, and stature. Shared with `smplx_body`."""
    rest_offsets = np.asarray(rest_offsets, dtype=float)
    rest = np.zeros_like(rest_offsets)
    for j in range(1, NUM_JOINTS):
        rest[j] = rest[PARENTS[j]] + rest_offsets[j]
    rows = []
    for row in CAPSULE_TABLE:
        rows.append(row)
        if row[0].startswith("left_"):
            rows.append(tuple(_mirror_name(v) for v in row[:4]) + (row[4],))
    names, joint, child, start, end, radius = [], [], [], [], [], []

    def point(frame: int, spec: str) -> tuple[np.ndarray, int]:
        if spec.startswith("@"):
            j = JOINT_INDEX[spec[1:]]
            return rest[j] - rest[frame], (j if j != frame else -1)
        frame_name, p = extras[spec]
        assert JOINT_INDEX[frame_name] == frame, (spec, frame_name)
        return np.asarray(p, float), -1

    for cap_name, frame_name, s, e, rkey in rows:
        frame = JOINT_INDEX[frame_name]
        ps, _ = point(frame, s)
        pe, c = point(frame, e)
        names.append(cap_name)
        joint.append(frame)
        child.append(c)
        start.append(ps)
        end.append(pe)
        radius.append(radii[rkey])

    def t(x) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x), dtype=dtype, device=device)

    caps = Capsules(
        tuple(names),
        torch.as_tensor(joint, dtype=torch.long, device=device),
        torch.as_tensor(child, dtype=torch.long, device=device),
        t(start),
        t(end),
        t(radius),
    )
    extra_points = {k: (JOINT_INDEX[f], t(p)) for k, (f, p) in extras.items()}
    return BodyModel(t(rest_offsets), caps, extra_points, height_m, PARENTS, name, proportions)


def _mirror_name(name: str) -> str:
    if name.startswith("@left_"):
        return "@right_" + name[6:]
    if name.startswith("left_"):
        return "right_" + name[5:]
    return name


def _to_tensor(x, device, dtype) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.to(device=device, dtype=dtype)
    return torch.as_tensor(np.asarray(x), dtype=dtype, device=device)
