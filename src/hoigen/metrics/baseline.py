"""The procedural baseline of the evaluation tables: the rule-based generator asked again for the
task of a held-out corpus sequence, from the same conditions, with its free choices drawn anew.

Conditions (what a motion model is given too): the body, the person's start pose, the object,
its start pose, its goal pose and the supports it stands on, and the carry path (read off the
ground truth's object track, as the models read waypoints off it). Redrawn from the evaluation
seed: walking speed, speed of the reach / lift / put-down, the grasp's side, height and finger
pitch, and the gait's own randomness. Re-running with the corpus's own seed would reproduce the
ground truth exactly and say nothing; see docs/evaluation.md.

The re-run's clock differs from the ground truth's (another walking speed), so two frame maps
are offered: `same_clock_map` (frame t against frame t) and `phase_aligned_map` (piecewise
linear between the starts of the named phases both share).
"""

from __future__ import annotations

import math

import numpy as np

from hoigen.errors import HoigenError

# Salt of the baseline's random stream: (eval seed, sequence index, salt), apart from the corpus's.
BASELINE_SALT = 0xBA5E
# Carry path read off the ground truth: the object's xy during the carry, simplified to this.
CARRY_PATH_TOLERANCE_M = 0.05


def _rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index), BASELINE_SALT]))


def _meta(motion) -> tuple[dict, dict, dict]:
    meta = motion.meta
    try:
        return meta["scene"], meta["body"]["proportions"], meta.get("goals", {})
    except (KeyError, TypeError):
        raise HoigenError("a held-out sequence has no scene or body in its meta; only corpora written by "
                          "`hoigen data synth` can be re-run by the procedural baseline.") from None


def _phase(entry: dict, name: str) -> tuple[int, int] | None:
    for p in entry.get("phases", []):
        if p["name"] == name:
            return int(p["frames"][0]), int(p["frames"][1])
    return None


def carry_path_of(object_trans: np.ndarray, carry: tuple[int, int] | None) -> np.ndarray:
    """The object's xy path (M, 2) over the carry frames, simplified (Douglas-Peucker) to
    CARRY_PATH_TOLERANCE_M; start to end when the carry is unknown."""
    from shapely.geometry import LineString

    xy = np.asarray(object_trans, float)[:, :2]
    if carry is None:
        return np.stack([xy[0], xy[-1]])
    a, b = carry
    track = np.concatenate([xy[:1], xy[a:b], xy[-1:]])
    if np.ptp(track, axis=0).max() < 1e-6:
        return np.stack([xy[0], xy[-1]])
    line = LineString(track).simplify(CARRY_PATH_TOLERANCE_M)
    pts = np.asarray(line.coords, float)
    pts[0], pts[-1] = xy[0], xy[-1]
    return pts


def rerun_interaction(motion, entry: dict, seed: int):
    """The procedural generator re-run on the task of corpus interaction `motion` (io.motion.Motion)
    with its index `entry`: a data.sequence.Sequence of the whole re-run (its own length)."""
    from hoigen.body.skeleton import default_body
    from hoigen.clip import scene_object_tracks
    from hoigen.data.synth import (
        BOX_HEIGHT_FRAC_RANGE,
        BOX_LIKE,
        FINGER_PITCH_RANGE_DEG,
        MOTION_SPEED_RANGE,
        WALK_SPEED_RANGE_MPS,
    )
    from hoigen.procedural.clearance import Furniture, Obstacle
    from hoigen.procedural.posture import standing_state
    from hoigen.procedural.sequence import (
        GraspVariation,
        ObjectInfo,
        interaction_sequence,
    )
    from hoigen.scene import object_geometry, parse_scene

    scene_dict, proportions, goals = _meta(motion)
    body = default_body(**proportions)
    scene = parse_scene(scene_dict, check_geometry=False)
    name = entry["object"]
    obj = scene.object(name)
    info = ObjectInfo.from_geometry(object_geometry(scene, name))
    goal = goals[name]
    start_t = np.asarray(obj.position, float)
    goal_t = np.asarray(goal["position"], float)
    goal_yaw = math.radians(float(goal["yaw"]))
    keep, obstacles = {}, []
    for o in scene.objects:
        if o.name == name:
            continue
        g = object_geometry(scene, o.name)
        role = "start" if np.linalg.norm(np.asarray(o.position[:2]) - start_t[:2]) < 1e-3 else "goal"
        keep[role] = g.footprint(o.position, o.yaw_rad)
        obstacles.append(Obstacle.of(g, np.asarray(o.position, float), o.yaw_rad))
    k = list(motion.object_names).index(name)
    carry_path = carry_path_of(motion.object_trans[k], _phase(entry, "carry"))
    rng = _rng(seed, int(entry["index"]))
    variation = GraspVariation(
        side=str(rng.choice(["left", "right"])),
        height_frac=float(rng.uniform(*BOX_HEIGHT_FRAC_RANGE)) if entry.get("category") in BOX_LIKE else None,
        finger_pitch_deg=float(rng.uniform(*FINGER_PITCH_RANGE_DEG)),
    )
    human = scene.human
    start = standing_state(body, np.asarray(human.position, float), human.yaw_rad)
    res = interaction_sequence(
        body, start, info, start_t, obj.yaw_rad, goal_t, goal_yaw, carry_path=carry_path,
        speed_mps=float(rng.uniform(*WALK_SPEED_RANGE_MPS)), motion_speed=float(rng.uniform(*MOTION_SPEED_RANGE)),
        variation=variation, rng=rng, start_keep_out=keep.get("start"), goal_keep_out=keep.get("goal"),
        furniture=Furniture(tuple(obstacles)))
    clip = res.clip
    obj_t, obj_R = scene_object_tracks(clip, scene.objects)
    i = [o.name for o in scene.objects].index(name)
    return _sequence(body, clip, entry, proportions, obj_t[i], obj_R[i], info.mesh)


def rerun_locomotion(motion, entry: dict, seed: int):
    """The procedural walk re-run on the path of corpus locomotion `motion`: the same start, the
    same waypoints, the same turn at the start and facing at the end where the ground truth has
    them; speed and gait drawn anew. A data.sequence.Sequence."""
    from hoigen.body.skeleton import default_body
    from hoigen.clip import concat
    from hoigen.data.synth import WALK_SPEED_RANGE_MPS
    from hoigen.geometry.rotations import axis_angle_to_matrix, heading_yaw_from_root
    from hoigen.procedural.locomotion import turn_in_place, walk
    from hoigen.procedural.posture import standing_state

    scene_dict, proportions, _ = _meta(motion)
    body = default_body(**proportions)
    nav = next((s for s in motion.segments if s.get("kind") == "navigation" and s.get("path")), None)
    if nav is None:
        raise HoigenError(f"corpus walk {entry['id']} has no path in its segments; regenerate the corpus with "
                          "`hoigen data synth`.")
    path = np.asarray(nav["path"], float)
    yaw_at = lambda f: float(heading_yaw_from_root(np.asarray(axis_angle_to_matrix(
        np.asarray(motion.root_orient[f], float)))))
    human = scene_dict["human"]
    start = standing_state(body, np.asarray(human["position"], float), math.radians(float(human["yaw"])))
    rng = _rng(seed, int(entry["index"]))
    parts = [start]
    walk_phase = _phase(entry, "walk")
    if entry.get("action", "").startswith("turn around") and walk_phase is not None:
        parts.append(turn_in_place(body, start, yaw_at(walk_phase[0]), rng=rng))
    end_yaw = yaw_at(-1) if entry.get("action", "").endswith("and turn") else None
    parts.append(walk(body, parts[-1], path[1:], end_yaw_rad=end_yaw,
                      speed_mps=float(rng.uniform(*WALK_SPEED_RANGE_MPS)), rng=rng))
    clip = concat(parts)
    return _sequence(body, clip, entry, proportions, None, None, None)


def _sequence(body, clip, entry, proportions, obj_t, obj_R, mesh):
    from hoigen.data.sequence import Sequence

    joints, _ = body.fk(clip.trans, clip.root_orient, clip.pose_body, clip.pose_hand)
    kw = {}
    if obj_t is not None:
        kw = {"object_name": entry["object"], "object_category": entry.get("category"), "object_mesh": mesh,
              "object_trans": np.asarray(obj_t, float), "object_rot": np.asarray(obj_R, float)}
    return Sequence(
        name=entry["id"] + "_procedural", trans=clip.trans, root_orient=clip.root_orient, pose_body=clip.pose_body,
        pose_hand=clip.pose_hand, joints=np.asarray(joints, float), contacts=clip.contacts, text=entry.get("action", ""),
        phases=[{"name": p["name"], "frames": [p["start"], p["end"]]} for p in clip.phases],
        kind=entry.get("kind", "interaction"), source="procedural baseline re-run", body=dict(proportions), **kw)


# --- frame maps -------------------------------------------------------------------------------


def same_clock_map(num_frames: int, rerun_frames: int) -> np.ndarray:
    """(num_frames,) re-run frame for each ground-truth frame: the same frame, the re-run's last
    frame held where it ends first."""
    return np.minimum(np.arange(num_frames), rerun_frames - 1)


def phase_aligned_map(phases: list[dict], num_frames: int, rerun_phases: list[dict], rerun_frames: int) -> np.ndarray:
    """(num_frames,) re-run frame for each ground-truth frame, piecewise linear between anchors:
    the first and last frames and the start of every named phase that both have (its first
    occurrence), kept where both sides increase."""
    def starts(ph):
        out = {}
        for p in ph:
            out.setdefault(p["name"], int(p["frames"][0]))
        return out

    a, b = starts(phases), starts(rerun_phases)
    pairs = sorted((a[n], b[n]) for n in a if n in b)
    xs, ys = [0], [0]
    for x, y in pairs:
        if x > xs[-1] and y > ys[-1] and x < num_frames - 1 and y < rerun_frames - 1:
            xs.append(x)
            ys.append(y)
    xs.append(num_frames - 1)
    ys.append(rerun_frames - 1)
    return np.clip(np.rint(np.interp(np.arange(num_frames), xs, ys)).astype(int), 0, rerun_frames - 1)
