"""Statistics of a corpus folder: counts, durations, contact ratios, and the quality figures of
metrics.motion_quality and the naturalness figures of metrics.naturalness over its sequences
(worst case and mean), with the bounds they must meet.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from hoigen.data.synth import INDEX_FILE
from hoigen.errors import HoigenError
from hoigen.io import jsontext
from hoigen.metrics.bounds import NATURALNESS_BOUNDS, QUALITY_BOUNDS, meets_bound
from hoigen.usertext import plain

# A point further than this outside an object's bounding sphere cannot touch it; its signed
# distance is then bounded from below instead of computed (penetration and contact-frame gaps,
# which is all the quality figures use, come out the same).
FAR_MARGIN_M = 0.05
POINT_QUANTUM_M = 5e-5  # points are measured on a 50 um grid
def fast_signed_distance(mesh, points: np.ndarray) -> np.ndarray:
    """Signed distance (positive outside) like scene.mesh.signed_distance (points snapped to a
    POINT_QUANTUM_M grid) within FAR_MARGIN_M of the mesh's bounding sphere, and a positive
    lower bound beyond it."""
    from hoigen.scene.mesh import signed_distance

    lo, hi = mesh.bounds
    centre, radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
    pts = np.asarray(points, dtype=float)
    out = np.linalg.norm(pts - centre, axis=-1) - radius
    near = out < FAR_MARGIN_M
    if near.any():
        # A held hand sits still in the object's frame: its points repeat from frame to frame,
        # so each distinct point (to POINT_QUANTUM_M) is measured once.
        q = np.round(pts[near] / POINT_QUANTUM_M).astype(np.int64)
        uniq, inverse = np.unique(q, axis=0, return_inverse=True)
        out[near] = signed_distance(mesh, uniq * POINT_QUANTUM_M)[inverse.reshape(-1)]
    return out


def load_index(corpus_dir: str | os.PathLike) -> dict:
    path = Path(corpus_dir) / INDEX_FILE
    if not path.is_file():
        raise HoigenError(f"{path} not found; make a corpus with `hoigen data synth --out {corpus_dir}` first.")
    try:
        index = jsontext.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise HoigenError(f"{plain(path)} could not be read ({plain(err, 80)}); re-run `hoigen data synth`.") from None
    problem = _index_problem(index)
    if problem:
        raise HoigenError(f"{plain(path)} is not a corpus index ({problem}); re-run `hoigen data synth --out "
                          f"{plain(corpus_dir)}`.")
    return index


# What every entry of index.json "sequences" holds, and the type each must have.
_ENTRY_FIELDS = {"id": str, "file": str, "kind": str, "duration_s": (int, float)}


def _index_problem(index) -> str | None:
    """Why a parsed index.json is not a corpus index, or None."""
    if not isinstance(index, dict):
        return "it is not a JSON object"
    entries = index.get("sequences")
    if not isinstance(entries, list):
        return "\"sequences\" is not a list"
    for k, e in enumerate(entries):
        if not isinstance(e, dict):
            return f"sequences[{k}] is not an object"
        for key, kind in _ENTRY_FIELDS.items():
            if isinstance(e.get(key), bool) or not isinstance(e.get(key), kind):
                return f"sequences[{k}].{key} is missing or not a {'number' if key == 'duration_s' else 'string'}"
        if e["kind"] == "interaction" and not isinstance(e.get("category"), str):
            return f"sequences[{k}].category is missing"
        if Path(e["file"]).is_absolute() or ".." in Path(e["file"]).parts:
            return f"sequences[{k}].file is not a file name inside the corpus folder"
    return None


def _motion_scene(motion, scene=None):
    """The scene a motion happens in: `scene`, else the one a corpus motion carries in its meta
    (None when neither is there)."""
    from hoigen.scene import parse_scene

    if scene is None and motion.meta.get("scene"):
        scene = parse_scene(motion.meta["scene"], check_geometry=False)
    return scene


def sequence_naturalness(motion, body=None, scene=None):
    """metrics.naturalness.motion_naturalness of one motion; scene defaults to the one a corpus
    motion carries in its meta."""
    from hoigen.io.rundir import body_for_motion
    from hoigen.metrics.naturalness import motion_naturalness

    return motion_naturalness(motion, body or body_for_motion(motion), _motion_scene(motion, scene))


def naturalness_checks(nat) -> dict[str, dict]:
    """Per naturalness figure: value (None when not measured: nothing held, no walking), bound
    ("" for a figure without one), ok (a figure that was not measured is not failed) and where
    (Naturalness.where's dict, {} when there is nothing to point at)."""
    out = {}
    for name, v in nat.figures().items():
        measured = math.isfinite(v)
        bound = NATURALNESS_BOUNDS.get(name)
        out[name] = {"value": v if measured else None, "bound": " ".join(map(str, bound)) if bound else "",
                     "ok": bool(bound is None or not measured or meets_bound(name, v)),
                     "where": nat.where.get(name, {})}
    return out


def sequence_quality(motion, body=None, scene=None, goals=None):
    """metrics.motion_quality of one motion plus the penetration over the frames a hand is
    labelled in contact (the bound's figure). scene / goals ({name: {"position", "yaw" deg}})
    default to those a corpus motion carries in its meta."""
    from hoigen.io.rundir import body_for_motion
    from hoigen.metrics.contact import hand_object_distances, motion_quality
    from hoigen.scene import object_geometry

    body = body or body_for_motion(motion)
    meta = motion.meta
    geoms = {}
    if motion.object_names:
        scene = _motion_scene(motion, scene)
    if scene is not None and motion.object_names:
        geoms = {n: object_geometry(scene, n) for n in motion.object_names}
    goals = meta.get("goals") if goals is None else goals
    goals = {n: (np.asarray(g["position"], float), math.radians(g["yaw"]))
             for n, g in (goals or {}).items() if n in motion.object_names}
    q = motion_quality(motion, body, geoms, goals=goals, signed_distance_fn=fast_signed_distance)
    pen = 0.0
    held = motion.contacts[:, :2] > 0.5
    if held.any() and geoms:
        from hoigen.body.hand import hand_points, hand_points_world

        joints, G = body.fk(motion.trans.astype(float), motion.root_orient.astype(float),
                            motion.pose_body.astype(float), motion.pose_hand.astype(float))
        # The bound is about the object in hand: take each frame's object from the interaction
        # segments (a motion without them is checked against every object).
        held_object = np.full(len(held), "", dtype=object)
        for seg in motion.segments or []:
            if seg.get("kind") == "interaction" and seg.get("object") in geoms:
                held_object[seg["frames"][0]:seg["frames"][1]] = seg["object"]
        checked = set(held_object) - {""}
        for c, side in enumerate(("left", "right")):
            hp = hand_points(body, side)
            for n, g in geoms.items():
                mask = held[:, c] & ((held_object == n) if checked else True)
                frames = np.flatnonzero(mask)
                if not len(frames):
                    continue
                pts = hand_points_world(hp, joints[frames], G[frames])
                i = motion.object_names.index(n)
                p, _ = hand_object_distances(pts, hp.palm.cpu().numpy(), g.mesh, motion.object_trans[i, frames].astype(float),
                                             motion.object_rot[i, frames].astype(float), fast_signed_distance)
                pen = max(pen, float(p.max()))
    return q, pen


def quality_figures(q, contact_penetration_m: float) -> dict[str, float]:
    """The issue's bound figures (QUALITY_BOUNDS keys) from a MotionQuality and the in-contact penetration."""
    return {
        "foot_slide_m_per_contact_frame": q.foot_slide_m_per_contact_frame,
        "min_foot_height_m": q.min_foot_height_m,
        "contact_penetration_max_m": contact_penetration_m,
        "contact_gap_max_m": q.contact_gap_max_m,
        "resting_error_max_m": q.resting_error_max_m,
        "goal_position_error_max_m": max([v[0] for v in q.goal_errors.values()], default=float("nan")),
        "goal_yaw_error_max_deg": max([v[1] for v in q.goal_errors.values()], default=float("nan")),
        "unheld_object_frames": sum(len(v) for v in q.unheld_object_motion.values()),
        "joint_speed_violations": len(q.joint_speed_violations),
        "angular_speed_violations": len(q.angular_speed_violations),
    }


def corpus_stats(corpus_dir: str | os.PathLike, quality: bool = True, limit: int | None = None,
                 progress=None) -> dict:
    """Counts per kind and category, durations, contact ratios and (quality=True) the quality
    figures over the first `limit` interaction / locomotion sequences (all by default)."""
    from hoigen.io.motion import load_motion

    corpus_dir = Path(corpus_dir)
    index = load_index(corpus_dir)
    entries = index.get("sequences", [])
    kinds: dict[str, int] = {}
    cats: dict[str, int] = {}
    dur: dict[str, list[float]] = {}
    for e in entries:
        kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
        dur.setdefault(e["kind"], []).append(float(e["duration_s"]))
        if e["kind"] == "interaction":
            cats[e["category"]] = cats.get(e["category"], 0) + 1
    out: dict = {
        "folder": str(corpus_dir), "seed": index.get("seed"), "sequences": index.get("num_sequences"),
        "files": len(entries), "kinds": kinds, "categories": dict(sorted(cats.items())),
        "duration_s": {k: {"total": round(sum(v), 1), "mean": round(float(np.mean(v)), 2),
                           "min": round(min(v), 2), "max": round(max(v), 2)} for k, v in dur.items()},
    }
    main = [e for e in entries if e["kind"] in ("interaction", "locomotion")]
    if limit is not None:
        main = main[:limit]
    hand_frames = foot_frames = frames = 0
    figures: dict[str, list[float]] = {k: [] for k in QUALITY_BOUNDS}
    natural: dict[str, list[float]] = {}
    failing, natural_failing = [], []
    for k, e in enumerate(main):
        motion = load_motion(corpus_dir / e["file"])
        c = motion.contacts > 0.5
        frames += len(c)
        hand_frames += int(c[:, :2].any(axis=1).sum())
        foot_frames += int(c[:, 2:].any(axis=1).sum())
        if quality:
            f = quality_figures(*sequence_quality(motion))
            # (a figure not measured — NaN: no object in a locomotion sequence — meets no bound
            # and breaks none)
            bad = [name for name, v in f.items() if math.isfinite(float(v)) and not meets_bound(name, v)]
            if bad:
                failing.append({"id": e["id"], "bounds": bad})
            for name, v in f.items():
                figures[name].append(float(v))
            checks = naturalness_checks(sequence_naturalness(motion))
            bad = [name for name, c in checks.items() if not c["ok"]]
            if bad:
                natural_failing.append({"id": e["id"], "bounds": bad,
                                        "where": {n: checks[n]["where"] for n in bad if checks[n]["where"]}})
            for name, c in checks.items():
                natural.setdefault(name, []).append(float("nan") if c["value"] is None else c["value"])
        if progress:
            progress(k + 1, len(main))
    out["contact_ratio"] = {"hands": round(hand_frames / max(frames, 1), 3),
                            "feet": round(foot_frames / max(frames, 1), 3)}
    if quality:
        out["quality"] = {}
        for name, vals in figures.items():
            v = np.asarray([x for x in vals if math.isfinite(x)])
            op, bound = QUALITY_BOUNDS[name]
            worst = (float(v.min()) if op == ">" else float(v.max())) if len(v) else float("nan")
            out["quality"][name] = {"worst": worst, "mean": float(v.mean()) if len(v) else float("nan"),
                                    "bound": f"{op} {bound}", "ok": bool(len(v) == 0 or meets_bound(name, worst))}
        out["quality_sequences"] = len(main)
        out["failing"] = failing
        out["naturalness"] = {}
        for name, vals in natural.items():
            v = np.asarray([x for x in vals if math.isfinite(x)])
            worst = float(v.max()) if len(v) else float("nan")
            bound = NATURALNESS_BOUNDS.get(name)
            out["naturalness"][name] = {
                "worst": worst, "mean": float(v.mean()) if len(v) else float("nan"),
                "bound": " ".join(map(str, bound)) if bound else "", "measured": len(v),
                "ok": bool(bound is None or len(v) == 0 or meets_bound(name, worst))}
        out["naturalness_failing"] = natural_failing
    return out
