"""motion.npz (DESIGN §3): the `Motion` record, validated atomic save / load, and building a
Motion from body parameters by forward kinematics. `tracked.npz` uses the same format.

Arrays are stored as float32 (contacts as 0.0 / 1.0), `object_names` as a unicode array and
`segments` / `meta` as JSON strings, so files load with allow_pickle=False.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from hoigen.conventions import CONTACT_NAMES, FPS, MOTION_FILE_VERSION, NUM_JOINTS
from hoigen.errors import MotionFileError
from hoigen.io.atomic import atomic_path, check_writable
from hoigen.usertext import redact

MOTION_KEYS = (
    "fps", "trans", "root_orient", "pose_body", "pose_hand", "joints", "contacts",
    "object_names", "object_trans", "object_rot", "segments", "meta",
)  # fmt: skip
ROTATION_TOL = 1e-4  # max |R R^T - I| and |det R - 1| of a stored object rotation
_FLOAT_KEYS = (
    "trans",
    "root_orient",
    "pose_body",
    "pose_hand",
    "joints",
    "contacts",
    "object_trans",
    "object_rot",
)
_STORE_DTYPE = np.float32


def _numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


@dataclass(eq=False)
class Motion:
    """A human + objects motion at `fps` frames per second (T frames, K objects).

    trans (T, 3) pelvis position, metres, world; root_orient (T, 3) pelvis axis-angle (body rest
    frame -> world); pose_body (T, 63) joints 1-21 axis-angle, local; pose_hand (T, 90) joints
    25-54 axis-angle (left hand then right); joints (T, 55, 3) world joint positions; contacts
    (T, 4) conventions.CONTACT_NAMES in {0, 1}; object_names K scene names; object_trans
    (K, T, 3) object-frame origins; object_rot (K, T, 3, 3); segments: per segment dicts (kind,
    frames, object, contact phases); meta: version, seeds, hashes, timings.
    Arrays become float32 numpy arrays on construction.
    """

    fps: int
    trans: np.ndarray
    root_orient: np.ndarray
    pose_body: np.ndarray
    pose_hand: np.ndarray
    joints: np.ndarray
    contacts: np.ndarray
    object_names: list[str]
    object_trans: np.ndarray
    object_rot: np.ndarray
    segments: list[dict] = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key in _FLOAT_KEYS:
            value = _numpy(getattr(self, key))
            if np.issubdtype(value.dtype, np.number) or value.dtype == bool:
                value = value.astype(_STORE_DTYPE, copy=False)
            setattr(self, key, value)
        if isinstance(self.fps, np.integer):
            self.fps = int(self.fps)
        self.object_names = [str(n) for n in self.object_names]

    @property
    def num_frames(self) -> int:
        return int(self.trans.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    @property
    def num_objects(self) -> int:
        return len(self.object_names)

    def object_index(self, name: str) -> int:
        return self.object_names.index(name)


# --- validation ---------------------------------------------------------------------------------


def _check_shape(source: str, key: str, value: np.ndarray, expected: tuple, label: str) -> None:
    ok = value.ndim == len(expected) and all(
        e is None or s == e for s, e in zip(value.shape, expected)
    )
    if not ok:
        raise MotionFileError(
            f"{source}: '{key}' has shape {tuple(value.shape)} but {label} is expected."
        )


def validate_motion(motion: Motion, source: str = "motion") -> None:
    """Raise MotionFileError (one sentence naming the key and the problem) unless `motion` is
    a valid DESIGN §3 motion: shapes agree, values finite, fps == conventions.FPS, contacts in
    {0, 1}, object rotations orthonormal, segments a list and meta a dict of JSON values."""
    fps = motion.fps
    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)):
        raise MotionFileError(f"{source}: 'fps' is {fps!r}, not an integer frame rate.")
    if fps != FPS:
        raise MotionFileError(f"{source}: 'fps' is {fps} but hoigen motions run at {FPS} fps.")
    for key in _FLOAT_KEYS:
        value = getattr(motion, key)
        if not (np.issubdtype(value.dtype, np.floating) or np.issubdtype(value.dtype, np.integer)):
            raise MotionFileError(f"{source}: '{key}' holds {value.dtype} values, not numbers.")
    trans = motion.trans
    if trans.ndim != 2 or trans.shape[-1] != 3 or trans.shape[0] < 1:
        raise MotionFileError(
            f"{source}: 'trans' has shape {tuple(trans.shape)} but (T, 3) with T >= 1 is expected."
        )
    T = trans.shape[0]
    names = motion.object_names
    K = len(names)
    _check_shape(source, "root_orient", motion.root_orient, (T, 3), f"({T}, 3)")
    _check_shape(source, "pose_body", motion.pose_body, (T, 63), f"({T}, 63)")
    _check_shape(source, "pose_hand", motion.pose_hand, (T, 90), f"({T}, 90)")
    _check_shape(source, "joints", motion.joints, (T, NUM_JOINTS, 3), f"({T}, {NUM_JOINTS}, 3)")
    _check_shape(
        source, "contacts", motion.contacts, (T, len(CONTACT_NAMES)), f"({T}, {len(CONTACT_NAMES)})"
    )
    _check_shape(
        source, "object_trans", motion.object_trans, (K, T, 3), f"({K}, {T}, 3) for {K} objects"
    )
    _check_shape(
        source, "object_rot", motion.object_rot, (K, T, 3, 3), f"({K}, {T}, 3, 3) for {K} objects"
    )
    for key in _FLOAT_KEYS:
        value = getattr(motion, key)
        if not np.isfinite(value).all():
            frame = int(np.argwhere(~np.isfinite(value))[0][1 if key.startswith("object_") else 0])
            raise MotionFileError(
                f"{source}: '{key}' has non-finite values (first at frame {frame})."
            )
    if not np.isin(motion.contacts, (0, 1)).all():
        raise MotionFileError(f"{source}: 'contacts' has values other than 0 and 1.")
    if any(not n for n in names) or len(set(names)) != K:
        raise MotionFileError(f"{source}: 'object_names' {names} has empty or repeated names.")
    if K:
        R = motion.object_rot.astype(np.float64)
        ortho = np.abs(R @ R.swapaxes(-1, -2) - np.eye(3)).max(axis=(-1, -2))
        det = np.linalg.det(R)
        bad = (ortho > ROTATION_TOL) | (np.abs(det - 1.0) > ROTATION_TOL)
        if bad.any():
            k, t = np.argwhere(bad)[0]
            raise MotionFileError(
                f"{source}: 'object_rot' of {names[k]!r} at frame {t} is not a rotation matrix "
                f"(|R R^T - I| = {ortho[k, t]:.2g}, det = {det[k, t]:.4g})."
            )
    if not isinstance(motion.segments, list) or not all(
        isinstance(s, dict) for s in motion.segments
    ):
        raise MotionFileError(f"{source}: 'segments' must be a JSON list of objects.")
    if not isinstance(motion.meta, dict):
        raise MotionFileError(f"{source}: 'meta' must be a JSON object.")
    for key in ("segments", "meta"):
        try:
            _dumps(getattr(motion, key))
        except (TypeError, ValueError) as err:
            raise MotionFileError(f"{source}: '{key}' is not JSON-serializable ({err}).") from err


def _json_default(o):
    if isinstance(o, (np.generic, np.ndarray)):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON-serializable")


def _dumps(value) -> str:
    return json.dumps(value, default=_json_default, allow_nan=False)


# --- files --------------------------------------------------------------------------------------


def save_motion(path: str | os.PathLike, motion: Motion, force: bool = False) -> Path:
    """Validate `motion` and write it to `path` atomically (np.savez_compressed).

    Raises OutputExistsError if `path` exists and not `force`, MotionFileError if invalid.
    """
    path = check_writable(path, force)
    validate_motion(motion, source=f"motion for {path}")
    arrays = {key: getattr(motion, key).astype(_STORE_DTYPE) for key in _FLOAT_KEYS}
    arrays["fps"] = np.array(motion.fps, dtype=np.int64)
    arrays["object_names"] = np.array(motion.object_names, dtype=np.str_).reshape(
        len(motion.object_names)
    )
    arrays["segments"] = np.array(redact(_dumps(motion.segments)))
    arrays["meta"] = np.array(redact(_dumps(motion.meta)))
    with atomic_path(path, force) as tmp:
        with open(tmp, "wb") as f:  # a file object: numpy would append ".npz" to a bare name
            np.savez_compressed(f, **arrays)
    return path


def load_motion(path: str | os.PathLike) -> Motion:
    """Read and validate a motion.npz; raises MotionFileError naming the key and the problem."""
    path = Path(path)
    if not path.is_file():
        raise MotionFileError(f"{path} does not exist; give the path of a motion.npz file.")
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as err:
        raise MotionFileError(f"{path} is not a readable .npz motion file ({err}).") from err
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise MotionFileError(f"{path} is a single .npy array, not a .npz motion file.")
    with data:
        missing = [k for k in MOTION_KEYS if k not in data.files]
        if missing:
            raise MotionFileError(
                f"{path}: key '{missing[0]}' is missing (the file has {sorted(data.files)})."
            )
        raw = {}
        for key in MOTION_KEYS:
            try:
                raw[key] = data[key]
            except Exception as err:  # any failure to decode a member means a bad file
                raise MotionFileError(f"{path}: '{key}' cannot be read ({err}).") from err
    fps = raw["fps"]
    if fps.shape != () or not np.issubdtype(fps.dtype, np.integer):
        raise MotionFileError(f"{path}: 'fps' is {fps!r}, not an integer scalar.")
    names = raw["object_names"]
    if names.ndim != 1 or not (names.dtype.kind == "U" or names.size == 0):
        raise MotionFileError(
            f"{path}: 'object_names' must be a 1-D array of strings, not {names.dtype} "
            f"{names.shape}."
        )
    parsed = {}
    for key in ("segments", "meta"):
        value = raw[key]
        if value.shape != () or value.dtype.kind != "U":
            raise MotionFileError(
                f"{path}: '{key}' must be a JSON string, got {value.dtype} {value.shape}."
            )
        try:
            parsed[key] = json.loads(str(value[()]))
        except json.JSONDecodeError as err:
            raise MotionFileError(
                f"{path}: '{key}' is not valid JSON ({err.msg} at char {err.pos})."
            ) from err
    for key in _FLOAT_KEYS:
        if raw[key].dtype.kind not in "fiub":
            raise MotionFileError(f"{path}: '{key}' holds {raw[key].dtype} values, not numbers.")
    motion = Motion(
        fps=int(fps),
        **{key: raw[key] for key in _FLOAT_KEYS},
        object_names=[str(n) for n in names],
        segments=parsed["segments"],
        meta=parsed["meta"],
    )
    validate_motion(motion, source=str(path))
    return motion


# --- from body parameters -----------------------------------------------------------------------


def motion_from_params(
    body,
    trans,
    root_orient,
    pose_body,
    pose_hand,
    contacts=None,
    object_names=(),
    object_trans=None,
    object_rot=None,
    segments=None,
    meta=None,
    fps: int = FPS,
) -> Motion:
    """A Motion whose `joints` are the FK of `body` (BodyModel) for the given parameters.

    trans (T, 3), root_orient (T, 3), pose_body (T, 63), pose_hand (T, 90) or None (flat hands);
    contacts (T, 4) (default zeros); object_trans (K, T, 3), object_rot (K, T, 3, 3) for
    `object_names` (default: no objects); meta gains {"version": MOTION_FILE_VERSION}.
    """
    trans = _numpy(trans).astype(np.float64)
    T = trans.shape[0]
    pose_hand = np.zeros((T, 90)) if pose_hand is None else _numpy(pose_hand).astype(np.float64)
    root_orient = _numpy(root_orient).astype(np.float64)
    pose_body = _numpy(pose_body).astype(np.float64)
    joints, _ = body.fk(trans, root_orient, pose_body, pose_hand)
    names = list(object_names)
    K = len(names)
    meta = {"version": MOTION_FILE_VERSION, **(meta or {})}
    return Motion(
        fps=fps,
        trans=trans,
        root_orient=root_orient,
        pose_body=pose_body,
        pose_hand=pose_hand,
        joints=joints,
        contacts=np.zeros((T, len(CONTACT_NAMES))) if contacts is None else _numpy(contacts),
        object_names=names,
        object_trans=np.zeros((K, T, 3)) if object_trans is None else _numpy(object_trans),
        object_rot=np.broadcast_to(np.eye(3), (K, T, 3, 3))
        if object_rot is None
        else _numpy(object_rot),
        segments=list(segments or []),
        meta=meta,
    )


def joints_error(body, motion: Motion) -> float:
    """Largest distance (metres) between `motion.joints` and the FK of its parameters."""
    joints, _ = body.fk(
        motion.trans.astype(np.float64),
        motion.root_orient.astype(np.float64),
        motion.pose_body.astype(np.float64),
        motion.pose_hand.astype(np.float64),
    )
    return float(np.linalg.norm(joints - motion.joints, axis=-1).max())
