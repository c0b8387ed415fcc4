"""Procedural locomotion on the default body: walking along a 2D path, turning in place,
side- and back-steps, standing still.

Every block starts exactly at the last frame of its `start` clip (a standing state) and ends
standing with the feet side by side, so blocks chain with `clip.concat`. The generator plans
footsteps first (alternating feet, stride and width from speed and body size, shorter steps in
tight turns, start and stop steps), then moves each foot (planted feet are fixed in the world;
swing feet follow a smooth arc with toe clearance; heel strike -> flat -> toe-off roll), then the
pelvis through the support points with gait-phase bob, sway and rotation (lowered smoothly where
a leg cannot reach), then solves the legs with analytic IK and adds arm swing, a head leading
turns and, under a load, a lean-back. numpy throughout: a 10 m walk takes a few tens of ms.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicHermiteSpline
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from hoigen.body.hand import reference_pose_hand
from hoigen.body.skeleton import BodyModel, params_to_local_rotmats
from hoigen.clip import Clip
from hoigen.conventions import (
    ANKLE,
    FPS,
    JOINT_INDEX,
    NUM_BODY_JOINTS,
    REFERENCE_HEIGHT_M,
    SIDES,
    facing_vector,
    yaw_of_vector,
)
from hoigen.geometry.interpolation import slerp_matrices, smoothstep
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    heading_rotation,
    heading_yaw_from_root,
    matrix_to_axis_angle,
    wrap_angle,
)
from hoigen.procedural.posture import (
    ARM_JOINTS,
    LEG_JOINTS,
    UPPER_BODY_JOINTS,
    flat_ankle_position,
    leg_geometry,
    leg_ik,
    relaxed_arm_pose,
    rx,
    ry,
    rz,
    stance_ankles_xy,
    standing_pelvis_height,
)

# Gait numbers below are for a body of conventions.REFERENCE_HEIGHT_M; they scale with its stature.

# --- gait parameters --------------------------------------------------------------------------
SPEED_RANGE_MPS = (0.3, 1.7)  # brisk walking at most: beyond it people run, which this does not model
# Step length (one heel strike to the next, opposite feet) of a 1.70 m adult at 1.1 m/s is
# ~0.62 m (cadence ~106 steps/min); it grows about as speed^0.42 (Kuo 2001, J. Biomech. Eng.).
STEP_LENGTH_OF_HEIGHT = 0.365
STEP_LENGTH_SPEED_EXPONENT = 0.42
STEP_WIDTH_OF_HEIGHT = 0.07  # ankle centres ~12 cm apart while walking
SWING_FRACTION = 0.76  # of a step period; the rest is double support
HEEL_STRIKE_RAD = 0.30  # toe-up foot pitch at heel strike
TOE_OFF_RAD = 0.75  # toe-down foot pitch at toe-off
HEEL_STRIKE_S = 0.10  # heel strike -> foot flat
HEEL_OFF_OF_STEP = 0.60  # heel rise -> toe-off, fraction of a step period
SWING_CLEARANCE_M = 0.025  # extra ankle lift at mid-swing (body of REFERENCE_HEIGHT_M)
STEP_IN_PLACE_CLEARANCE_M = 0.04  # ankle lift of turning, side and back steps (flat steps)
FOOT_CLEARANCE_MIN_M = 0.012  # the lowest foot point clears the floor by at least this mid-swing
TOE_OUT_RAD = np.radians(5.0)
BOB_M = 0.006  # pelvis lowering toward double support (2 * BOB_M), beside what reaching both feet needs
PELVIS_DROP_M = 0.0  # mean pelvis lowering while walking (the stance knee is nearly straight)
SWAY_M = 0.020  # lateral pelvis shift toward the stance foot
ARM_SWING_RAD = np.radians(16.0)  # shoulder flexion amplitude at 1.1 m/s
CARRY_LEAN_BACK_RAD_PER_KG = np.radians(0.4)  # trunk extension under a carried load ...
CARRY_LEAN_BACK_MAX_RAD = np.radians(7.0)  # ... at most this
CARRY_CHEST_YAW_OF_PELVIS = 0.4  # chest counter-rotation while carrying, of the pelvis rotation
HEAD_LEAD_S = 0.25  # the head turns toward the heading this far ahead ...
HEAD_LEAD_GAIN = 0.8  # ... by this share of the coming heading change ...
HEAD_TURN_MAX_RAD = np.radians(35.0)  # ... at most this (neck + head)
HEAD_SMOOTH_S = 0.1  # Gaussian sigma of the head turn
ELBOW_SWING_GAIN = 0.5  # extra elbow flexion per radian of forward arm swing
LEAN_RAD = np.radians(2.5)  # forward trunk lean at 1.1 m/s
PELVIS_YAW_OSC_RAD = np.radians(4.0)  # pelvis transverse rotation amplitude
PELVIS_TILT_OSC_RAD = np.radians(2.5)  # pelvic obliquity amplitude (swing side drops)
# Footstep planning.
# Heading change between consecutive walking footprints: a 90-120 deg corner in three steps, as
# people walk it (30 deg, four or more shuffling steps, made slow corners turning nearly on the
# spot); a walk whose pelvis had to sink to reach a footprint that far round is walked again with
# GENTLE_TURN_PER_STEP_RAD, as is one made with tighter turns (room_scale < 1: it went into
# furniture).
MAX_TURN_PER_STEP_RAD = np.radians(40.0)
GENTLE_TURN_PER_STEP_RAD = np.radians(30.0)
MAX_FOOT_SPLAY_RAD = np.radians(50.0)  # yaw between the two feet while walking
CUSP_TURN_RAD = np.radians(130.0)  # the path turns this much within CUSP_WINDOW_M: stop and turn
CUSP_WINDOW_M = 0.6
MAX_TURN_PER_PAIR_RAD = np.radians(75.0)  # turning in place: yaw change per pair of steps
TURN_BEFORE_WALK_RAD = np.radians(40.0)  # a path starting further off the facing starts with a turn
# A walk that had to sink the pelvis further than this below standing to reach its footprints is
# redone with end facings stepped into only up to SAFE_END_YAW_IN_STEPS_RAD (a turn on the spot).
MAX_WALK_SINK_OF_STATURE = 0.08
SAFE_END_YAW_IN_STEPS_RAD = np.radians(40.0)
END_YAW_IN_STEPS_RAD = np.radians(120.0)  # end_yaw closer than this to the path's end heading is stepped into ...
END_TURN_BLEND_M = 1.0  # ... turning the footprints toward it over this last stretch of the path
# Turning within the walk (body of REFERENCE_HEIGHT_M): a path starting more than
# TURN_IN_WALK_MIN_RAD off the facing is entered on an arc tangent to the facing (_curved_start).
TURN_IN_WALK_MIN_RAD = np.radians(10.0)
TURN_RADIUS_M = 0.45
TURN_RADIUS_MIN_M = 0.15
TURN_TARGET_M = 2.0
ARC_FIT = 0.7
ARC_WAYPOINT_M = 0.1
ARC_BLEND_SIGMA_M = 0.1  # the curve is smooth already: a light low-pass where it joins the path
# A path starting more than RETREAT_MIN_RAD off the facing (behind) and longer than
# RETREAT_MIN_PATH_M starts with a pair of back steps of RETREAT_M turning by RETREAT_TURN_RAD.
RETREAT_MIN_RAD = np.radians(120.0)
RETREAT_MIN_PATH_M = 1.0
RETREAT_M = 0.3
RETREAT_TURN_RAD = np.radians(45.0)
# Where there is no room ahead for an arc (walk's room_scale < 0: furniture or a wall in front), a
# path starting more than TURN_BEFORE_WALK_RAD off the facing starts with back steps of
# BACK_TURN_M that turn all the way toward it (a drop step back from a shelf), not a turn on the spot.
BACK_TURN_M = 0.45
# ... and one starting within EITHER_WAY_RAD of straight behind is walked both ways round and the
# one whose longest turn in one go (_longest_turn) is shorter taken (walk).
EITHER_WAY_RAD = np.radians(30.0)
EITHER_WAY_GAIN_RAD = np.radians(20.0)  # (the other way only where it saves this much rotation)
TURN_BACK_DEADBAND_RAD = np.radians(10.0)  # a turn goes on until the heading turns back this much
SHUFFLE_MAX_M = 1.3  # a short move (body of REFERENCE_HEIGHT_M) ...
SHUFFLE_MIN_ANGLE_RAD = np.radians(60.0)  # ... this far off the facing is side-stepped / back-stepped
SHUFFLE_MAX_TURN_RAD = np.radians(180.0)  # yaw change folded into side / back steps
SIDE_STEP_MAX_M = 0.30
BACK_STEP_MAX_M = 0.35
MIN_MOVE_M = 0.03  # paths shorter than this are not walked
MIN_TURN_RAD = np.radians(2.0)
# Timing (seconds).
PRE_S = 0.20  # weight shift before the first step
POST_S = 0.35  # settling after the last step
TURN_SWING_S, TURN_DS_S = 0.30, 0.09
SHUFFLE_SWING_S, SHUFFLE_DS_S = 0.40, 0.14
RELAX_S = 0.8  # upper body / pelvis height blend from the start pose to the walking pose
MIN_SWING_FRAMES, MIN_DS_FRAMES = 6, 2
# Pelvis lowering where a leg cannot reach its foot: a running maximum over this fraction of a
# step period, then a Gaussian of this many seconds (sigma), so heel strikes do not drop the pelvis.
PELVIS_LOWER_WINDOW_OF_STEP = 0.5
PELVIS_LOWER_SIGMA_S = 0.07
# The pelvis passes the middle of the support polygon this far into each double support.
KEY_IN_DOUBLE_SUPPORT = 0.3
# Path smoothing.
PATH_SAMPLE_M = 0.02
PATH_SMOOTH_SIGMA_M = 0.22  # Gaussian low-pass of the spline, bounds the path curvature
MIN_SMOOTH_SCALE = 0.25  # the least smoothing (of PATH_SMOOTH_SIGMA_M), walking close past furniture
PATH_JOIN_M = 0.35  # a path whose first point is this close to the pelvis starts at the pelvis

AMP_WALK, AMP_FIRST, AMP_SECOND, AMP_LAST, AMP_CLOSE, AMP_TURN, AMP_SHUFFLE = 1.0, 0.55, 0.85, 0.6, 0.3, 0.3, 0.35


@dataclass(frozen=True)
class GaitParams:
    """Gait of one walk: lengths in metres, angles in radians, durations in seconds."""

    speed_mps: float
    step_length_m: float
    step_width_m: float
    stance_width_m: float
    step_period_s: float
    swing_fraction: float
    heel_strike_rad: float
    toe_off_rad: float
    clearance_m: float
    toe_out_rad: float
    bob_m: float
    drop_m: float
    sway_m: float
    arm_swing_rad: float
    lean_rad: float
    pelvis_yaw_rad: float
    pelvis_tilt_rad: float
    scale: float  # body height / REFERENCE_HEIGHT_M


def gait_params(body: BodyModel, speed_mps: float = 1.1, stride_m: float | None = None,
                rng: np.random.Generator | None = None) -> GaitParams:
    """Gait parameters for `body` at `speed_mps`, varied by `rng` (None: the nominal gait).

    stride_m: stride length (two steps, one foot's heel strike to its next); default from speed
    and body height. rng varies speed (±10 %), step length (±7 %), step width, arm swing, bob,
    sway, toe-out and lean.
    """
    r = (lambda lo, hi: 1.0) if rng is None else (lambda lo, hi: float(rng.uniform(lo, hi)))
    scale = body.height_m / REFERENCE_HEIGHT_M
    v = float(np.clip(speed_mps * r(0.9, 1.1), *SPEED_RANGE_MPS))
    rel = v / 1.1
    if stride_m is None:
        step = STEP_LENGTH_OF_HEIGHT * body.height_m * rel**STEP_LENGTH_SPEED_EXPONENT * r(0.93, 1.07)
    else:
        step = float(stride_m) / 2.0
    step = float(np.clip(step, 0.2 * scale, 0.5 * body.height_m))
    g = leg_geometry(body)
    return GaitParams(
        speed_mps=v,
        step_length_m=step,
        step_width_m=STEP_WIDTH_OF_HEIGHT * body.height_m * (1.0 - 0.1 * (v - 1.1)) * r(0.85, 1.15),
        stance_width_m=2 * abs(g.hip["left"][0]),
        step_period_s=step / v,
        swing_fraction=float(np.clip(SWING_FRACTION + 0.05 * (v - 1.1), 0.68, 0.82)),
        heel_strike_rad=HEEL_STRIKE_RAD * min(rel, 1.3) ** 0.5,
        toe_off_rad=TOE_OFF_RAD * min(rel, 1.3) ** 0.5,
        clearance_m=SWING_CLEARANCE_M * scale,
        toe_out_rad=TOE_OUT_RAD * r(0.4, 1.6),
        bob_m=BOB_M * scale * min(rel, 1.5) * r(0.8, 1.2),
        drop_m=PELVIS_DROP_M * scale,
        sway_m=SWAY_M * scale / max(rel, 0.6) ** 0.5 * r(0.8, 1.2),
        arm_swing_rad=ARM_SWING_RAD * min(rel, 1.6) * r(0.7, 1.3),
        lean_rad=LEAN_RAD * min(rel, 1.6) * r(0.6, 1.4),
        pelvis_yaw_rad=PELVIS_YAW_OSC_RAD * min(rel, 1.5),
        pelvis_tilt_rad=PELVIS_TILT_OSC_RAD,
        scale=scale,
    )


# --- planning data ------------------------------------------------------------------------------


@dataclass
class Footstep:
    """One step: the `side` foot swings to a flat footprint (ankle xy, yaw).

    swing_frames: lift-off to landing; ds_frames: both feet down after landing (the last step's
    is the settling time); roll: heel-toe roll in [0, 1] (toe-off at lift, heel strike at
    landing, scaled by roll_in); amp: scale of bob / sway / arm swing around the step.
    lift / land: frame of the last contact before the swing and the first after (set by the
    executor).
    """

    side: str
    ankle_xy: np.ndarray
    yaw: float
    swing_frames: int
    ds_frames: int
    kind: str
    roll: float = 0.0
    roll_in: float = 0.0
    clearance_m: float = 0.03
    amp: float = 1.0
    lift: int = -1
    land: int = -1


@dataclass
class _Start:
    clip: Clip  # one frame
    pelvis: np.ndarray  # (3,)
    root_R: np.ndarray  # (3, 3)
    yaw: float
    local_R: np.ndarray  # (55, 3, 3)
    ankle: dict[str, np.ndarray]  # (3,) world
    ankle_R: dict[str, np.ndarray]  # (3, 3) world
    feet: dict[str, tuple[np.ndarray, float]] = field(default_factory=dict)  # side -> (ankle xy, yaw)


def _start_state(body: BodyModel, start: Clip) -> _Start:
    if start.num_frames < 1:
        raise ValueError("the start clip has no frames")
    c = start.frame(-1)
    joints, G = body.fk(c.trans, c.root_orient, c.pose_body, c.pose_hand)
    joints, G = np.asarray(joints, float)[0], np.asarray(G, float)[0]
    local = np.asarray(params_to_local_rotmats(c.root_orient[0], c.pose_body[0], c.pose_hand[0]), float)
    root_R = local[0]
    st = _Start(c, c.trans[0].astype(float), root_R, float(heading_yaw_from_root(root_R)), local,
                {s: joints[ANKLE[s]] for s in SIDES}, {s: G[ANKLE[s]] for s in SIDES})
    st.feet = {s: (st.ankle[s][:2].copy(), float(heading_yaw_from_root(st.ankle_R[s]))) for s in SIDES}
    return st


def _frames(seconds: float, minimum: int = 1) -> int:
    return max(minimum, round(seconds * FPS))


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


# --- path ---------------------------------------------------------------------------------------


@dataclass
class _Path:
    """A smoothed path sampled every ~PATH_SAMPLE_M: points (M, 2), arc length s (M,), heading
    yaw (M,), curvature |dyaw/ds| (M,)."""

    points: np.ndarray
    s: np.ndarray
    yaw: np.ndarray
    curvature: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def at(self, sigma) -> tuple[np.ndarray, np.ndarray]:
        """Points (..., 2) and headings (...) at arc lengths sigma."""
        sigma = np.clip(sigma, 0.0, self.length)
        p = np.stack([np.interp(sigma, self.s, self.points[:, 0]), np.interp(sigma, self.s, self.points[:, 1])], -1)
        return p, np.interp(sigma, self.s, self.yaw)


def _catmull_rom(points: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """A centripetal Catmull-Rom spline through `points` (N, 2), densely sampled."""
    P = np.vstack([2 * points[0] - points[1], points, 2 * points[-1] - points[-2]])
    out = [points[:1]]
    for i in range(1, len(P) - 2):
        p0, p1, p2, p3 = P[i - 1], P[i], P[i + 1], P[i + 2]
        t0 = 0.0
        t1 = t0 + max(np.linalg.norm(p1 - p0), 1e-9) ** alpha
        t2 = t1 + max(np.linalg.norm(p2 - p1), 1e-9) ** alpha
        t3 = t2 + max(np.linalg.norm(p3 - p2), 1e-9) ** alpha
        n = max(2, int(np.ceil(np.linalg.norm(p2 - p1) / (PATH_SAMPLE_M / 2))))
        t = np.linspace(t1, t2, n + 1)[1:, None]
        a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
        a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
        a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
        b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
        b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
        out.append((t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2)
    return np.vstack(out)


def _resample(points: np.ndarray, step: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(np.ceil(s[-1] / step)) + 1)
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, points[:, 0]), np.interp(q, s, points[:, 1])], -1)


def _smooth_path(start_xy: np.ndarray, path_xy: np.ndarray, sigma_m: float) -> _Path:
    pts = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    if len(pts) == 0 or not np.isfinite(pts).all():
        raise ValueError("the walking path is empty or has non-finite points; give at least one (x, y) waypoint.")
    if np.linalg.norm(pts[0] - start_xy) < PATH_JOIN_M:
        pts = np.vstack([start_xy, pts[1:]])
    else:
        pts = np.vstack([start_xy, pts])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6])
    pts = pts[keep]
    if len(pts) == 1:
        return _Path(pts.copy(), np.zeros(1), np.zeros(1), np.zeros(1))
    dense = _resample(_catmull_rom(pts) if len(pts) > 2 else pts, PATH_SAMPLE_M)
    n_sigma = sigma_m / PATH_SAMPLE_M
    if len(dense) > 4 and n_sigma > 0.5:
        pad = min(len(dense) - 1, int(4 * n_sigma))
        # Odd reflection about both end points: the smoothed path keeps its exact end points.
        head = 2 * dense[0] - dense[1:pad + 1][::-1]
        tail = 2 * dense[-1] - dense[-pad - 1:-1][::-1]
        padded = np.vstack([head, dense, tail])
        dense = gaussian_filter1d(padded, n_sigma, axis=0, mode="nearest")[pad:pad + len(dense)]
        dense[0], dense[-1] = pts[0], pts[-1]
        dense = _resample(dense, PATH_SAMPLE_M)
    seg = np.linalg.norm(np.diff(dense, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    d = np.gradient(dense, axis=0)
    yaw = np.unwrap(yaw_of_vector(d))
    curv = np.abs(np.gradient(yaw, s)) if len(s) > 2 else np.zeros(len(s))
    curv = gaussian_filter1d(curv, max(1.0, 0.1 / PATH_SAMPLE_M), mode="nearest") if len(curv) > 2 else curv
    return _Path(dense, s, yaw, curv)


def _sub_path(path: _Path, s0: float, s1: float) -> _Path:
    """The part of `path` between arc lengths s0 and s1, re-parametrized from 0."""
    keep = (path.s > s0) & (path.s < s1)
    p0, y0 = path.at(s0)
    p1, y1 = path.at(s1)
    pts = np.vstack([p0, path.points[keep], p1])
    ss = np.concatenate([[s0], path.s[keep], [s1]]) - s0
    yaw = np.concatenate([[y0], path.yaw[keep], [y1]])
    curv = np.concatenate([[np.interp(s0, path.s, path.curvature)], path.curvature[keep],
                           [np.interp(s1, path.s, path.curvature)]])
    return _Path(pts, ss, yaw, curv)


def _split_at_cusps(path: _Path, scale: float) -> list[_Path]:
    """Pieces of `path` between its cusps: places where it turns by more than CUSP_TURN_RAD
    within CUSP_WINDOW_M (a path doubling back), where walking stops and turns in place."""
    L = path.length
    w = CUSP_WINDOW_M * scale / 2
    if L < 2 * w:
        return [path]
    turn = np.abs(np.interp(path.s + w, path.s, path.yaw) - np.interp(path.s - w, path.s, path.yaw))
    cusp = (turn > CUSP_TURN_RAD) & (path.s > w) & (path.s < L - w)
    cuts, i = [], 0
    while i < len(cusp):
        if cusp[i]:
            j = i
            while j + 1 < len(cusp) and cusp[j + 1]:
                j += 1
            k = i + int(np.argmax(path.curvature[i:j + 1]))
            cuts.append(float(path.s[k]))
            i = j + 1
        else:
            i += 1
    bounds = [0.0] + cuts + [L]
    return [_sub_path(path, a, b) for a, b in itertools.pairwise(bounds)]


def _curved_start(path: _Path, yaw: float, scale: float, radius_scale: float = 1.0) -> tuple[np.ndarray, str] | None:
    """Waypoints (K, 2) that leave the start of `path` along the facing `yaw`, turn the short way
    round on a circular arc (radius TURN_RADIUS_M, less where the path is close: the arc takes at
    most ARC_FIT of the way) until they head for the path point TURN_TARGET_M along it, go
    straight there and follow the path on; and the foot on the turn's side (it steps out first).
    None when the path starts within TURN_IN_WALK_MIN_RAD of the facing or no arc of at least
    TURN_RADIUS_MIN_M fits (the walk then turns on the spot first); radius_scale scales
    TURN_RADIUS_M (not below TURN_RADIUS_MIN_M) and TURN_TARGET_M (not below MIN_SMOOTH_SCALE of
    it): a tighter turn, back on the path sooner, where furniture is close; 0: on the spot."""
    if radius_scale <= 0.0:
        return None
    start = path.points[0]
    target = min(path.length, TURN_TARGET_M * max(radius_scale, MIN_SMOOTH_SCALE) * scale)
    q, _ = path.at(target)
    d = float(np.linalg.norm(q - start))
    _, head0 = path.at(min(0.3 * scale, path.length / 2))
    theta = float(wrap_angle(yaw_of_vector(q - start) - yaw)) if d > 1e-6 else 0.0
    if abs(float(wrap_angle(head0 - yaw))) < TURN_IN_WALK_MIN_RAD or abs(theta) < TURN_IN_WALK_MIN_RAD:
        return None
    radius = min(max(TURN_RADIUS_M * radius_scale, TURN_RADIUS_MIN_M) * scale, ARC_FIT * d / (2.0 * max(np.sin(abs(theta)), 1e-6)))
    if radius < TURN_RADIUS_MIN_M * scale:
        return None
    sgn = 1.0 if theta > 0 else -1.0
    centre = start + radius * facing_vector(yaw + sgn * np.pi / 2)
    alpha = np.arange(0.0, 1.5 * np.pi, PATH_SAMPLE_M / radius)
    arc = centre + radius * facing_vector(yaw - sgn * np.pi / 2 + sgn * alpha)
    bearing = sgn * wrap_angle(yaw_of_vector(q - arc) - (yaw + sgn * alpha))
    done = np.flatnonzero(bearing <= 0.0)
    if len(done) == 0:
        return None
    arc = arc[1:done[0] + 1]
    keep = max(1, round(ARC_WAYPOINT_M / PATH_SAMPLE_M))
    arc = arc[::-1][::keep][::-1]  # every ARC_WAYPOINT_M, ending where the arc ends
    rest = path.points[path.s > target + ARC_WAYPOINT_M][::keep]
    tail = [] if target >= path.length else [path.points[-1:]]
    return np.vstack([arc, q[None], rest, *tail]), ("left" if sgn > 0 else "right")


# --- footstep planners ---------------------------------------------------------------------------


def _turn_steps(body, gait: GaitParams, feet, yaw_from: float, yaw_to: float) -> tuple[list[Footstep], float]:
    """Pairs of steps turning on the spot about the middle of the feet: the foot on the turn's
    side opens first (<= MAX_TURN_PER_PAIR_RAD), the other closes beside it."""
    delta = float(wrap_angle(yaw_to - yaw_from))
    if abs(delta) < MIN_TURN_RAD:
        return [], yaw_from
    g = leg_geometry(body)
    back = float(g.hip["left"][2] + g.knee["left"][2] + g.ankle["left"][2])
    mid = 0.5 * (feet["left"][0] + feet["right"][0])
    n = int(np.ceil(abs(delta) / MAX_TURN_PER_PAIR_RAD))
    lead = "left" if delta > 0 else "right"
    steps = []
    for i in range(1, n + 1):
        yaw = yaw_from + delta * i / n
        stance = stance_ankles_xy(body, mid - facing_vector(yaw) * back, yaw, gait.stance_width_m)
        for side in (lead, _other(lead)):
            steps.append(Footstep(side, stance[side], yaw, _frames(TURN_SWING_S, MIN_SWING_FRAMES),
                                  _frames(TURN_DS_S, MIN_DS_FRAMES), "turn",
                                  clearance_m=STEP_IN_PLACE_CLEARANCE_M * gait.scale, amp=AMP_TURN))
            feet[side] = (stance[side], yaw)
    return steps, yaw_from + delta


def _longest_turn(root_orient: np.ndarray, deadband: float = TURN_BACK_DEADBAND_RAD) -> float:
    """The largest rotation (radians) of the heading of `root_orient` (T, 3) made without
    turning back by `deadband` or more in between."""
    h = np.unwrap(np.asarray(heading_yaw_from_root(axis_angle_to_matrix(np.asarray(root_orient, float))), float))
    best, start, extreme, way = 0.0, h[0], h[0], 0.0
    for x in h[1:]:
        if way == 0.0:
            if abs(x - start) >= deadband:
                way, extreme = float(np.sign(x - start)), x
        elif way * (x - extreme) > 0.0:
            extreme = x
        elif way * (extreme - x) >= deadband:
            best, start, extreme, way = max(best, abs(extreme - start)), extreme, x, -way
    return max(best, abs(extreme - start))


def _join(steps: list[Footstep], more: list[Footstep]) -> list[Footstep]:
    """steps + more; when `more` starts with the foot that just closed beside the other (the last
    step of a stop or a shuffle pair), that closing step is dropped so the feet keep alternating:
    the foot goes straight from its previous footprint to its next one."""
    if steps and more and steps[-1].side == more[0].side and len(steps) > 1 and \
            steps[-2].side != steps[-1].side:
        steps = steps[:-1]
    return steps + more


def _shuffle_steps(body, gait: GaitParams, feet, start_xy, end_xy, yaw_from: float, yaw_to: float,
                   first_side: str | None) -> list[Footstep]:
    D = np.asarray(end_xy, float) - np.asarray(start_xy, float)
    fwd, left = facing_vector(yaw_from), facing_vector(yaw_from + np.pi / 2)
    f, lat = float(D @ fwd), float(D @ left)
    lateral = abs(lat) >= abs(f)
    max_step = (SIDE_STEP_MAX_M if lateral else BACK_STEP_MAX_M) * gait.scale
    delta = float(wrap_angle(yaw_to - yaw_from))
    n = max(1, int(np.ceil(np.linalg.norm(D) / max_step)), int(np.ceil(abs(delta) / MAX_TURN_PER_PAIR_RAD)))
    if lateral:
        lead = "left" if lat > 0 else "right"
    else:
        lead = first_side or "right"
    kind = "side_step" if lateral else ("back_step" if f < 0 else "step")
    steps = []
    for i in range(1, n + 1):
        centre = np.asarray(start_xy, float) + D * i / n
        yaw = yaw_from + delta * i / n
        stance = stance_ankles_xy(body, centre, yaw, gait.stance_width_m)
        for side in (lead, _other(lead)):
            steps.append(Footstep(side, stance[side], yaw, _frames(SHUFFLE_SWING_S, MIN_SWING_FRAMES),
                                  _frames(SHUFFLE_DS_S, MIN_DS_FRAMES), kind,
                                  clearance_m=STEP_IN_PLACE_CLEARANCE_M * gait.scale, amp=AMP_SHUFFLE))
            feet[side] = (stance[side], yaw)
    return steps


def _step_weights(n: int) -> np.ndarray:
    """Relative lengths of n walking steps: short start and stop steps (acceleration)."""
    w = np.ones(n)
    if n >= 2:
        w[0], w[-1] = 0.55, 0.55
    if n >= 4:
        w[1], w[-2] = 0.85, 0.85
    return w


def _walk_steps(body, gait: GaitParams, path: _Path, feet, first_side: str, final_yaw: float,
                turn_per_step: float = MAX_TURN_PER_STEP_RAD) -> list[Footstep]:
    """Walking steps along `path` from standing to standing (feet side by side, facing
    `final_yaw`): short first and last steps, shorter steps where the path turns tightly."""
    # Arc length is stretched where the path turns tightly, so that equal steps in the stretched
    # parameter turn by at most turn_per_step: shorter "turning steps" on corners.
    s = gait.step_length_m
    stretch = np.maximum(1.0, path.curvature * s / turn_per_step)
    u = np.concatenate([[0.0], np.cumsum(0.5 * (stretch[1:] + stretch[:-1]) * np.diff(path.s))])
    U = float(u[-1])
    n = 1
    while U / _step_weights(n).sum() > 1.08 * s:
        n += 1
    w = _step_weights(n)
    sigma = np.interp(np.cumsum(w) * U / w.sum(), u, path.s)
    period = gait.step_period_s
    sw = _frames(period * gait.swing_fraction, MIN_SWING_FRAMES)
    ds = _frames(period - sw / FPS, MIN_DS_FRAMES)
    end_xy, end_heading = path.at(path.length)
    end_stance = stance_ankles_xy(body, end_xy, final_yaw, gait.stance_width_m)
    end_turn = float(wrap_angle(final_yaw - end_heading))
    blend = max(min(END_TURN_BLEND_M * gait.scale, path.length), 1e-6)
    steps = []
    side = first_side
    back = leg_geometry(body)
    back = float(back.hip["left"][2] + back.knee["left"][2] + back.ankle["left"][2])
    for k in range(n + 1):
        if k < n - 1:
            p, yaw = path.at(sigma[k])
            # Turning toward the end facing over the last steps, not on the spot after them.
            yaw = yaw + end_turn * smoothstep((sigma[k] - (path.length - blend)) / blend)
            lateral = facing_vector(yaw + np.pi / 2) * (gait.step_width_m / 2) * (1 if side == "left" else -1)
            xy = p + facing_vector(yaw) * back + lateral
            foot_yaw = float(yaw + gait.toe_out_rad * (1 if side == "left" else -1))
            # Never splay the feet further apart than a person would on a walking turn.
            other_yaw = feet[_other(side)][1]
            foot_yaw = other_yaw + float(np.clip(wrap_angle(foot_yaw - other_yaw), -MAX_FOOT_SPLAY_RAD,
                                                 MAX_FOOT_SPLAY_RAD))
        else:  # the last step and the closing step end in the standing stance at the path's end
            xy, foot_yaw = end_stance[side], final_yaw
        old_xy, _ = feet[side]
        stride = float(np.linalg.norm(xy - old_xy))
        roll = float(np.clip((stride - 0.25 * gait.scale) / (0.5 * gait.scale), 0.0, 1.0))
        closing = k == n
        amp = AMP_CLOSE if closing else AMP_LAST if k == n - 1 and n > 1 else AMP_FIRST if k == 0 else \
            AMP_SECOND if k == 1 else AMP_WALK
        k_sw = sw * (1.15 if k == 0 else 1.05 if k == 1 else 0.9 if closing else 1.0)
        steps.append(Footstep(side, xy, foot_yaw, max(MIN_SWING_FRAMES, round(k_sw)), ds, "walk",
                              roll=roll, roll_in=0.0 if closing else roll, clearance_m=gait.clearance_m *
                              (0.6 if closing else 1.0), amp=amp))
        feet[side] = (xy, foot_yaw)
        side = _other(side)
    return steps


# --- execution ------------------------------------------------------------------------------------


def _hermite(a, b, ma, mb, u):
    """Cubic Hermite between values a, b with tangents ma, mb (per unit u), u (...,)."""
    u2, u3 = u * u, u * u * u
    h00, h10, h01, h11 = 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2
    ex = (slice(None),) + (None,) * (np.ndim(a))
    return h00[ex] * a + h10[ex] * ma + h01[ex] * b + h11[ex] * mb


def _bump(u):
    """16 u^2 (1-u)^2: 0 with zero slope at both ends, 1 at u = 0.5."""
    return 16.0 * u * u * (1.0 - u) ** 2


def _foot_tracks(body: BodyModel, st: _Start, steps: list[Footstep], T: int, gait: GaitParams):
    """Per foot: ankle positions (T, 3), ankle rotations (T, 3, 3), toe bend (T,), contact (T,)."""
    g = leg_geometry(body)
    n_hs_full = _frames(HEEL_STRIKE_S, 2)
    n_ho_full = _frames(HEEL_OFF_OF_STEP * gait.step_period_s, 3)
    tracks = {}
    for s in SIDES:
        pos = np.zeros((T, 3))
        R = np.zeros((T, 3, 3))
        bend = np.zeros(T)
        contact = np.ones(T)
        mine = [k for k in steps if k.side == s]
        states = [(st.ankle[s], st.ankle_R[s])] + [
            (flat_ankle_position(body, k.ankle_xy), heading_rotation(k.yaw)) for k in mine]
        # Stance phases.
        for i, (p, Rf) in enumerate(states):
            a = 0 if i == 0 else mine[i - 1].land
            b = T - 1 if i == len(mine) else mine[i].lift
            pos[a:b + 1] = p
            R[a:b + 1] = Rf
            room = b - a
            if i > 0 and mine[i - 1].roll_in > 0:  # heel strike: pivot about the heel sphere centre
                th = gait.heel_strike_rad * mine[i - 1].roll_in
                n = min(n_hs_full, max(1, room // 3))
                uu = np.arange(n + 1) / n
                pitch = -th * (1 - uu) ** 2
                Rt = Rf @ rx(pitch)
                hc = p + Rf @ g.heel[s]
                pos[a:a + n + 1] = hc - Rt @ g.heel[s]
                R[a:a + n + 1] = Rt
            if i < len(mine) and mine[i].roll > 0:  # heel off: pivot about the toe-ball joint
                th = gait.toe_off_rad * mine[i].roll
                n = min(n_ho_full, max(1, room // 2))
                uu = np.arange(n + 1) / n
                pitch = th * uu * uu * (2.0 - uu)  # from rest, still turning at toe-off
                Rt = Rf @ rx(pitch)
                bc = p + Rf @ g.ball[s]
                pos[b - n:b + 1] = bc - Rt @ g.ball[s]
                R[b - n:b + 1] = Rt
                bend[b - n:b + 1] = pitch
        # Swing phases.
        for i, k in enumerate(mine):
            a, b = k.lift, k.land
            n = b - a
            contact[a + 1:b] = 0.0
            uu = (np.arange(1, n) / n)
            vel_a = pos[a] - pos[a - 1] if a > 0 and k.roll > 0 else np.zeros(3)
            vel_b = pos[b + 1] - pos[b] if b + 1 < T and k.roll_in > 0 else np.zeros(3)
            p_sw = _hermite(pos[a], pos[b], vel_a * n, vel_b * n, uu)
            p_sw[:, 2] += k.clearance_m * _bump(uu)
            R_prev = states[i][1]
            yaw_a = float(heading_yaw_from_root(R_prev))
            yaw_b = yaw_a + wrap_angle(k.yaw - yaw_a)
            res_a = heading_rotation(yaw_a).T @ R_prev  # non-yaw part of the old stance (I when flat)
            pitch_a = gait.toe_off_rad * k.roll
            pitch_b = -gait.heel_strike_rad * k.roll_in
            rate_a = 0.3 * pitch_a / max(1, n_ho_full) * n
            rate_b = 2 * gait.heel_strike_rad * k.roll_in / max(1, n_hs_full) * n
            pitch = _hermite(np.float64(pitch_a), np.float64(pitch_b), rate_a, rate_b, uu)
            w = smoothstep(uu)
            res = slerp_matrices(np.broadcast_to(res_a, (n - 1, 3, 3)), np.broadcast_to(np.eye(3), (n - 1, 3, 3)), w)
            R_sw = heading_rotation(yaw_a + (yaw_b - yaw_a) * w) @ res @ rx(pitch)
            bend_sw = pitch_a * (1 - smoothstep(uu / 0.5))
            # Toe clearance: lift the arc where the lowest foot point would come too close.
            low = _lowest_foot_z(g, s, p_sw, R_sw, bend_sw)
            shape = _bump(uu)
            mid = shape > 0.05
            if mid.any():
                need = FOOT_CLEARANCE_MIN_M * shape - low
                extra = float(np.max(need[mid] / shape[mid]))
                if extra > 0:
                    p_sw[:, 2] += extra * shape
            pos[a + 1:b] = p_sw
            R[a + 1:b] = R_sw
            bend[a + 1:b] = bend_sw
        tracks[s] = (pos, R, bend, contact)
    return tracks


def _lowest_foot_z(g, s: str, ankle: np.ndarray, R: np.ndarray, bend: np.ndarray) -> np.ndarray:
    heel = ankle + R @ g.heel[s]
    ball = ankle + R @ g.ball[s]
    toe = ball + (R @ rx(-bend)) @ g.toe_tip[s]
    return np.minimum(np.minimum(heel[:, 2], ball[:, 2]), toe[:, 2]) - g.foot_radius


def _schedule(steps: list[Footstep], pre_frames: int) -> int:
    """Set lift / land frames; returns the number of frames T."""
    t = pre_frames
    for k in steps:
        k.lift = t
        k.land = t + k.swing_frames
        t = k.land + k.ds_frames
    return t + 1


def _circular_mean(a: float, b: float) -> float:
    return float(a + wrap_angle(b - a) / 2)


def _smooth_lowering(lower: np.ndarray, step_period_s: float) -> np.ndarray:
    """A smooth pelvis lowering profile (T,) metres, never less than `lower` (T,), the lowering
    each frame needs for the legs to reach the feet: a running maximum over about half a step,
    then a Gaussian, so that a heel strike does not drop the pelvis in a few frames. Frame 0
    keeps its height (the start frame is exact)."""
    width = max(3, round(PELVIS_LOWER_WINDOW_OF_STEP * step_period_s * FPS) | 1)
    env = gaussian_filter1d(maximum_filter1d(lower, width, mode="nearest"), PELVIS_LOWER_SIGMA_S * FPS,
                            mode="nearest")
    out = np.maximum(env, lower)
    # Frame 0 is the start; its own lowering fades in over the weight shift instead of a jump.
    out -= out[0] * (1.0 - smoothstep(np.arange(len(out)) / max(1.0, PRE_S * FPS)))
    return np.maximum(out, lower * (np.arange(len(out)) > 0))


def _synthesize(body: BodyModel, st: _Start, steps: list[Footstep], gait: GaitParams, *,
                upper_body_hold: bool, carry: Sequence[str], carry_mass_kg: float = 0.0) -> Clip:
    pre = _frames(PRE_S, 2)
    T = _schedule(steps, pre)
    phases = _phases_of(steps, T)
    t = np.arange(T, dtype=float)
    g = leg_geometry(body)
    back = float(g.hip["left"][2] + g.knee["left"][2] + g.ankle["left"][2])

    # Support keys: the start, then the middle of each double support, then the end.
    feet = {s: st.feet[s] for s in SIDES}
    key_t, key_xy, key_yaw, key_amp = [0.0], [st.pelvis[:2]], [st.yaw], [0.0]
    for i, k in enumerate(steps):
        feet[k.side] = (k.ankle_xy, k.yaw)
        last = i == len(steps) - 1
        yaw = _circular_mean(feet["left"][1], feet["right"][1])
        yaw = key_yaw[-1] + float(wrap_angle(yaw - key_yaw[-1]))
        mid = 0.5 * (feet["left"][0] + feet["right"][0]) - facing_vector(yaw) * back
        key_t.append(float(T - 1) if last else k.land + KEY_IN_DOUBLE_SUPPORT * (steps[i + 1].lift - k.land))
        key_xy.append(mid)
        key_yaw.append(yaw)
        key_amp.append(0.0 if last else 0.5 * (k.amp + steps[i + 1].amp))
    key_t = np.asarray(key_t)
    X = np.column_stack([np.asarray(key_xy), np.asarray(key_yaw)])
    V = np.zeros_like(X)
    if len(key_t) > 2:
        V[1:-1] = (X[2:] - X[:-2]) / (key_t[2:] - key_t[:-2])[:, None]
    base = CubicHermiteSpline(key_t, X, V)(t)
    amp = CubicHermiteSpline(key_t, np.asarray(key_amp), np.zeros(len(key_t)))(t)
    # Gait phase: step k swings between key k and key k+1.
    idx = np.clip(np.searchsorted(key_t, t, side="right") - 1, 0, len(steps) - 1)
    u = np.clip((t - key_t[idx]) / (key_t[idx + 1] - key_t[idx]), 0.0, 1.0)
    swing_left = np.array([1.0 if k.side == "left" else -1.0 for k in steps])[idx]
    yaw = base[:, 2]
    left_axis = facing_vector(yaw + np.pi / 2)
    sway = -gait.sway_m * amp * swing_left * np.sin(np.pi * u)  # toward the stance foot
    xy = base[:, :2] + sway[:, None] * left_axis
    relax = smoothstep(t / max(1.0, min(RELAX_S * FPS, T - 1)))
    h_stand = standing_pelvis_height(body)
    z = st.pelvis[2] + (h_stand - st.pelvis[2]) * relax - amp * (gait.drop_m + 2 * gait.bob_m * np.cos(np.pi * u) ** 2)

    # Pelvis orientation: heading, the start's tilt relaxing upright, gait lean and oscillation.
    tilt0 = heading_rotation(st.yaw).T @ st.root_R  # in the body frame
    tilt = np.broadcast_to(tilt0, (T, 3, 3)) if upper_body_hold else \
        slerp_matrices(np.broadcast_to(tilt0, (T, 3, 3)), np.broadcast_to(np.eye(3), (T, 3, 3)), relax)
    lean = gait.lean_rad * amp * (0.5 if upper_body_hold else 1.0)
    osc_yaw = gait.pelvis_yaw_rad * amp * swing_left * np.cos(np.pi * u)
    osc_tilt = -gait.pelvis_tilt_rad * amp * swing_left * np.sin(np.pi * u)
    R_gait = rx(lean) @ ry(osc_yaw) @ rz(osc_tilt)
    Rz_yaw = heading_rotation(yaw)
    root_R = Rz_yaw @ tilt @ R_gait
    root_R[0] = st.root_R

    # Feet, then lower the pelvis wherever a leg could not reach its ankle target.
    tracks = _foot_tracks(body, st, steps, T, gait)
    _avoid_stance_foot(body, tracks, steps)
    pelvis = np.column_stack([xy, z])
    pelvis[0] = st.pelvis
    reach = g.leg_length * 0.995
    lower = np.zeros(T)
    for s in SIDES:
        H = pelvis + root_R @ g.hip[s]
        A = tracks[s][0]
        horiz2 = np.sum((H[:, :2] - A[:, :2]) ** 2, axis=1)
        allowed = A[:, 2] + np.sqrt(np.maximum(reach**2 - horiz2, 0.0))
        lower = np.maximum(lower, H[:, 2] - allowed)
    if lower.max() > 0:
        pelvis[:, 2] -= _smooth_lowering(lower, gait.step_period_s)

    # Legs by analytic IK; the start's own leg rotations fade out over the weight shift so that
    # frame 0 is exactly the start even if its knees were not where this IK puts them.
    local = np.broadcast_to(st.local_R, (T, 55, 3, 3)).copy()
    local[:, 0] = root_R
    fade = 1.0 - smoothstep(t / max(1.0, pre))
    for s in SIDES:
        pos, R, bend, _ = tracks[s]
        R_hip, R_knee, R_ankle = leg_ik(body, pelvis, root_R, s, pos, R)
        hip, knee, ankle, ball = LEG_JOINTS[s]
        for j, Rj in ((hip, R_hip), (knee, R_knee), (ankle, R_ankle)):
            resid = st.local_R[j] @ Rj[0].T
            local[:, j] = slerp_matrices(np.broadcast_to(np.eye(3), (T, 3, 3)), np.broadcast_to(resid, (T, 3, 3)),
                                         fade) @ Rj
        first_lift = next((k.lift for k in steps if k.side == s), T - 1)
        first_land = next((k.land for k in steps if k.side == s), T - 1)
        w_toe = smoothstep((t - first_lift) / max(1, first_land - first_lift))
        toe_base = slerp_matrices(np.broadcast_to(st.local_R[ball], (T, 3, 3)), np.broadcast_to(np.eye(3), (T, 3, 3)),
                                  w_toe)
        local[:, ball] = toe_base @ rx(-bend)

    # Trunk: spine1 cancels the pelvis oscillation so the chest follows the smooth heading.
    s1, s2, s3 = JOINT_INDEX["spine1"], JOINT_INDEX["spine2"], JOINT_INDEX["spine3"]
    cancel = rz(-osc_tilt) @ ry(-osc_yaw)
    eye = np.broadcast_to(np.eye(3), (T, 3, 3))
    if upper_body_hold:
        # Under a load the trunk leans back (more for a heavier one) and the chest turns a little
        # against the pelvis; whatever the hands hold follows spine3 rigidly.
        back = min(CARRY_LEAN_BACK_MAX_RAD, CARRY_LEAN_BACK_RAD_PER_KG * max(0.0, carry_mass_kg)) * relax
        local[:, s1] = cancel @ rx(-back) @ st.local_R[s1]
        local[:, s2] = ry(-CARRY_CHEST_YAW_OF_PELVIS * osc_yaw) @ st.local_R[s2]
    else:
        local[:, s1] = cancel @ slerp_matrices(np.broadcast_to(st.local_R[s1], (T, 3, 3)), eye, relax)
        local[:, s2] = slerp_matrices(np.broadcast_to(st.local_R[s2], (T, 3, 3)), eye, relax) @ ry(-0.5 * osc_yaw)
        for j in (s3, JOINT_INDEX["neck"], JOINT_INDEX["head"]):
            local[:, j] = slerp_matrices(np.broadcast_to(st.local_R[j], (T, 3, 3)), eye, relax)
        # Arms: relax toward hanging, then swing opposite to the legs.
        fwd = facing_vector(yaw)
        lead = np.sum((tracks["right"][0][:, :2] - tracks["left"][0][:, :2]) * fwd, axis=1)
        phase = np.clip(lead / max(gait.step_length_m, 1e-3), -1.0, 1.0)
        for s in SIDES:
            relaxed = relaxed_arm_pose(s)
            swing = gait.arm_swing_rad * amp * phase * (-1.0 if s == "left" else 1.0)  # <0: forward
            for j in ARM_JOINTS[s]:
                Rj = slerp_matrices(np.broadcast_to(st.local_R[j], (T, 3, 3)),
                                    np.broadcast_to(relaxed[j], (T, 3, 3)), relax)
                if j == ARM_JOINTS[s][1]:
                    Rj = rx(swing) @ Rj
                elif j == ARM_JOINTS[s][2]:
                    flex = ELBOW_SWING_GAIN * np.maximum(-swing, 0.0)
                    Rj = Rj @ ry(-flex if s == "left" else flex)
                local[:, j] = Rj

    # Head: turns toward where the heading will be HEAD_LEAD_S ahead (neck and head are children
    # of spine3, not of the arms' chain, so this is safe while holding too).
    ahead = np.interp(t + HEAD_LEAD_S * FPS, t, yaw) - yaw
    look = np.clip(HEAD_LEAD_GAIN * ahead, -HEAD_TURN_MAX_RAD, HEAD_TURN_MAX_RAD)
    look = gaussian_filter1d(look, HEAD_SMOOTH_S * FPS, mode="nearest") * smoothstep(t / max(1.0, pre))
    for j, share in ((JOINT_INDEX["neck"], 0.4), (JOINT_INDEX["head"], 0.6)):
        local[:, j] = ry(share * look) @ local[:, j]

    # Parameters.
    pose_body = st.clip.pose_body.repeat(T, axis=0)
    pb = pose_body.reshape(T, NUM_BODY_JOINTS, 3)
    head_ids = (JOINT_INDEX["neck"], JOINT_INDEX["head"])
    changed = [j for j in range(1, 22) if not (upper_body_hold and j in UPPER_BODY_JOINTS) or j in head_ids]
    pb[:, [j - 1 for j in changed]] = matrix_to_axis_angle(local[:, changed])
    pb[0] = st.clip.pose_body[0].reshape(NUM_BODY_JOINTS, 3)
    root_orient = matrix_to_axis_angle(root_R)
    root_orient[0] = st.clip.root_orient[0]
    if upper_body_hold:
        pose_hand = st.clip.pose_hand.repeat(T, axis=0)
    else:
        relaxed_hand = reference_pose_hand(body, "relaxed")
        pose_hand = st.clip.pose_hand[0] + (relaxed_hand - st.clip.pose_hand[0]) * relax[:, None]
    contacts = np.zeros((T, 4))
    contacts[:, 2] = tracks["left"][3]
    contacts[:, 3] = tracks["right"][3]
    contacts[:, :2] = st.clip.contacts[0, :2] if upper_body_hold else 0.0
    contacts[0, :2] = st.clip.contacts[0, :2]
    objects = {}
    carry = list(carry)
    for name, (ot, orr) in st.clip.objects.items():
        objects[name] = (np.repeat(ot[:1], T, axis=0), np.repeat(orr[:1], T, axis=0))
    if carry:
        missing = [n for n in carry if n not in st.clip.objects]
        if missing:
            raise ValueError(f"carry names objects the start clip does not hold: {missing}")
        P3, G3 = _spine3_world(body, pelvis, root_R, local)
        for name in carry:
            ot, orr = st.clip.objects[name]
            rel_R = G3[0].T @ orr[0]
            rel_t = G3[0].T @ (ot[0] - P3[0])
            objects[name] = (P3 + G3 @ rel_t, G3 @ rel_R)
    return Clip(pelvis, root_orient, pose_body, pose_hand, contacts, objects, phases)


def _spine3_world(body: BodyModel, pelvis, root_R, local):
    off = body.rest_offsets.detach().cpu().double().numpy()
    P, G = pelvis, root_R
    for j in (JOINT_INDEX["spine1"], JOINT_INDEX["spine2"], JOINT_INDEX["spine3"]):
        P = P + G @ off[j]
        G = G @ local[:, j]
    return P, G


def _phases_of(steps: list[Footstep], T: int) -> list[dict]:
    phases, current, start = [], None, 0
    names = {"walk": "walk", "turn": "turn_in_place", "side_step": "side_step", "back_step": "back_step",
             "step": "step"}
    for k in steps:
        name = names[k.kind]
        if name != current:
            if current is not None:
                phases.append({"name": current, "start": start, "end": k.lift})
            current, start = name, (0 if current is None else k.lift)
    if current is not None:
        phases.append({"name": current, "start": start, "end": T})
    return phases


def _finish(body, st, steps, gait, upper_body_hold, carry, carry_mass_kg: float = 0.0) -> Clip:
    if carry and not upper_body_hold:
        raise ValueError("carrying objects needs upper_body_hold=True (the hands must keep their grip)")
    if not steps:
        return stand_still(st.clip, 1)
    steps[-1].ds_frames = _frames(POST_S, MIN_DS_FRAMES)
    _separate_footprints(body, st, steps)
    return _synthesize(body, st, steps, gait, upper_body_hold=upper_body_hold, carry=carry,
                       carry_mass_kg=carry_mass_kg)


# --- keeping the feet apart -----------------------------------------------------------------------

FOOT_GAP_M = 0.012  # least clearance between the two feet's capsules
_FOOT_AXIS_SAMPLES = 9


def _foot_axis_points(g, side: str, ankle: np.ndarray, R: np.ndarray, bend: np.ndarray) -> np.ndarray:
    """Points (..., S, 3) along the axes of one foot's capsules (ankle -> heel -> ball -> toe tip)."""
    heel = ankle + R @ g.heel[side]
    ball = ankle + R @ g.ball[side]
    toe = ball + (R @ rx(-bend)) @ g.toe_tip[side]
    w = np.linspace(0.0, 1.0, _FOOT_AXIS_SAMPLES)[:, None]
    parts = [p0[..., None, :] + (p1 - p0)[..., None, :] * (w if i == 0 else w[1:])
             for i, (p0, p1) in enumerate(((ankle, heel), (heel, ball), (ball, toe)))]
    return np.concatenate(parts, axis=-2)


def _foot_gap(g, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Clearance (...) between two feet given by their axis points (..., S, 3)."""
    d = np.linalg.norm(pa[..., :, None, :] - pb[..., None, :, :], axis=-1)
    return d.min(axis=(-1, -2)) - 2 * g.foot_radius


def _separate_footprints(body: BodyModel, st: _Start, steps: list[Footstep]) -> None:
    """Move any footprint that would overlap the other (planted) foot outward along its own
    lateral axis until the feet are FOOT_GAP_M apart (tight turns, turning and back steps)."""
    g = leg_geometry(body)
    current = {s: (st.ankle[s], st.ankle_R[s]) for s in SIDES}
    for k in steps:
        other = _other(k.side)
        pb = _foot_axis_points(g, other, current[other][0], current[other][1], np.zeros(()))
        out = facing_vector(k.yaw + np.pi / 2) * (1.0 if k.side == "left" else -1.0)
        R = heading_rotation(k.yaw)
        for _ in range(6):
            pa = _foot_axis_points(g, k.side, flat_ankle_position(body, k.ankle_xy), R, np.zeros(()))
            need = FOOT_GAP_M - float(_foot_gap(g, pa, pb))
            if need <= 1e-4:
                break
            k.ankle_xy = k.ankle_xy + out * (need + 0.002)
        current[k.side] = (flat_ankle_position(body, k.ankle_xy), R)


def _avoid_stance_foot(body: BodyModel, tracks: dict, steps: list[Footstep]) -> None:
    """Bow each swing foot's path sideways, away from the planted foot, where it would brush it."""
    g = leg_geometry(body)
    for k in steps:
        a, b = k.lift, k.land
        if b - a < 3:
            continue
        frames = np.arange(a + 1, b)
        other = _other(k.side)
        pos, R, bend, _ = tracks[k.side]
        opos, oR, obend, _ = tracks[other]
        pb = _foot_axis_points(g, other, opos[frames], oR[frames], obend[frames])
        uu = (frames - a) / (b - a)
        shape = _bump(uu)
        travel = pos[b, :2] - pos[a, :2]
        normal = np.array([-travel[1], travel[0]]) / max(np.linalg.norm(travel), 1e-9)
        # Away from the other foot: the side of the swing line its ankle is not on.
        side_of_other = float(np.sign((opos[frames, :2] - pos[a, :2]).mean(axis=0) @ normal)) or \
            (1.0 if k.side == "right" else -1.0)
        away = np.append(-side_of_other * normal, 0.0)
        offset = 0.0
        for _ in range(6):
            pa = _foot_axis_points(g, k.side, pos[frames] + offset * shape[:, None] * away, R[frames], bend[frames])
            gap = _foot_gap(g, pa, pb)
            ok = shape > 0.05
            need = np.max(np.where(ok, (FOOT_GAP_M - gap) / np.maximum(shape, 1e-9), 0.0))
            if need <= 1e-4:
                break
            offset += need + 0.002
        if offset > 0:
            pos[frames] += offset * shape[:, None] * away


# --- public API -----------------------------------------------------------------------------------


def walk(body: BodyModel, start: Clip, path_xy, *, end_yaw_rad: float | None = None, speed_mps: float = 1.1,
         stride_m: float | None = None, upper_body_hold: bool = False, carry: Sequence[str] = (),
         carry_mass_kg: float = 0.0, rng: np.random.Generator | int | None = None,
         room_scale: float = 1.0) -> Clip:
    """Walk from `start`'s last frame (standing) along `path_xy` and stop standing at its end.

    path_xy: (N, 2) waypoints (world metres, e.g. the planner's A* path, <= 1 m apart); the
    pelvis follows a smoothed version and stops over the last point. end_yaw_rad: scene yaw to
    face at the end (default: the path's final heading; for a side-/back-step: the start yaw).
    speed_mps: cruising speed; stride_m: stride (two steps), default from speed and body height.
    upper_body_hold: spine3 and everything above it (neck, head, collars, arms, wrists) and the
    fingers keep `start`'s local rotations exactly, so whatever both hands hold stays rigid
    relative to the wrists (and to spine3); hand contact labels are kept. carry: names of
    objects in `start.objects` that move rigidly with the upper body (use with upper_body_hold).
    carry_mass_kg: mass in the hands (kg); with upper_body_hold the trunk leans back with it.
    rng: varies speed, stride, step width, arm swing, bob, sway, lean. room_scale: how much room
    the walk's curves take, scaling the radius of the turns within the walk and the smoothing of
    the path's corners (< 1 where furniture is close; 0: turn on the spot, least smoothing; < 0:
    step back while turning, least smoothing).

    Plans: a path starting more than 10 deg off the facing is entered on an arc tangent to the
    facing (radius 0.45 m, the short way round), turning within the first steps; one starting
    more than 120 deg off (behind) begins with a pair of back steps turning 45 deg, and one
    within 30 deg of straight behind is made both ways round, the one turning less in one go
    taken (the other only where it saves 20 deg); a move under 1.3 m more than 60 deg off the
    facing is done with side- or back-steps (turning up to 100 deg within them); where the path
    doubles back (turns > 130 deg within 0.6 m) the walk stops and
    the next piece again starts on an arc; an end_yaw up to 120 deg off the path's end heading is
    turned into over the last metre of footprints, beyond that with a turn in place. The turn on
    the spot remains only where no arc fits. room_scale < 0 (no room ahead for an arc): a path
    starting more than 40 deg off the facing starts with back steps (0.45 m) turning all the way
    toward it. The head turns toward the heading 0.25 s ahead.
    The returned clip's frame 0 equals `start`'s last frame; feet contacts (columns 2, 3) are 1
    during stance; object poses in `start` are held (carried ones follow the body).
    """
    rng = np.random.default_rng(rng) if isinstance(rng, (int, np.integer)) else rng
    state = None if rng is None else rng.bit_generator.state
    kw = dict(end_yaw_rad=end_yaw_rad, speed_mps=speed_mps, stride_m=stride_m, upper_body_hold=upper_body_hold,
              carry=carry, carry_mass_kg=carry_mass_kg, rng=rng, room_scale=room_scale)

    max_sink = MAX_WALK_SINK_OF_STATURE * body.height_m

    def sink(clip: Clip) -> float:
        return float(start.trans[-1, 2] - clip.trans[:, 2].min())

    def make(turn: float, end_in_steps: float, flip: bool = False, check: bool = True) -> tuple[Clip | None, bool]:
        if state is not None:
            rng.bit_generator.state = state
        clip, behind = _walk(body, start, path_xy, end_in_steps_rad=end_in_steps, flip=flip, turn_per_step=turn,
                             **kw)
        # Turning into the end facing within the last steps can leave a foot out of the legs'
        # reach (the pelvis had to sink to it).
        sunk = check and end_yaw_rad is not None and sink(clip) > max_sink
        return (None if sunk else clip), behind

    def walked(turn: float) -> Clip:
        end_in_steps = END_YAW_IN_STEPS_RAD
        clip, behind = make(turn, end_in_steps)
        if clip is None:  # end with a turn on the spot instead
            end_in_steps = SAFE_END_YAW_IN_STEPS_RAD
            clip, behind = make(turn, end_in_steps, check=False)
        if behind:
            # Either way round is about as short at the start; the walk then curves one way or the
            # other: the way that turns less in one go (not most of a circle) is taken.
            after = None if rng is None else rng.bit_generator.state
            other, _ = make(turn, end_in_steps, flip=True)
            if other is not None and \
                    _longest_turn(other.root_orient) < _longest_turn(clip.root_orient) - EITHER_WAY_GAIN_RAD:
                return other
            if after is not None:  # the random draws as after the walk taken
                rng.bit_generator.state = after
        return clip

    # (a walk re-made tighter where it went into furniture takes the gentler steps as well)
    turn = MAX_TURN_PER_STEP_RAD if room_scale >= 1.0 else GENTLE_TURN_PER_STEP_RAD
    clip = walked(turn)
    if turn > GENTLE_TURN_PER_STEP_RAD and sink(clip) > max_sink:
        after = None if rng is None else rng.bit_generator.state
        gentle = walked(GENTLE_TURN_PER_STEP_RAD)
        if sink(gentle) < sink(clip):
            return gentle
        if after is not None:
            rng.bit_generator.state = after
    return clip


def _walk(body: BodyModel, start: Clip, path_xy, *, end_yaw_rad, speed_mps, stride_m, upper_body_hold, carry,
          carry_mass_kg, rng, end_in_steps_rad: float, room_scale: float = 1.0,
          flip: bool = False, turn_per_step: float = MAX_TURN_PER_STEP_RAD) -> tuple[Clip, bool]:
    """walk()'s walk, and whether its path starts within EITHER_WAY_RAD of straight behind;
    flip: such a path is turned into the long way round (the back steps' turn sets the way for
    the rest)."""
    behind = False
    st = _start_state(body, start)
    gait = gait_params(body, speed_mps, stride_m, rng)
    sigma = PATH_SMOOTH_SIGMA_M * max(room_scale, MIN_SMOOTH_SCALE) * gait.scale
    path = _smooth_path(st.pelvis[:2], path_xy, sigma)
    feet = dict(st.feet)
    end_xy = path.points[-1]
    direct = end_xy - st.pelvis[:2]
    dist = float(np.linalg.norm(direct))
    yaw_now = st.yaw
    if path.length < MIN_MOVE_M * gait.scale:
        steps = [] if end_yaw_rad is None else _turn_steps(body, gait, feet, yaw_now, end_yaw_rad)[0]
        return _finish(body, st, steps, gait, upper_body_hold, carry, carry_mass_kg), behind
    off_facing = abs(float(wrap_angle(yaw_of_vector(direct) - yaw_now)))
    if dist < SHUFFLE_MAX_M * gait.scale and off_facing > SHUFFLE_MIN_ANGLE_RAD and path.length < 1.3 * dist + 0.1:
        target_yaw = yaw_now if end_yaw_rad is None else float(end_yaw_rad)
        delta = float(wrap_angle(target_yaw - yaw_now))
        in_steps = delta if abs(delta) <= SHUFFLE_MAX_TURN_RAD else 0.0
        first = None if rng is None else ("left" if rng.random() < 0.5 else "right")
        steps = _shuffle_steps(body, gait, feet, st.pelvis[:2], end_xy, yaw_now, yaw_now + in_steps, first)
        if abs(delta - in_steps) > MIN_TURN_RAD:
            steps = _join(steps, _turn_steps(body, gait, feet, yaw_now + in_steps, target_yaw)[0])
        return _finish(body, st, steps, gait, upper_body_hold, carry, carry_mass_kg), behind
    # A path starting behind: a pair of back steps first, turning partly toward it (a person
    # who stands at a table steps back before turning away from it).
    steps: list[Footstep] = []
    _, head0 = path.at(min(0.3 * gait.scale, path.length / 2))
    turn0 = float(wrap_angle(head0 - yaw_now))
    start_xy = st.pelvis[:2]
    arc_side = None
    back_xy = None
    if room_scale < 0.0 and abs(turn0) > TURN_BEFORE_WALK_RAD and path.length > RETREAT_MIN_PATH_M * gait.scale:
        # (no room ahead: the back steps turn toward the path as it lies from where they end)
        back_xy = start_xy - facing_vector(yaw_now) * BACK_TURN_M * gait.scale
        path = _smooth_path(back_xy, path_xy, sigma)
        _, head_b = path.at(min(0.3 * gait.scale, path.length / 2))
        back_turn = float(wrap_angle(head_b - yaw_now))
    elif abs(turn0) > RETREAT_MIN_RAD and path.length > RETREAT_MIN_PATH_M * gait.scale:
        if abs(turn0) > np.pi - EITHER_WAY_RAD:
            behind = True
            if flip:
                turn0 -= float(np.sign(turn0)) * 2.0 * np.pi
        back_turn = float(np.sign(turn0)) * RETREAT_TURN_RAD
        back_xy = start_xy - facing_vector(yaw_now) * RETREAT_M * gait.scale
        path = _smooth_path(back_xy, path_xy, sigma)
    if back_xy is not None:
        lead = "left" if back_turn > 0 else "right"
        steps = _shuffle_steps(body, gait, feet, start_xy, back_xy, yaw_now, yaw_now + back_turn, lead)
        start_xy, yaw_now = back_xy, yaw_now + back_turn
    # A path starting off the facing: walk off along the facing and turn within the first steps.
    curved = _curved_start(path, yaw_now, gait.scale, room_scale)
    if curved is not None:
        path = _smooth_path(start_xy, curved[0], ARC_BLEND_SIGMA_M * gait.scale)
        arc_side = curved[1]
    # Walk each piece between cusps, turning toward it first if it starts far off the facing.
    pieces = _split_at_cusps(path, gait.scale)
    for i, piece in enumerate(pieces):
        last = i == len(pieces) - 1
        _, head0 = piece.at(min(0.3 * gait.scale, piece.length / 2))
        turn0 = float(wrap_angle(head0 - yaw_now))
        if i > 0 and abs(turn0) > TURN_IN_WALK_MIN_RAD:  # after a cusp: turn within the next walk too
            curved = _curved_start(piece, yaw_now, gait.scale, room_scale)
            if curved is not None:
                piece = _smooth_path(piece.points[0], curved[0], ARC_BLEND_SIGMA_M * gait.scale)
                _, head0 = piece.at(min(0.3 * gait.scale, piece.length / 2))
                turn0 = float(wrap_angle(head0 - yaw_now))
        if abs(turn0) > TURN_BEFORE_WALK_RAD and not (i == 0 and arc_side is not None and room_scale < 1.0):
            # (a tight arc, where furniture is close, leaves along the facing by construction)
            steps = _join(steps, _turn_steps(body, gait, feet, yaw_now, float(head0))[0])
            yaw_now = float(head0)
            first = _other(steps[-1].side)
        elif steps and arc_side is not None and i == 0:
            first = arc_side  # the closing back step goes straight on into the turn
        elif steps:
            first = _other(steps[-1].side)
        elif arc_side is not None and i == 0:
            first = arc_side
        elif abs(turn0) > np.radians(8.0):
            first = "left" if turn0 > 0 else "right"  # step out toward the turn, never across
        else:
            first = "right" if rng is None else ("left" if rng.random() < 0.5 else "right")
        _, head_end = piece.at(piece.length)
        final_yaw = float(head_end)
        end_turn = None
        if last and end_yaw_rad is not None:
            d_end = float(wrap_angle(end_yaw_rad - head_end))
            if abs(d_end) <= end_in_steps_rad:
                final_yaw = float(head_end + d_end)
            else:
                end_turn = float(end_yaw_rad)
        steps = _join(steps, _walk_steps(body, gait, piece, feet, first, final_yaw, turn_per_step))
        yaw_now = final_yaw
        if end_turn is not None:
            steps = _join(steps, _turn_steps(body, gait, feet, final_yaw, end_turn)[0])
    return _finish(body, st, steps, gait, upper_body_hold, carry, carry_mass_kg), behind


def turn_in_place(body: BodyModel, start: Clip, target_yaw_rad: float, *, upper_body_hold: bool = False,
                  carry: Sequence[str] = (), rng: np.random.Generator | int | None = None) -> Clip:
    """Turn on the spot by stepping (pairs of steps, <= 60 deg each) to face `target_yaw_rad`.

    The pelvis stays over the start position; ends standing with the feet side by side. Same
    start / upper_body_hold / carry semantics as `walk`. A turn under 2 deg gives the start frame.
    """
    rng = np.random.default_rng(rng) if isinstance(rng, (int, np.integer)) else rng
    st = _start_state(body, start)
    gait = gait_params(body, 1.0, None, rng)
    feet = dict(st.feet)
    steps, _ = _turn_steps(body, gait, feet, st.yaw, float(target_yaw_rad))
    return _finish(body, st, steps, gait, upper_body_hold, carry)


def stand_still(start: Clip, frames: int) -> Clip:
    """`frames` frames (>= 1) holding `start`'s last frame exactly (objects included)."""
    if frames < 1:
        raise ValueError(f"stand_still needs at least one frame, got {frames}")
    c = start.frame(-1)
    rep = lambda a: np.repeat(a, frames, axis=0)
    return Clip(rep(c.trans), rep(c.root_orient), rep(c.pose_body), rep(c.pose_hand), rep(c.contacts),
                {n: (rep(t), rep(r)) for n, (t, r) in c.objects.items()},
                [{"name": "stand", "start": 0, "end": frames}])
