"""The hand the grasp optimizer poses: `body.hand.HandModel` as torch tensors plus what the
energies need (contact candidates on the palm side, capsules for penetration, spheres for
self-penetration, joint limits and the pose prior), and `pose_hand`, its differentiable FK.

A hand pose is a wrist rotation and position (object frame) and 15 finger flexion angles
(radians, FINGER_NAMES order x 3 joints), the angles `body.hand.hand_frames` takes. The left hand
is the mirror image of the right one because `hand_model` samples both that way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from hoigen.body.hand import HAND_POSES_DEG, REST_HAND_POSE, hand_frames, hand_model
from hoigen.body.skeleton import BodyModel
from hoigen.conventions import FINGER_NAMES, JOINTS_PER_FINGER

# Joint limits of the flexion angles: a little hyperextension, and a bit beyond the "closed"
# reference pose (which is a fist, not the limit).
HYPEREXTENSION_DEG = 10.0
BEYOND_CLOSED_OF_CLOSED = 0.25
# Pose prior: a Gaussian per joint around a natural grasp (between the relaxed and the closed
# reference poses), as wide as this fraction of the joint's relaxed-to-closed range.
PRIOR_MEAN_OF_CLOSING = 0.0
PRIOR_STD_OF_RANGE = 0.6
# The optimizer starts from the flat hand (SMPL-X's flat_hand_mean): start wrists are placed with
# the flat palm on the surface (rule provider), where relaxed fingers would already be inside it.
START_HAND_POSE = "open"
# Self-penetration spheres: this many along each finger capsule (ends and between).
SPHERES_PER_CAPSULE = 3


@dataclass(eq=False)
class GraspHand:
    """One hand as torch tensors (one device and dtype). Shapes: N surface points, K contact
    candidates, C capsules, S self-penetration spheres; frame indices 0 = wrist, 1 + k = finger
    joint k (the frames of `hand_frames`)."""

    side: str
    offsets: torch.Tensor  # (15, 3) finger joint offsets, rest frame
    axes: torch.Tensor  # (15, 3) flexion axes, local
    points: torch.Tensor  # (N, 3) surface points, local to point_frame
    point_frame: torch.Tensor  # (N,) long
    candidates: torch.Tensor  # (K,) long: indices of the palm-side points a contact may sit on
    capsule_frame: torch.Tensor  # (C,) long
    capsule_ends: torch.Tensor  # (C, 2, 3) local
    capsule_radius: torch.Tensor  # (C,)
    sphere_frame: torch.Tensor  # (S,) long
    sphere_centre: torch.Tensor  # (S, 3) local
    sphere_radius: torch.Tensor  # (S,)
    sphere_pairs: torch.Tensor  # (P, 2) long: sphere pairs on different fingers
    lower: torch.Tensor  # (15,) joint limits, radians
    upper: torch.Tensor  # (15,)
    rest: torch.Tensor  # (15,) the rest angles the optimizer starts from: the flat ("open") hand
    prior_mean: torch.Tensor  # (15,)
    prior_std: torch.Tensor  # (15,)
    palm_centre: torch.Tensor  # (3,) wrist frame: the middle of the palm surface

    def pose_axis_angle(self, angles: torch.Tensor) -> torch.Tensor:
        """The finger pose (..., 45) axis-angle of flexion angles (..., 15), as `pose_hand` of a
        motion file stores one hand."""
        return (self.axes * angles[..., None]).reshape(*angles.shape[:-1], 3 * len(self.axes))


def _angles_deg(name: str) -> np.ndarray:
    return np.array([a for f in FINGER_NAMES for a in HAND_POSES_DEG[name][f]], float)


def grasp_hand(body: BodyModel, side: str, device=None, dtype=torch.float32) -> GraspHand:
    """The GraspHand of one side of `body` (built once per device and dtype, kept on the body)."""
    device = torch.device(device or "cpu")
    key = ("grasp_hand", side, str(device), str(dtype))
    return body.derived(key, lambda: _build(body, side, device, dtype))


def _build(body: BodyModel, side: str, device, dtype) -> GraspHand:
    from hoigen.body.hand import palm_contact_point

    model = hand_model(body, side)
    closed, relaxed = _angles_deg("closed"), _angles_deg(REST_HAND_POSE)
    lower = np.full(15, -HYPEREXTENSION_DEG)
    upper = closed * (1.0 + BEYOND_CLOSED_OF_CLOSED)
    mean = relaxed + PRIOR_MEAN_OF_CLOSING * (closed - relaxed)
    std = PRIOR_STD_OF_RANGE * (closed - relaxed)
    # Spheres along the finger capsules (not the palm's): self-penetration is between fingers.
    s_frame, s_centre, s_radius, s_finger = [], [], [], []
    for c, frame in enumerate(model.capsule_frame):
        if frame == 0:
            continue
        a, b = model.capsule_ends[c]
        for w in np.linspace(0.0, 1.0, SPHERES_PER_CAPSULE):
            s_frame.append(frame)
            s_centre.append(a + w * (b - a))
            s_radius.append(model.capsule_radius[c])
            s_finger.append((frame - 1) // JOINTS_PER_FINGER)
    s_finger = np.array(s_finger)
    i, j = np.triu_indices(len(s_finger), 1)
    pairs = np.stack([i, j], 1)[s_finger[i] != s_finger[j]]

    def t(x, kind=dtype):
        return torch.as_tensor(np.asarray(x), dtype=kind, device=device)

    return GraspHand(
        side=side, offsets=t(model.offsets), axes=t(model.axes), points=t(model.points),
        point_frame=t(model.point_joint, torch.long), candidates=t(np.flatnonzero(model.palm), torch.long),
        capsule_frame=t(model.capsule_frame, torch.long), capsule_ends=t(model.capsule_ends),
        capsule_radius=t(model.capsule_radius), sphere_frame=t(s_frame, torch.long),
        sphere_centre=t(np.array(s_centre)), sphere_radius=t(s_radius), sphere_pairs=t(pairs, torch.long),
        lower=t(np.radians(lower)), upper=t(np.radians(upper)), rest=t(np.radians(_angles_deg(START_HAND_POSE))),
        prior_mean=t(np.radians(mean)), prior_std=t(np.radians(std)),
        palm_centre=t(palm_contact_point(model, "centre")),
    )


class HandPose(NamedTuple):
    """A posed hand, in the wrist pose's frame (the object frame for the optimizer).

    frames_R (..., 16, 3, 3), frames_t (..., 16, 3); capsules (..., C, 2, 3); spheres (..., S, 3);
    palm (..., 3) the palm centre. Surface points: `surface_points`.
    """

    frames_R: torch.Tensor
    frames_t: torch.Tensor
    capsules: torch.Tensor
    spheres: torch.Tensor
    palm: torch.Tensor


def surface_points(hand: GraspHand, pose: HandPose, idx: torch.Tensor | None = None) -> torch.Tensor:
    """The posed hand's surface points (..., N, 3), or only points idx (..., K) (indices into
    `hand.points`, batched like the pose) -> (..., K, 3)."""
    if idx is None:
        return _place(pose.frames_R, pose.frames_t, hand.point_frame, hand.points)
    frame, local = hand.point_frame[idx], hand.points[idx]  # (..., K), (..., K, 3)
    batch = frame.shape[:-1]
    R = torch.gather(pose.frames_R, -3, frame[..., None, None].expand(*batch, -1, 3, 3))
    t = torch.gather(pose.frames_t, -2, frame[..., None].expand(*batch, -1, 3))
    return t + (R @ local[..., None])[..., 0]


def _place(R: torch.Tensor, t: torch.Tensor, frame: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
    """Points local (M, 3) fixed in frames `frame` (M,) of frames R (..., F, 3, 3), t (..., F, 3)
    -> (..., M, 3)."""
    return t[..., frame, :] + (R[..., frame, :, :] @ local[..., None])[..., 0]


def pose_hand(hand: GraspHand, wrist_R: torch.Tensor, wrist_t: torch.Tensor, angles: torch.Tensor) -> HandPose:
    """Differentiable FK of one hand: wrist_R (..., 3, 3), wrist_t (..., 3), angles (..., 15)."""
    R, t = hand_frames(hand, angles, wrist_R, wrist_t)
    C = hand.capsule_ends.shape[0]
    ends = _place(R, t, hand.capsule_frame.repeat_interleave(2), hand.capsule_ends.reshape(-1, 3))
    return HandPose(
        frames_R=R, frames_t=t,
        capsules=ends.reshape(*ends.shape[:-2], C, 2, 3),
        spheres=_place(R, t, hand.sphere_frame, hand.sphere_centre),
        palm=t[..., 0, :] + (R[..., 0, :, :] @ hand.palm_centre[:, None])[..., 0],
    )
