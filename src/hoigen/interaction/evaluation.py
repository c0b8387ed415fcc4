"""The motion-model rows of the evaluation tables (`hoigen eval interaction` / `navigation`):
windows sampled by a diffusion model from the conditions of held-out windows.

`sample_windows(stage, gt, starts, seed)` returns, per window start of the ground-truth Sequence
`gt`, one WINDOW_FRAMES-frame Sequence in the world, sampled from that window's conditions as the
model was trained on them (first pose, object start and end pose, waypoints every 30 frames,
object BPS, action text for CoarseNet; first pose, waypoints with facing for the navigation
model), DDIM 50 with the conditions hard-masked. Stages:

- "CNet": CoarseNet alone. It makes no fingers, so the hands are held flat (the rest pose).
- "navigation": the navigation model on locomotion windows.
- "C+RNet", "C+R+FNet": need the interaction pipeline that chains CoarseNet, the grasp
  optimizer, RefineNet and FingerNet (issue 14); `unavailable` says so until it exists.

Models are the shipped ones unless `use_models(coarse=FOLDER, nav=FOLDER)` names others.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from hoigen.data.sequence import Sequence

SAMPLER = ("ddim", 50)
STAGE_MODELS = {"CNet": "coarse", "navigation": "nav"}
TABLE_MODELS = {"interaction": "coarse", "navigation": "nav"}  # the model each table's model row samples
PIPELINE_STAGES = ("C+RNet", "C+R+FNet")

_folders: dict[str, str] = {}
_loaded: dict[str, object] = {}


def use_models(**folders: str | os.PathLike | None) -> None:
    """Sample with these checkpoint folders (keys: coarse, nav) instead of the shipped models; a
    folder that holds another model is refused in one sentence (CheckpointError)."""
    from hoigen.diffusion.checkpoint import CheckpointError, read_config

    for name, folder in folders.items():
        if folder is None:
            continue
        if name not in STAGE_MODELS.values():
            raise ValueError(f"no evaluation stage uses a {name!r} model")
        got = read_config(folder).get("model")
        if got != name:
            raise CheckpointError(f"{folder} holds a {got} model; the evaluation samples a {name} model there.")
        _folders[name] = str(folder)
        _loaded.pop(name, None)


def unavailable(stage: str) -> str | None:
    """Why `stage` cannot be sampled here, or None when it can."""
    from hoigen.diffusion.api import shipped_models

    if stage in PIPELINE_STAGES:
        return "needs the interaction pipeline (CoarseNet, grasp optimization, RefineNet, FingerNet; issue 14)"
    if stage not in STAGE_MODELS:
        return f"unknown stage {stage}"
    name = STAGE_MODELS[stage]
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


def _coarse(gt: Sequence, starts, seed: int) -> list[Sequence]:
    from hoigen.data import features as F
    from hoigen.data.bps import SurfaceIndex, basis_points, bps_deltas

    model = _model("coarse")
    ws = _windows(gt, starts)
    known = np.stack([F.interaction_features(w.seq) for w in ws])
    index, basis = SurfaceIndex(gt.object_mesh), basis_points()
    geometry = (np.stack([bps_deltas(index, w.seq.object_rot[0], basis) for w in ws]).astype(np.float32),
                np.stack([w.seq.object_trans[0] for w in ws]).astype(np.float32))  # as the feature cache's
    text = np.repeat(_text(gt.text, model.denoiser.config.text_dim)[None], len(ws), 0)
    x = model.sample(known, text=text, geometry=geometry, scheduler=SAMPLER[0], steps=SAMPLER[1], seed=seed)
    return [_in_world(F.decode_interaction(x[k]), w, gt) for k, w in enumerate(ws)]


def _navigation(gt: Sequence, starts, seed: int) -> list[Sequence]:
    from hoigen.data import features as F

    model = _model("nav")
    ws = _windows(gt, starts)
    known = np.stack([F.navigation_features(w.seq) for w in ws])
    x = model.sample(known, scheduler=SAMPLER[0], steps=SAMPLER[1], seed=seed)
    return [_in_world(F.decode_navigation(x[k]), w, gt) for k, w in enumerate(ws)]


def sample_windows(stage: str, gt: Sequence, starts, seed: int) -> list[Sequence]:
    """One sampled Sequence (WINDOW_FRAMES frames, world coordinates) per window start of `gt`."""
    reason = unavailable(stage)
    if reason:
        raise ValueError(f"{stage} cannot be sampled: {reason}")
    starts = [int(s) for s in starts]
    if not starts:
        return []
    return _coarse(gt, starts, seed) if stage == "CNet" else _navigation(gt, starts, seed)
