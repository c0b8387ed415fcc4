"""The wrap start of the grasp optimizer: fingers pre-flexed around what the palm faces (a pole),
each curled as far as it goes without entering the object, with the wrist held where it is."""

from __future__ import annotations

import numpy as np
import torch

from hoigen.conventions import FINGER_NAMES, JOINTS_PER_FINGER
from hoigen.grasp.hand import GraspHand, pose_hand
from hoigen.scene.mesh import MeshSDF

WRAP_CLEARANCE_M = 0.001  # a curling finger stops this far outside the surface
WRAP_MAX_OF_CLOSED = 1.2  # curl at most this multiple of the "closed" reference pose
WRAP_CURL_STEPS = 49  # curl values tried per finger, 0 .. WRAP_MAX_OF_CLOSED
WRAP_AXIS_POINTS = 8  # points along each finger capsule's axis checked against the surface


def wrap_angles(hand: GraspHand, sdf: MeshSDF, wrist_R: np.ndarray, wrist_t: np.ndarray,
                closed_rad: np.ndarray) -> np.ndarray:
    """Flexion angles (15,) radians that curl each finger of `hand` at the wrist pose wrist_R
    (3, 3), wrist_t (3,) (object frame) around the object: the angles s * closed_rad (15,) of the
    largest curl s for which the finger (its phalanx capsules) stays WRAP_CLEARANCE_M outside the
    surface at every curl up to s. The palm does not move, so a finger already inside stays open."""
    curl = np.linspace(0.0, WRAP_MAX_OF_CLOSED, WRAP_CURL_STEPS)
    dtype, device = hand.points.dtype, hand.points.device
    angles = torch.as_tensor(curl[:, None] * closed_rad[None], dtype=dtype, device=device)  # (S, 15)
    with torch.no_grad():
        pose = pose_hand(hand, torch.as_tensor(wrist_R, dtype=dtype, device=device),
                         torch.as_tensor(wrist_t, dtype=dtype, device=device), angles)
        ends = pose.capsules.cpu().double().numpy()  # (S, C, 2, 3)
    # The capsules themselves, not the hand's surface points (~1 cm apart), so that a thin part
    # (a screen's edge) cannot slip between them: a capsule clears the surface by its gap along
    # its axis minus its radius.
    w = np.linspace(0.0, 1.0, WRAP_AXIS_POINTS)[:, None]
    axis = ends[:, :, None, 0] + w * (ends[:, :, None, 1] - ends[:, :, None, 0])  # (S, C, A, 3)
    gap = sdf(axis.reshape(-1, 3)).reshape(axis.shape[:3]).min(-1) - hand.capsule_radius.cpu().numpy()
    frame = hand.capsule_frame.cpu().numpy()
    out = np.zeros(len(closed_rad))
    for f in range(len(FINGER_NAMES)):
        first = 1 + JOINTS_PER_FINGER * f
        on_finger = (frame >= first) & (frame < first + JOINTS_PER_FINGER)
        d = gap[:, on_finger].min(1)  # (S,)
        blocked = np.flatnonzero(d < WRAP_CLEARANCE_M)
        last = len(curl) - 1 if not len(blocked) else blocked[0] - 1
        joints = slice(first - 1, first - 1 + JOINTS_PER_FINGER)
        out[joints] = curl[max(last, 0)] * closed_rad[joints]
    return out
