"""The `synthesize` stage: plan.json + scene → motion.npz (DESIGN §3), alternating navigation and
interaction over the plan's steps.

The "procedural" generator follows each step with the procedural blocks: walk along the step's
approach_path to a standing point facing the object, grasp and lift it, carry it along the
carry_path and put it down exactly at the goal pose, release, step away. Objects that a step
does not move stay exactly where the last step left them.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from hoigen import __version__
from hoigen.errors import HoigenError, PlanError, SceneError
from hoigen.io.atomic import check_writable

PLAN_FILE = "plan.json"
SCENE_FILE = "scene.json"
MOTION_FILE = "motion.npz"
GENERATORS = ("procedural",)


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _load_plan(path: Path) -> dict:
    if not path.is_file():
        raise PlanError(f"{path} not found; run `hoigen plan --out {path.parent}` first or pass the "
                        "folder that holds plan.json.")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise PlanError(f"plan file {path} could not be read ({err}); re-run `hoigen plan`.") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("steps"), list):
        raise PlanError(f"plan file {path} has no list of steps; re-run `hoigen plan`.")
    return doc


def _pose(entry, where: str) -> tuple[np.ndarray, float]:
    try:
        pos = np.asarray(entry["position"], dtype=float)
        yaw = math.radians(float(entry["yaw"]))
    except (KeyError, TypeError, ValueError):
        raise PlanError(f"{where} needs a position [x, y, z] and a yaw in degrees; re-run `hoigen plan`.") from None
    if pos.shape != (3,) or not np.isfinite(pos).all() or not math.isfinite(yaw):
        raise PlanError(f"{where} needs a position [x, y, z] and a yaw in degrees; re-run `hoigen plan`.")
    return pos, yaw


def _path(step: dict, key: str, where: str) -> np.ndarray | None:
    pts = step.get(key)
    if pts is None:
        return None
    arr = np.asarray(pts, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 1 or not np.isfinite(arr).all():
        raise PlanError(f"{where}.{key} must be a list of [x, y] points; re-run `hoigen plan`.")
    return arr


def find_scene_file(plan_dir: Path, scene_path=None) -> Path:
    """The scene of a plan folder: `scene_path` if given, else PLAN_DIR/scene.json."""
    path = Path(scene_path) if scene_path is not None else plan_dir / SCENE_FILE
    if not path.is_file():
        raise SceneError(f"no scene file {path}; copy the scene the plan was made in there as "
                         f"{SCENE_FILE} or pass --scene.")
    return path


def synthesize(plan_dir: str | os.PathLike, generator: str = "procedural", out: str | os.PathLike | None = None,
               seed: int = 0, force: bool = False, *, scene_path: str | os.PathLike | None = None,
               body=None) -> Path:
    """Turn PLAN_DIR/plan.json (and the scene beside it) into a motion file; returns its path.

    out: motion file (default PLAN_DIR/motion.npz); an existing file is only replaced with
    `force`. seed: varies walking style and speeds. scene_path: the scene (default
    PLAN_DIR/scene.json). body: a BodyModel (default: the default body).
    """
    plan_dir = Path(plan_dir)
    if plan_dir.is_file():
        plan_path, plan_dir = plan_dir, plan_dir.parent
    else:
        plan_path = plan_dir / PLAN_FILE
    out = Path(out) if out is not None else plan_dir / MOTION_FILE
    check_writable(out, force)
    if generator not in GENERATORS:
        raise HoigenError(f"generator {generator!r} is not available; choose one of {', '.join(GENERATORS)}.")
    t0 = time.perf_counter()
    plan = _load_plan(plan_path)
    scene_file = find_scene_file(plan_dir, scene_path)
    from hoigen.scene import load_scene

    scene = load_scene(scene_file)
    motion, timings = synthesize_procedural(plan, scene, seed=seed, body=body)
    timings["total_s"] = round(time.perf_counter() - t0, 3)
    try:
        scene_ref = os.path.relpath(scene_file.resolve(), out.resolve().parent)
    except ValueError:  # another drive
        scene_ref = str(scene_file.resolve())
    motion.meta.update({
        "generator": generator,
        "seed": int(seed),
        "hoigen_version": __version__,
        "planner": plan.get("llm", {}),
        "instruction": plan.get("instruction"),
        "timings": timings,
        "input_hashes": {"plan.json": _sha256(plan_path), "scene.json": _sha256(scene_file)},
        "scene_path": scene_ref,
    })
    from hoigen.io.motion import save_motion

    return save_motion(out, motion, force=force)


# Objects flatter than this (a yoga mat) can be stood on; they are not in the way.
STEP_ON_HEIGHT_M = 0.05


def _furniture(scene, poses: dict, exclude: str):
    """Union (shapely, world) of the floor footprints of every object but `exclude` at its
    current pose: where the person cannot stand."""
    import shapely

    from hoigen.scene import object_geometry

    parts = []
    for o in scene.objects:
        if o.name == exclude:
            continue
        geom = object_geometry(scene, o.name)
        if geom.height < STEP_ON_HEIGHT_M:
            continue
        t, yaw = poses[o.name]
        parts.append(geom.footprint(t, yaw))
    return shapely.union_all(parts) if parts else None


def synthesize_procedural(plan: dict, scene, seed: int = 0, body=None):
    """(Motion, stage timings) for a parsed plan in a loaded Scene with the procedural generator."""
    from hoigen.body.skeleton import default_body
    from hoigen.io.motion import motion_from_params
    from hoigen.procedural.clip import concat, scene_object_tracks
    from hoigen.procedural.posture import standing_state
    from hoigen.procedural.sequence import ObjectInfo, hand_contact_phases, interaction_sequence
    from hoigen.scene import object_geometry

    body = body or default_body()
    rng = np.random.default_rng(seed)
    names = scene.object_names
    poses = {o.name: (np.asarray(o.position, float), math.radians(o.yaw)) for o in scene.objects}
    start = standing_state(body, np.asarray(scene.human.position, float), scene.human.yaw_rad)
    room = scene.room.outline()
    parts, segments, timings = [start], [], {"steps_s": []}
    length = 1
    for k, step in enumerate(plan["steps"]):
        where = f"plan step {k}"
        if not isinstance(step, dict) or not isinstance(step.get("object"), str):
            raise PlanError(f"{where} has no object name; re-run `hoigen plan`.")
        name = step["object"]
        if name not in poses:
            raise PlanError(f"{where} moves {name!r}, which is not in the scene {scene.label}; plan in the "
                            "same scene.")
        geom = object_geometry(scene, name)
        if geom.static:
            raise PlanError(f"{where} moves {name!r}, which the scene marks static; re-plan without it.")
        goal_t, goal_yaw = _pose(step.get("goal"), f"{where}.goal")
        cur_t, cur_yaw = poses[name]
        keep_out = _furniture(scene, poses, exclude=name)
        t_step = time.perf_counter()
        try:
            res = interaction_sequence(body, parts[-1], ObjectInfo.from_geometry(geom), cur_t, cur_yaw, goal_t,
                                       goal_yaw, approach_path=_path(step, "approach_path", where),
                                       carry_path=_path(step, "carry_path", where), rng=rng,
                                       start_keep_out=keep_out, goal_keep_out=keep_out, room=room)
        except ValueError as err:
            raise PlanError(f"{where}: the {name} cannot be handled ({err}).") from None
        timings["steps_s"].append(round(time.perf_counter() - t_step, 3))
        offset = length - 1
        a, b = res.navigation
        c, d = res.interaction
        segments.append({"kind": "navigation", "frames": [length if k else 0, offset + b], "object": name,
                         "step": k})
        segments.append({
            "kind": "interaction", "frames": [offset + c, offset + d], "object": name, "step": k,
            "action": step.get("action", ""), "grasp": res.grasp.style,
            "contact_phases": hand_contact_phases(res, offset),
            "phases": [{"name": p["name"], "frames": [offset + p["start"], offset + p["end"]]} for p in res.phases],
        })
        parts.append(res.clip)
        length += res.clip.num_frames - 1
        poses[name] = (goal_t, goal_yaw)
    clip = concat(parts)
    obj_t, obj_R = scene_object_tracks(clip, scene.objects)
    meta = {"body": {"name": body.name, "proportions": dict(body.proportions)}}
    motion = motion_from_params(body, clip.trans, clip.root_orient, clip.pose_body, clip.pose_hand, clip.contacts,
                                names, obj_t, obj_R, segments=segments, meta=meta)
    return motion, timings
