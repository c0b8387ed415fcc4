"""The embedded training corpus: procedural human-object interaction sequences, pure locomotion
sequences, and the approach / release finger clips around each grasp, on the default body with
varied proportions and the object catalog with varied sizes.

Each sequence is a motion.npz (DESIGN §3: contacts T x 4, segments with contact phases, meta with
the action text, object, phases and the sequence's own little scene); `index.json` lists them.
Sequence i is generated from its own seed (base seed, i), so a corpus is the same whatever the
number of worker processes, and an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from hoigen.conventions import FPS, MOTION_FILE_VERSION, action_text, object_noun
from hoigen.data.sequence import corpus_splits
from hoigen.errors import HoigenError, OutputExistsError
from hoigen.io.atomic import check_out_dir, make_out_dir, remove_stale_temps, write_text
from hoigen.segments import interaction_segment, navigation_segment

INDEX_FILE = "index.json"
CORPUS_VERSION = 1
# Movable catalog kinds of the FullBodyManipulation style that the corpus moves.
CORPUS_CATEGORIES = (
    "large_box", "small_box", "plastic_box", "wood_chair", "white_chair", "large_table", "small_table",
    "monitor", "floor_lamp", "clothes_stand", "tripod", "trash_can", "suitcase",
)
BOX_LIKE = frozenset({"large_box", "small_box", "plastic_box", "trash_can", "suitcase"})
# Tops objects are put on (or taken from), and which objects are small enough to go there.
SUPPORT_CATEGORIES = ("large_table", "desk", "small_table")
ON_TOP_CATEGORIES = frozenset({"small_box", "plastic_box", "monitor", "trash_can", "large_box"})
LOCOMOTION_SHARE = 0.25  # of the sequences; the rest are interactions
GOAL_ON_TOP_P = 0.25
START_ON_TOP_P = 0.15
FINGER_CLIP_S = 1.0  # approach clip: this long before the grasp; release clip: after the release
ROOM_SIZE_M = 14.0
# Variation ranges.
HEIGHT_RANGE_M = (1.55, 1.90)
LEG_RATIO_RANGE = (0.49, 0.54)
ARM_RATIO_RANGE = (0.29, 0.32)
HAND_SCALE_RANGE = (0.92, 1.08)
SIZE_SCALE_RANGE = (0.85, 1.15)
SIZE_ANISOTROPY = 0.08
WALK_SPEED_RANGE_MPS = (0.8, 1.5)
MOTION_SPEED_RANGE = (0.85, 1.2)
HUMAN_DISTANCE_RANGE_M = (1.5, 3.5)
GOAL_DISTANCE_RANGE_M = (1.8, 4.0)
CARRY_BEND_RANGE_M = 0.7  # sideways offset of the carry path's middle waypoint
BOX_HEIGHT_FRAC_RANGE = (0.55, 0.85)
FINGER_PITCH_RANGE_DEG = (10.0, 50.0)
LOCOMOTION_WAYPOINTS = (2, 5)
LOCOMOTION_END_TURN_RAD = math.radians(60.0)  # end facing off the path's last heading, at most
LOCOMOTION_START_TURN_RAD = math.radians(150.0)  # first heading off the start facing, at most
LOCOMOTION_RADIUS_M = 4.0
LOCOMOTION_MAX_CORNER_RAD = math.radians(100.0)  # a path's corner turns at most this (a sharper one is cut)


def sequence_rng(seed: int, index: int) -> np.random.Generator:
    """The random stream of sequence `index` of a corpus with base seed `seed`."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


def sequence_kind(seed: int, index: int) -> str:
    """"locomotion" or "interaction", fixed per (seed, index)."""
    return "locomotion" if sequence_rng(seed, index).random() < LOCOMOTION_SHARE else "interaction"


def random_body(rng: np.random.Generator):
    from hoigen.body.skeleton import default_body

    return default_body(height_m=float(rng.uniform(*HEIGHT_RANGE_M)), leg_ratio=float(rng.uniform(*LEG_RATIO_RANGE)),
                        arm_ratio=float(rng.uniform(*ARM_RATIO_RANGE)),
                        hand_scale=float(rng.uniform(*HAND_SCALE_RANGE)))


def _body_meta(body) -> dict:
    return {"name": body.name, "proportions": {k: float(v) for k, v in body.proportions.items()}}


def _obj_entry(name: str, category: str, size, position, yaw_rad: float) -> dict:
    return {"name": name, "category": category, "size": [round(float(s), 4) for s in size],
            "position": [round(float(p), 4) for p in position], "yaw": round(math.degrees(yaw_rad), 3)}


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


# --- one interaction sequence ------------------------------------------------------------------


def _place_support(rng, centre_xy: np.ndarray, obj_size: np.ndarray):
    """A support (category, size, yaw, top height) at centre_xy that the object's footprint fits
    on, or None."""
    from hoigen.scene.catalog import CATEGORIES, support_top

    cat = str(rng.choice(SUPPORT_CATEGORIES))
    size = np.array(CATEGORIES[cat].default_size) * rng.uniform(0.95, 1.1)
    top = support_top(cat, size)
    need = 1.2 * float(np.hypot(obj_size[0], obj_size[1]))
    minx, miny, maxx, maxy = top.extent.bounds
    if min(maxx - minx, maxy - miny) < need:
        return None
    return cat, size, float(rng.uniform(-math.pi, math.pi)), float(top.height_m)


def _interaction(index: int, seed: int, rng: np.random.Generator):
    from hoigen.clip import scene_object_tracks
    from hoigen.io.motion import motion_from_params
    from hoigen.procedural.posture import standing_state
    from hoigen.procedural.sequence import (
        GraspVariation,
        ObjectInfo,
        interaction_sequence,
    )
    from hoigen.scene import object_geometry, parse_scene
    from hoigen.scene.catalog import CATEGORIES

    body = random_body(rng)
    cat = str(rng.choice(CORPUS_CATEGORIES))
    size = np.array(CATEGORIES[cat].default_size) * rng.uniform(*SIZE_SCALE_RANGE) * \
        (1.0 + rng.uniform(-SIZE_ANISOTROPY, SIZE_ANISOTROPY, 3))
    # Two hands on opposite faces must reach across: scale a too-wide object down for this body.
    from hoigen.procedural.interaction import MAX_TWO_HAND_SPAN_OF_STATURE

    span = 0.95 * MAX_TWO_HAND_SPAN_OF_STATURE * body.height_m
    if min(size[0], size[1]) > span:
        size[:2] *= span / min(size[0], size[1])
    centre = np.full(2, ROOM_SIZE_M / 2)
    start_yaw = float(rng.uniform(-math.pi, math.pi))
    goal_dir = float(rng.uniform(-math.pi, math.pi))
    goal_xy = centre + _unit(goal_dir) * rng.uniform(*GOAL_DISTANCE_RANGE_M)
    goal_yaw = float(start_yaw + rng.uniform(-math.pi, math.pi))
    objects = []
    start_z = goal_z = 0.0
    supports = {}
    if cat in ON_TOP_CATEGORIES and rng.random() < START_ON_TOP_P:
        sup = _place_support(rng, centre, size)
        if sup is not None:
            supports["start"] = sup
            start_z = sup[3]
    if cat in ON_TOP_CATEGORIES and rng.random() < GOAL_ON_TOP_P:
        sup = _place_support(rng, goal_xy, size)
        if sup is not None:
            supports["goal"] = sup
            goal_z = sup[3]
    start_t = np.array([centre[0], centre[1], start_z])
    goal_t = np.array([goal_xy[0], goal_xy[1], goal_z])
    objects.append(_obj_entry("object", cat, size, start_t, start_yaw))
    for role, (scat, ssize, syaw, _) in supports.items():
        xy = centre if role == "start" else goal_xy
        objects.append(_obj_entry(f"{role}_support", scat, ssize, [xy[0], xy[1], 0.0], syaw))
    # Where the person starts: away from the object, on the side away from the goal half the time.
    h_dir = goal_dir + math.pi + rng.uniform(-2.0, 2.0)
    human_xy = centre + _unit(h_dir) * rng.uniform(*HUMAN_DISTANCE_RANGE_M)
    human_yaw = float(rng.uniform(-math.pi, math.pi))
    scene_dict = {"name": f"corpus_{index:05d}", "room": {"size": [ROOM_SIZE_M, ROOM_SIZE_M]},
                  "human": {"position": [round(float(v), 4) for v in human_xy], "yaw": round(math.degrees(human_yaw), 3)},
                  "objects": objects}
    scene = parse_scene(scene_dict, check_geometry=False)
    info = ObjectInfo.from_geometry(object_geometry(scene, "object"))
    from hoigen.planner.paths import CARRY_MARGIN_M, HUMAN_RADIUS_M, walk_path
    from hoigen.planner.solver import Pose
    from hoigen.procedural.clearance import Furniture, Obstacle

    keep, obstacles = {}, []
    for role in supports:
        g = object_geometry(scene, f"{role}_support")
        o = scene.object(f"{role}_support")
        keep[role] = g.footprint(o.position, o.yaw_rad)
        obstacles.append(Obstacle.of(g, np.asarray(o.position, float), o.yaw_rad))
    carry_path = [start_t[:2], goal_t[:2]]
    if rng.random() < 0.6:
        mid = 0.5 * (start_t[:2] + goal_t[:2])
        d = goal_t[:2] - start_t[:2]
        perp = np.array([-d[1], d[0]]) / max(np.linalg.norm(d), 1e-9)
        carry_path = [start_t[:2], mid + perp * rng.uniform(-CARRY_BEND_RANGE_M, CARRY_BEND_RANGE_M), goal_t[:2]]
    variation = GraspVariation(
        side=str(rng.choice(["left", "right"])),
        height_frac=float(rng.uniform(*BOX_HEIGHT_FRAC_RANGE)) if cat in BOX_LIKE else None,
        finger_pitch_deg=float(rng.uniform(*FINGER_PITCH_RANGE_DEG)),
    )
    start = standing_state(body, human_xy, human_yaw)
    poses = {o.name: Pose(tuple(float(v) for v in o.position), o.yaw_rad) for o in scene.objects}

    def route(a, b, clearance=None, carrying=True):
        # Walks around the supports (and, walking to it, the object) as the planner's A* does;
        # with no support in the way the carry keeps the sequence's own (bent) carry path.
        if carrying and not supports:
            return None
        radius = max(HUMAN_RADIUS_M + (CARRY_MARGIN_M if carrying else 0.0), clearance or 0.0)
        return walk_path(scene, poses, a, b, radius, exclude=("object",) if carrying else ())

    res = interaction_sequence(
        body, start, info, start_t, start_yaw, goal_t, goal_yaw, carry_path=np.array(carry_path),
        speed_mps=float(rng.uniform(*WALK_SPEED_RANGE_MPS)), motion_speed=float(rng.uniform(*MOTION_SPEED_RANGE)),
        variation=variation, rng=rng, start_keep_out=keep.get("start"), goal_keep_out=keep.get("goal"),
        furniture=Furniture(tuple(obstacles)), route=route)
    clip = res.clip
    names = [o["name"] for o in objects]
    T = clip.num_frames
    obj_t, obj_R = scene_object_tracks(clip, scene.objects)
    action = action_text(object_noun(cat))
    segments = [
        navigation_segment(*res.navigation, "object"),
        interaction_segment(*res.interaction, "object", action, res.grasp.style, res.contact,
                            [{"name": p["name"], "frames": [p["start"], p["end"]]} for p in res.phases]),
    ]
    goals = {"object": {"position": [float(v) for v in goal_t], "yaw": math.degrees(goal_yaw)}}
    meta = {"generator": "procedural-corpus", "body": _body_meta(body), "scene": scene_dict, "goals": goals}
    motion = motion_from_params(body, clip.trans, clip.root_orient, clip.pose_body, clip.pose_hand, clip.contacts,
                                names, obj_t, obj_R, segments=segments, meta=meta)
    phases = [{"name": p["name"], "frames": [p["start"], p["end"]]} for p in clip.phases]
    entry = {"kind": "interaction", "action": action, "object": "object", "category": cat,
             "frames": T, "duration_s": round(T / FPS, 3), "phases": phases, "grasp": res.grasp.style,
             "hands": list(res.grasp.sides), "contact": {s: list(v) for s, v in res.contact.items()},
             "on_support": sorted(supports)}
    clips = [("", motion, entry)]
    # Finger clips around the grasp and the release (for the finger model).
    g = min(v[0] for v in res.contact.values())
    r = max(v[1] for v in res.contact.values()) - 1
    n = int(round(FINGER_CLIP_S * FPS))
    for kind, a, b in (("finger_approach", max(0, g - n), g + 1), ("finger_release", r, min(T, r + n + 1))):
        sub = _slice_motion(motion, a, b, kind, action)
        clips.append((f"_{kind.split('_')[1]}", sub, {
            "kind": kind, "action": action, "object": "object", "category": cat, "frames": b - a,
            "duration_s": round((b - a) / FPS, 3), "source_frames": [a, b], "hands": list(res.grasp.sides),
            "phases": [{"name": kind.split("_")[1], "frames": [0, b - a]}]}))
    return clips


def _slice_motion(motion, a: int, b: int, kind: str, action: str):
    from hoigen.io.motion import Motion

    return Motion(
        fps=motion.fps, trans=motion.trans[a:b], root_orient=motion.root_orient[a:b],
        pose_body=motion.pose_body[a:b], pose_hand=motion.pose_hand[a:b], joints=motion.joints[a:b],
        contacts=motion.contacts[a:b], object_names=list(motion.object_names),
        object_trans=motion.object_trans[:, a:b], object_rot=motion.object_rot[:, a:b],
        segments=[{"kind": "interaction", "frames": [0, b - a], "object": "object", "action": action,
                   "clip": kind, "source_frames": [a, b]}],
        meta=dict(motion.meta))


# --- one locomotion sequence -----------------------------------------------------------------


def _locomotion(index: int, seed: int, rng: np.random.Generator):
    from hoigen.clip import concat
    from hoigen.io.motion import motion_from_params
    from hoigen.planner.paths import resample
    from hoigen.conventions import yaw_of_vector
    from hoigen.procedural.locomotion import walk
    from hoigen.procedural.posture import standing_state
    from hoigen.procedural.sequence import without_cusps

    body = random_body(rng)
    centre = np.full(2, ROOM_SIZE_M / 2)
    xy = centre + rng.uniform(-1.0, 1.0, 2)
    yaw = float(rng.uniform(-math.pi, math.pi))
    start = standing_state(body, xy, yaw)
    # A path in any direction from the facing (one behind starts with back steps and turns within
    # the walk); an end facing stepped into over the last steps (turns on the spot are left to
    # where a person makes them: next to an object, not in open space).
    parts = [start]
    text = []
    n = int(rng.integers(*LOCOMOTION_WAYPOINTS))
    pts = [parts[-1].trans[-1, :2]]
    # A path that winds about but never further round than half a turn from the start facing,
    # first heading within LOCOMOTION_START_TURN_RAD of it (a walk that turns a full circle is a
    # detour people do not make). _unit takes a math angle: the facing's is yaw + 90 deg.
    facing = yaw + math.pi / 2
    rel = float(rng.uniform(-LOCOMOTION_START_TURN_RAD, LOCOMOTION_START_TURN_RAD))
    for i in range(n):
        if i:
            rel = float(np.clip(rel + rng.uniform(-1.2, 1.2), -math.pi, math.pi))
        heading = facing + rel
        nxt = pts[-1] + _unit(heading) * rng.uniform(0.8, 2.5)
        pts.append(np.clip(nxt, centre - LOCOMOTION_RADIUS_M, centre + LOCOMOTION_RADIUS_M))
    # A point clipped to the square can fold the path back on itself (down a wall and back up):
    # such corners are left out, as a person walking it would cut them.
    kept = without_cusps(pts[0], pts[1:-1], pts[-1], LOCOMOTION_MAX_CORNER_RAD)
    path = resample(np.array([pts[0], *([] if kept is None else kept), pts[-1]]))
    end_heading = float(yaw_of_vector(path[-1] - path[-2])) if len(path) > 1 else yaw
    end_yaw = end_heading + float(rng.uniform(-LOCOMOTION_END_TURN_RAD, LOCOMOTION_END_TURN_RAD)) \
        if rng.random() < 0.5 else None
    parts.append(walk(body, parts[-1], path[1:], end_yaw_rad=end_yaw,
                      speed_mps=float(rng.uniform(*WALK_SPEED_RANGE_MPS)), rng=rng))
    text.append("walk along the path" + (" and turn" if end_yaw is not None else ""))
    clip = concat(parts)
    T = clip.num_frames
    action = ", ".join(text)
    scene_dict = {"name": f"corpus_{index:05d}", "room": {"size": [ROOM_SIZE_M, ROOM_SIZE_M]},
                  "human": {"position": [round(float(v), 4) for v in xy], "yaw": round(math.degrees(yaw), 3)},
                  "objects": []}
    meta = {"generator": "procedural-corpus", "body": _body_meta(body), "scene": scene_dict, "goals": {}}
    segments = [navigation_segment(0, T, None, action=action,
                                   path=[[round(float(a), 4), round(float(b), 4)] for a, b in path])]
    motion = motion_from_params(body, clip.trans, clip.root_orient, clip.pose_body, clip.pose_hand, clip.contacts,
                                [], None, None, segments=segments, meta=meta)
    entry = {"kind": "locomotion", "action": action, "object": None, "category": None, "frames": T,
             "duration_s": round(T / FPS, 3),
             "phases": [{"name": p["name"], "frames": [p["start"], p["end"]]} for p in clip.phases]}
    return [("", motion, entry)]


# --- the corpus --------------------------------------------------------------------------------


def sequence_name(index: int) -> str:
    return f"seq_{index:05d}"


def make_sequence(index: int, seed: int):
    """The motions of sequence `index`: [(file suffix, Motion, index entry)], the sequence first,
    then its finger clips (interactions only)."""
    kind = sequence_kind(seed, index)
    rng = sequence_rng(seed, index)
    rng.random()  # the draw that decided the kind
    out = _interaction(index, seed, rng) if kind == "interaction" else _locomotion(index, seed, rng)
    base = sequence_name(index)
    entries = []
    for suffix, motion, entry in out:
        entry = {"id": base + suffix, "file": base + suffix + ".npz", "index": index, "seed": int(seed), **entry}
        entries.append(entry)
    for (suffix, motion, _), entry in zip(out, entries):
        motion.meta["corpus"] = {"version": CORPUS_VERSION, "seed": int(seed), "index": index,
                                 "entry": entry, "entries": entries if suffix == "" else None}
    return [(e["file"], m) for (_, m, _), e in zip(out, entries)], entries


def _existing_entries(out_dir: Path, index: int, seed: int) -> list[dict] | None:
    """The index entries of sequence `index` if its files exist and were made with `seed`."""
    path = out_dir / f"{sequence_name(index)}.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"][()]))
    except Exception:  # unreadable or half-written: make it again
        return None
    corpus = meta.get("corpus") if isinstance(meta, dict) else None
    if not isinstance(corpus, dict):
        return None
    entries = corpus.get("entries")
    if corpus.get("seed") != int(seed) or corpus.get("index") != index or not entries or \
            corpus.get("version") != CORPUS_VERSION:
        return None
    if not all((out_dir / e["file"]).is_file() for e in entries):
        return None
    return entries


def _work(args) -> list[dict]:
    out_dir, index, seed = args
    from hoigen.io.motion import save_motion

    files, entries = make_sequence(index, seed)
    # Finger clips first: the sequence file, written last, marks the whole sequence as done.
    for name, motion in reversed(files):
        save_motion(Path(out_dir) / name, motion, force=True)
    return entries


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)


def synth_corpus(out_dir: str | os.PathLike, sequences: int, seed: int = 0, workers: int = 1, force: bool = False,
                 progress: Callable[[int, int], None] | None = None) -> Path:
    """Write a corpus of `sequences` sequences into `out_dir` and its index.json; returns the
    index path. Sequences already there with the same seed are kept (resume); a folder holding
    a corpus of another seed is only overwritten with `force`. workers > 1 uses processes.
    progress(done, total) is called after each sequence."""
    if sequences < 1:
        raise HoigenError(f"--sequences must be at least 1, got {sequences}.")
    out_dir = check_out_dir(out_dir)
    index_path = out_dir / INDEX_FILE
    if index_path.is_file() and not force:
        try:
            old = json.loads(index_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
            old = {}
        if not isinstance(old, dict):
            old = {}
        if old.get("seed") not in (None, int(seed)):
            raise OutputExistsError(f"{out_dir} holds a corpus made with seed {old.get('seed')}; pass --force to "
                                    "replace it or choose another --out.")
    make_out_dir(out_dir)
    remove_stale_temps(out_dir)  # left by a run that was killed
    done: dict[int, list[dict]] = {}
    todo = []
    for i in range(sequences):
        entries = None if force else _existing_entries(out_dir, i, seed)
        if entries is None:
            todo.append(i)
        else:
            done[i] = entries
    count = len(done)
    if progress:
        progress(count, sequences)
    jobs = [(str(out_dir), i, int(seed)) for i in todo]
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker) as pool:
            for i, entries in zip(todo, pool.map(_work, jobs, chunksize=1)):
                done[i] = entries
                count += 1
                if progress:
                    progress(count, sequences)
    else:
        for i, job in zip(todo, jobs):
            done[i] = _work(job)
            count += 1
            if progress:
                progress(count, sequences)
    items = [e for i in range(sequences) for e in done[i]]
    index = {"version": CORPUS_VERSION, "motion_version": MOTION_FILE_VERSION, "seed": int(seed),
             "num_sequences": sequences, "fps": FPS, "sequences": items,
             "splits": corpus_splits(items, int(seed))}
    write_text(index_path, json.dumps(index, indent=1) + "\n", force=True)
    return index_path
