"""A grasp, in the object frame: where each hand goes and how the person stands to it.

Everything is in the object frame so that the same grasp serves the pick-up, the carry and the
put-down: the wrists of a held object are the object's pose composed with the grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class HandGrasp:
    """One hand on the object, object frame: wrist global rotation (3, 3) and position (3,),
    finger pose (45,) axis-angle, outward surface normal (3,) at the palm, and how well the hand
    sits (penetration and palm gap, metres)."""

    side: str
    wrist_R: np.ndarray
    wrist_t: np.ndarray
    pose: np.ndarray
    normal: np.ndarray
    penetration_m: float
    gap_m: float


@dataclass
class Grasp:
    """Where the hands go and how the person stands to them, in the object frame.

    facing_rad: body heading (scene yaw) in the object frame; lateral_m: the pelvis' offset to
    its left from the wrists' midpoint (0 for two hands, to the side for one); near_face_m: how
    far the object reaches back from the wrists toward the body (metres, along the heading);
    style "two_hand" or "one_hand"; provider: the name of the provider that made it.
    """

    hands: tuple[HandGrasp, ...]
    facing_rad: float
    lateral_m: float
    near_face_m: float
    style: str
    provider: str = "rule"

    @property
    def sides(self) -> tuple[str, ...]:
        return tuple(h.side for h in self.hands)

    def hand(self, side: str) -> HandGrasp:
        return next(h for h in self.hands if h.side == side)

    def wrists_world(self, obj_t: np.ndarray, obj_R: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Wrist targets per side: (position (..., 3), rotation (..., 3, 3)) for object poses
        obj_t (..., 3), obj_R (..., 3, 3)."""
        obj_t = np.asarray(obj_t, float)
        obj_R = np.asarray(obj_R, float)
        return {h.side: (obj_t + obj_R @ h.wrist_t, obj_R @ h.wrist_R) for h in self.hands}
