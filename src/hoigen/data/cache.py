"""`hoigen data features`: precompute, for a corpus, every model's windows, features, condition
tensors (object BPS, FingerNet's hand-object condition, waypoints), text embeddings and the
training-split normalization statistics into one cache folder.

Folder: `interaction.npz` (CoarseNet's features (N, L, 214) and RefineNet's extra columns
`refine_extra` (N, L, 22), object BPS, `object_points` (N, 100, 3): object-frame surface samples
for RefineNet's wrist-object loss), `finger.npz`, `navigation.npz` (features (N, L, D)
float32, mask (N, L), split, sequence, start, text index and conditions), `texts.json` + `text_embeddings.npy`, `{model}_stats.npz/json`,
`bps/` (the per-(mesh, rotation) BPS cache) and `manifest.json` (corpus, splits, counts, sizes).
"""

from __future__ import annotations

import io
import json
import os
import shutil
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from hoigen.conventions import FPS
from hoigen.data.sequence import DataError, Sequence, read_index
from hoigen.errors import OutputExistsError

MODELS = ("interaction", "refine", "finger", "navigation")
FILES = ("interaction", "finger", "navigation")  # refine reads interaction.npz: features + refine_extra
INTERACTION_D = 214
MANIFEST = "manifest.json"
CACHE_VERSION = 1
FINGER_WINDOW_FRAMES = FPS + 1  # the corpus's finger clips: 1 s and the grasp (or release) frame
MIN_WALK_FRAMES = 30  # an interaction's walk shorter than this gives no navigation window
OBJECT_POINTS = 100  # object-frame surface samples per interaction window: RefineNet's wrist-object loss
OBJECT_POINTS_SEED = 0
_WALK_PHASE = "walk"


def _body(proportions: dict | None, bodies: dict):
    from hoigen.body.skeleton import default_body

    key = tuple(sorted((proportions or {}).items()))
    if key not in bodies:
        bodies[key] = default_body(**(proportions or {}))
    return bodies[key]


def sequence_records(seq: Sequence, bps_dir: Path, bodies: dict) -> dict[str, list[dict]]:
    """Per model, the records (arrays of one window) that `seq` contributes."""
    from hoigen.data import features as F
    from hoigen.data.bps import (
        HAND_BPS_POINTS,
        HAND_BPS_RADIUS_M,
        HAND_BPS_SEED,
        BPSCache,
        basis_points,
    )
    from hoigen.data.windows import windows

    out: dict[str, list[dict]] = {m: [] for m in FILES}
    base = {"split": seq.split, "sequence": seq.name, "text": seq.text}
    if seq.kind == "interaction" and seq.has_object:
        from hoigen.scene.mesh import sample_surface

        cache = BPSCache(bps_dir)
        points = sample_surface(seq.object_mesh, OBJECT_POINTS, seed=OBJECT_POINTS_SEED)[0].astype(np.float32)
        for w in windows(seq):
            bps = cache.get(seq.object_mesh, w.seq.object_rot[0])
            rec = {**base, "start": w.start, "mask": w.mask, "bps": bps,
                   "object_position0": w.seq.object_trans[0].astype(np.float32), "object_points": points}
            x = F.refine_features(w.seq)  # the interaction features, then the refine extras
            out["interaction"].append({**rec, "features": x[:, :INTERACTION_D], "refine_extra": x[:, INTERACTION_D:]})
    if seq.kind in ("finger_approach", "finger_release") and seq.has_object:
        from hoigen.data.bps import SurfaceIndex

        body = _body(seq.body, bodies)
        surface = SurfaceIndex(seq.object_mesh)
        hand_basis = basis_points(HAND_BPS_POINTS, HAND_BPS_RADIUS_M, HAND_BPS_SEED)
        for w in windows(seq, length=FINGER_WINDOW_FRAMES):
            for side in seq.hands:
                dist, hbps = F.finger_condition(w.seq, side, body, surface, hand_basis)
                out["finger"].append({**base, "start": w.start, "mask": w.mask, "side": side,
                                      "features": F.finger_features(w.seq.pose_hand, side),
                                      "hand_distances": dist.astype(np.float32),
                                      "hand_bps": hbps.astype(np.float16)})
    walks = []
    if seq.kind == "locomotion":
        walks = [seq]
    elif seq.kind == "interaction":
        walks = [seq.slice(*p["frames"]) for p in seq.phases or ()
                 if p["name"] == _WALK_PHASE and p["frames"][1] - p["frames"][0] >= MIN_WALK_FRAMES]
    for walk in walks:
        for w in windows(walk):
            out["navigation"].append({**base, "text": "", "start": w.start, "mask": w.mask,
                                      "features": F.navigation_features(w.seq),
                                      "waypoints": F.navigation_condition(w.seq).astype(np.float32)})
    return out


def _work(args):
    folder, entry, split, bps_dir = args
    import torch

    from hoigen.data.sequence import load_corpus_sequence

    torch.set_num_threads(1)
    seq = load_corpus_sequence(folder, entry, split)
    return sequence_records(seq, Path(bps_dir), _work.bodies)


_work.bodies = {}


def _stack(records: list[dict]) -> dict[str, np.ndarray]:
    out = {}
    for k in records[0]:
        if k == "text":
            continue
        v = [r[k] for r in records]
        if isinstance(v[0], str):
            out[k] = np.array(v)
        elif isinstance(v[0], (int, np.integer)):
            out[k] = np.array(v, np.int64)
        else:
            arr = np.stack(v)
            out[k] = arr.astype(np.float32) if arr.dtype == np.float64 else arr
    return out


def _save_npz(path: Path, arrays: dict) -> int:
    from hoigen.io.atomic import write_bytes

    buf = io.BytesIO()
    np.savez(buf, **arrays)  # uncompressed: the Dataset memory-maps nothing but reads fast
    write_bytes(path, buf.getvalue(), force=True)
    return len(buf.getvalue())


def folder_size(folder: Path) -> int:
    return sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())


def build_feature_cache(corpus: str | os.PathLike, out: str | os.PathLike, workers: int = 1, force: bool = False,
                        text_encoder: str = "minilm", clip_weights: str | None = None,
                        progress: Callable[[int, int], None] | None = None) -> dict:
    """Write the feature cache of `corpus` into `out`; returns the manifest. The BPS cache in
    `out/bps` is kept between runs (a second run computes no BPS); other files are replaced.
    A folder that is not a feature cache is only written into with `force`."""
    from hoigen.data.features import compute_stats
    from hoigen.data.text import TextEncoder

    t0 = time.perf_counter()
    corpus, out = Path(corpus), Path(out)
    index = read_index(corpus)
    if out.exists() and any(out.iterdir()) and not (out / MANIFEST).is_file() and not force:
        raise OutputExistsError(f"{out} holds files but no {MANIFEST}; pass --force to write the feature cache "
                                "there or choose another --out.")
    if out.resolve() == corpus.resolve():
        raise DataError(f"{out} is the corpus folder itself; choose another --out for the feature cache.")
    out.mkdir(parents=True, exist_ok=True)
    bps_dir = out / "bps"
    before = len(list(bps_dir.glob("*.npy"))) if bps_dir.is_dir() else 0
    lookup = {i: s for s, members in index["splits"]["members"].items() for i in members}
    entries = [e for e in index["sequences"] if e.get("kind") in
               ("interaction", "locomotion", "finger_approach", "finger_release")]
    jobs = [(str(corpus), e, lookup.get(int(e["index"]), "train"), str(bps_dir)) for e in entries]
    records: dict[str, list[dict]] = {m: [] for m in FILES}

    def take(result, done):
        for m in FILES:
            records[m].extend(result[m])
        if progress:
            progress(done, len(jobs))

    if progress:
        progress(0, len(jobs))
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            for done, result in enumerate(pool.map(_work, jobs, chunksize=1), 1):
                take(result, done)
    else:
        for done, job in enumerate(jobs, 1):
            take(_work(job), done)
    t_features = time.perf_counter() - t0
    for m in FILES:  # checked before anything is written, so a refused run leaves the folder as it was
        if records[m] and not any(r["split"] == "train" for r in records[m]):
            raise DataError(f"{corpus} has no training windows for the {m} model; make a larger corpus.")

    texts = sorted({r["text"] for m in FILES for r in records[m] if r["text"]})
    encoder = TextEncoder(text_encoder, cache_dir=out, clip_weights=clip_weights)
    emb = encoder.encode(texts) if texts else np.zeros((0, 0), np.float32)
    text_id = {t: i for i, t in enumerate(texts)}
    from hoigen.io.atomic import write_bytes, write_text

    buf = io.BytesIO()
    np.save(buf, emb.astype(np.float32))
    write_bytes(out / "text_embeddings.npy", buf.getvalue(), force=True)
    write_text(out / "texts.json", json.dumps(texts, indent=0) + "\n", force=True)

    counts, files = {}, {}
    for m in FILES:
        recs = records[m]
        counts[m] = {s: sum(r["split"] == s for r in recs) for s in index["splits"]["members"]}
        path = out / f"{m}.npz"
        if not recs:
            path.unlink(missing_ok=True)
            continue
        arrays = _stack(recs)
        arrays["text_index"] = np.array([text_id.get(r["text"], -1) for r in recs], np.int64)
        files[m] = _save_npz(path, arrays)
        train = arrays["split"] == "train"
        x = arrays["features"][train]
        compute_stats(m, x, arrays["mask"][train]).save(out)
        if m == "interaction":
            x = np.concatenate([x, arrays["refine_extra"][train]], -1)
            compute_stats("refine", x, arrays["mask"][train]).save(out)
    counts["refine"] = counts["interaction"]
    bps_files = len(list(bps_dir.glob("*.npy"))) if bps_dir.is_dir() else 0
    manifest = {
        "version": CACHE_VERSION, "corpus": str(corpus.resolve()), "corpus_seed": index.get("seed"),
        "splits": index["splits"], "windows": counts, "text_encoder": text_encoder, "texts": len(texts),
        "text_dim": int(emb.shape[1]) if emb.size else 0,
        "bps": {"entries": bps_files, "computed": bps_files - before},
        "files": {f"{m}.npz": n for m, n in files.items()},
        "seconds": {"features": round(t_features, 2), "total": round(time.perf_counter() - t0, 2)},
    }
    write_text(out / MANIFEST, json.dumps(manifest, indent=1) + "\n", force=True)
    manifest["bytes"] = folder_size(out)
    write_text(out / MANIFEST, json.dumps(manifest, indent=1) + "\n", force=True)
    return manifest


def clear_cache(out: Path) -> None:
    """Remove a feature cache folder (only one that has a manifest)."""
    if (Path(out) / MANIFEST).is_file():
        shutil.rmtree(out)
