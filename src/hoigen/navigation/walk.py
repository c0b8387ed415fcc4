"""Walking a path with the navigation model (paper §5): the path is timed at a walking speed,
its position and facing every 30 frames are the model's waypoints, and a long path is walked in
120-frame windows chained by their last pose. The feet are planted where the model says they
are (its foot-contact labels) and each window starts exactly at the frame before it.
"""

from __future__ import annotations

import math

import numpy as np

from hoigen.clip import Clip, concat
from hoigen.conventions import FPS, WINDOW_FRAMES, yaw_of_vector
from hoigen.geometry.interpolation import smoothstep
from hoigen.geometry.rotations import wrap_angle
from hoigen.interaction.motion import (
    clip_sequence,
    calm,
    despike,
    join_start,
    plant_feet,
    planted,
    sequence_clip,
    smooth_path,
    smooth_rotations,
)

WALK_SPEED_MPS = 1.0
SPEED_RANGE_MPS = (0.6, 1.3)  # a path is walked at a speed in this range that fills whole windows
EASE_S = 0.5  # speeding up from standing and slowing down to it
SETTLE_FRAMES = 20  # standing at the end, turning into the final heading (at least)
LOOK_AHEAD_M = 0.35  # the body faces where the path is this far on
# The fastest the body turns into the path at the start and into the final heading at the end
# (the peak of a smoothstep turn, whose mean is two thirds of it). The navigation model learned
# from the procedural corpus, whose walks turn at most about 77 deg in any second (99 % of its
# windows: 68 deg); conditions turning faster lie outside what it saw, and it drifts off them
# (a 150 deg turn asked of it in half a second: the body walked sideways and ended 110 deg off).
TURN_RATE_RAD_S = math.radians(75.0)
STEP = WINDOW_FRAMES - 1  # frames a window adds (its first frame is the one before it)


def path_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def _at(path: np.ndarray, cum: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points (n, 2) at arc lengths s (n,) along a polyline with cumulative lengths cum."""
    return np.stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])], -1)


def _ease(u: np.ndarray, ease: float) -> np.ndarray:
    """Arc-length fraction at time fraction u (0..1): constant speed with a smooth start and stop
    over the first and last `ease` of the time (the speed ramps linearly)."""
    u = np.clip(u, 0.0, 1.0)
    e = min(max(ease, 1e-6), 0.5)
    peak = 1.0 / (1.0 - e)  # the speed in the middle, so that the distance is 1
    s = np.where(u < e, 0.5 * peak * u * u / e,
                 np.where(u > 1 - e, 1.0 - 0.5 * peak * (1 - u) ** 2 / e, 0.5 * peak * e + peak * (u - e)))
    return s


def _turn_frames(turn_rad: float, least: float) -> int:
    """Frames of a smoothstep turn by `turn_rad` peaking at TURN_RATE_RAD_S, at least `least`."""
    return int(math.ceil(max(least, 1.5 * abs(turn_rad) / TURN_RATE_RAD_S * FPS)))


def timed_path(path: np.ndarray, end_yaw: float, start_yaw: float) -> tuple[np.ndarray, np.ndarray, int]:
    """(xy (n, 2), yaw (n,), windows) per frame of a walk along `path` (M, 2) (its first point is
    where the person stands), ending facing `end_yaw`: n = windows * 119 + 1 frames. The body
    turns from `start_yaw` into the path over EASE_S, or, for a larger turn than that allows at
    TURN_RATE_RAD_S, turns on the spot first and sets off as the turn ends; walks at a speed in
    SPEED_RANGE_MPS (WALK_SPEED_MPS where that fills whole windows); then stands while it turns
    into end_yaw over SETTLE_FRAMES, or longer for a larger turn (at TURN_RATE_RAD_S)."""
    path = np.asarray(path, float)
    L = path_length(path)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]) if len(path) > 1 else \
        np.zeros(1)

    def facing(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per arc length: the path's facing (where it is LOOK_AHEAD_M on) and whether it has one."""
        if len(path) < 2:
            return np.full(len(s), float(start_yaw)), np.zeros(len(s), bool)
        d = _at(path, cum, np.minimum(s + LOOK_AHEAD_M, L)) - _at(path, cum, s)
        return yaw_of_vector(d), np.linalg.norm(d, axis=1) > 1e-3

    y0, m0 = facing(np.array([0.0]))
    ease = EASE_S * FPS
    start_turn = wrap_angle(float(y0[0]) - start_yaw) if m0[0] else 0.0
    turn0 = _turn_frames(start_turn, ease)
    lead = turn0 - int(round(ease)) if turn0 > ease else 0  # frames turning on the spot before setting off
    ends = facing(np.array([max(L - 1e-6, 0.0)]))
    walk_end_yaw = float(ends[0][0]) if ends[1][0] else float(y0[0] if m0[0] else start_yaw)
    settle = _turn_frames(wrap_angle(end_yaw - walk_end_yaw) if L > 0 else wrap_angle(end_yaw - start_yaw), SETTLE_FRAMES)
    walk = L / WALK_SPEED_MPS * FPS
    K = max(1, round((lead + walk + settle) / STEP))
    n = K * STEP + 1
    speed = L * FPS / max(n - 1 - lead - settle, 1)
    if speed > SPEED_RANGE_MPS[1] or n - 1 - lead - settle < 1:
        K = math.ceil((lead + L / SPEED_RANGE_MPS[1] * FPS + settle) / STEP)
        n = K * STEP + 1
        speed = L * FPS / max(n - 1 - lead - settle, 1)
    walk_frames = max(round(L / min(max(speed, SPEED_RANGE_MPS[0]), SPEED_RANGE_MPS[1]) * FPS), 1)
    walk_frames = min(walk_frames, n - 1 - lead - settle)
    f = np.arange(n)
    s = L * _ease((f - lead) / walk_frames, ease / walk_frames)
    xy = _at(path, cum, s) if len(path) > 1 else np.repeat(path[:1], n, 0)
    yaw, moving = facing(s)
    moving &= s < L - 1e-6
    if moving.any():
        last = float(yaw[np.flatnonzero(moving)[-1]])
        first = np.flatnonzero(moving)[0]
        yaw[~moving & (f > first)] = last
        yaw[:first] = yaw[first]
    else:
        yaw[:] = start_yaw
    yaw = np.unwrap(yaw)
    # Into the final heading by the short way after the walk, out of the starting one before it.
    stop = lead + walk_frames
    end = yaw[stop] + wrap_angle(end_yaw - yaw[stop])
    u = np.clip((f - stop) / settle, 0.0, 1.0)
    yaw = np.where(f >= stop, yaw[stop] + (end - yaw[stop]) * smoothstep(u), yaw)
    start = yaw[0] + wrap_angle(start_yaw - yaw[0])
    v = np.clip(f / turn0, 0.0, 1.0)
    yaw = start + (yaw - start) * smoothstep(v)
    return xy, yaw, K


def walk(model, body, state: Clip, path: np.ndarray, end_yaw: float, seed: int = 0, steps: int = 50) -> Clip:
    """The navigation model's walk from the state's last frame along `path` (M, 2) (from where the
    person is; a first point elsewhere is walked to), ending facing `end_yaw`: a clip starting
    exactly at that frame, feet planted, hands as they were."""
    from hoigen.data import features as F
    from hoigen.data.windows import canonical_frame, canonicalize, to_world
    from hoigen.diffusion.models import block, waypoint_frames
    from hoigen.geometry.rotations import axis_angle_to_matrix, heading_yaw_from_root

    here = state.frame(-1)
    start_yaw = float(heading_yaw_from_root(axis_angle_to_matrix(here.root_orient[0])))
    pts = np.concatenate([here.trans[:1, :2], np.asarray(path, float).reshape(-1, 2)])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-4])
    xy, yaw, K = timed_path(pts[keep], end_yaw, start_yaw)
    lay = "navigation"
    root, head, pos = block(lay, "root_position"), block(lay, "heading_cos_sin"), block(lay, "joint_positions")
    clips = [here]
    for k in range(K):
        first = clips[-1].frame(-1)
        seq0 = clip_sequence(body, first)
        frame = canonical_frame(seq0)
        canon, _ = canonicalize(seq0, frame)
        known = np.zeros((WINDOW_FRAMES, F.feature_size(lay)))
        known[0] = F.navigation_features(canon)[0]
        for w in waypoint_frames():
            g = k * STEP + w
            p = frame.R[:2, :2] @ (xy[g] - frame.t[:2])
            a = yaw[g] - frame.yaw_rad
            known[w, root.start:root.start + 2] = p
            known[w, pos.start:pos.start + 2] = p
            known[w, head] = (math.cos(a), math.sin(a))
        x = model.sample(known, steps=steps, seed=seed + k)[0]
        world = to_world(F.decode_navigation(x), frame)
        clips.append(join_start(sequence_clip(world, first.pose_hand[0]), first))
    clip = calm(body, despike(smooth_rotations(smooth_path(concat(clips)))))
    feet = planted(body, clip, clip.contacts[:, 2:4])
    return plant_feet(body, clip, feet)
