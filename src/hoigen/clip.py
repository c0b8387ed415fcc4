"""A clip: a piece of body (and object) motion at conventions.FPS, the unit every generator hands to
the step loop of `hoigen.synthesis` (and the procedural blocks pass to each other).

Blocks take the last frame of the previous clip as their start state and return a new clip that
starts exactly there, so `concat` can join them without pops.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hoigen.conventions import FPS


@dataclass
class Clip:
    """Body parameters in the motion-file layout (numpy, float64) plus optional object poses.

    trans (T,3) pelvis position, world; root_orient (T,3) axis-angle; pose_body (T,63);
    pose_hand (T,90); contacts (T,4) in {0,1} (left hand, right hand, left foot, right foot);
    objects: name -> (object_trans (T,3), object_rot (T,3,3)) for objects this clip moves;
    phases: list of {"name": str, "start": int, "end": int} frame ranges (end exclusive).
    """

    trans: np.ndarray
    root_orient: np.ndarray
    pose_body: np.ndarray
    pose_hand: np.ndarray
    contacts: np.ndarray
    objects: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    phases: list[dict] = field(default_factory=list)

    @property
    def num_frames(self) -> int:
        return int(self.trans.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames / FPS

    def frames(self, index) -> "Clip":
        """The body at frames `index` (a slice or an index array), without objects or phases."""
        return Clip(self.trans[index], self.root_orient[index], self.pose_body[index], self.pose_hand[index],
                    self.contacts[index])

    def frame(self, i: int) -> "Clip":
        """A one-frame clip holding frame i (negative indices allowed): a start state."""
        sl = slice(i, i + 1 if i != -1 else None)
        return Clip(
            self.trans[sl].copy(), self.root_orient[sl].copy(), self.pose_body[sl].copy(),
            self.pose_hand[sl].copy(), self.contacts[sl].copy(),
            {k: (t[sl].copy(), r[sl].copy()) for k, (t, r) in self.objects.items()}, [],
        )


def concat(clips: list[Clip], drop_first_frame: bool = True) -> Clip:
    """Join clips in time. A clip that starts at the previous clip's last frame (the usual case)
    has that duplicate first frame dropped when `drop_first_frame` is True.

    Objects missing from a clip are held at their last known pose; phases are re-indexed.
    """
    if not clips:
        raise ValueError("concat needs at least one clip")
    parts: list[Clip] = []
    for k, c in enumerate(clips):
        if k > 0 and drop_first_frame and c.num_frames > 1:
            c = Clip(c.trans[1:], c.root_orient[1:], c.pose_body[1:], c.pose_hand[1:], c.contacts[1:],
                     {n: (t[1:], r[1:]) for n, (t, r) in c.objects.items()},
                     [dict(p, start=max(p["start"] - 1, 0), end=max(p["end"] - 1, 0)) for p in c.phases])
        parts.append(c)
    names: list[str] = []
    for c in parts:
        for n in c.objects:
            if n not in names:
                names.append(n)
    objects: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for n in names:
        ts, rs = [], []
        first = next(c.objects[n] for c in parts if n in c.objects)
        last_t, last_r = first[0][0], first[1][0]
        for c in parts:
            if n in c.objects:
                t, r = c.objects[n]
                last_t, last_r = t[-1], r[-1]
            else:
                t = np.repeat(last_t[None], c.num_frames, axis=0)
                r = np.repeat(last_r[None], c.num_frames, axis=0)
            ts.append(t)
            rs.append(r)
        objects[n] = (np.concatenate(ts), np.concatenate(rs))
    phases, offset = [], 0
    for c in parts:
        phases += [dict(p, start=p["start"] + offset, end=p["end"] + offset) for p in c.phases]
        offset += c.num_frames
    return Clip(
        np.concatenate([c.trans for c in parts]), np.concatenate([c.root_orient for c in parts]),
        np.concatenate([c.pose_body for c in parts]), np.concatenate([c.pose_hand for c in parts]),
        np.concatenate([c.contacts for c in parts]), objects, phases,
    )


def scene_object_tracks(clip: Clip, scene_objects) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame poses of every scene object, in scene order: (object_trans (K,T,3),
    object_rot (K,T,3,3)). Objects the clip moves follow it; the rest stay at their scene pose."""
    from hoigen.geometry.rotations import rot_z

    T = clip.num_frames
    obj_t = np.zeros((len(scene_objects), T, 3))
    obj_R = np.zeros((len(scene_objects), T, 3, 3))
    for i, o in enumerate(scene_objects):
        if o.name in clip.objects:
            obj_t[i], obj_R[i] = clip.objects[o.name]
        else:
            obj_t[i] = np.asarray(o.position, float)
            obj_R[i] = rot_z(np.radians(float(o.yaw)))
    return obj_t, obj_R
