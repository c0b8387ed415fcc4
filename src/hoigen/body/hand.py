"""The hand model on top of the skeleton: surface points (for grasp energies, contact metrics and
FingerNet's palm distances), fingertips, left/right mirroring, reference finger poses, and a hand
posed by its wrist alone (`HandModel`, a local hand FK for grasp search and optimisation).

Palm convention: in the rest frame (T-pose) both palms face -y (down), fingers point along +x
(left hand) or -x (right hand), thumbs point to +z (front). `HandPoints.palm` marks points whose
rest surface normal lies within PALM_CONE_DEG of -y.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from hoigen.body.skeleton import BodyModel, local_points_world
from hoigen.conventions import (
    FINGER_CHAINS,
    FINGER_NAMES,
    JOINTS_PER_FINGER,
    NUM_HAND_JOINTS,
    WRIST,
)
from hoigen.geometry.rotations import axis_angle_to_matrix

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
    """Surface points of one hand (~450 for the default body), deterministic; built once per
    body and side (kept on the body) at the default spacing.

    Samples each hand capsule (palm, thumb base, phalanges) on a regular grid and keeps the
    points that no other hand capsule covers, so the set lies on the hand's outer surface.
    """
    if side not in WRIST:
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    if spacing_m is not None:
        return _sample_hand_points(body, side, spacing_m)
    return body.derived(("hand_points", side), lambda: _sample_hand_points(body, side, None))


def _sample_hand_points(body: BodyModel, side: str, spacing_m: float | None) -> HandPoints:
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


# --- a hand posed by its wrist -----------------------------------------------------------------

REST_HAND_POSE = "relaxed"  # the reference pose fingers rest in when nothing is held
# Points whose rest normal has a y component above this (dorsal side) cannot touch first when a
# finger closes.
SEARCH_NORMAL_MAX_Y = 0.3
# A pole is held this far along the palm toward the knuckles (fraction of the wrist-knuckle distance).
KNUCKLE_CONTACT_FRACTION = 0.85


@dataclass(eq=False)
class HandModel:
    """One hand of a body as the grasp search and optimisation use it: rest offsets of its 15
    finger joints (wrist frame), flexion axes (15, 3), reference angles (15,) and its surface
    points (`hand_points`) by joint. Pose it with `hand_frames` / `hand_points_from_angles`."""

    side: str
    offsets: np.ndarray  # (15, 3) child minus parent, rest frame
    axes: np.ndarray  # (15, 3) flexion axes, local
    closed_rad: np.ndarray  # (15,) flexion of the "closed" reference pose
    rest_pose: np.ndarray  # (45,) REST_HAND_POSE
    points: np.ndarray  # (N, 3) hand surface points, local to point_joint
    point_joint: np.ndarray  # (N,) 0 = wrist, 1 + k = finger joint k (FINGER_NAMES order x 3)
    palm: np.ndarray  # (N,) bool
    search: np.ndarray  # (N,) bool: points that can touch first when a finger closes
    # The hand's capsules (palm pieces, thumb base, phalanges), each fixed in one local frame:
    capsule_frame: np.ndarray  # (C,) 0 = wrist, 1 + k = finger joint k
    capsule_ends: np.ndarray  # (C, 2, 3) start and end, local to capsule_frame
    capsule_radius: np.ndarray  # (C,) metres


def hand_model(body: BodyModel, side: str) -> HandModel:
    """The HandModel of `side` for `body` (built once, kept on the body)."""
    if side not in WRIST:
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    return body.derived(("hand_model", side), lambda: _build_hand_model(body, side))


def _build_hand_model(body: BodyModel, side: str) -> HandModel:
    chain = [j for f in FINGER_NAMES for j in FINGER_CHAINS[side][f]]
    offsets = body.rest_offsets.detach().cpu().double().numpy()[chain]
    hp = hand_points(body, side)
    joint_to_local = {WRIST[side]: 0, **{j: 1 + k for k, j in enumerate(chain)}}
    pj = np.array([joint_to_local[int(j)] for j in hp.joint.tolist()])
    closed = np.radians([a for f in FINGER_NAMES for a in HAND_POSES_DEG["closed"][f]])
    normals = hp.normals.detach().cpu().double().numpy()
    thumb = np.isin(pj, [1 + 3 * FINGER_NAMES.index("thumb") + k for k in range(JOINTS_PER_FINGER)])
    # A closing finger leads with its palmar side (rest normals toward -y); the thumb also
    # swings sideways, so all of its points count.
    search = thumb | (normals[:, 1] < SEARCH_NORMAL_MAX_Y)
    caps = body.capsules
    idx = _hand_capsules(body, side)
    cap_frame = np.array([joint_to_local[int(caps.joint[i])] for i in idx])
    cap_ends = np.stack([caps.start.detach().cpu().double().numpy()[idx],
                         caps.end.detach().cpu().double().numpy()[idx]], 1)
    return HandModel(side, offsets, flexion_axes(body, side), closed,
                     hand_pose(body, side, REST_HAND_POSE), hp.points.detach().cpu().double().numpy(),
                     pj, hp.palm.cpu().numpy().astype(bool), search, cap_frame, cap_ends,
                     caps.radius.detach().cpu().double().numpy()[idx])


def flexion_angles(model: HandModel, pose: np.ndarray) -> np.ndarray:
    """The 15 flexion angles (radians) of a finger pose (45,) axis-angle about the model's
    flexion axes (the inverse of building a pose as axes x angles)."""
    return (np.asarray(pose, float).reshape(len(model.axes), 3) * model.axes).sum(-1)


def _like(a, ref):
    """Array `a` in the kind of `ref`: a torch tensor of its dtype and device, or numpy float."""
    if isinstance(ref, torch.Tensor):
        return torch.as_tensor(a, dtype=ref.dtype, device=ref.device)
    return np.asarray(a, dtype=float)


def hand_frames(model: HandModel, angles, wrist_R, wrist_t):
    """Global rotations (..., 16, 3, 3) and positions (..., 16, 3) of the wrist (0) and the 15
    finger joints for flexion angles (..., 15) and a wrist pose wrist_R (3, 3), wrist_t (3,).

    numpy or torch (the kind of `angles`; differentiable in the angles and the wrist pose).
    """
    angles = _like(angles, angles)
    wrist_R, wrist_t = _like(wrist_R, angles), _like(wrist_t, angles)
    axes, offsets = _like(model.axes, angles), _like(model.offsets, angles)
    batch = tuple(angles.shape[:-1])
    R_loc = axis_angle_to_matrix(axes * angles[..., None])  # (..., 15, 3, 3)
    if isinstance(angles, torch.Tensor):
        G, P, stack = [wrist_R.expand(batch + (3, 3))], [wrist_t.expand(batch + (3,))], torch.stack
    else:
        G = [np.broadcast_to(wrist_R, batch + (3, 3)).copy()]
        P, stack = [np.broadcast_to(wrist_t, batch + (3,)).copy()], np.stack
    for f in range(len(FINGER_NAMES)):
        parent = 0
        for k in range(JOINTS_PER_FINGER):
            j = 3 * f + k  # joint j is frame 1 + j: the frames are appended in joint order
            P.append(P[parent] + G[parent] @ offsets[j])
            G.append(G[parent] @ R_loc[..., j, :, :])
            parent = 1 + j
    return stack(G, -3), stack(P, -2)


def hand_points_from_angles(model: HandModel, angles, wrist_R, wrist_t, idx: np.ndarray | None = None):
    """Hand surface points (..., N, 3) (or only those in `idx`) for flexion angles (..., 15)
    and a wrist pose wrist_R (3, 3), wrist_t (3,) (global rotation and position in any frame);
    numpy or torch like `hand_frames`."""
    G, P = hand_frames(model, angles, wrist_R, wrist_t)
    pj = model.point_joint if idx is None else model.point_joint[idx]
    pts = _like(model.points if idx is None else model.points[idx], P)
    if isinstance(P, torch.Tensor):
        pj = torch.as_tensor(pj, device=P.device)
    return P[..., pj, :] + (G[..., pj, :, :] @ pts[..., None])[..., 0]


def palm_contact_point(model: HandModel, where: str = "centre") -> np.ndarray:
    """The point of the palm (3,), wrist frame, that goes against the object: the middle of the
    palm ("centre", for flat faces) or the knuckle line ("knuckles", for a pole the fingers
    wrap around). Its depth is the palm surface (the deepest palmar point of the wrist)."""
    local = model.points[(model.point_joint == 0) & model.palm]
    depth = local[:, 1].min()
    if where == "centre":
        return np.array([local[:, 0].mean(), depth, local[:, 2].mean()])
    if where == "knuckles":
        roots = model.offsets[[3 * f for f in range(len(FINGER_NAMES)) if FINGER_NAMES[f] != "thumb"]]
        return np.array([KNUCKLE_CONTACT_FRACTION * roots[:, 0].mean(), depth, roots[:, 2].mean()])
    raise ValueError(f"where must be 'centre' or 'knuckles', got {where!r}")
