"""The motion-model rows of the evaluation tables (`hoigen eval interaction` / `navigation`):
windows sampled by a diffusion model from the conditions of held-out windows.

`sample_windows(stage, gt, starts, seed)` returns, per window start of the ground-truth Sequence
`gt`, one WINDOW_FRAMES-frame Sequence in the world, sampled from that window's conditions as the
model was trained on them (first pose, object start and end pose, waypoints every 30 frames,
object BPS, action text for CoarseNet; first pose, waypoints with facing for the navigation
model), DDIM 50 with the conditions hard-masked. Stages:

- "CNet": CoarseNet alone. It makes no fingers, so the hands are held flat (the rest pose).
- "navigation": the navigation model on locomotion windows.
- "C+RNet", "C+R+FNet": the interaction module (hoigen.interaction.pipeline) on each window:
  CoarseNet's sample (the CNet row's) -> the window's contact span from its hand-contact
  labels -> RefineNet with the span, the grasp's wrist poses and the object still outside
  contact -> post-processing (object path, hands attached to the grasp, feet planted) -> the
  fingers blended between rest and grasp pose (C+RNet) or by FingerNet (C+R+FNet). One grasp per
  held-out sequence: the rule grasp of the sequence's style and hand (as the plan gives them to
  the generator), optimized from CoarseNet's average wrist poses in the object frame over every
  window's predicted contact. Nothing of the ground truth is read beyond the CNet conditions,
  the grasp style and hand.

Models are the shipped ones unless `use_models(coarse=FOLDER, refine=FOLDER, finger=FOLDER,
nav=FOLDER)` names others.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from hoigen.conventions import WINDOW_FRAMES
from hoigen.data.sequence import Sequence

SAMPLER = ("ddim", 50)
STAGE_MODELS = {"CNet": ("coarse",), "navigation": ("nav",), "C+RNet": ("coarse", "refine"),
                "C+R+FNet": ("coarse", "refine", "finger")}
TABLE_MODELS = {"interaction": "coarse", "navigation": "nav"}  # the model each table's model row samples
PIPELINE_STAGES = ("C+RNet", "C+R+FNet")
MODEL_NAMES = ("coarse", "refine", "finger", "nav")
# A window's contact span: the hands' predicted runs at least this long; without one, the frames
# where CoarseNet's object is this far from both its start and its end pose (it moves there).
MIN_SPAN_FRAMES = 4
MOVED_M = 0.01

_folders: dict[str, str] = {}
_loaded: dict[str, object] = {}


def use_models(**folders: str | os.PathLike | None) -> None:
    """Sample with these checkpoint folders (keys: coarse, nav) instead of the shipped models; a
    folder that holds another model is refused in one sentence (CheckpointError)."""
    from hoigen.diffusion.checkpoint import CheckpointError, read_config

    for name, folder in folders.items():
        if folder is None:
            continue
        if name not in MODEL_NAMES:
            raise ValueError(f"no evaluation stage uses a {name!r} model")
        got = read_config(folder).get("model")
        if got != name:
            raise CheckpointError(f"{folder} holds a {got} model; the evaluation samples a {name} model there.")
        _folders[name] = str(folder)
        _loaded.pop(name, None)


def unavailable(stage: str) -> str | None:
    """Why `stage` cannot be sampled here, or None when it can."""
    from hoigen.diffusion.api import shipped_models

    if stage not in STAGE_MODELS:
        return f"unknown stage {stage}"
    for name in STAGE_MODELS[stage]:
        if name not in _folders and name not in shipped_models():
            return f"the {name} model is not installed (train one with `hoigen train {name}`)"
    return None


def _model(name: str):
    from hoigen.diffusion.api import load

    if name not in _loaded:
        _loaded[name] = load(_folders.get(name, name))
    return _loaded[name]


def _text(text: str, dim: int) -> np.ndarray:
    if not text or not dim:
        return np.zeros(dim, np.float32)
    from hoigen.data.text import embed_minilm

    return np.asarray(embed_minilm([text])[0], np.float32)


def _windows(gt: Sequence, starts) -> list:
    from hoigen.data.windows import windows

    by_start = {w.start: w for w in windows(gt)}
    missing = [s for s in starts if s not in by_start]
    if missing:
        raise ValueError(f"{gt.name} has no windows starting at frames {missing}")
    return [by_start[s] for s in starts]


def _in_world(decoded: Sequence, w, gt: Sequence) -> Sequence:
    from hoigen.data.windows import to_world

    keep = {f: getattr(gt, f) for f in ("text", "object_name", "object_category", "object_mesh", "kind", "source",
                                        "split", "fps", "hands", "betas", "body")}
    return to_world(dataclasses.replace(decoded, name=f"{gt.name}@{w.start}", **keep), w.frame)


_memo: dict = {}  # the CoarseNet samples (and pipeline windows) of the last sequence asked for


def _coarse_samples(gt: Sequence, starts, seed: int) -> dict:
    """{"windows": ground-truth windows, "x": CoarseNet's samples (B, L, 214), feature units}, made
    once per (sequence, starts, seed) for the CNet row and the pipeline rows."""
    from hoigen.data import features as F
    from hoigen.data.bps import SurfaceIndex, basis_points, bps_deltas

    key = (gt.name, tuple(starts), int(seed), _folders.get("coarse"))
    if _memo.get("key") == key:
        return _memo
    model = _model("coarse")
    ws = _windows(gt, starts)
    known = np.stack([F.interaction_features(w.seq) for w in ws])
    index, basis = SurfaceIndex(gt.object_mesh), basis_points()
    geometry = (np.stack([bps_deltas(index, w.seq.object_rot[0], basis) for w in ws]).astype(np.float32),
                np.stack([w.seq.object_trans[0] for w in ws]).astype(np.float32))  # as the feature cache's
    text = np.repeat(_text(gt.text, model.denoiser.config.text_dim)[None], len(ws), 0)
    x = model.sample(known, text=text, geometry=geometry, scheduler=SAMPLER[0], steps=SAMPLER[1], seed=seed)
    _memo.clear()
    _memo.update(key=key, windows=ws, x=x, text=text[0])
    return _memo


def _coarse(gt: Sequence, starts, seed: int) -> list[Sequence]:
    from hoigen.data import features as F

    got = _coarse_samples(gt, starts, seed)
    return [_in_world(F.decode_interaction(got["x"][k]), w, gt) for k, w in enumerate(got["windows"])]


# --- the interaction module on held-out windows (C+RNet, C+R+FNet) -------------------------------


def window_span(labels: np.ndarray, sides, obj_t: np.ndarray) -> tuple[int, int] | None:
    """[first, end) of the hands' contact in one sampled window: per grasping hand its longest
    predicted run (labels (L, 4), cleaned of flickers) of at least MIN_SPAN_FRAMES, the median
    ends over the hands; where no hand has one but CoarseNet's object (obj_t (L, 3)) moves, the
    frames where it is away from both its start and its end; None when neither."""
    from hoigen.interaction.motion import clean_labels, runs

    starts, ends = [], []
    for side in sides:
        col = 0 if side == "left" else 1
        found = [r for r in runs(clean_labels(np.asarray(labels)[:, col], 3)) if r[1] - r[0] >= MIN_SPAN_FRAMES]
        if found:
            a, b = max(found, key=lambda r: r[1] - r[0])
            starts.append(a)
            ends.append(b)
    if starts:
        return int(np.median(starts)), int(np.median(ends))
    t = np.asarray(obj_t, float)
    if np.linalg.norm(t[-1] - t[0]) < MOVED_M:
        return None
    away = (np.linalg.norm(t - t[0], axis=1) > MOVED_M) & (np.linalg.norm(t - t[-1], axis=1) > MOVED_M)
    idx = np.flatnonzero(away)
    if len(idx) == 0:  # a jump between two frames: the hands hold it across the jump
        idx = np.flatnonzero(np.linalg.norm(t - t[0], axis=1) > MOVED_M)[:1]
        idx = np.array([max(idx[0] - 1, 0), idx[0]])
    a, b = int(idx[0]), int(idx[-1]) + 1
    if b - a < MIN_SPAN_FRAMES:
        a, b = max(0, b - MIN_SPAN_FRAMES), min(len(t), max(b, MIN_SPAN_FRAMES))
    return a, b


def _object_info(gt: Sequence, motion, entry):
    """The held-out object as the interaction module needs it (procedural.sequence.ObjectInfo):
    from the corpus scene when the motion is given, else from the sequence's own mesh."""
    from hoigen.procedural.sequence import ObjectInfo

    if motion is not None and entry is not None and isinstance(motion.meta.get("scene"), dict):
        from hoigen.scene import object_geometry, parse_scene

        scene = parse_scene(motion.meta["scene"], check_geometry=False)
        return ObjectInfo.from_geometry(object_geometry(scene, entry["object"]))
    mesh = gt.object_mesh
    b = np.asarray(mesh.bounds, float)
    return ObjectInfo(gt.object_name or "object", gt.object_category or "object", b[1] - b[0], mesh)


def _mean_pose(poses: list) -> tuple[np.ndarray, np.ndarray]:
    """The average of wrist poses [(R, t), ...]: mean position, rotation projected from the mean matrix."""
    from hoigen.geometry.rotations import nearest_rotation

    return nearest_rotation(np.mean([R for R, _ in poses], 0)), np.mean([t for _, t in poses], 0)


def _sequence_grasp(body, gt: Sequence, info, decoded, spans, style: str, sides):
    """The one grasp of a held-out sequence: the rule grasp of `style` and `sides` for the
    object as it stands at the first frame, seen from where the person starts; then the grasp
    optimizer's, started from CoarseNet's average wrists over the windows' contact spans."""
    import math

    from hoigen.grasp.provider import GraspRequest, make_grasp_provider
    from hoigen.interaction.pipeline import _optimized, mean_wrists
    from hoigen.procedural.sequence import toward_local

    R0 = np.asarray(gt.object_rot[0], float)
    yaw = math.atan2(R0[1, 0], R0[0, 0])  # an upright object's yaw
    toward = toward_local(gt.object_trans[0], yaw, gt.trans[0, :2])
    request = GraspRequest(info.mesh, info.size, info.category, toward, object_z_m=float(gt.object_trans[0, 2]),
                           support_z_m=info.support_z_m, sdf=info.sdf, style=style,
                           side=sides[0] if style == "one_hand" else None)
    grasp = make_grasp_provider("rule").grasp(body, request)
    wrists: dict[str, list] = {s: [] for s in grasp.sides}
    for (clip, t, R, _), span in zip(decoded, spans):
        if span is None or span[1] - span[0] < 2:
            continue
        for side, pose in mean_wrists(body, clip, t, R, span, grasp.sides).items():
            wrists[side].append(pose)
    if not all(wrists.values()):
        return grasp
    starts = {s: _mean_pose(p) for s, p in wrists.items()}
    return _optimized(body, grasp, make_grasp_provider("optimized"), request, starts)


def _window_script(w, span, n: int):
    """A one-window Script of the conditions only: the pelvis xy at frame 0 and the waypoint
    frames (linear between them), the object at its start until the last frame, its end pose
    there; the span as the contact (lift and carry inside it, for the phase names)."""
    from hoigen.data.windows import to_world
    from hoigen.diffusion.models import waypoint_frames
    from hoigen.interaction.pipeline import Script

    world = to_world(w.seq, w.frame)
    keys = [0, *waypoint_frames(n)]
    f = np.arange(n)
    xy = np.stack([np.interp(f, keys, world.trans[keys, k]) for k in (0, 1)], -1)
    obj_t = np.repeat(world.object_trans[:1], n, 0)
    obj_R = np.repeat(world.object_rot[:1], n, 0)
    obj_t[-1], obj_R[-1] = world.object_trans[-1], world.object_rot[-1]
    a, b = span if span is not None else (n, n)
    q = max((b - a) // 4, 1)
    return Script(1, a, b, min(a + q, n - 1), max(b - q, 0), xy, np.zeros(n), obj_t, obj_R)


def _pipeline(gt: Sequence, starts, seed: int, motion=None, entry=None) -> dict[str, list[Sequence]]:
    """{"C+RNet": [...], "C+R+FNet": [...]}: the interaction module on each window (module doc)."""
    from hoigen.body.skeleton import default_body
    from hoigen.clip import Clip
    from hoigen.data.bps import SurfaceIndex, basis_points
    from hoigen.interaction.motion import calm, clip_sequence, despike, plant_feet, planted, smooth_path, smooth_rotations
    from hoigen.interaction.pipeline import Models, _decode, post_process, refine_conditions, with_fingers

    got = _coarse_samples(gt, starts, seed)
    if "pipeline" in got:
        return got["pipeline"]
    body = default_body(**(gt.body or {}))
    info = _object_info(gt, motion, entry)
    mesh = gt.object_mesh
    ws, x = got["windows"], got["x"]
    models = Models(_model("coarse"), _model("refine"), _model("finger"), SAMPLER[1])
    whole = Clip(np.asarray(gt.trans, float), np.asarray(gt.root_orient, float), np.asarray(gt.pose_body, float),
                 np.asarray(gt.pose_hand, float), np.asarray(gt.contacts, float))
    style = (entry or {}).get("grasp") or ("two_hand" if len(gt.hands) == 2 else "one_hand")
    sides = tuple((entry or {}).get("hands") or gt.hands or ("right",))
    firsts = [whole.frame(min(w.start, whole.num_frames - 1)) for w in ws]  # each window's given first pose
    decoded = [_decode(x[k], w.frame, firsts[k]) for k, w in enumerate(ws)]
    spans = [window_span(labels, sides, t) for _, t, _, labels in decoded]
    grasp = _sequence_grasp(body, gt, info, decoded, spans, style, sides)
    # RefineNet on every window of the sequence at once (one batch, as CoarseNet's).
    n = WINDOW_FRAMES
    index, basis = SurfaceIndex(mesh), basis_points()
    scripts = [_window_script(w, spans[k], n) for k, w in enumerate(ws)]
    conds = [refine_conditions(models.refine, body, firsts[k], (sc.obj_t[0], sc.obj_R[0]), sc, 0,
                               spans[k] if spans[k] is not None else (n, n), grasp, decoded[k][1:3], mesh, index, basis)
             for k, sc in enumerate(scripts)]
    xr = models.refine.sample(np.stack([c[0] for c in conds]), text=np.repeat(got["text"][None], len(ws), 0),
                              geometry=(np.stack([c[1][0] for c in conds]), np.stack([c[1][1] for c in conds])),
                              scheduler=SAMPLER[0], steps=SAMPLER[1], seed=seed + 100)
    out: dict[str, list[Sequence]] = {"C+RNet": [], "C+R+FNet": []}
    for k, w in enumerate(ws):
        first, span, script = firsts[k], spans[k], scripts[k]
        start, goal = (script.obj_t[0], script.obj_R[0]), (script.obj_t[-1], script.obj_R[-1])
        clip, t, R, _ = _decode(xr[k], conds[k][2], first)
        if span is None:  # no contact: the object stays, the body is smoothed and its feet planted
            t, R = np.repeat(start[0][None], n, 0), np.repeat(start[1][None], n, 0)
            clip = calm(body, despike(smooth_rotations(smooth_path(clip))))
            clip = plant_feet(body, clip, planted(body, clip))
            variants = {"C+RNet": clip, "C+R+FNet": clip}
        else:
            clip, t, R, _, feet = post_process(body, clip, t, R, span, start, goal, grasp, mesh)
            variants = {stage: with_fingers(models, body, clip, grasp, t, R, span, mesh, seed + k, learned, feet)
                        for stage, learned in (("C+RNet", False), ("C+R+FNet", True))}
        for stage, c in variants.items():
            c.contacts[:, :2] = 0.0
            if span is not None:
                for j, side in enumerate(("left", "right")):
                    if side in grasp.sides:
                        c.contacts[span[0]:span[1], j] = 1.0
            seq = clip_sequence(body, c, name=f"{gt.name}@{w.start}", obj=(t, R, mesh), text=gt.text)
            keep = {f: getattr(gt, f) for f in ("object_name", "object_category", "kind", "split", "fps", "hands",
                                                "betas", "body")}
            out[stage].append(dataclasses.replace(seq, source=f"{stage} ({SAMPLER[0]} {SAMPLER[1]})", **keep))
    got["pipeline"] = out
    return out


def _navigation(gt: Sequence, starts, seed: int) -> list[Sequence]:
    from hoigen.data import features as F

    model = _model("nav")
    ws = _windows(gt, starts)
    known = np.stack([F.navigation_features(w.seq) for w in ws])
    x = model.sample(known, scheduler=SAMPLER[0], steps=SAMPLER[1], seed=seed)
    return [_in_world(F.decode_navigation(x[k]), w, gt) for k, w in enumerate(ws)]


def sample_windows(stage: str, gt: Sequence, starts, seed: int, motion=None, entry=None) -> list[Sequence]:
    """One sampled Sequence (WINDOW_FRAMES frames, world coordinates) per window start of `gt`.
    motion, entry: the corpus motion and index entry of `gt`, when known (the pipeline rows read
    the object's catalog geometry, the grasp style and hands there)."""
    reason = unavailable(stage)
    if reason:
        raise ValueError(f"{stage} cannot be sampled: {reason}")
    starts = [int(s) for s in starts]
    if not starts:
        return []
    if stage in PIPELINE_STAGES:
        return _pipeline(gt, starts, seed, motion, entry)[stage]
    return _coarse(gt, starts, seed) if stage == "CNet" else _navigation(gt, starts, seed)
