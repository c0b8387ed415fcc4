"""Benchmark: the motion diffusion models on the held-out test split of a feature cache.

    python bench/bench_diffusion.py --data FEATURES [--models coarse nav refine finger]
        [--windows 32] [--threads 2] [--render OUT_DIR --corpus CORPUS]

For each model (a shipped name or a checkpoint folder) prints the sampling time of one
120-frame window (31 for FingerNet) with DDIM 10, DDIM 50 and DDPM 1000, and how well the
test windows' conditions are met by DDIM-50 samples — with the known entries hard-masked (the
sampler's default: exact by construction, the check is that decoding keeps them) and with
inpainting off (the conditions only as network inputs: what the model learned):
- coarse: pelvis xy error at the waypoint frames 29/59/89/119 (T_xy) and final object position
  error; MPJPE of the 22 joints against the test window (cm); whether it interacts: each
  wrist's position in the object frame against the test window's over its contact frames
  (wrist_in_object_cm) and the hand-contact labels' precision / recall / F1; foot slide per
  contact frame, lowest foot height and joint acceleration against the test windows' own.
- refine: wrist-object error (object points in each wrist's frame, contact frames, cm) and the
  object's drift while no hand holds it.
- nav: pelvis xy and facing error at the waypoints, foot figures as for coarse.
- finger: finger-joint rotation error against the corpus (degrees, frames between the given
  first and last poses).
--render writes a CoarseNet and a navigation sample as MP4 and a strip of stills (CoarseNet: the
first test window whose object moves, --render-window K for another; navigation: window 0).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from hoigen.data import features as F
from hoigen.data.dataset import FeatureDataset
from hoigen.diffusion.api import load
from hoigen.diffusion.models import block, waypoint_frames, wrist_object_points

CM = 100.0


def _batch(ds, idx):
    from hoigen.diffusion.trainer import batch_of

    return batch_of(ds, np.asarray(idx), "cpu")


def _conditions_of(model, ds, idx):
    """(known raw (B, L, D), text, geometry, frame_cond) of test windows idx."""
    b = _batch(ds, idx)
    raw = model.stats.denormalize(b["x"]).numpy().astype(np.float64)
    s = model.spec
    return raw, (b["text"] if s.text else None), s.geometry_condition(b), s.frame_condition(b), b


def time_sampling(model, ds) -> dict:
    raw, text, geo, fc, _ = _conditions_of(model, ds, [0])
    out = {}
    for sched, steps, reps in (("ddim", 10, 3), ("ddim", 50, 3), ("ddpm", 1000, 1)):
        model.sample(raw, text=text, geometry=geo, frame_cond=fc, scheduler=sched, steps=10 if sched == "ddim" else 1000)
        t0 = time.perf_counter()
        for r in range(reps):
            model.sample(raw, text=text, geometry=geo, frame_cond=fc, scheduler=sched, steps=steps, seed=r)
        out[f"{sched}{steps}_s"] = (time.perf_counter() - t0) / reps
    return out


def _fk_joints(x, layout, body):
    from hoigen.io.motion import motion_from_params

    seq = F.decode_navigation(x) if layout == "navigation" else F.decode_interaction(x)
    return motion_from_params(body, seq.trans, seq.root_orient, seq.pose_body, None).joints.astype(np.float64), seq


def _body_figures(samples, truth, layout, body) -> dict:
    """Foot slide, lowest foot height, mean joint acceleration of samples vs the test windows."""
    from hoigen.metrics.motion import foot_slide_per_contact_frame, min_foot_height

    foot = block(layout, "foot_contacts" if layout == "navigation" else "contacts")
    out = {"sample": {"slide": [], "low": [], "acc": []}, "test": {"slide": [], "low": [], "acc": []}}
    for kind, xs in (("sample", samples), ("test", truth)):
        for x in xs:
            j, _ = _fk_joints(x, layout, body)
            c = np.zeros((len(x), 4))
            c[:, 2:4] = x[:, foot.stop - 2:foot.stop] > 0.5
            out[kind]["slide"].append(foot_slide_per_contact_frame(j, c))
            out[kind]["low"].append(min_foot_height(j))
            out[kind]["acc"].append(np.linalg.norm(np.diff(j[:, :22], 2, axis=0), axis=-1).mean() * 30 ** 2)
    return {f"{k}_{m}": float(np.mean(v)) for k, d in out.items() for m, v in d.items()}


def _waypoint_error(x, raw, xy: slice, frames) -> float:
    return float(np.linalg.norm(x[:, frames, xy] - raw[:, frames, xy], axis=-1).mean() * CM)


def _coarse_interaction(x, raw) -> dict:
    """wrist_in_object_cm: mean distance between each sampled and true wrist position in the
    object frame over the true contact frames of that hand; contact precision / recall / F1 of
    the sampled hand labels (> 0.5) against the true ones, over all hands and frames."""
    from hoigen.conventions import WRIST

    lay = "interaction"
    jp, op, orr, c = (block(lay, k) for k in ("joint_positions", "object_position", "object_rotation", "contacts"))

    def wrist_in_object(a):
        J = a[..., jp].reshape(*a.shape[:2], 22, 3)
        R = a[..., orr].reshape(*a.shape[:2], 3, 3)
        return np.stack([np.einsum("blji,blj->bli", R, J[:, :, WRIST[s]] - a[..., op]) for s in ("left", "right")], 2)

    held = raw[..., c.start:c.start + 2] > 0.5
    pred = x[..., c.start:c.start + 2] > 0.5
    err = np.linalg.norm(wrist_in_object(x) - wrist_in_object(raw), axis=-1)
    tp = float((pred & held).sum())
    prec, rec = tp / max(pred.sum(), 1), tp / max(held.sum(), 1)
    return {"wrist_in_object_cm": float(err[held].mean() * CM) if held.any() else float("nan"),
            "contact_precision": prec, "contact_recall": rec, "contact_f1": 2 * prec * rec / max(prec + rec, 1e-9)}


def evaluate(name, model, ds, n, body) -> dict:
    idx = list(range(min(n, len(ds))))
    raw, text, geo, fc, b = _conditions_of(model, ds, idx)
    res = {"windows": len(idx)}
    s = model.spec
    for mode, inpaint in (("masked", True), ("conditioned", False)):
        x = model.sample(raw, text=text, geometry=geo, frame_cond=fc, steps=50, seed=0, inpaint=inpaint)
        r = {}
        L = x.shape[1]
        if name in ("coarse", "refine"):
            lay = s.features
            pelvis = slice(block(lay, "joint_positions").start, block(lay, "joint_positions").start + 2)
            r["T_xy_cm"] = _waypoint_error(x, raw, pelvis, waypoint_frames(L))
            op = block(lay, "object_position")
            r["object_final_cm"] = float(np.linalg.norm(x[:, -1, op] - raw[:, -1, op], axis=-1).mean() * CM)
            jp = block(lay, "joint_positions")
            r["mpjpe_cm"] = float(np.linalg.norm((x[..., jp] - raw[..., jp]).reshape(*x.shape[:2], 22, 3), axis=-1).mean() * CM)
        if name == "coarse":
            # Does it interact: each wrist's position in the object frame against the test
            # window's over its contact frames, and the predicted hand-contact labels.
            r.update(_coarse_interaction(x, raw))
        if name == "refine":
            pts = b["object_points"]
            kp = wrist_object_points(torch.tensor(x), pts.double()) - wrist_object_points(torch.tensor(raw), pts.double())
            c = block("refine", "contacts")
            held = raw[..., c.start:c.start + 2] > 0.5  # (B, L, 2)
            err = kp.norm(dim=-1).mean(-1).numpy()  # (B, L, 2)
            r["wrist_object_cm"] = float(err[held].mean() * CM) if held.any() else float("nan")
            free = ~held.any(-1)
            op = block("refine", "object_position")
            r["object_free_drift_cm"] = float(np.linalg.norm(x[..., op] - raw[..., op], axis=-1)[free].mean() * CM)
        if name == "nav":
            lay = "navigation"
            root = block(lay, "root_position")
            r["waypoint_cm"] = _waypoint_error(x, raw, slice(root.start, root.start + 2), waypoint_frames(L))
            h = block(lay, "heading_cos_sin")
            wp = waypoint_frames(L)
            ang = np.arctan2(x[:, wp, h.start + 1], x[:, wp, h.start]) - np.arctan2(raw[:, wp, h.start + 1], raw[:, wp, h.start])
            r["facing_deg"] = float(np.degrees(np.abs(np.angle(np.exp(1j * ang)))).mean())
            jp = block(lay, "joint_positions")
            r["mpjpe_cm"] = float(np.linalg.norm((x[..., jp] - raw[..., jp]).reshape(*x.shape[:2], 22, 3), axis=-1).mean() * CM)
        if name == "finger":
            from hoigen.geometry.rotations import rotation_6d_to_matrix

            Rp = rotation_6d_to_matrix(x.reshape(*x.shape[:2], 15, 6))
            Rt = rotation_6d_to_matrix(raw.reshape(*raw.shape[:2], 15, 6))
            cos = (np.trace(np.swapaxes(Rp, -1, -2) @ Rt, axis1=-2, axis2=-1) - 1) / 2
            ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))[:, 1:-1]
            r["finger_joint_deg"] = float(ang.mean())
            r["finger_joint_deg_p95"] = float(np.percentile(ang, 95))
            r["finger_rest_deg"] = float(np.degrees(np.arccos(np.clip((np.trace(Rt, axis1=-2, axis2=-1) - 1) / 2, -1, 1)))[:, 1:-1].mean())
        if name in ("coarse", "nav") and mode == "masked":
            r.update(_body_figures(x, raw, s.features, body))
        res[mode] = r
    return res


def moving_window(ds) -> int:
    """The first test window in which the object moves by 20 cm or more (a lift, carry or put
    down), or 0 (navigation windows, or none moves)."""
    if ds.model not in ("interaction", "refine"):
        return 0
    raw = ds.stats.denormalize(np.asarray(ds.x, np.float64))
    moved = np.linalg.norm(raw[:, -1, :3] - raw[:, 0, :3], axis=-1)
    hits = np.flatnonzero(moved >= 0.2)
    return int(hits[0]) if len(hits) else 0


def render(model_name, model, ds, corpus: Path, out: Path, body_fn, window: int = 0) -> list[Path]:
    """MP4 and stills of test window `window` sampled with DDIM 50, in a one-object scene."""
    from PIL import Image, ImageDraw

    from hoigen.data.sequence import load_corpus_sequence, read_index
    from hoigen.io.motion import motion_from_params
    from hoigen.io.video import PreviewScene, follow_camera, render_video
    from hoigen.scene.schema import Scene

    raw, text, geo, fc, _ = _conditions_of(model, ds, [window])
    x = model.sample(raw, text=text, geometry=geo, frame_cond=fc, steps=50, seed=0)[0]
    index = read_index(corpus)
    entry = next(e for e in index["sequences"] if e["id"] == str(ds.sequence[window]))
    src = load_corpus_sequence(corpus, entry, "test")
    body = body_fn(src.body)
    shift = np.array([4.0, 4.0, 0.0])
    seq = F.decode_navigation(x) if model.spec.features == "navigation" else F.decode_interaction(x)
    objects, kw = [], {}
    out.mkdir(parents=True, exist_ok=True)
    if model.spec.features != "navigation":
        src.object_mesh.export(out / f"{model_name}_object.obj")
        objects = [{"name": "object", "category": src.object_category or "box", "mesh": f"{model_name}_object.obj",
                    "position": (seq.object_trans[0] + shift).tolist(), "yaw": 0.0}]
        kw = {"object_names": ["object"], "object_trans": (seq.object_trans + shift)[None], "object_rot": seq.object_rot[None]}
    scene = Scene.model_validate({"name": f"{model_name} sample", "room": {"size": [8.0, 8.0]},
                                  "human": {"position": (seq.trans[0, :2] + shift[:2]).tolist()}, "objects": objects})
    scene._source_dir = out
    contacts = np.zeros((len(x), 4))
    if model.spec.features == "navigation":
        contacts[:, 2:] = seq.contacts[:, 2:]
    else:
        contacts = seq.contacts
    motion = motion_from_params(body, seq.trans + shift, seq.root_orient, seq.pose_body, None,
                                contacts=(contacts > 0.5).astype(float), **kw)
    mp4 = render_video(motion, body, scene, out / f"{model_name}_sample.mp4", force=True)
    ps = PreviewScene(motion, body, scene, (320, 240))
    cams = follow_camera(motion, ps.tracks)
    tiles = []
    with ps.renderer() as draw:
        for t in (0, 20, 40, 60, 80, 100, 119):
            img = Image.fromarray(np.asarray(draw(t, cams[t]))[..., :3])
            ImageDraw.Draw(img).text((6, 6), f"{model_name} w{window} #{t}", fill=(0, 0, 0))
            tiles.append(np.asarray(img))
    png = out / f"{model_name}_stills.png"
    Image.fromarray(np.concatenate(tiles, 1)).save(png)
    return [mp4, png]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="feature cache folder (hoigen data features)")
    parser.add_argument("--models", nargs="*", default=["coarse", "refine", "finger", "nav"],
                        help="shipped model names or checkpoint folders")
    parser.add_argument("--windows", type=int, default=32, help="test windows per model")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--split", default="test")
    parser.add_argument("--render", type=Path, default=None, help="folder for the sample MP4s and stills")
    parser.add_argument("--corpus", type=Path, default=None, help="the corpus of --data (for --render)")
    parser.add_argument("--render-window", type=int, default=None,
                        help="test window to render (default: the first whose object moves 20 cm; nav: 0)")
    parser.add_argument("--no-timing", action="store_true", help="skip the sampling times")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    from functools import lru_cache

    from hoigen.body.skeleton import default_body

    @lru_cache(maxsize=8)
    def body_of(key):
        return default_body(**dict(key))

    body_fn = lambda proportions: body_of(tuple(sorted((proportions or {}).items())))
    report = {"threads": args.threads, "split": args.split, "models": {}}
    for m in args.models:
        model = load(m)
        name = model.name
        ds = FeatureDataset(args.data, model.spec.features, args.split)
        r = {"folder": str(model.loaded.folder), "steps": model.loaded.config.get("steps"),
             "val_loss": model.loaded.config.get("val_loss")}
        r["timing"] = {} if args.no_timing else time_sampling(model, ds)
        r.update(evaluate(name, model, ds, args.windows, body_fn(None)))
        if args.render and name in ("coarse", "nav"):
            w = args.render_window if args.render_window is not None else moving_window(ds)
            r["rendered"] = [str(p) for p in render(name, model, ds, args.corpus, args.render, body_fn, w)]
        report["models"][name] = r
        if not args.json:
            print(f"== {name} ({r['folder']}, {r['steps']} steps, val loss {r['val_loss']:.4f}) on {r['windows']} "
                  f"{args.split} windows")
            t = r["timing"]
            if t:
                print(f"   sampling one window: DDIM 10 {t['ddim10_s']:.3f} s, DDIM 50 {t['ddim50_s']:.3f} s, "
                      f"DDPM 1000 {t['ddpm1000_s']:.2f} s ({args.threads} threads)")
            for mode in ("masked", "conditioned"):
                print(f"   {mode:12s} " + ", ".join(f"{k} {v:.3f}" for k, v in r[mode].items()))
    if args.json:
        print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
