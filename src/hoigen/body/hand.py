"""Hand model on top of the skeleton: surface points (for grasp energies, contact metrics and
FingerNet's palm distances), fingertips, left/right mirroring and reference finger poses.

Palm convention: in the rest frame (T-pose) both palms face -y (down), fingers point along +x
(left hand) or -x (right hand), thumbs point to +z (front). `HandPoints.palm` marks points whose
rest surface normal lies within PALM_CONE_DEG of -y.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from hoigen.body.skeleton import BodyModel, local_points_world
from hoigen.conventions import FINGER_CHAINS, FINGER_NAMES, NUM_HAND_JOINTS, WRIST

PALM_NORMAL_REST = np.array([0.0, -1.0, 0.0])  # palmar direction of both hands at rest
PALM_CONE_DEG = 60.0  # a point is palmar if its rest normal is within this angle of -y
POINT_SPACING_M = 0.0095  # surface sample spacing for a hand of the reference size
REFERENCE_PALM_LENGTH_M = 0.094  # wrist -> middle1 of the default 1.70 m body
_INSIDE_TOL_M = 1e-4  # a sample this far inside another hand capsule is not on the surface

# Reference finger poses: flexion angles (degrees) of joints 1, 2, 3 per finger. The flexion
# axis of each joint curls its bone toward the palm (see `flexion_axes`).
HAND_POSES_DEG: dict[str, dict[str, tuple[float, float, float]]] = {
    "open": {f: (0.0, 0.0, 0.0) for f in FINGER_NAMES},  # flat, = SMPL-X flat_hand_mean
    "relaxed": {
        "index": (12.0, 18.0, 10.0),
        "middle": (16.0, 22.0, 12.0),
        "ring": (20.0, 24.0, 12.0),
        "pinky": (24.0, 26.0, 14.0),
        "thumb": (10.0, 10.0, 12.0),
    },
    "closed": {
        "index": (80.0, 95.0, 60.0),
        "middle": (85.0, 95.0, 60.0),
        "ring": (85.0, 95.0, 60.0),
        "pinky": (85.0, 90.0, 55.0),
        "thumb": (35.0, 30.0, 45.0),
    },
}
HAND_POSE_NAMES = tuple(HAND_POSES_DEG)
# The thumb closes toward the palm and across it (toward the little finger, -z).
_THUMB_CLOSING_DIR = np.array([0.0, -1.0, -0.5]) / np.linalg.norm([0.0, -1.0, -0.5])


class HandPoints(NamedTuple):
    """Points on one hand's capsule surfaces, fixed in joint frames.

    points (N, 3): local to `joint` (N,) (the wrist or a finger joint); palm (N,) bool: on the
    palmar side; normals (N, 3): outward surface normals in the same frames; side: "left" or
    "right".
    """

    points: torch.Tensor
    joint: torch.Tensor
    palm: torch.Tensor
    normals: torch.Tensor
    side: str


def _hand_capsules(body: BodyModel, side: str) -> list[int]:
    hand = {WRIST[side], *(j for chain in FINGER_CHAINS[side].values() for j in chain)}
    return [i for i, j in enumerate(body.capsules.joint.tolist()) if j in hand]


def _perpendiculars(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([0.0, 1.0, 0.0]) if abs(u[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    v = np.cross(u, helper)
    v /= np.linalg.norm(v)
    return v, np.cross(u, v)


def _fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5.0**0.5) * k
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], -1)


def _sample_capsule(a: np.ndarray, b: np.ndarray, r: float, spacing: float):
    """Points and outward normals (M, 3) on the surface of the capsule a-b of radius r."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    u = axis / length if length > 0 else np.array([1.0, 0.0, 0.0])
    v, w = _perpendiculars(u)
    n_around = max(6, int(round(2 * np.pi * r / spacing)))
    n_along = max(1, int(round(length / spacing)))
    pts, nrm = [], []
    for i in range(n_along):
        t = (i + 0.5) / n_along * length
        phase = (i % 2) * np.pi / n_around  # stagger the rings
        ang = phase + 2 * np.pi * np.arange(n_around) / n_around
        n = np.cos(ang)[:, None] * v + np.sin(ang)[:, None] * w
        pts.append(a + t * u + r * n)
        nrm.append(n)
    n_sphere = max(8, int(round(4 * np.pi * r * r / spacing**2)))
    sphere = _fibonacci_sphere(n_sphere)
    for centre, sign in ((a, -1.0), (b, 1.0)):
        cap = sphere[sign * (sphere @ u) > 0]
        pts.append(centre + r * cap)
        nrm.append(cap)
    return np.concatenate(pts), np.concatenate(nrm)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=-1)


def hand_points(body: BodyModel, side: str, spacing_m: float | None = None) -> HandPoints:
    """Surface points of one hand (~450 for the default body), deterministic.

    Samples each hand capsule (palm, thumb base, phalanges) on a regular grid and keeps the
    points that no other hand capsule covers, so the set lies on the hand's outer surface.
    """
    if side not in WRIST:
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    caps = body.capsules
    idx = _hand_capsules(body, side)
    rest = body.rest_joints.detach().cpu().double().numpy()
    frame = caps.joint.tolist()
    starts = caps.start.detach().cpu().double().numpy()
    ends = caps.end.detach().cpu().double().numpy()
    radii = caps.radius.detach().cpu().double().numpy()
    wrist = WRIST[side]
    palm_len = float(np.linalg.norm(rest[FINGER_CHAINS[side]["middle"][0]] - rest[wrist]))
    spacing = spacing_m or POINT_SPACING_M * palm_len / REFERENCE_PALM_LENGTH_M
    # Capsules in the rest frame (global rest rotations are identity). The right hand is sampled
    # in mirrored coordinates so that a symmetric body gets mirror-image point sets.
    flip = np.array([-1.0, 1.0, 1.0]) if side == "right" else np.ones(3)
    seg = {
        i: ((rest[frame[i]] + starts[i]) * flip, (rest[frame[i]] + ends[i]) * flip, radii[i])
        for i in idx
    }
    all_pts, all_nrm, all_joint = [], [], []
    for i in idx:
        a, b, r = seg[i]
        p, n = _sample_capsule(a, b, r, spacing)
        keep = np.ones(len(p), bool)
        for k in idx:
            if k != i:
                ka, kb, kr = seg[k]
                keep &= _segment_distance(p, ka, kb) >= kr - _INSIDE_TOL_M
        all_pts.append(p[keep] * flip - rest[frame[i]])
        all_nrm.append(n[keep] * flip)
        all_joint.append(np.full(int(keep.sum()), frame[i]))
    points = np.concatenate(all_pts)
    normals = np.concatenate(all_nrm)
    palm = normals @ PALM_NORMAL_REST > np.cos(np.radians(PALM_CONE_DEG))
    dev, dt = body.device, body.dtype
    return HandPoints(
        points=torch.as_tensor(points, dtype=dt, device=dev),
        joint=torch.as_tensor(np.concatenate(all_joint), dtype=torch.long, device=dev),
        palm=torch.as_tensor(palm, device=dev),
        normals=torch.as_tensor(normals, dtype=dt, device=dev),
        side=side,
    )


def hand_points_world(hand_points: HandPoints, joints, global_R):
    """World positions (..., N, 3) of hand points for FK output joints (..., 55, 3), global_R
    (..., 55, 3, 3); torch or numpy (the kind of `joints`)."""
    return local_points_world(hand_points.points, hand_points.joint, joints, global_R)


def hand_normals_world(hand_points: HandPoints, global_R):
    """World outward normals (..., N, 3) of hand points."""
    if isinstance(global_R, torch.Tensor):
        n = hand_points.normals.to(device=global_R.device, dtype=global_R.dtype)
        R = global_R[..., hand_points.joint.to(global_R.device), :, :]
    else:
        n = hand_points.normals.cpu().numpy()
        R = global_R[..., hand_points.joint.cpu().numpy(), :, :]
    return (R @ n[..., None])[..., 0]


# --- mirroring ----------------------------------------------------------------------------------

_AXIS_ANGLE_MIRROR = np.array([1.0, -1.0, -1.0])  # reflection across the body's x = 0 plane


def mirror_hand_pose(pose_hand_side):
    """One hand's pose (..., 45) mirrored across the body's x = 0 plane: a left-hand pose becomes
    the right-hand pose that looks like its mirror image (and back). Each joint's axis-angle
    (a_x, a_y, a_z) becomes (a_x, -a_y, -a_z); the finger order is the same on both hands."""
    x = pose_hand_side
    if isinstance(x, torch.Tensor):
        sign = torch.as_tensor(_AXIS_ANGLE_MIRROR, dtype=x.dtype, device=x.device)
    else:
        x = np.asarray(x, dtype=float)
        sign = _AXIS_ANGLE_MIRROR
    if x.shape[-1] != 3 * NUM_HAND_JOINTS:
        raise ValueError(f"mirror_hand_pose expects (..., 45), got {tuple(x.shape)}")
    shape = tuple(x.shape)
    return (x.reshape(*shape[:-1], NUM_HAND_JOINTS, 3) * sign).reshape(shape)


def mirror_pose_hand(pose_hand):
    """Both hands' pose (..., 90) of the mirrored body: sides swapped, each one mirrored."""
    n = 3 * NUM_HAND_JOINTS
    left, right = pose_hand[..., :n], pose_hand[..., n:]
    parts = [mirror_hand_pose(right), mirror_hand_pose(left)]
    if isinstance(pose_hand, torch.Tensor):
        return torch.cat(parts, -1)
    return np.concatenate(parts, -1)


# --- fingertips and reference poses -------------------------------------------------------------


def finger_tips(body: BodyModel, joints, global_R, side: str | None = None):
    """Fingertip positions: (..., 5, 3) for one side (FINGER_NAMES order: index, middle, pinky,
    ring, thumb) or (..., 10, 3) left then right when `side` is None. A fingertip is the centre
    of the distal capsule's end sphere."""
    sides = ("left", "right") if side is None else (side,)
    pts, idx = [], []
    for s in sides:
        for f in FINGER_NAMES:
            j, p = body.extra_points[f"{s}_{f}_tip"]
            pts.append(p)
            idx.append(j)
    return local_points_world(torch.stack(pts), torch.tensor(idx), joints, global_R)


def flexion_axes(body: BodyModel, side: str) -> np.ndarray:
    """(15, 3) unit axes, in each finger joint's local frame, that curl its bone toward the palm
    for a positive angle (hand-joint order of conventions.HAND_JOINTS for that side)."""
    rest = body.rest_joints.detach().cpu().double().numpy()
    axes = []
    for f in FINGER_NAMES:
        chain = FINGER_CHAINS[side][f]
        toward = _THUMB_CLOSING_DIR if f == "thumb" else PALM_NORMAL_REST
        for k, j in enumerate(chain):
            if k < 2:
                bone = rest[chain[k + 1]] - rest[j]
            else:
                bone = body.extra_points[f"{side}_{f}_tip"][1].detach().cpu().double().numpy()
            # Rotating `bone` about bone x toward moves it toward `toward`.
            axis = np.cross(bone, toward)
            axes.append(axis / np.linalg.norm(axis))
    return np.stack(axes)


def hand_pose(body: BodyModel, side: str, name: str = "relaxed") -> np.ndarray:
    """A reference finger pose (45,) axis-angle for one hand: "open", "relaxed" or "closed"."""
    if name not in HAND_POSES_DEG:
        raise ValueError(f"unknown hand pose {name!r}; choose one of {HAND_POSE_NAMES}")
    angles = np.radians([a for f in FINGER_NAMES for a in HAND_POSES_DEG[name][f]])
    return (flexion_axes(body, side) * angles[:, None]).reshape(-1)


def reference_pose_hand(body: BodyModel, name: str = "relaxed") -> np.ndarray:
    """Both hands (90,) in the reference pose `name`, left then right."""
    return np.concatenate([hand_pose(body, "left", name), hand_pose(body, "right", name)])
