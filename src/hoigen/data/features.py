"""Feature vectors of the four motion models, each with its exact inverse, and the
normalization statistics (mean / std over the training split) saved as npz + json.

All functions take a canonical-frame Sequence window (hoigen.data.windows) and return (T, D)
float64 arrays; `decode_*` returns a Sequence whose re-encoding gives the same features.
Layouts (`LAYOUTS`) name each block and its columns.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from hoigen.conventions import PARENTS, WRIST, hand_slice
from hoigen.data.sequence import DataError, Sequence
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    heading_yaw_from_root,
    matrix_to_axis_angle,
    matrix_to_rotation_6d,
    nearest_rotation,
    rotation_6d_to_matrix,
)

NUM_FEATURE_JOINTS = 22  # pelvis .. right_wrist: the body the motion models see
NUM_FINGER_JOINTS = 15
FINGER_SIDE = "right"  # FingerNet sees right hands; left hands are mirrored into right ones
STD_FLOOR = 1e-4  # a constant column normalizes by this instead of dividing by ~0

LAYOUTS: dict[str, list[tuple[str, int]]] = {
    "interaction": [("object_position", 3), ("object_rotation", 9), ("joint_positions", 66),
                    ("joint_rotations_6d", 132), ("contacts", 4)],
}
LAYOUTS["refine"] = LAYOUTS["interaction"] + [("wrists_in_object_frame", 18), ("root_xy", 2),
                                              ("heading_cos_sin", 2)]
LAYOUTS["finger"] = [("finger_rotations_6d", 90)]
LAYOUTS["navigation"] = [("root_position", 3), ("heading_cos_sin", 2), ("joint_positions", 66),
                         ("joint_rotations_6d", 132), ("foot_contacts", 2)]


def feature_size(model: str) -> int:
    return sum(n for _, n in LAYOUTS[model])


def _blocks(model: str, x: np.ndarray) -> dict[str, np.ndarray]:
    x = np.asarray(x, np.float64)
    if x.shape[-1] != feature_size(model):
        raise ValueError(f"{model} features have {feature_size(model)} columns, got {x.shape[-1]}")
    out, a = {}, 0
    for name, n in LAYOUTS[model]:
        out[name] = x[..., a:a + n]
        a += n
    return out


# --- body rotations ---------------------------------------------------------------------------


def global_rotations(root_orient, pose_body) -> np.ndarray:
    """Global rotations (T, 22, 3, 3) of the body joints 0-21 from root_orient (T, 3) and
    pose_body (T, 63)."""
    aa = np.concatenate([np.asarray(root_orient, np.float64), np.asarray(pose_body, np.float64)], -1)
    local = np.asarray(axis_angle_to_matrix(aa.reshape(*aa.shape[:-1], NUM_FEATURE_JOINTS, 3)))
    g = [local[..., 0, :, :]]
    for j in range(1, NUM_FEATURE_JOINTS):
        g.append(g[PARENTS[j]] @ local[..., j, :, :])
    return np.stack(g, -3)


def local_from_global(global_R) -> tuple[np.ndarray, np.ndarray]:
    """(root_orient (T, 3), pose_body (T, 63)) of global rotations (T, 22, 3, 3)."""
    G = np.asarray(global_R, np.float64)
    local = [G[..., 0, :, :]]
    for j in range(1, NUM_FEATURE_JOINTS):
        local.append(np.swapaxes(G[..., PARENTS[j], :, :], -1, -2) @ G[..., j, :, :])
    aa = np.asarray(matrix_to_axis_angle(np.stack(local, -3)))
    return aa[..., 0, :], aa[..., 1:, :].reshape(*aa.shape[:-2], 63)


def _six(R) -> np.ndarray:
    R = np.asarray(R, np.float64)
    return np.asarray(matrix_to_rotation_6d(R)).reshape(*R.shape[:-3], -1)


def _unsix(x, n: int) -> np.ndarray:
    x = np.asarray(x, np.float64)
    return np.asarray(rotation_6d_to_matrix(x.reshape(*x.shape[:-1], n, 6)))


def _heading(root_orient) -> np.ndarray:
    yaw = np.asarray(heading_yaw_from_root(np.asarray(axis_angle_to_matrix(np.asarray(root_orient, np.float64)))))
    return np.stack([np.cos(yaw), np.sin(yaw)], -1)


def _need_object(seq: Sequence, model: str) -> None:
    if not seq.has_object:
        raise DataError(f"sequence {seq.name} has no object; {model} features need one.")


# --- interaction (CoarseNet) and refine (RefineNet) -------------------------------------------


def interaction_features(seq: Sequence) -> np.ndarray:
    """(T, 214): object position (3) + rotation matrix (9), joints 0-21 positions (66), their
    global 6D rotations (132), contacts (4: hands, feet)."""
    _need_object(seq, "interaction")
    T = seq.num_frames
    G = global_rotations(seq.root_orient, seq.pose_body)
    return np.concatenate([seq.object_trans, np.asarray(seq.object_rot).reshape(T, 9),
                           np.asarray(seq.joints)[:, :NUM_FEATURE_JOINTS].reshape(T, -1), _six(G),
                           seq.contacts], -1)


def decode_interaction(x, name: str = "decoded", pose_hand=None) -> Sequence:
    """The Sequence of interaction (or refine) features: object pose, 22 joints, body
    parameters from the global rotations (trans = joint 0), contacts; fingers flat unless
    `pose_hand` (T, 90) is given. An inexact rotation block is projected onto a rotation."""
    b = _blocks("interaction", np.asarray(x)[..., :feature_size("interaction")])
    T = b["contacts"].shape[0]
    joints = b["joint_positions"].reshape(T, NUM_FEATURE_JOINTS, 3)
    root_orient, pose_body = local_from_global(_unsix(b["joint_rotations_6d"], NUM_FEATURE_JOINTS))
    obj_R = b["object_rotation"].reshape(T, 3, 3)
    obj_R = nearest_rotation(obj_R)  # exact for a stored rotation, the nearest rotation for a predicted matrix
    return Sequence(name=name, trans=joints[:, 0].copy(), root_orient=root_orient, pose_body=pose_body,
                    pose_hand=np.zeros((T, 90)) if pose_hand is None else np.asarray(pose_hand, np.float64),
                    joints=joints, contacts=b["contacts"].copy(), object_trans=b["object_position"].copy(),
                    object_rot=obj_R)


def wrists_in_object_frame(seq: Sequence) -> np.ndarray:
    """(T, 18): per wrist (left, right) its position (3) and 6D rotation (6) in the object frame."""
    G = global_rotations(seq.root_orient, seq.pose_body)
    Ro = np.asarray(seq.object_rot, np.float64)
    RoT = np.swapaxes(Ro, -1, -2)
    parts = []
    for side in ("left", "right"):
        j = WRIST[side]
        p = (RoT @ (np.asarray(seq.joints)[:, j] - seq.object_trans)[..., None])[..., 0]
        parts += [p, np.asarray(matrix_to_rotation_6d(RoT @ G[:, j]))]
    return np.concatenate(parts, -1)


def refine_features(seq: Sequence) -> np.ndarray:
    """(T, 236): interaction features + both wrists in the object frame (18) + root xy (2) +
    heading (cos, sin) (2). Foot contacts are the interaction block's last two labels."""
    return np.concatenate([interaction_features(seq), wrists_in_object_frame(seq), seq.trans[:, :2],
                           _heading(seq.root_orient)], -1)


def decode_refine(x, name: str = "decoded", pose_hand=None) -> Sequence:
    """The Sequence of refine features (the extra blocks follow from the interaction part)."""
    return decode_interaction(x, name, pose_hand)


# --- finger (FingerNet) -----------------------------------------------------------------------


def finger_features(pose_hand, side: str) -> np.ndarray:
    """(T, 90): one hand's 15 finger rotations as 6D, a left hand mirrored into a right hand."""
    from hoigen.body.hand import mirror_hand_pose

    pose = np.asarray(pose_hand, np.float64)[..., hand_slice(side)]
    if side != FINGER_SIDE:
        pose = mirror_hand_pose(pose)
    R = np.asarray(axis_angle_to_matrix(pose.reshape(*pose.shape[:-1], NUM_FINGER_JOINTS, 3)))
    return _six(R)


def decode_finger(x, side: str) -> np.ndarray:
    """One hand's pose (T, 45) (axis-angle, in `side`'s own convention) of finger features."""
    from hoigen.body.hand import mirror_hand_pose

    aa = np.asarray(matrix_to_axis_angle(_unsix(x, NUM_FINGER_JOINTS))).reshape(*np.shape(x)[:-1], 45)
    return aa if side == FINGER_SIDE else mirror_hand_pose(aa)


# --- navigation -------------------------------------------------------------------------------


def navigation_features(seq: Sequence) -> np.ndarray:
    """(T, 205): pelvis position (3) + heading (cos, sin) (2) + joints 0-21 (66) + global 6D (132)
    + foot contacts (2)."""
    T = seq.num_frames
    G = global_rotations(seq.root_orient, seq.pose_body)
    return np.concatenate([seq.trans, _heading(seq.root_orient),
                           np.asarray(seq.joints)[:, :NUM_FEATURE_JOINTS].reshape(T, -1), _six(G),
                           seq.contacts[:, 2:4]], -1)


def decode_navigation(x, name: str = "decoded") -> Sequence:
    b = _blocks("navigation", x)
    T = b["root_position"].shape[0]
    joints = b["joint_positions"].reshape(T, NUM_FEATURE_JOINTS, 3)
    root_orient, pose_body = local_from_global(_unsix(b["joint_rotations_6d"], NUM_FEATURE_JOINTS))
    contacts = np.zeros((T, 4))
    contacts[:, 2:4] = b["foot_contacts"]
    return Sequence(name=name, trans=b["root_position"].copy(), root_orient=root_orient, pose_body=pose_body,
                    pose_hand=np.zeros((T, 90)), joints=joints, contacts=contacts, kind="locomotion")


def navigation_condition(seq: Sequence, every: int | None = None) -> np.ndarray:
    """(K, 4): the 2D waypoint (x, y) and facing (cos, sin) at frames every-1, 2*every-1, ...
    (29, 59, 89, 119 for a 120-frame window)."""
    from hoigen.conventions import WAYPOINT_EVERY_FRAMES

    every = every or WAYPOINT_EVERY_FRAMES
    idx = np.arange(every - 1, seq.num_frames, every)
    return np.concatenate([seq.trans[idx, :2], _heading(seq.root_orient[idx])], -1)


ENCODERS = {"interaction": interaction_features, "refine": refine_features, "navigation": navigation_features}


# --- normalization ----------------------------------------------------------------------------


@dataclasses.dataclass
class FeatureStats:
    """Per-column mean and std (D,) of one model's features over the training split."""

    model: str
    mean: np.ndarray
    std: np.ndarray
    count: int

    def normalize(self, x):
        return (x - self.mean) / self.std

    def denormalize(self, z):
        return z * self.std + self.mean

    def save(self, folder: str | os.PathLike, force: bool = True) -> tuple[Path, Path]:
        """`{model}_stats.npz` (mean, std) and `{model}_stats.json` (layout, count) in `folder`."""
        import io

        from hoigen.io.atomic import write_bytes, write_text

        folder = Path(folder)
        buf = io.BytesIO()
        np.savez(buf, mean=self.mean.astype(np.float64), std=self.std.astype(np.float64))
        a = write_bytes(folder / f"{self.model}_stats.npz", buf.getvalue(), force=force)
        doc = {"model": self.model, "count_frames": int(self.count), "std_floor": STD_FLOOR,
               "layout": [[n, k] for n, k in LAYOUTS.get(self.model, [])]}
        b = write_text(folder / f"{self.model}_stats.json", json.dumps(doc, indent=1) + "\n", force=force)
        return a, b


def compute_stats(model: str, features: np.ndarray, mask: np.ndarray | None = None) -> FeatureStats:
    """Statistics of features (N, T, D) (or (N, D)) over the frames where mask (N, T) is 1."""
    x = np.asarray(features, np.float64).reshape(-1, np.shape(features)[-1])
    if mask is not None:
        x = x[np.asarray(mask).reshape(-1) > 0.5]
    if len(x) == 0:
        raise DataError(f"no training frames to compute the {model} normalization from.")
    return FeatureStats(model, x.mean(0), np.maximum(x.std(0), STD_FLOOR), len(x))


def load_stats(folder: str | os.PathLike, model: str) -> FeatureStats:
    path = Path(folder) / f"{model}_stats.npz"
    meta = Path(folder) / f"{model}_stats.json"
    try:
        with np.load(path, allow_pickle=False) as d:
            mean, std = d["mean"], d["std"]
        doc = json.loads(meta.read_text(encoding="utf-8"))
    except FileNotFoundError as e:
        raise DataError(f"{e.filename} is missing; run `hoigen data features` to compute the statistics.") from None
    except Exception as e:  # corrupt npz or json
        raise DataError(f"{path} or {meta} is unreadable ({e}); recompute it with `hoigen data features`.") from None
    return FeatureStats(model, mean, std, int(doc.get("count_frames", 0)))


# --- FingerNet's hand-object condition --------------------------------------------------------

HAND_POINTS = 100  # palm-side hand points whose distances to the object condition FingerNet
_MIRROR_X = np.array([-1.0, 1.0, 1.0])


def finger_condition(seq: Sequence, side: str, body, surface, basis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """FingerNet's hand-object condition of one hand over a window: distances (T, 100) from
    100 palm-side hand points to the object surface, and the hand-local BPS (T, N, 3): deltas to
    the object surface from `basis` (N, 3) about the palm centre in the wrist frame. A left
    hand's basis and deltas are mirrored (x -> -x) so that they read as a right hand's.

    seq: a window with 55 FK joints; body: its BodyModel; surface: the object's
    hoigen.data.bps.SurfaceIndex."""
    from hoigen.body.hand import hand_points, hand_points_world
    from hoigen.body.skeleton import forward_kinematics, params_to_local_rotmats

    _need_object(seq, "finger condition")
    hp = hand_points(body, side)
    palm = np.flatnonzero(np.asarray(hp.palm))
    pick = palm[np.linspace(0, len(palm) - 1, HAND_POINTS).round().astype(int)]
    local = params_to_local_rotmats(seq.root_orient, seq.pose_body, seq.pose_hand)
    _, G = forward_kinematics(local, np.zeros((len(local[0]), 3)), seq.trans)
    joints = np.asarray(seq.joints, np.float64)
    pts = np.asarray(hand_points_world(hp, joints, G))[:, pick]  # (T, 100, 3) world
    Ro, to = np.asarray(seq.object_rot, np.float64), np.asarray(seq.object_trans, np.float64)
    to_obj = lambda p: np.einsum("tji,tnj->tni", Ro, p - to[:, None])
    dist = surface.distance(to_obj(pts))
    w = WRIST[side]
    on_wrist = np.asarray(hp.joint) == w
    centre = np.asarray(hp.points)[on_wrist & np.asarray(hp.palm)].mean(0)
    b = basis * _MIRROR_X if side != FINGER_SIDE else basis
    Gw, pw = G[:, w], joints[:, w]
    world = pw[:, None] + np.einsum("tij,nj->tni", Gw, centre + b)
    q = to_obj(world)
    near = surface.nearest(q)
    delta_world = np.einsum("tij,tnj->tni", Ro, near - q)
    delta = np.einsum("tji,tnj->tni", Gw, delta_world)  # into the wrist frame
    if side != FINGER_SIDE:
        delta = delta * _MIRROR_X
    return dist, delta
