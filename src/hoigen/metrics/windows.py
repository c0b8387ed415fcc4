"""The figures of the paper's interaction and navigation tables for one evaluated window against
its ground-truth window, built from per-frame tracks of whole sequences (so that overlapping
windows cut from one sequence measure each frame once).

`sequence_tracks` measures a Sequence frame by frame (joints, hand contact from the geometry,
contact coverage, intersection volume, object pose, floor and support depth); `window_figures`
compares two tracks over one window's frames. Figures are in the tables' units: cm, %, cm^3.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hoigen.conventions import HAND_CONTACT_DISTANCE_M, SIDES, WINDOW_FRAMES, WRIST
from hoigen.metrics.hand import (
    CM3_PER_M3,
    CONTACT_COVERAGE_BAND_M,
    SurfaceDistance,
    capsule_hand,
    contact_coverage,
    to_manifold,
)
from hoigen.metrics.interaction import (
    floor_penetration,
    object_centres,
    object_position_error,
    object_rotation_error,
    support_penetration,
    unheld_motion_frames,
    waypoint_error_xy,
)
from hoigen.metrics.motion import foot_skating_chois, h_feet

CM_PER_M = 100.0
BODY_JOINTS = 22  # SMPL-X pelvis ... right wrist: the joints FullBodyManipulation's MPJPE covers
# The kinematic contact rule of the tables (CHOIS): a hand touches when its wrist joint is within
# 5 cm of the object's surface... measured here with the hand's surface points instead (see
# docs/evaluation.md): the point set the grasp touches with, at CONTACT_LABEL_DISTANCE_M.
CONTACT_LABEL_DISTANCE_M = 0.01

# The columns of the interaction table: key, header, unit, better ("lower" / "higher").
INTERACTION_COLUMNS: tuple[tuple[str, str, str, str], ...] = (
    ("T_xy", "T_xy", "cm", "lower"),
    ("H_feet", "H_feet", "cm", "lower"),
    ("FS", "FS", "", "lower"),
    ("C_prec", "C_prec", "", "higher"),
    ("C_rec", "C_rec", "", "higher"),
    ("C_F1", "C_F1", "", "higher"),
    ("CC", "CC", "%", "higher"),
    ("IV", "IV", "cm³", "lower"),
    ("MPJPE", "MPJPE", "cm", "lower"),
    ("T_obj", "T_obj", "cm", "lower"),
    ("O_obj", "O_obj", "", "lower"),
    ("unheld", "unheld", "frames", "lower"),
    ("floor_pen", "floor pen.", "cm", "lower"),
    ("support_pen", "support pen.", "cm", "lower"),
)
NAVIGATION_COLUMNS: tuple[tuple[str, str, str, str], ...] = (
    ("T_xy", "T_xy", "cm", "lower"),
    ("H_feet", "H_feet", "cm", "lower"),
    ("FS", "FS", "", "lower"),
    ("MPJPE", "MPJPE", "cm", "lower"),
)


@dataclasses.dataclass
class Tracks:
    """Per-frame measurements of one sequence (T frames).

    trans (T, 3); joints (T, 22, 3) body joints; labels (T, 2) bool per hand [left, right]
    (hand surface within CONTACT_LABEL_DISTANCE_M of the object); cc (T, 2) fraction of each
    hand's points within the 2 mm band, iv_cm3 (T, 2) each hand's volume inside the object
    (both NaN where that hand is not in contact: only contact frames are measured);
    centres (T, 3) object box centre; rot (T, 3, 3); floor_cm (T,), support_cm (T,) depths;
    object_trans (T, 3). Object fields are None without an object.
    """

    trans: np.ndarray
    joints: np.ndarray
    labels: np.ndarray | None = None
    cc: np.ndarray | None = None
    iv_cm3: np.ndarray | None = None
    centres: np.ndarray | None = None
    rot: np.ndarray | None = None
    object_trans: np.ndarray | None = None
    floor_cm: np.ndarray | None = None
    support_cm: np.ndarray | None = None

    @property
    def has_object(self) -> bool:
        return self.centres is not None


def body_of(seq):
    """The default body of a Sequence's proportions (hoigen.body.skeleton.default_body keywords)."""
    from hoigen.body.skeleton import default_body

    return default_body(**(seq.body or {}))


def sequence_tracks(seq, body=None, supports: tuple = ()) -> Tracks:
    """Measure `seq` (data.sequence.Sequence) frame by frame on `body` (default: body_of(seq)).

    supports: trimesh meshes, posed in the world, of the static things the object may stand on
    (tables); the floor is always one. Hand figures use the FK of the sequence's parameters.
    """
    from hoigen.body.hand import hand_points, hand_points_world
    from hoigen.metrics.contact import to_object_frame

    body = body_of(seq) if body is None else body
    joints, G = body.fk(np.asarray(seq.trans, float), np.asarray(seq.root_orient, float),
                        np.asarray(seq.pose_body, float), np.asarray(seq.pose_hand, float))
    joints, G = np.asarray(joints, float), np.asarray(G, float)
    tracks = Tracks(trans=np.asarray(seq.trans, float), joints=joints[:, :BODY_JOINTS])
    if not seq.has_object or seq.object_mesh is None:
        return tracks
    mesh = seq.object_mesh
    T = seq.num_frames
    obj_t, obj_R = np.asarray(seq.object_trans, float), np.asarray(seq.object_rot, float)
    surface = SurfaceDistance(mesh)
    solid = to_manifold(mesh)
    lo, hi = np.asarray(mesh.bounds, float)
    labels = np.zeros((T, 2), bool)
    cc = np.full((T, 2), np.nan)
    iv = np.full((T, 2), np.nan)
    cap_start, cap_end = body.capsules.world(joints, G)
    cap_start, cap_end = np.asarray(cap_start, float), np.asarray(cap_end, float)
    bounds = np.stack([lo, hi])
    for h, side in enumerate(SIDES):
        hp = hand_points(body, side)
        pts = to_object_frame(hand_points_world(hp, joints, G), obj_t, obj_R)  # (T, N, 3)
        labels[:, h] = surface.any_within(pts, CONTACT_LABEL_DISTANCE_M)
        on = np.flatnonzero(labels[:, h])
        if not len(on):
            continue
        cc[on, h] = contact_coverage(pts[on], surface, CONTACT_COVERAGE_BAND_M)
        # Only capsules with a surface point inside the object can overlap it: the rest add 0.
        inside = np.asarray(solid.winding_number(pts[on].reshape(-1, 3)), int).reshape(len(on), -1) != 0
        hand, idx = capsule_hand(body, side)
        cap_joint = body.capsules.joint.cpu().numpy()[idx]
        point_joint = hp.joint.cpu().numpy()
        s_loc = to_object_frame(cap_start[:, idx], obj_t, obj_R)
        e_loc = to_object_frame(cap_end[:, idx], obj_t, obj_R)
        iv[on, h] = 0.0
        for k in np.flatnonzero(inside.any(axis=1)):
            t = on[k]
            only = np.isin(cap_joint, point_joint[inside[k]])
            iv[t, h] = hand.intersection_volume_m3(s_loc[t], e_loc[t], solid, bounds, only) * CM3_PER_M3
    tracks.labels, tracks.cc, tracks.iv_cm3 = labels, cc, iv
    tracks.centres = object_centres(obj_t, obj_R, 0.5 * (lo + hi))
    tracks.rot, tracks.object_trans = obj_R, obj_t
    tracks.floor_cm = floor_penetration(mesh.vertices, obj_t, obj_R) * CM_PER_M
    support = np.zeros(T)
    for s in supports:
        support = np.maximum(support, support_penetration(solid, obj_t, obj_R, to_manifold(s)))
    tracks.support_cm = support * CM_PER_M
    return tracks


def wrist_contact_labels(joints: np.ndarray, surface: SurfaceDistance, obj_t, obj_R,
                         threshold_m: float = HAND_CONTACT_DISTANCE_M) -> np.ndarray:
    """CHOIS's own rule, for comparison: (T, 2) the wrist joint within 5 cm of the surface."""
    from hoigen.metrics.contact import to_object_frame

    out = []
    for side in SIDES:
        p = to_object_frame(joints[:, [WRIST[side]]], obj_t, obj_R)
        out.append(surface(p.reshape(-1, 3), threshold_m) < threshold_m)
    return np.stack(out, axis=1)


def _prf(pred: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """Frame-level precision / recall / F1 of either-hand contact, NaN where undefined (no
    predicted contact: precision; no reference contact: recall; neither: F1)."""
    p, r = pred.any(axis=1), ref.any(axis=1)
    tp, fp, fn = int(np.sum(p & r)), int(np.sum(p & ~r)), int(np.sum(~p & r))
    prec = tp / (tp + fp) if tp + fp else float("nan")
    rec = tp / (tp + fn) if tp + fn else float("nan")
    if tp + fp + fn == 0:
        f1 = float("nan")
    else:
        f1 = 2 * tp / (2 * tp + fp + fn)
    return {"C_prec": prec, "C_rec": rec, "C_F1": f1}


def _nanmean(x: np.ndarray) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if len(x) else float("nan")


def window_figures(pred: Tracks, pred_idx: np.ndarray, ref: Tracks, ref_idx: np.ndarray,
                   mask: np.ndarray | None = None, with_reference: bool = True) -> dict[str, float]:
    """Every table figure of one window: the evaluated `pred` at frames `pred_idx` (L,) against
    the ground truth `ref` at `ref_idx` (L,); mask (L,) bool keeps the real frames (a padded
    window's tail is dropped). with_reference=False leaves the ground-truth columns NaN (for
    the ground truth itself). Units: cm, %, cm^3; NaN where a figure is undefined."""
    pred_idx, ref_idx = np.asarray(pred_idx, int), np.asarray(ref_idx, int)
    if mask is not None:
        keep = np.asarray(mask, bool)
        pred_idx, ref_idx = pred_idx[keep], ref_idx[keep]
    nan = float("nan")
    joints = pred.joints[pred_idx]
    out = {"H_feet": h_feet(joints) * CM_PER_M, "FS": foot_skating_chois(joints)}
    if with_reference:
        wp = np.arange(len(ref_idx))
        wp = wp[(wp + 1) % 30 == 0] if len(wp) >= 30 else wp[-1:]
        out["T_xy"] = waypoint_error_xy(pred.trans[pred_idx], ref.trans[ref_idx], wp) * CM_PER_M
        out["MPJPE"] = float(np.linalg.norm(joints - ref.joints[ref_idx], axis=-1).mean()) * CM_PER_M
    if pred.has_object:
        labels = pred.labels[pred_idx]
        on = labels
        out["CC"] = _nanmean(pred.cc[pred_idx][on]) * 100.0 if on.any() else nan
        out["IV"] = _nanmean(pred.iv_cm3[pred_idx][on]) if on.any() else nan
        out["unheld"] = float(len(unheld_motion_frames(pred.object_trans[pred_idx], pred.rot[pred_idx], labels)))
        out["floor_pen"] = float(pred.floor_cm[pred_idx].max())
        out["support_pen"] = float(pred.support_cm[pred_idx].max())
        if with_reference and ref.has_object:
            out.update(_prf(labels, ref.labels[ref_idx]))
            out["T_obj"] = object_position_error(pred.centres[pred_idx], ref.centres[ref_idx]) * CM_PER_M
            out["O_obj"] = object_rotation_error(pred.rot[pred_idx], ref.rot[ref_idx])
    return out


def window_index(start: int, num_frames: int, length: int = WINDOW_FRAMES) -> tuple[np.ndarray, np.ndarray]:
    """Frames (L,) of the window at `start` in a sequence of `num_frames` (the last frame repeated
    past the end, as data.windows pads) and the mask (L,) of real frames."""
    idx = start + np.arange(length)
    return np.minimum(idx, num_frames - 1), idx < num_frames


def summarize(rows: list[dict[str, float]], columns) -> dict[str, dict]:
    """Mean of each column over the windows where it is defined, and how many windows that is."""
    out = {}
    for key, *_ in columns:
        vals = np.array([r.get(key, np.nan) for r in rows], float)
        ok = np.isfinite(vals)
        out[key] = {"mean": float(vals[ok].mean()) if ok.any() else None, "windows": int(ok.sum())}
    return out
