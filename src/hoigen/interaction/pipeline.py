"""The interaction module of the learned generator (paper §5, supplement §B): one plan step from
the frame where the navigation hands over to the step back after the put-down.

1. A script of the step (`Script`): when the hands should close and open, where the pelvis is
   every 30 frames (the pick-up standing point, the carry route, the put-down standing point, a
   step back) and a prior of the object's path (still, lifted to a carry pose in front of the
   body, carried, put down at its goal), whose pose at the end of each 120-frame window is that
   window's object condition (the object's goal at the last one).
2. CoarseNet, window by window, each starting at the last frame of the one before: body without
   fingers, object motion and per-hand contact labels.
3. The contact phases from the predicted labels (pre-contact, contact, post-contact) and the
   average wrist pose in the object frame during contact, from which the grasp optimizer starts.
4. RefineNet with CoarseNet's conditions plus the contact labels, each wrist's pose in the object
   frame (the grasp's) while in contact and the object held still outside contact.
5. Post-processing (supplement §B.3): the object still outside contact, its refined path during
   contact shifted so that it leaves its start pose and lands on its goal exactly (the offset at
   each phase boundary blended in over the contact), the wrists recomputed from the object and
   the grasp during contact (arm IK, the pelvis moved where an arm cannot reach), feet planted.
6. Fingers: FingerNet's approach and release windows between the rest pose and the grasp pose,
   the grasp pose held during contact (left hands by mirroring).

`stages`: "cnet" stops after 2 (the paper's CNet ablation: hands as they were, no
post-processing), "cnet+rnet" after 5 with the fingers blended between rest and grasp pose
(C+RNet), "full" runs all of it (C+R+FNet).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.ndimage import maximum_filter1d

from hoigen.clip import Clip, concat
from hoigen.conventions import ANKLE, FLOOR_Z, FPS, SHOULDER, WINDOW_FRAMES, WRIST, hand_slice
from hoigen.geometry.interpolation import slerp_matrices, smoothstep
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    heading_rotation,
    heading_yaw_from_root,
    nearest_rotation,
    rot_z,
)
from hoigen.interaction.motion import (
    MIN_FOOT_RUN,
    SIDES,
    calm,
    calm_object,
    clean_labels,
    clip_sequence,
    despike,
    join_start,
    plant_feet,
    planted,
    runs,
    sequence_clip,
    smooth_matrices,
    smooth_path,
    smooth_rotations,
    stand_up,
)
from hoigen.procedural.posture import leg_geometry, place_feet

STAGES = ("cnet", "cnet+rnet", "full")
STEP = WINDOW_FRAMES - 1
# The script's phases (seconds at their own pace; all are stretched to fill whole windows).
REACH_S = 1.1
LIFT_S = 0.8
CARRY_SPEED_MPS = 0.8
PUT_S = 1.0
RELEASE_S = 1.0
STEP_BACK_M = 0.3
CARRY_HAND_HEIGHT_OF_STATURE = 0.5  # the hands' height while carrying
BELLY_OF_STATURE = 0.11  # the object's near face this far in front of the pelvis while carried
MIN_LIFT_M = 0.06
MIN_CONTACT_FRAMES = 20
SPAN_SLACK_FRAMES = 6  # the predicted contact may close this much earlier (twice as much later) than scripted
HAND_BLEND_FRAMES = 24  # the wrists ease onto the grasp (and off it) over this many frames
REACH_TOLERANCE_M = 0.001  # an arm ending further than this from its grasp moves the pelvis
REACH_TRIES = 12
LEVEL_TRIES = 3  # the first tries move the pelvis only across the floor: a far object is walked to
SHIFT_EASE_FRAMES = 24  # the pelvis eases into such a move over this many frames (and out of its height)
BOUNDARY_BLEND_FRAMES = 30  # frames over which the object's offset at a contact boundary is blended in,
BOUNDARY_BLEND_MPS = 0.8  # ... or more, so that the offset is made up at no more than this speed
TRUNK_LEVER_M = 0.45  # pelvis to shoulders: how far a radian of trunk bend lowers the hands, about
MAX_LEAN_RAD = 1.8  # the most trunk bend the post-processing adds (103 deg) ...
HINGE_SHARE = 0.65  # ... this share of it at the hips (the pelvis tipping forward, 67 deg at most), the rest
# by the spine: bent over at the spine alone the trunk tips only about half as far as its joints
# turn (the lowest spine segment does not turn at all), and the shoulders stay high over the pelvis.
MIN_PELVIS_OF_STATURE = 0.18  # a deep squat's pelvis height (0.31 m at 1.70 m): the post-processing never goes lower
PELVIS_GRID_M = 0.02  # the pelvis heights tried for a knee clear of the floor
MAX_LEAN_RATE_RAD_S = 2.5  # the added bend comes and goes no faster than this ...
MAX_RISE_MPS = 0.8  # ... nor the added crouch (head under 2.5 m/s with a 0.6 m pelvis-to-head lever)
GROUNDED_ANKLE_M = 0.05  # an ankle at most this far above its flat-foot height has its foot down
FLOOR_HOLD_FRAMES = 6  # the pelvis floor is the highest within this many frames, then smoothed
CARRY_SLACK_M = 0.10  # how far below the script's carry height the refined object may be carried
OBJECT_SMOOTH_FRAMES = 5.0  # Gaussian sigma of the refined object path (frames): a carry is slow
FINGER_FRAMES = 31
ARM_MIN_REACH = 0.6  # a held wrist at least this fraction of the arm's length from its shoulder
ARM_MAX_REACH = 0.93  # ... and at most this fraction: the elbow keeps a bend
POLE_SMOOTH_FRAMES = 6.0  # Gaussian sigma of the elbows' bending direction (frames)
# The elbows bend out and back, and down as much as the hand is in front (ELBOW_DOWN times the
# forward part of the shoulder-to-wrist direction): the arm hanging, its elbow points back; held
# out in front, down and a little out. Only a hand held out sideways behind the body would be
# along that direction.
ELBOW_OUT, ELBOW_BACK, ELBOW_DOWN = 0.5, 0.6, 2.0


@dataclasses.dataclass
class Script:
    """The timeline of one step, frames 0..n-1 (n = windows * 119 + 1), frame 0 the state's:
    the hands hold the object over [grasp, release); pelvis_xy (n, 2) and yaw (n,) where the
    body should be; obj_t (n, 3), obj_R (n, 3, 3) the object's prior path."""

    windows: int
    grasp: int
    release: int
    lifted: int
    carried: int
    pelvis_xy: np.ndarray
    yaw: np.ndarray
    obj_t: np.ndarray
    obj_R: np.ndarray

    @property
    def frames(self) -> int:
        return self.windows * STEP + 1


@dataclasses.dataclass
class InteractionMotion:
    """What the step loop reads (hoigen.synthesis.InteractionMotion): the clip, per grasping hand
    its contact frames [first, end), the grasp style."""

    clip: Clip
    contact: dict[str, tuple[int, int]]
    grasp_style: str
    grasp: object = None
    reach_error_m: float = float("nan")  # the worst wrist-to-grasp distance left in contact
    seconds: dict = dataclasses.field(default_factory=dict)  # wall time per part of the module


def _yaw(R) -> float:
    return float(math.atan2(R[1, 0], R[0, 0]))


def _path_at(path: np.ndarray, u: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.clip(u, 0, 1) * cum[-1]
    return np.stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])], -1)


def make_script(body, state: Clip, grasp, start_t, start_yaw: float, goal_t, goal_yaw: float, mesh,
                route=None) -> Script:
    """The script of a step from the state's last frame (the person at the pick-up standing point)
    for an object at (start_t, start_yaw) going to (goal_t, goal_yaw) with `grasp`. route(a, b):
    a carrying walk (M, 2) between two pelvis points, or None (then straight)."""
    here = state.frame(-1)
    p0 = here.trans[0, :2].copy()
    yaw0 = float(heading_yaw_from_root(axis_angle_to_matrix(here.root_orient[0])))
    start_t, goal_t = np.asarray(start_t, float), np.asarray(goal_t, float)
    R0, R1 = rot_z(start_yaw), rot_z(goal_yaw)
    # The put-down standing point: the pick-up one, carried with the object to its goal.
    rel = R0[:2, :2].T @ (p0 - start_t[:2])
    p1 = goal_t[:2] + R1[:2, :2] @ rel
    yaw1 = yaw0 - start_yaw + goal_yaw
    back = p1 - STEP_BACK_M * np.array([-math.sin(yaw1), math.cos(yaw1)])
    path = route(p0, p1) if route is not None else None
    path = np.asarray([p0, p1] if path is None or len(path) < 2 else path, float)
    path[0], path[-1] = p0, p1
    carry_m = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    base = np.array([REACH_S, LIFT_S, carry_m / CARRY_SPEED_MPS, PUT_S, RELEASE_S]) * FPS
    K = max(1, round(base.sum() / STEP))
    n = K * STEP + 1
    ends = np.round(np.cumsum(base * (n - 1) / base.sum())).astype(int)
    g, lifted, carried, r = ends[0], ends[1], ends[2], ends[3]
    f = np.arange(n)
    # Pelvis: still for the reach and the lift, along the route, still for the put-down, a step back.
    u = smoothstep((f - lifted) / max(carried - lifted, 1))
    xy = _path_at(path, u)
    xy[f >= r] = p1 + (back - p1) * smoothstep((f[f >= r] - r) / max(n - 1 - r, 1))[:, None]
    d = np.gradient(xy, axis=0)
    yaw = np.full(n, yaw0)
    walking = (f > lifted) & (f < carried) & (np.linalg.norm(d, axis=1) > 1e-4)
    if walking.any():
        yaw[walking] = np.arctan2(-d[walking, 0], d[walking, 1])
    yaw = np.unwrap(yaw)
    turn_to = lambda a, b: a + (b - a + np.pi) % (2 * np.pi) - np.pi
    k1 = max(carried - int(0.6 * FPS), lifted + 1)
    yaw[f >= k1] = yaw[k1] + (turn_to(yaw[k1], yaw1) - yaw[k1]) * smoothstep((f[f >= k1] - k1) / max(carried - k1, 1))
    # The object: still, lifted to its carry pose, carried in front of the body, put down.
    hands = np.stack([h.wrist_t for h in grasp.hands])
    wm = hands.mean(0)  # the wrists' midpoint, object frame
    lo = float(np.asarray(mesh.bounds)[0][2]) if mesh is not None else 0.0
    forward = BELLY_OF_STATURE * body.height_m + grasp.near_face_m
    carry_z = max(CARRY_HAND_HEIGHT_OF_STATURE * body.height_m - wm[2], start_t[2] + MIN_LIFT_M, goal_t[2] + MIN_LIFT_M,
                  -lo + MIN_LIFT_M)
    oyaw = yaw - grasp.facing_rad
    fwd = np.stack([-np.sin(yaw), np.cos(yaw)], -1)
    left = np.stack([-np.cos(yaw), -np.sin(yaw)], -1)
    Ro = rot_z(oyaw)
    wm_world = np.einsum("tij,j->ti", Ro, wm)[:, :2]
    carry_t = np.concatenate([xy + forward * fwd - grasp.lateral_m * left - wm_world, np.full((n, 1), carry_z)], -1)
    obj_t = np.repeat(start_t[None], n, 0)
    obj_R = np.repeat(R0[None], n, 0)
    a = smoothstep((f - g) / max(lifted - g, 1))[:, None]
    lift = (f >= g) & (f < lifted)
    obj_t[lift] = (1 - a[lift]) * start_t + a[lift] * carry_t[lift]
    obj_R[lift] = slerp_matrices(np.broadcast_to(R0, (lift.sum(), 3, 3)), Ro[lift], a[lift, 0])
    mid = (f >= lifted) & (f < carried)
    obj_t[mid], obj_R[mid] = carry_t[mid], Ro[mid]
    b = smoothstep((f - carried) / max(r - carried, 1))[:, None]
    put = (f >= carried) & (f < r)
    c_t, c_R = carry_t[min(carried, n - 1)], Ro[min(carried, n - 1)]
    obj_t[put] = (1 - b[put]) * c_t + b[put] * goal_t
    obj_R[put] = slerp_matrices(np.broadcast_to(c_R, (put.sum(), 3, 3)), np.broadcast_to(R1, (put.sum(), 3, 3)),
                                b[put, 0])
    obj_t[f >= r], obj_R[f >= r] = goal_t, R1
    return Script(K, int(g), int(r), int(lifted), int(carried), xy, yaw, obj_t, obj_R)


# --- the models, window by window ----------------------------------------------------------------


@dataclasses.dataclass
class Models:
    """The loaded motion models (hoigen.diffusion.api.MotionModel) and how they are sampled."""

    coarse: object
    refine: object | None = None
    finger: object | None = None
    steps: int = 50


def _canon_first(body, first: Clip, obj_t, obj_R, mesh):
    from hoigen.data.windows import canonical_frame, canonicalize

    seq0 = clip_sequence(body, first, obj=(obj_t[None], obj_R[None], mesh))
    frame = canonical_frame(seq0)
    canon, _ = canonicalize(seq0, frame)
    return canon, frame


def _to_canon(frame, t=None, R=None):
    out = []
    if t is not None:
        out.append((np.asarray(t, float) - frame.t) @ frame.R.T)
    if R is not None:
        out.append(frame.R @ np.asarray(R, float))
    return out[0] if len(out) == 1 else out


def _window_conditions(model, body, first: Clip, first_obj, mesh, end_obj, pelvis_xy, index, basis):
    """(known (120, D) zeros outside the conditions, geometry (BPS, first position), frame) of one
    interaction window: frame 0's human and object pose, the object at the last frame, the
    pelvis xy at the waypoint frames; in the window's canonical frame."""
    from hoigen.data import features as F
    from hoigen.data.bps import bps_deltas
    from hoigen.diffusion.models import _joint_xy, block, waypoint_frames

    lay = model.spec.features
    canon, frame = _canon_first(body, first, first_obj[0], first_obj[1], mesh)
    enc = F.refine_features if lay == "refine" else F.interaction_features
    known = np.zeros((WINDOW_FRAMES, F.feature_size(lay)))
    known[0] = enc(canon)[0]
    et, eR = _to_canon(frame, end_obj[0], end_obj[1])
    known[-1, block(lay, "object_position")] = et
    known[-1, block(lay, "object_rotation")] = eR.reshape(9)
    for w in waypoint_frames():
        p = frame.R[:2, :2] @ (pelvis_xy[w] - frame.t[:2])
        known[w, _joint_xy(lay)] = p
        if lay == "refine":
            known[w, block(lay, "root_xy")] = p
    geometry = (bps_deltas(index, canon.object_rot[0], basis).astype(np.float32),
                canon.object_trans[0].astype(np.float32))
    return known, geometry, frame


def _decode(x, frame, first: Clip):
    """A sampled window back in the world: (clip joined to `first`, object_t, object_R, contacts)."""
    from hoigen.data import features as F
    from hoigen.data.windows import to_world

    world = to_world(F.decode_interaction(x), frame)
    clip = join_start(sequence_clip(world, first.pose_hand[0]), first)
    return clip, world.object_trans, world.object_rot, np.asarray(world.contacts, float)


def _text_embedding(text: str) -> np.ndarray:
    from hoigen.data.text import embed_minilm

    return np.asarray(embed_minilm([text])[0], np.float32)


def sample_coarse(models: Models, body, state: Clip, script: Script, mesh, text_emb, seed: int):
    """CoarseNet over the script's windows: (clip (n frames, world), object_t (n, 3), object_R
    (n, 3, 3), contacts (n, 4) predicted labels)."""
    from hoigen.data.bps import SurfaceIndex, basis_points

    index, basis = SurfaceIndex(mesh), basis_points()
    here = state.frame(-1)
    clips, ts, Rs, cs = [here], [script.obj_t[:1]], [script.obj_R[:1]], [here.contacts[:1]]
    for k in range(script.windows):
        a = k * STEP
        first = clips[-1].frame(-1)
        known, geometry, frame = _window_conditions(
            models.coarse, body, first, (ts[-1][-1], Rs[-1][-1]), mesh, (script.obj_t[a + STEP], script.obj_R[a + STEP]),
            script.pelvis_xy[a:a + WINDOW_FRAMES], index, basis)
        x = models.coarse.sample(known, text=text_emb, geometry=geometry, steps=models.steps, seed=seed + k)[0]
        clip, t, R, c = _decode(x, frame, first)
        clips.append(clip)
        ts.append(t[1:])
        Rs.append(R[1:])
        cs.append(c[1:])
    return concat(clips), np.concatenate(ts), np.concatenate(Rs), np.concatenate(cs)


def contact_span(labels: np.ndarray, sides, script: Script) -> tuple[int, int]:
    """[first, end) frames of the hands' contact: per grasping hand the predicted run (labels
    (n, 4)) that overlaps the script's [grasp, release) most, their median ends, kept within
    SPAN_SLACK_FRAMES of the script (the body has walked there for the scripted reach); the
    script's own span where the prediction overlaps it less than half."""
    n = len(labels)
    want = (script.grasp, script.release)
    starts, ends = [], []
    for side in sides:
        col = 0 if side == "left" else 1
        best, best_overlap = None, 0
        for a, b in runs(clean_labels(labels[:, col], 3)):
            ov = min(b, want[1]) - max(a, want[0])
            if ov > best_overlap:
                best, best_overlap = (a, b), ov
        if best is None or best_overlap < 0.5 * (want[1] - want[0]):
            return want
        starts.append(best[0])
        ends.append(best[1])
    a, b = int(np.median(starts)), int(np.median(ends))
    a = int(np.clip(a, want[0] - SPAN_SLACK_FRAMES, want[0] + 2 * SPAN_SLACK_FRAMES))
    b = int(np.clip(b, want[1] - 2 * SPAN_SLACK_FRAMES, want[1] + SPAN_SLACK_FRAMES))
    a = min(max(a, HAND_BLEND_FRAMES + 1), n - 2)
    b = min(max(b, a + MIN_CONTACT_FRAMES), n - HAND_BLEND_FRAMES - 1)
    return (a, b) if b - a >= MIN_CONTACT_FRAMES else want


def mean_wrists(body, clip: Clip, obj_t, obj_R, span, sides) -> dict:
    """Per side, the average wrist pose (R (3, 3), t (3,)) in the object frame over the contact span."""
    from hoigen.procedural.posture import clip_fk

    joints, G = clip_fk(body, clip)
    a, b = span
    out = {}
    for side in sides:
        j = WRIST[side]
        RoT = np.swapaxes(obj_R[a:b], -1, -2)
        t = np.einsum("tij,tj->ti", RoT, joints[a:b, j] - obj_t[a:b]).mean(0)
        out[side] = (nearest_rotation((RoT @ G[a:b, j]).mean(0)), t)
    return out


def refine_known_extra(known, frame, span_local, grasp, free_obj, lay="refine"):
    """Fill RefineNet's extra conditions of one window in place: the hands' contact labels over
    the window, the grasp's wrist poses (object frame) while in contact, the object still (its
    pose `free_obj` (L, 3) / (L, 3, 3), world) while no hand holds it."""
    from hoigen.data import features as F
    from hoigen.diffusion.models import block
    from hoigen.geometry.rotations import matrix_to_rotation_6d

    contacts, wcols = block(lay, "contacts"), block(lay, "wrists_in_object_frame")
    L = known.shape[0]
    held = np.zeros(L, bool)
    a, b = span_local
    held[max(a, 0):max(min(b, L), 0)] = True
    for k, side in enumerate(SIDES):
        on = held if side in grasp.sides else np.zeros(L, bool)
        known[:, contacts.start + k] = on
        if side in grasp.sides:
            h = grasp.hand(side)
            six = np.asarray(matrix_to_rotation_6d(h.wrist_R)).reshape(6)
            known[on, wcols.start + 9 * k:wcols.start + 9 * k + 3] = h.wrist_t
            known[on, wcols.start + 9 * k + 3:wcols.start + 9 * k + 9] = six
    free = ~held
    t, R = _to_canon(frame, free_obj[0], free_obj[1])
    known[free, block(lay, "object_position")] = t[free]
    known[free, block(lay, "object_rotation")] = R[free].reshape(-1, 9)
    del F
    return known


def _still(script: Script, span) -> tuple[np.ndarray, np.ndarray]:
    """The object held still outside contact: (t (n, 3), R (n, 3, 3)) at its start before the
    span, at its goal from its start on."""
    f = np.arange(script.frames)
    before = f < span[0]
    return (np.where(before[:, None], script.obj_t[0], script.obj_t[-1]),
            np.where(before[:, None, None], script.obj_R[0], script.obj_R[-1]))


def refine_conditions(model, body, first: Clip, first_obj, script: Script, k: int, span, grasp, coarse_obj, mesh,
                      index, basis):
    """(known, geometry, frame) of RefineNet's window k of the script, starting at `first` with the
    object at `first_obj` (t, R): CoarseNet's conditions (the object at the window's end from
    CoarseNet's path `coarse_obj` (t, R) while held, still where not, its goal at the last
    window) plus the contact span, the grasp's wrists while held and the object still outside."""
    a = k * STEP
    e = a + STEP
    still_t, still_R = _still(script, span)
    end_t, end_R = coarse_obj
    last = (script.obj_t[-1], script.obj_R[-1]) if k == script.windows - 1 else (end_t[e], end_R[e])
    if not span[0] <= e < span[1]:
        last = (still_t[e], still_R[e])
    known, geometry, frame = _window_conditions(model, body, first, first_obj, mesh, last,
                                                script.pelvis_xy[a:a + WINDOW_FRAMES], index, basis)
    refine_known_extra(known, frame, (span[0] - a, span[1] - a), grasp,
                       (still_t[a:a + WINDOW_FRAMES], still_R[a:a + WINDOW_FRAMES]))
    return known, geometry, frame


def sample_refine(models: Models, body, state: Clip, script: Script, mesh, text_emb, seed: int, span, grasp,
                  coarse_obj):
    """RefineNet over the script's windows with the contact span, the grasp and the object still
    outside contact: (clip, object_t, object_R)."""
    from hoigen.data.bps import SurfaceIndex, basis_points

    index, basis = SurfaceIndex(mesh), basis_points()
    here = state.frame(-1)
    clips, ts, Rs = [here], [script.obj_t[:1]], [script.obj_R[:1]]
    for k in range(script.windows):
        first = clips[-1].frame(-1)
        known, geometry, frame = refine_conditions(models.refine, body, first, (ts[-1][-1], Rs[-1][-1]), script, k,
                                                   span, grasp, coarse_obj, mesh, index, basis)
        x = models.refine.sample(known, text=text_emb, geometry=geometry, steps=models.steps, seed=seed + 100 + k)[0]
        clip, t, R, _ = _decode(x, frame, first)
        clips.append(clip)
        ts.append(t[1:])
        Rs.append(R[1:])
    return concat(clips), np.concatenate(ts), np.concatenate(Rs)


# --- post-processing ---------------------------------------------------------------------------


def _gauss(x: np.ndarray, sigma: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(x, sigma, axis=0, mode="nearest") if len(x) > 2 else x


def object_path(obj_t, obj_R, span, start, goal, mesh, prior_z=None) -> tuple[np.ndarray, np.ndarray]:
    """The object's final path: still at `start` (t, R) before the contact span, at `goal` from its
    end; during contact the predicted path, smoothed, with the offsets at both ends blended in
    (Ô_t = O_t + α_t Δ_start + β_t Δ_goal, α falling from 1 to 0 over the first
    BOUNDARY_BLEND_FRAMES of the span (more for an offset that would be made up faster than
    BOUNDARY_BLEND_MPS), β rising over its last; rotations likewise), with
    `prior_z` (n,) (the script's object height) no lower than it less CARRY_SLACK_M away from
    the span's ends, and never below the floor."""
    n = len(obj_t)
    a, b = span
    t = np.repeat(np.asarray(start[0], float)[None], n, 0)
    R = np.repeat(np.asarray(start[1], float)[None], n, 0)
    t[b:], R[b:] = goal[0], goal[1]
    pt = _gauss(np.asarray(obj_t[a:b], float), OBJECT_SMOOTH_FRAMES)
    pR = smooth_matrices(np.asarray(obj_R[a:b], float), OBJECT_SMOOTH_FRAMES)
    m = b - a
    # α_t: each end's offset is carried over BOUNDARY_BLEND_FRAMES inside the span and gone after
    # it, so an offset at the release does not tilt the whole carry (a span ending before the
    # predicted object reaches its goal would otherwise pull the carry down by half the gap).
    # A large offset is blended over more frames, at no more than BOUNDARY_BLEND_MPS.
    k = np.arange(m)
    d0, d1 = np.asarray(start[0]) - pt[0], np.asarray(goal[0]) - pt[-1]
    ramp0, ramp1 = (max(1, min(max(BOUNDARY_BLEND_FRAMES, 1.5 * np.linalg.norm(d) * FPS / BOUNDARY_BLEND_MPS), m - 1))
                    for d in (d0, d1))
    w0 = smoothstep(1.0 - k / ramp0)[:, None]
    w1 = smoothstep(1.0 - (m - 1 - k) / ramp1)[:, None]
    t[a:b] = pt + w0 * d0 + w1 * d1
    I = np.broadcast_to(np.eye(3), (m, 3, 3))
    c0 = slerp_matrices(I, np.broadcast_to(np.asarray(start[1]) @ pR[0].T, (m, 3, 3)), w0[:, 0])
    c1 = slerp_matrices(I, np.broadcast_to(np.asarray(goal[1]) @ pR[-1].T, (m, 3, 3)), w1[:, 0])
    R[a:b] = c1 @ c0 @ pR
    t[a:b], R[a:b] = calm_object(t[a:b], R[a:b], OBJECT_SMOOTH_FRAMES)
    if prior_z is not None:
        # Carried, not dragged: no lower than the script's carry height less CARRY_SLACK_M,
        # faded out toward both ends of the contact (where the object sits on its support).
        short = np.maximum(np.asarray(prior_z, float)[a:b] - CARRY_SLACK_M - t[a:b, 2], 0.0)
        t[a:b, 2] += _gauss(short, 3.0) * ((1.0 - w0) * (1.0 - w1))[:, 0]
    if mesh is not None:
        v = np.asarray(mesh.vertices, float)
        low = np.einsum("tij,vj->tvi", R[a:b], v)[..., 2].min(1) + t[a:b, 2]
        t[a:b, 2] += np.maximum(-low, 0.0)
    return t, R


def reach_arms(body, trans, root_orient, pose_body, pose_hand, targets: dict) -> np.ndarray:
    """pose_body (T, 63) with each arm of `targets` (side -> wrist position (T, 3), global
    rotation (T, 3, 3)) reaching it by two-bone IK, the elbow bending out, back and (for a hand
    in front) down in the body's heading frame (ELBOW_OUT, ELBOW_BACK, ELBOW_DOWN), smoothed over
    time: a direction far from the shoulder-wrist line wherever a hand can be held, so the elbow
    cannot swing over from one frame to the next (the sampled arm's own bend is no guide: the
    grasp puts the wrist elsewhere). The wrist turned to the target
    rotation. Frame by frame in closed form, so it cannot flip between frames the way an
    iterative solve can."""
    from hoigen.body.ik import limb_ik
    from hoigen.conventions import JOINT_INDEX
    from hoigen.geometry.rotations import matrix_to_axis_angle

    pose = np.array(pose_body, float)
    yaw = np.unwrap(np.asarray(heading_yaw_from_root(axis_angle_to_matrix(np.asarray(root_orient, float))), float))
    fwd = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], -1)
    left = np.stack([-np.cos(yaw), -np.sin(yaw), np.zeros_like(yaw)], -1)
    joints, _ = body.fk(trans, root_orient, pose, pose_hand)
    for side, (p, Rw) in targets.items():
        sh, el, wr = (JOINT_INDEX[f"{side}_{n}"] for n in ("shoulder", "elbow", "wrist"))
        out = left if side == "left" else -left
        u = np.asarray(p, float) - joints[:, sh]
        u = u / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-6)
        down = np.clip(np.sum(u * fwd, -1, keepdims=True), 0.0, None) * ELBOW_DOWN
        pole = ELBOW_OUT * out - ELBOW_BACK * fwd + down * np.array([0.0, 0.0, -1.0])
        pole = pole - np.sum(pole * u, -1, keepdims=True) * u
        pole = _gauss(pole / np.maximum(np.linalg.norm(pole, axis=-1, keepdims=True), 1e-6), POLE_SMOOTH_FRAMES)
        pose = np.asarray(limb_ik(body, f"{side}_arm", trans, root_orient, pose, p, pole, pose_hand=pose_hand,
                                  keep_end_orientation=False))
        _, G = body.fk(trans, root_orient, pose, pose_hand)
        local = np.swapaxes(G[:, el], -1, -2) @ np.asarray(Rw, float)
        pose[:, 3 * (wr - 1):3 * wr] = np.asarray(matrix_to_axis_angle(local))
    return pose


def _out_of_range(body, d: np.ndarray) -> np.ndarray:
    """(F, 3) how far the shoulder must move for a wrist target at `d` (F, 3, from the shoulder)
    to lie between ARM_MIN_REACH and ARM_MAX_REACH of the arm's length: away where the arm would
    fold shut, toward it where the arm would be nearly straight (a straight arm snaps its elbow
    from bent to locked and back as the body sways; what lies beyond the full length is the
    wrist's own miss, not counted again)."""
    from hoigen.conventions import JOINT_INDEX

    off = np.asarray(body.rest_offsets, float)
    arm = np.linalg.norm(off[JOINT_INDEX["right_elbow"]]) + np.linalg.norm(off[JOINT_INDEX["right_wrist"]])
    r = np.linalg.norm(d, axis=-1, keepdims=True)
    move = np.maximum(np.minimum(r, arm) - ARM_MAX_REACH * arm, 0.0) - np.maximum(ARM_MIN_REACH * arm - r, 0.0)
    return move * d / np.maximum(r, 1e-6)


def lean_trunk(pose_body: np.ndarray, lean: np.ndarray) -> np.ndarray:
    """pose_body (T, 63) with the trunk bent forward by `lean` (T,) radians more, shared equally
    by the three spine joints (a bend about each one's lateral axis, the body frame's x)."""
    from hoigen.conventions import JOINT_INDEX
    from hoigen.geometry.rotations import matrix_to_axis_angle

    pose = np.array(pose_body, float)
    if not np.any(lean > 0.0):
        return pose
    bend = axis_angle_to_matrix(np.asarray(lean, float)[:, None] / 3.0 * np.array([1.0, 0.0, 0.0]))
    for name in ("spine1", "spine2", "spine3"):
        sl = slice(3 * (JOINT_INDEX[name] - 1), 3 * JOINT_INDEX[name])
        pose[:, sl] = np.asarray(matrix_to_axis_angle(bend @ axis_angle_to_matrix(pose[:, sl])))
    return pose


def hinge_trunk(root_orient: np.ndarray, pose_body: np.ndarray, lean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(root_orient, pose_body) (T, 3), (T, 63) with the trunk bent forward by `lean` (T,) radians
    more: HINGE_SHARE of it by tipping the pelvis forward about its own lateral axis (a bend at
    the hips: the legs must be placed again afterwards), the rest by the spine (lean_trunk)."""
    from hoigen.geometry.rotations import matrix_to_axis_angle
    from hoigen.procedural.posture import rx

    lean = np.asarray(lean, float)
    root = np.array(root_orient, float)
    if np.any(lean > 0.0):
        root = np.asarray(matrix_to_axis_angle(axis_angle_to_matrix(root) @ rx(HINGE_SHARE * lean)))
    return root, lean_trunk(pose_body, (1.0 - HINGE_SHARE) * lean)


def knee_safe_pelvis_z(body, trans: np.ndarray, root_orient: np.ndarray, ankles: dict, low: float) -> np.ndarray:
    """(T,) the lowest pelvis height, from `low` up in PELVIS_GRID_M steps, at which both legs,
    bent by leg IK to feet flat on the floor under `ankles` (side -> (T, 2) ankle xy) with the
    pelvis at trans' xy and orientation root_orient, keep their knees out of the floor (by the
    thigh's radius): a pelvis dropped straight down over feet set one before the other would put
    the back knee through it. Where no height up to standing works, the standing height."""
    from hoigen.procedural.posture import flat_ankle_position, leg_ik

    g = leg_geometry(body)
    T = len(trans)
    zs = np.arange(low, g.standing_pelvis_height, PELVIS_GRID_M)
    if not len(zs):
        return np.full(T, low)
    caps = body.capsules
    clear = float(max(caps.radius[caps.index("left_thigh")], caps.radius[caps.index("left_shank")]))
    Rp = np.broadcast_to(axis_angle_to_matrix(np.asarray(root_orient, float)), (len(zs), T, 3, 3)).reshape(-1, 3, 3)
    P = np.broadcast_to(np.asarray(trans, float), (len(zs), T, 3)).copy()
    P[..., 2] = zs[:, None]
    P = P.reshape(-1, 3)
    flat = heading_rotation(heading_yaw_from_root(Rp))
    ok = np.ones(len(P), bool)
    for side, xy in ankles.items():
        A = np.broadcast_to(flat_ankle_position(body, np.asarray(xy, float)), (len(zs), T, 3)).reshape(-1, 3)
        R_hip, _, _ = leg_ik(body, P, Rp, side, A, flat)
        knee = P + np.einsum("tij,j->ti", Rp, g.hip[side]) + np.einsum("tij,j->ti", Rp @ R_hip, g.knee[side])
        ok &= knee[:, 2] - clear >= FLOOR_Z
    bad = ~ok.reshape(len(zs), T)
    top = np.where(bad.any(0), len(zs) - 1 - np.argmax(bad[::-1], 0), -1)  # the highest failing height
    return np.where(top + 1 < len(zs), zs[np.minimum(top + 1, len(zs) - 1)], g.standing_pelvis_height)


def _eased_off(x: np.ndarray, b: int, step: float) -> np.ndarray:
    """x (T,) >= 0 kept from falling by more than `step` per frame from frame b on: what is held
    at the release is let go no faster (before the grasp the clip's first frame is given, and the
    ease-in stays as it is)."""
    x = np.array(x, float)
    for f in range(max(b, 1), len(x)):
        x[f] = max(x[f], x[f - 1] - step)
    return x


def _at_least(z: np.ndarray, floor: float) -> np.ndarray:
    """z (T,) raised to `floor` wherever it is below, the raise smoothed over time so that it
    eases in and out rather than clipping."""
    return np.maximum(z + _gauss(np.maximum(floor - z, 0.0), 3.0), floor)


def attach_hands(body, clip: Clip, grasp, obj_t, obj_R, span) -> tuple[Clip, float]:
    """The arms of the grasping hands reaching the grasp on the object during the contact span
    (reach_arms), eased onto it and off it over HAND_BLEND_FRAMES. Where an arm cannot reach, the
    pelvis moves toward the grasp by what the arms miss (and away from it where an arm would have
    to fold shut, ARM_MIN_REACH, and toward it where it would be nearly straight,
    ARM_MAX_REACH; smoothed, eased in over the reach; its height eased out after the release,
    no faster than MAX_RISE_MPS,
    its move across the floor kept) and the arms reach again, up to REACH_TRIES times (the first
    LEVEL_TRIES across the floor only, so that a hand far from the object is not met by
    crouching toward it); the pelvis never below a deep squat (MIN_PELVIS_OF_STATURE, the
    models' own deeper crouches raised to it too) nor below the height that keeps the knees out
    of the floor over the feet where the model set them (knee_safe_pelvis_z), the trunk bent
    over at the hips and the spine (hinge_trunk) for what is still too low, the legs then
    placed back on the feet. Returns the clip and the worst remaining wrist error in contact
    (metres)."""
    n = clip.num_frames
    a, b = span
    lo, hi = max(a - HAND_BLEND_FRAMES, 1), min(b + HAND_BLEND_FRAMES, n)
    f = np.arange(lo, hi)
    w = np.ones(len(f))
    w[f < a] = smoothstep((f[f < a] - lo + 1) / (a - lo + 1))
    w[f >= b] = smoothstep((hi - f[f >= b]) / (hi - b + 1))
    # The pelvis moves over a wider span than the hands, so that it leans in before they close.
    allf = np.arange(n)
    s_lo, s_hi = max(a - SHIFT_EASE_FRAMES, 1), min(b + SHIFT_EASE_FRAMES, n)
    ws_floor = np.where(allf < a, smoothstep((allf - s_lo) / max(a - s_lo, 1)), 1.0)  # eased in, then kept
    if a == 0:  # held from the first frame, which is given: the move eases in after it
        ws_floor = ws_floor * smoothstep(allf / SHIFT_EASE_FRAMES)
    ws = np.where(allf >= b, smoothstep((s_hi - 1 - allf) / max(s_hi - 1 - b, 1)), ws_floor)  # ... and eased out
    wants = grasp.wrists_world(obj_t[lo:hi], obj_R[lo:hi])
    if a == 0:  # already holding at the given first frame: the wrists move from its hold to the grasp
        wants = _from_first_hold(body, clip, grasp, obj_t, obj_R, lo, hi, wants)
    trans = np.array(clip.trans, float)
    held = (f >= a) & (f < b)
    ph = clip.pose_hand[lo:hi]
    zmin = MIN_PELVIS_OF_STATURE * body.height_m
    # The feet where the model has them (they move with the pelvis across the floor until planted).
    joints0, _ = body.fk(trans, clip.root_orient, clip.pose_body, clip.pose_hand)

    # The legs will be bent to the feet as they are: the pelvis no lower than keeps the knees out
    # of the floor; in a step (a foot up, which that check would put down) no lower than that
    # either, unless the model itself went lower.
    flat_z = leg_geometry(body).flat_ankle_height
    grounded = np.all(joints0[:, [ANKLE["left"], ANKLE["right"]], 2] < flat_z + GROUNDED_ANKLE_M, axis=1)
    model_z = trans[:, 2].copy()

    # The lowest the pelvis may be per frame: a squat, or higher for the knees. (The same
    # wherever the pelvis moves across the floor: the feet move with it until they are planted.)
    safe = knee_safe_pelvis_z(body, trans, clip.root_orient, {side: joints0[:, ANKLE[side], :2] for side in SIDES},
                              zmin)
    floor = np.where(grounded, safe, np.maximum(np.minimum(safe, model_z), zmin))
    # Smooth in time, and no lower than the raw floor nearby: it changes with every step.
    floor = np.maximum(_gauss(maximum_filter1d(floor, 2 * FLOOR_HOLD_FRAMES + 1, mode="nearest"), 3.0), zmin)

    trans[:, 2] = _at_least(trans[:, 2], floor)  # the models' deepest crouches, raised
    shift = np.zeros((n, 3))
    lean = np.zeros(n)  # radians of trunk bend added where the pelvis can go no lower
    worst = 0.0

    def reach(lean, shift):
        """(pelvis, root, arm targets, pose_body) over frames lo..hi, the arms reaching."""
        root, pb = hinge_trunk(clip.root_orient, clip.pose_body, lean)
        ro, pb = root[lo:hi], pb[lo:hi]
        tr = trans[lo:hi] + shift[lo:hi]
        joints, G = body.fk(tr, ro, pb, ph)
        targets = {side: (joints[:, WRIST[side]] + w[:, None] * (p - joints[:, WRIST[side]]),
                          slerp_matrices(G[:, WRIST[side]], Rw, w)) for side, (p, Rw) in wants.items()}
        return tr, ro, targets, reach_arms(body, tr, ro, pb, ph, targets)

    for attempt in range(REACH_TRIES):
        tr, ro, targets, pose = reach(lean, shift)
        joints2, _ = body.fk(tr, ro, pose, ph)
        miss = np.stack([targets[s][0] - joints2[:, WRIST[s]]
                         + _out_of_range(body, targets[s][0] - joints2[:, SHOULDER[s]])
                         for s in wants]).mean(0)  # (F, 3)
        worst = float(np.linalg.norm(miss[held], axis=-1).max()) if held.any() else 0.0
        if worst <= REACH_TOLERANCE_M or attempt == REACH_TRIES - 1:
            break
        # What the arms miss in contact (a little more, so that the elbows keep a bend), spread
        # over the pelvis' wider span and smoothed.
        need = np.zeros((n, 3))
        need[f[held]] = 1.15 * miss[held]
        need[:a] = need[a]
        need[b:] = need[b - 1]
        if attempt < LEVEL_TRIES:
            need[:, 2] = 0.0  # the body walks to the object before it crouches for it
        # Across the floor the move is kept to the end (the body stays by the object it put
        # down; the next walk starts from there); up and down it eases out after the release.
        shift += _gauss(need, 2.5) * np.stack([ws_floor, ws_floor, ws], -1)
        wanted = trans[:, 2] + shift[:, 2]
        shift[:, 2] = _at_least(wanted, floor) - trans[:, 2]  # no lower than a squat ...
        # ... and what is still too low for the hands, reached by bending the trunk over.
        lean = np.clip(lean + _gauss((trans[:, 2] + shift[:, 2] - wanted) / TRUNK_LEVER_M, 3.0) * ws, 0.0, MAX_LEAN_RAD)
    # Straightening up after the release no faster than a person does (a deep bend eased out
    # over more frames): the frames held are as they were, the arms reach again.
    eased = _eased_off(lean, b, MAX_LEAN_RATE_RAD_S / FPS)
    low = np.maximum(-shift[:, 2], 0.0)
    lowered = _eased_off(low, b, MAX_RISE_MPS / FPS)
    if np.any(eased > lean) or np.any(lowered > low):
        lean, shift[:, 2] = eased, np.minimum(shift[:, 2], -lowered)
        pose = reach(lean, shift)[3]
    trans += shift
    # The legs placed again where they were before the pelvis tipped forward (they turned with it).
    joints_u, G_u = body.fk(trans, clip.root_orient, clip.pose_body, clip.pose_hand)
    root, pb = hinge_trunk(clip.root_orient, clip.pose_body, lean)
    pb[lo:hi] = pose
    out = dataclasses.replace(clip, trans=trans, root_orient=root, pose_body=pb, objects=dict(clip.objects),
                              phases=list(clip.phases))
    if np.any(lean > 0.0):
        out = place_feet(body, out, joints_u[:, ANKLE["left"]], joints_u[:, ANKLE["right"]], G_u[:, ANKLE["left"]],
                         G_u[:, ANKLE["right"]])
    return out, worst


def _from_first_hold(body, clip: Clip, grasp, obj_t, obj_R, lo: int, hi: int, wants: dict) -> dict:
    """Wrist targets (as grasp.wrists_world's, frames lo..hi) for a clip whose first frame already
    holds the object with another hold: in the object frame each wrist moves from where it is
    at frame 0 to the grasp's pose over HAND_BLEND_FRAMES (smoothstep), so no hand jumps."""
    from hoigen.procedural.posture import clip_fk

    joints, G = clip_fk(body, clip.frame(0))
    u = smoothstep(np.clip((np.arange(lo, hi)) / HAND_BLEND_FRAMES, 0.0, 1.0))
    out = {}
    for h in grasp.hands:
        j = WRIST[h.side]
        R0 = np.asarray(obj_R[0], float)
        t_obj = R0.T @ (joints[0, j] - np.asarray(obj_t[0], float))  # frame 0's wrist, object frame
        R_obj = R0.T @ G[0, j]
        pos = (1 - u)[:, None] * t_obj + u[:, None] * h.wrist_t
        rot = slerp_matrices(np.broadcast_to(R_obj, (len(u), 3, 3)), np.broadcast_to(h.wrist_R, (len(u), 3, 3)), u)
        Ro, to = np.asarray(obj_R[lo:hi], float), np.asarray(obj_t[lo:hi], float)
        out[h.side] = (to + np.einsum("fij,fj->fi", Ro, pos), Ro @ rot)
    return out


def finger_track(models: Models | None, body, clip: Clip, grasp, obj_t, obj_R, span, mesh, seed: int,
                 learned: bool) -> np.ndarray:
    """pose_hand (n, 90): each grasping hand from its pose at the start to the grasp pose over the
    FINGER_FRAMES before contact, the grasp pose held in contact, back to the starting pose over
    the FINGER_FRAMES after it; by FingerNet when `learned`, else blended (smoothstep)."""
    n = clip.num_frames
    rest = np.array(clip.pose_hand[0], float)
    hand = np.repeat(rest[None], n, 0)
    a, b = span
    for side in grasp.sides:
        sl = hand_slice(side)
        gpose = np.asarray(grasp.hand(side).pose, float)
        hand[a:b, sl] = gpose
        for lo, hi, p0, p1 in ((max(a - FINGER_FRAMES + 1, 0), a + 1, rest[sl], gpose),
                               (b - 1, min(b - 1 + FINGER_FRAMES, n), gpose, rest[sl])):
            m = hi - lo
            if m < 2:
                continue
            if learned and m == FINGER_FRAMES:
                hand[lo:hi, sl] = _finger_window(models, body, clip, hand, obj_t, obj_R, mesh, side, lo, hi, p0, p1,
                                                 seed)
            else:
                u = smoothstep(np.linspace(0, 1, m))[:, None]
                hand[lo:hi, sl] = (1 - u) * p0 + u * p1
    return hand


def _finger_window(models, body, clip, hand, obj_t, obj_R, mesh, side, lo, hi, p0, p1, seed):
    from hoigen.data import features as F
    from hoigen.data.bps import (
        HAND_BPS_POINTS,
        HAND_BPS_RADIUS_M,
        HAND_BPS_SEED,
        SurfaceIndex,
        basis_points,
    )

    win = dataclasses.replace(clip, trans=clip.trans[lo:hi], root_orient=clip.root_orient[lo:hi],
                              pose_body=clip.pose_body[lo:hi], pose_hand=hand[lo:hi], contacts=clip.contacts[lo:hi],
                              objects={}, phases=[])
    seq = clip_sequence(body, win, obj=(obj_t[lo:hi], obj_R[lo:hi], mesh))
    basis = basis_points(HAND_BPS_POINTS, HAND_BPS_RADIUS_M, HAND_BPS_SEED)
    dist, hbps = F.finger_condition(seq, side, body, SurfaceIndex(mesh), basis)
    both = np.zeros((hi - lo, 90))
    both[0, hand_slice(side)], both[-1, hand_slice(side)] = p0, p1
    known = F.finger_features(both, side)
    x = models.finger.sample(known, frame_cond=(dist.astype(np.float32), hbps.astype(np.float32)),
                             steps=models.steps, seed=seed)[0]
    out = F.decode_finger(x, side)
    out[0], out[-1] = p0, p1
    return out


# --- the module ----------------------------------------------------------------------------------


def interact(models: Models, body, state: Clip, name: str, mesh, grasp, start_t, start_yaw: float, goal_t,
             goal_yaw: float, text: str, seed: int = 0, stages: str = "full", route=None, provider=None,
             request=None) -> InteractionMotion:
    """One step's interaction from the state's last frame (see the module docstring).

    grasp: the approach's grasp (the stance it was chosen for); with `provider` (the grasp
    optimizer) and `request` (its GraspRequest) the grasp is re-optimized from CoarseNet's
    average wrist poses in contact, kept when it succeeds."""
    if stages not in STAGES:
        raise ValueError(f"stages must be one of {', '.join(STAGES)}, not {stages!r}")
    import time

    seconds: dict[str, float] = {}
    clock = [time.perf_counter()]

    def tick(name: str) -> None:
        now = time.perf_counter()
        seconds[name] = round(seconds.get(name, 0.0) + now - clock[0], 3)
        clock[0] = now

    script = make_script(body, state, grasp, start_t, start_yaw, goal_t, goal_yaw, mesh, route)
    emb = _text_embedding(text)
    tick("script")
    clip, t, R, labels = sample_coarse(models, body, state, script, mesh, emb, seed)
    tick("coarse")
    start = (script.obj_t[0], script.obj_R[0])
    goal = (script.obj_t[-1], script.obj_R[-1])
    span = contact_span(labels, grasp.sides, script)
    if stages == "cnet":
        t[-1], R[-1] = goal
        # CoarseNet's own foot labels, as labels (its feet are not planted in this ablation).
        for k in (2, 3):
            clip.contacts[:, k] = clean_labels(clip.contacts[:, k], MIN_FOOT_RUN)
        _label(clip, grasp, span, name, t, R, script)
        return InteractionMotion(clip, {s: span for s in grasp.sides}, grasp.style, grasp, seconds=seconds)
    if provider is not None and request is not None:
        grasp = _optimized(body, grasp, provider, request, mean_wrists(body, clip, t, R, span, grasp.sides))
    tick("grasp")
    clip, t, R = sample_refine(models, body, state, script, mesh, emb, seed, span, grasp, (t, R))
    tick("refine")
    clip, t, R, miss, feet = post_process(body, clip, t, R, span, start, goal, grasp, mesh, script.obj_t[:, 2])
    tick("post")
    clip = with_fingers(models, body, clip, grasp, t, R, span, mesh, seed, stages == "full", feet)
    tick("finger")
    _label(clip, grasp, span, name, t, R, script)
    return InteractionMotion(clip, {s: span for s in grasp.sides}, grasp.style, grasp, miss, seconds)


def post_process(body, clip: Clip, t, R, span, start, goal, grasp, mesh, prior_z=None):
    """Step 5 on RefineNet's clip and object path (t, R): the object's final path (object_path),
    the body smoothed and stood up after the release, the hands attached to the grasp, the feet
    planted. Returns (clip, object t, object R, the worst wrist error left in contact, the
    planted-feet labels)."""
    t, R = object_path(t, R, span, start, goal, mesh, prior_z=prior_z)
    clip = stand_up(calm(body, despike(smooth_rotations(smooth_path(clip)))), span[1])
    clip, miss = attach_hands(body, clip, grasp, t, R, span)
    feet = planted(body, clip)  # where the feet rest once the pelvis has moved for the hands
    return plant_feet(body, clip, feet), t, R, miss, feet


def with_fingers(models: Models | None, body, clip: Clip, grasp, t, R, span, mesh, seed: int, learned: bool,
                 feet: np.ndarray) -> Clip:
    """Step 6: a copy of the post-processed `clip` with its finger track (finger_track: by
    FingerNet when `learned`), despiked and its feet (`feet`, post_process's) planted again."""
    clip = dataclasses.replace(clip, objects=dict(clip.objects), phases=list(clip.phases))
    clip.pose_hand = finger_track(models, body, clip, grasp, t, R, span, mesh, seed, learned=learned)
    # The last pass bridges what IK and the finger track left (a knee or free arm flipping); the
    # feet are planted again on what it made, so none ends below the floor.
    return plant_feet(body, despike(clip, _settled(clip.num_frames, grasp.sides, span)), feet)


def _settled(n: int, sides, span) -> np.ndarray:
    """(n, 52) True (columns: root, the 21 body joints, the 30 finger joints, as despike reads a
    clip) for what the last despiking pass must leave alone: the root (the pelvis path was
    settled before the hands were attached), and while they hold the object the holding arms
    (collar to wrist) and their fingers."""
    from hoigen.conventions import JOINT_INDEX, hand_slice

    keep = np.zeros((n, 52), bool)
    keep[:, 0] = True
    for side in sides:
        sl = hand_slice(side)
        a, b = span
        keep[a:b, 22 + sl.start // 3:22 + sl.stop // 3] = True
        for part in ("collar", "shoulder", "elbow", "wrist"):
            keep[a:b, JOINT_INDEX[f"{side}_{part}"]] = True
    return keep


def _label(clip: Clip, grasp, span, name: str, t, R, script: Script) -> None:
    """Set the clip's object track, hand contact labels (the span) and named phases in place."""
    clip.contacts[:, :2] = 0.0
    for k, side in enumerate(SIDES):
        if side in grasp.sides:
            clip.contacts[span[0]:span[1], k] = 1.0
    clip.objects[name] = (t, R)
    clip.phases = phases(script, span, clip.num_frames)


def phases(script: Script, span, n: int) -> list[dict]:
    """The named parts of the clip (the procedural generator's names: reach, lift, carry,
    put_down, release), consecutive parts sharing their boundary frame: the hands close on the
    last frame of the reach and open on the last frame of the put-down (the contact span); lift
    and carry end where the script's do, kept inside the span."""
    a, b = span
    lifted = int(np.clip(script.lifted, a + 1, b - 3))
    carried = int(np.clip(script.carried, lifted + 1, b - 2))
    bounds = [("reach", 0, a + 1), ("lift", a, lifted + 1), ("carry", lifted, carried + 1),
              ("put_down", carried, b), ("release", b - 1, n)]
    return [{"name": k, "start": int(s), "end": int(e)} for k, s, e in bounds]


def _optimized(body, grasp, provider, request, starts):
    """The grasp optimizer's grasp from `starts` (CoarseNet's wrists), with the approach grasp's
    stance; the approach grasp where the optimizer finds none."""
    import warnings

    from hoigen.errors import NoGraspError

    req = dataclasses.replace(request, wrist_start=starts, style=grasp.style,
                              side=grasp.sides[0] if grasp.style == "one_hand" else None)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            g = provider.grasp(body, req)
    except NoGraspError:
        return grasp
    if caught or set(g.sides) != set(grasp.sides):
        return grasp  # no candidate met the optimizer's thresholds: keep the one the stance is for
    return dataclasses.replace(g, facing_rad=grasp.facing_rad, lateral_m=grasp.lateral_m,
                               near_face_m=grasp.near_face_m, style=grasp.style)
