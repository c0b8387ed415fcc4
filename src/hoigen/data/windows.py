"""Training windows: 120-frame cuts of a Sequence at stride 30, each moved into its canonical
frame (first frame's pelvis xy at the origin, its heading facing +y), a padding mask for short
sequences, and the exact inverse that puts a window back into the world."""

from __future__ import annotations

import dataclasses

import numpy as np

from hoigen.conventions import WAYPOINT_EVERY_FRAMES, WINDOW_FRAMES
from hoigen.data.sequence import Sequence
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    heading_yaw_from_root,
    matrix_to_axis_angle,
    rot_z,
)

WINDOW_STRIDE = WAYPOINT_EVERY_FRAMES  # 30 frames between window starts


@dataclasses.dataclass(frozen=True)
class CanonicalFrame:
    """World -> canonical: p' = rot_z(-yaw_rad) @ (p - [x, y, 0]) with origin_xy = (x, y)."""

    yaw_rad: float
    origin_xy: tuple[float, float]

    @property
    def R(self) -> np.ndarray:
        """World -> canonical rotation (3, 3)."""
        return np.asarray(rot_z(-self.yaw_rad), np.float64)

    @property
    def t(self) -> np.ndarray:
        return np.array([self.origin_xy[0], self.origin_xy[1], 0.0])


@dataclasses.dataclass
class Window:
    """One window: `seq` (length WINDOW_FRAMES, padded) in the canonical `frame`, `mask` (L,)
    1 for real frames, `start` frame in the source sequence."""

    seq: Sequence
    frame: CanonicalFrame
    mask: np.ndarray
    start: int


def window_starts(num_frames: int, length: int = WINDOW_FRAMES, stride: int = WINDOW_STRIDE) -> list[int]:
    """Start frames of the windows of a sequence: every `stride` frames, plus one ending at the
    last frame when the stride does not land there; one window (padded) when shorter."""
    if num_frames <= length:
        return [0]
    starts = list(range(0, num_frames - length + 1, stride))
    if starts[-1] != num_frames - length:
        starts.append(num_frames - length)
    return starts


def canonical_frame(seq: Sequence, frame: int = 0) -> CanonicalFrame:
    """The canonical frame of `seq` at `frame`: its pelvis xy and body heading."""
    R = np.asarray(axis_angle_to_matrix(np.asarray(seq.root_orient[frame], np.float64)))
    yaw = float(heading_yaw_from_root(R))
    return CanonicalFrame(yaw, (float(seq.trans[frame, 0]), float(seq.trans[frame, 1])))


def _apply(seq: Sequence, R: np.ndarray, t_before: np.ndarray, t_after: np.ndarray) -> Sequence:
    """p -> R @ (p - t_before) + t_after on every world quantity of `seq`."""
    move = lambda p: (np.asarray(p, np.float64) - t_before) @ R.T + t_after
    root_R = R @ np.asarray(axis_angle_to_matrix(np.asarray(seq.root_orient, np.float64)))
    kw = {"trans": move(seq.trans), "joints": move(seq.joints),
          "root_orient": np.asarray(matrix_to_axis_angle(root_R))}
    if seq.has_object:
        kw["object_trans"] = move(seq.object_trans)
        kw["object_rot"] = R @ np.asarray(seq.object_rot, np.float64)
    return dataclasses.replace(seq, **kw)


def canonicalize(seq: Sequence, frame: CanonicalFrame | None = None) -> tuple[Sequence, CanonicalFrame]:
    """`seq` in `frame` (default: its own first frame's) and that frame."""
    frame = canonical_frame(seq) if frame is None else frame
    return _apply(seq, frame.R, frame.t, np.zeros(3)), frame


def to_world(seq: Sequence, frame: CanonicalFrame) -> Sequence:
    """The exact inverse of canonicalize: a canonical-frame sequence back in the world."""
    return _apply(seq, frame.R.T, np.zeros(3), frame.t)


def pad(seq: Sequence, length: int = WINDOW_FRAMES) -> tuple[Sequence, np.ndarray]:
    """`seq` padded to `length` frames by repeating its last frame, and the mask (length,)."""
    T = seq.num_frames
    mask = np.zeros(length, np.float32)
    mask[:min(T, length)] = 1.0
    if T >= length:
        return seq.slice(0, length), mask
    idx = np.minimum(np.arange(length), T - 1)
    kw = {f: getattr(seq, f)[idx] for f in ("trans", "root_orient", "pose_body", "pose_hand", "joints",
                                            "contacts", "object_trans", "object_rot")
          if getattr(seq, f) is not None}
    return dataclasses.replace(seq, **kw), mask


def windows(seq: Sequence, length: int = WINDOW_FRAMES, stride: int = WINDOW_STRIDE) -> list[Window]:
    """Every window of `seq`, canonicalized, padded when the sequence is short."""
    out = []
    for start in window_starts(seq.num_frames, length, stride):
        cut, mask = pad(seq.slice(start, start + length), length)
        canon, frame = canonicalize(cut)
        out.append(Window(canon, frame, mask, start))
    return out
