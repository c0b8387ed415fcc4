"""Load what `hoigen run` left in a run folder (plan, kinematic and tracked motion, scene, body),
or a lone motion.npz, for the output commands (export, render, view).

A run folder holds plan.json, motion.npz, optionally tracked.npz, and scene.json (a copy of the
input scene). Without scene.json the scene is the file recorded in the motion's meta
(`scene_path`, relative paths taken from the motion file's folder).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hoigen.conventions import MOTION_FILE, PLAN_FILE, SCENE_FILE, TRACKED_FILE
from hoigen.errors import HoigenError, MotionFileError, SceneError
from hoigen.io.plan import Plan, load_plan
from hoigen.usertext import plain

if TYPE_CHECKING:
    from hoigen.body.skeleton import BodyModel
    from hoigen.io.motion import Motion
    from hoigen.scene.schema import Scene

# FK of the chosen body must reproduce the file's stored joints this closely; more means the
# motion was made with another body (other proportions, or SMPL-X) than the one we would draw.
BODY_MATCH_TOLERANCE_M = 0.01


@dataclass
class RunDir:
    """A loaded run folder. motion: the kinematic motion; tracked: the physics-tracked motion or
    None; plan: the validated plan.json (io.plan.Plan) or None; scene: the Scene or None (a motion without objects
    can be shown without one); body: the body whose FK reproduces the motion."""

    path: Path
    motion: Motion
    tracked: Motion | None
    plan: Plan | None
    scene: Scene | None
    body: BodyModel

    def pick(self, tracked: bool) -> Motion:
        """The tracked motion if `tracked`, else the kinematic one (error if none was tracked)."""
        if not tracked:
            return self.motion
        if self.tracked is None:
            raise HoigenError(f"{self.path} has no {TRACKED_FILE}; make one with `hoigen track {self.path}` "
                              "or leave out --tracked to use the kinematic motion.")
        return self.tracked


def reference_clip(reference: Motion, tracked: Motion) -> Motion:
    """The frames of the kinematic `reference` that `tracked` covers: meta['clip_frames'] [a, b]
    when `hoigen track --frames` tracked only a clip, else all of it (arrays only; segments kept)."""
    import copy

    a, b = tracked.meta.get("clip_frames", [0, reference.num_frames])
    if (a, b) == (0, reference.num_frames):
        return reference
    clip = copy.copy(reference)
    for key in ("trans", "root_orient", "pose_body", "pose_hand", "joints", "contacts"):
        setattr(clip, key, getattr(reference, key)[a:b])
    clip.object_trans = reference.object_trans[:, a:b]
    clip.object_rot = reference.object_rot[:, a:b]
    return clip


def load_run(path: str | os.PathLike) -> RunDir:
    """Load a run folder, or a motion.npz file (then its folder is the run folder).

    Raises MotionFileError when there is no motion, SceneError when the motion moves objects but
    no scene can be found.
    """
    from hoigen.io.motion import load_motion

    path = Path(path)
    if path.is_dir():
        folder, motion_path = path, path / MOTION_FILE
        if not motion_path.is_file():
            raise MotionFileError(f"{path} has no {MOTION_FILE}; pass a run folder written by "
                                  "`hoigen run` or a motion.npz file.")
    elif path.is_file():
        folder, motion_path = path.parent, path
    else:
        raise MotionFileError(f"{path} not found; pass a run folder or a motion.npz file.")
    motion = load_motion(motion_path)
    tracked_path = folder / TRACKED_FILE
    tracked = load_motion(tracked_path) if path.is_dir() and tracked_path.is_file() else None
    plan = load_plan(folder / PLAN_FILE) if (folder / PLAN_FILE).is_file() else None
    scene = find_scene(folder, motion, motion_path)
    body = body_for_motion(motion)
    return RunDir(folder, motion, tracked, plan, scene, body)


def find_scene(folder: Path, motion: Motion, motion_path: Path | None = None) -> Scene | None:
    """The run's scene: folder/scene.json, else meta['scene_path'], else None.

    SceneError if the motion has objects and neither exists.
    """
    from hoigen.scene.schema import load_scene

    candidates = [Path(folder) / SCENE_FILE]
    recorded = _meta(motion).get("scene_path")
    if isinstance(recorded, str) and recorded:
        rec = Path(recorded).expanduser()
        if not rec.is_absolute():
            base = motion_path.parent if motion_path is not None else Path(folder)
            candidates += [base / rec, rec]
        else:
            candidates.append(rec)
    for cand in candidates:
        if cand.is_file():
            return load_scene(cand)
    if len(motion.object_names):
        looked = ", ".join(str(c) for c in candidates)
        raise SceneError(f"no scene file for {folder} (looked for {looked}); copy the input scene "
                         f"there as {SCENE_FILE}.")
    return None


def body_for_motion(motion: Motion) -> BodyModel:
    """The body the motion was made with (meta['body']: name and proportions), checked by FK.

    meta['body'] may be "smplx" / {"name": "smplx"} (needs HOIGEN_SMPLX_DIR) or
    {"name": "default", "proportions": {...}} (default_body keyword arguments); missing means the
    default body. MotionFileError if the body's FK does not reproduce the stored joints.
    """
    from hoigen.body.skeleton import default_body

    spec: Any = _meta(motion).get("body")
    name = spec if isinstance(spec, str) else (spec.get("name") if isinstance(spec, dict) else None)
    if name == "smplx":
        from hoigen.body.smplx_body import load_body

        body = load_body()
    else:
        props = spec.get("proportions", {}) if isinstance(spec, dict) else {}
        if not isinstance(props, dict):
            raise MotionFileError("the motion's meta['body']['proportions'] is not a JSON object; "
                                  "re-create the motion with `hoigen synthesize`.")
        allowed = ("height_m", "shoulder_width", "leg_ratio", "arm_ratio", "hand_scale")
        kwargs = {}
        for k, v in props.items():
            if k not in allowed or v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise MotionFileError(f"the motion's meta['body']['proportions']['{k}'] is {plain(v, 40)!r}, "
                                      "not a finite number; re-create the motion with `hoigen synthesize`.")
            kwargs[k] = float(v)
        try:
            body = default_body(**kwargs)
        except ValueError as err:  # a proportion outside the body model's range
            raise MotionFileError(f"the motion's meta['body'] describes a body the default body cannot take "
                                  f"({err}); re-create the motion with `hoigen synthesize`.") from None
    joints, _ = body.fk(motion.trans, motion.root_orient, motion.pose_body, motion.pose_hand)
    err = float(np.abs(joints - motion.joints).max()) if len(joints) else 0.0
    if err > BODY_MATCH_TOLERANCE_M:
        raise MotionFileError(
            f"the motion's joints are {err * 100:.1f} cm away from the forward kinematics of the "
            f"{body.name} body; record the body it was made with in meta['body'] (name and "
            "proportions) or re-create the motion.")
    return body


def _meta(motion: Motion) -> dict:
    meta = getattr(motion, "meta", None)
    if isinstance(meta, str):
        try:
            meta = json.loads(meta)
        except json.JSONDecodeError:
            return {}
    return meta if isinstance(meta, dict) else {}


# --- object poses over time ----------------------------------------------------------------------

# An object whose pose changes less than this over the motion is drawn unanimated.
MOVED_TOLERANCE_M = 1e-4
MOVED_TOLERANCE_ROT = 1e-4  # max |R_t - R_0| entry


@dataclass
class ObjectTrack:
    """One scene object through the motion: mesh (object frame), trans (T, 3) metres and rot
    (T, 3, 3) world pose of the object frame per frame; moved: whether the pose changes."""

    name: str
    mesh: Any  # trimesh.Trimesh
    trans: np.ndarray
    rot: np.ndarray
    moved: bool
    static: bool


def object_tracks(motion: Motion, scene: Scene | None) -> list[ObjectTrack]:
    """Every scene object, posed per frame: from the motion's object_trans/object_rot when the
    motion has it, else fixed at its scene pose. SceneError for a motion object not in the scene."""
    from hoigen.geometry.rotations import rot_z
    from hoigen.scene.objects import object_geometry

    T = len(motion.trans)
    names = [str(n) for n in motion.object_names]
    if scene is None:
        if names:
            raise SceneError(f"the motion moves {', '.join(names)} but no scene was given; pass the "
                             "scene the motion was made in.")
        return []
    for n in names:
        scene.object(n)  # SceneError naming the scene's objects
    tracks = []
    for obj in scene.objects:
        geo = object_geometry(scene, obj)
        if obj.name in names:
            k = names.index(obj.name)
            trans = np.asarray(motion.object_trans[k], dtype=float)
            rot = np.asarray(motion.object_rot[k], dtype=float)
            moved = bool(
                np.abs(trans - trans[:1]).max(initial=0.0) > MOVED_TOLERANCE_M
                or np.abs(rot - rot[:1]).max(initial=0.0) > MOVED_TOLERANCE_ROT
            )
        else:
            trans = np.repeat(np.asarray(obj.position, dtype=float)[None], T, 0)
            rot = np.repeat(np.asarray(rot_z(obj.yaw_rad), dtype=float)[None], T, 0)
            moved = False
        tracks.append(ObjectTrack(obj.name, geo.mesh, trans, rot, moved, bool(obj.static)))
    return tracks


def floor_outline(scene: Scene | None, motion: Motion, margin_m: float = 1.0):
    """The floor as a shapely Polygon: the room's outline, or (no scene) the pelvis path's
    bounding box grown by `margin_m`."""
    from shapely.geometry import box

    if scene is not None:
        return scene.room.outline()
    xy = np.asarray(motion.trans, dtype=float)[:, :2]
    lo, hi = xy.min(0) - margin_m, xy.max(0) + margin_m
    return box(lo[0], lo[1], hi[0], hi[1])


def floor_slab(outline, thickness_m: float) -> Any:
    """A trimesh slab `thickness_m` thick under the floor outline (shapely Polygon), top at z = 0."""
    import trimesh

    slab = trimesh.creation.extrude_polygon(outline, height=thickness_m)
    slab.apply_translation([0.0, 0.0, -thickness_m])
    return slab


# --- the body as capsules ------------------------------------------------------------------------


@dataclass
class CapsuleFrames:
    """World capsules of a motion: start, end (T, L, 3) segment end points, metres; radius (L,);
    centre (T, L, 3); wxyz (T, L, 4) rotation taking local +z onto start->end; contacts (T, 4)
    bool (conventions.CONTACT_NAMES)."""

    start: np.ndarray
    end: np.ndarray
    radius: np.ndarray
    centre: np.ndarray
    wxyz: np.ndarray
    contacts: np.ndarray

    @property
    def length(self) -> np.ndarray:
        """(L,) segment lengths (rigid, so frame 0's)."""
        return np.linalg.norm(self.end[0] - self.start[0], axis=-1)


def capsule_frames(body: BodyModel, motion: Motion) -> CapsuleFrames:
    """The body's capsules posed by FK at every frame of `motion`."""
    joints, global_R = body.fk(
        motion.trans.astype(np.float64), motion.root_orient.astype(np.float64),
        motion.pose_body.astype(np.float64), motion.pose_hand.astype(np.float64),
    )
    start, end = body.capsules.world(joints, global_R)
    radius = body.capsules.radius.detach().cpu().double().numpy()
    return CapsuleFrames(start, end, radius, (start + end) / 2, z_to_quat(end - start),
                         np.asarray(motion.contacts) > 0.5)


def z_to_quat(direction: np.ndarray) -> np.ndarray:
    """(w, x, y, z) quaternions (..., 4) of the shortest rotations taking +z to `direction`."""
    n = np.linalg.norm(direction, axis=-1, keepdims=True)
    d = np.where(n > 1e-9, direction / np.maximum(n, 1e-12), np.array([0.0, 0.0, 1.0]))
    q = np.stack([1.0 + d[..., 2], -d[..., 1], d[..., 0], np.zeros_like(d[..., 0])], -1)
    q[q[..., 0] < 1e-9] = (0.0, 1.0, 0.0, 0.0)  # direction = -z: half turn about x
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def contact_capsule_masks(body: BodyModel) -> np.ndarray:
    """(4, L) bool: the capsules marked for each contact label (CONTACT_NAMES order): a hand is
    the wrist's and that side's finger capsules, a foot the ankle's and toe-ball joint's."""
    from hoigen.conventions import ANKLE, CONTACT_NAMES, FINGER_CHAINS, FOOT, WRIST

    joint = body.capsules.joint.detach().cpu().numpy()
    masks = []
    for name in CONTACT_NAMES:
        side, part = name.split("_")
        if part == "hand":
            js = {WRIST[side], *(j for chain in FINGER_CHAINS[side].values() for j in chain)}
        else:
            js = {ANKLE[side], FOOT[side]}
        masks.append(np.isin(joint, sorted(js)))
    return np.stack(masks)
