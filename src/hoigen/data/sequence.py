"""The one in-memory sequence type that the procedural corpus and the real datasets load into,
the corpus loader, and the corpus's deterministic train / validation / test split.

A `Sequence` is one person moving (at most) one object: SMPL-X-style body parameters, joints,
the object's mesh and pose track, per-hand and per-foot contacts, text, phases, source, split.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from hoigen.conventions import FPS
from hoigen.errors import HoigenError

SPLITS = ("train", "val", "test", "test_unseen")
# Object categories that never appear in training: sequences moving them form `test_unseen`,
# the generalization-to-unseen-objects split (a box-like kind and a tall thin kind).
HELD_OUT_CATEGORIES = ("trash_can", "tripod")
VAL_FRACTION = 0.1
TEST_FRACTION = 0.1
_SPLIT_SALT = 0x5EED5  # keeps the split draw apart from the generator's own (seed, index) stream
CORPUS_KINDS = ("interaction", "locomotion", "finger_approach", "finger_release")


class DataError(HoigenError):
    """A data file, folder or layout that cannot be read as asked."""


@dataclasses.dataclass
class Sequence:
    """One motion of a person and at most one object, T frames at `fps`.

    trans (T, 3) pelvis, metres, world (z up); root_orient (T, 3) and pose_body (T, 63)
    axis-angle; pose_hand (T, 90) left then right hand; joints (T, J, 3) world positions
    (J = 55 from FK, or 22 after decoding body features); contacts (T, 4)
    conventions.CONTACT_NAMES; object_trans (T, 3) / object_rot (T, 3, 3) object-frame origin
    and rotation (None without an object); object_mesh: trimesh in the object frame; text: the
    instruction; phases: [{"name", "frames": [a, b)}] when known; source: where it came from
    (dataset and how joints were made); split: one of SPLITS.
    """

    name: str
    trans: np.ndarray
    root_orient: np.ndarray
    pose_body: np.ndarray
    pose_hand: np.ndarray
    joints: np.ndarray
    contacts: np.ndarray
    text: str = ""
    object_name: str | None = None
    object_category: str | None = None
    object_mesh: object | None = None
    object_trans: np.ndarray | None = None
    object_rot: np.ndarray | None = None
    phases: list | None = None
    kind: str = "interaction"
    source: str = ""
    split: str = "train"
    fps: int = FPS
    hands: tuple[str, ...] = ()
    betas: np.ndarray | None = None
    body: dict | None = None  # default-body proportions (hoigen.body.skeleton.default_body keywords)

    @property
    def num_frames(self) -> int:
        return int(self.trans.shape[0])

    @property
    def has_object(self) -> bool:
        return self.object_trans is not None

    def slice(self, a: int, b: int) -> Sequence:
        """Frames [a, b) as a new Sequence (phases shifted and clipped)."""
        cut = {f: getattr(self, f)[a:b] for f in _FRAME_FIELDS if getattr(self, f) is not None}
        phases = None
        if self.phases is not None:
            phases = [{"name": p["name"], "frames": [max(p["frames"][0], a) - a, min(p["frames"][1], b) - a]}
                      for p in self.phases if p["frames"][1] > a and p["frames"][0] < b]
        return dataclasses.replace(self, **cut, phases=phases)


_FRAME_FIELDS = ("trans", "root_orient", "pose_body", "pose_hand", "joints", "contacts", "object_trans", "object_rot")


# --- splits -----------------------------------------------------------------------------------


def split_of(index: int, seed: int, category: str | None,
             held_out: tuple[str, ...] = HELD_OUT_CATEGORIES) -> str:
    """The split of corpus sequence `index` of a corpus made with `seed`: `test_unseen` when it
    moves a held-out category, else train / val / test by a draw from (seed, index) alone, so a
    sequence keeps its split whatever the corpus size."""
    if category is not None and category in held_out:
        return "test_unseen"
    u = np.random.default_rng([int(seed), int(index), _SPLIT_SALT]).random()
    if u < VAL_FRACTION:
        return "val"
    if u < VAL_FRACTION + TEST_FRACTION:
        return "test"
    return "train"


def corpus_splits(entries: list[dict], seed: int, held_out: tuple[str, ...] = HELD_OUT_CATEGORIES) -> dict:
    """The split manifest of a corpus index: rule, held-out categories, fractions, and
    {split: [sequence index, ...]}; finger clips follow their sequence."""
    by_index: dict[int, str | None] = {}
    for e in entries:
        if e.get("kind") in ("interaction", "locomotion"):
            by_index[int(e["index"])] = e.get("category")
    members: dict[str, list[int]] = {s: [] for s in SPLITS}
    for i in sorted(by_index):
        members[split_of(i, seed, by_index[i], held_out)].append(i)
    return {"rule": "by sequence index: held-out categories -> test_unseen, else a (seed, index) draw",
            "held_out_categories": list(held_out), "val_fraction": VAL_FRACTION,
            "test_fraction": TEST_FRACTION, "seed": int(seed), "members": members}


# --- the procedural corpus --------------------------------------------------------------------


def read_index(folder: str | os.PathLike) -> dict:
    """The corpus's index.json as a dict, with its split manifest (computed when an older
    corpus lacks one)."""
    from hoigen.data.synth import INDEX_FILE

    folder = Path(folder)
    path = folder / INDEX_FILE
    if not folder.is_dir():
        raise DataError(f"{folder} is not a folder; pass a corpus folder written by `hoigen data synth`.")
    if not path.is_file():
        raise DataError(f"{folder} has no {INDEX_FILE}; pass a corpus folder written by `hoigen data synth`.")
    try:
        index = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DataError(f"{path} is not valid JSON ({e}); regenerate it with `hoigen data synth`.") from None
    if not isinstance(index, dict) or not isinstance(index.get("sequences"), list):
        raise DataError(f"{path} has no 'sequences' list; it is not a hoigen corpus index.")
    if "splits" not in index:
        index["splits"] = corpus_splits(index["sequences"], int(index.get("seed", 0)))
    return index


def _split_lookup(index: dict) -> dict[int, str]:
    return {i: s for s, members in index["splits"]["members"].items() for i in members}


def sequence_from_motion(motion, entry: dict, split: str, source: str) -> Sequence:
    """A corpus motion (hoigen.io.motion.Motion) and its index entry as a Sequence."""
    from hoigen.scene.catalog import catalog_mesh

    obj = entry.get("object")
    kw: dict = {}
    if obj is not None and obj in list(motion.object_names):
        k = list(motion.object_names).index(obj)
        scene_obj = next((o for o in motion.meta.get("scene", {}).get("objects", []) if o["name"] == obj), None)
        category = entry.get("category") or (scene_obj or {}).get("category")
        size = None if scene_obj is None else scene_obj.get("size")
        kw = {"object_name": obj, "object_category": category, "object_mesh": catalog_mesh(category, size),
              "object_trans": np.asarray(motion.object_trans[k], np.float64),
              "object_rot": np.asarray(motion.object_rot[k], np.float64)}
    f64 = lambda a: np.asarray(a, np.float64)
    return Sequence(
        name=entry["id"], trans=f64(motion.trans), root_orient=f64(motion.root_orient),
        pose_body=f64(motion.pose_body), pose_hand=f64(motion.pose_hand), joints=f64(motion.joints),
        contacts=f64(motion.contacts), text=entry.get("action", ""), phases=entry.get("phases"),
        kind=entry.get("kind", "interaction"), source=source, split=split, fps=int(motion.fps),
        hands=tuple(entry.get("hands", ())), body=(motion.meta.get("body") or {}).get("proportions"), **kw)


def load_corpus_sequence(folder: str | os.PathLike, entry: dict, split: str) -> Sequence:
    """The corpus file of index entry `entry` as a Sequence of `split`."""
    from hoigen.errors import MotionFileError
    from hoigen.io.motion import load_motion

    path = Path(folder) / entry["file"]
    if not path.is_file():
        raise DataError(f"{path} is listed in {Path(folder) / 'index.json'} but missing; rerun `hoigen data synth`.")
    try:
        motion = load_motion(path)
    except MotionFileError as err:
        raise DataError(str(err)) from None
    return sequence_from_motion(motion, entry, split, source="hoigen procedural corpus (default-body FK joints)")


def load_corpus(folder: str | os.PathLike, kinds: tuple[str, ...] = ("interaction", "locomotion"),
                splits: tuple[str, ...] | None = None, limit: int | None = None) -> list[Sequence]:
    """The corpus's sequences of the given kinds (and splits), in index order."""
    folder = Path(folder)
    index = read_index(folder)
    lookup = _split_lookup(index)
    out = []
    for e in index["sequences"]:
        if e.get("kind") not in kinds:
            continue
        split = lookup.get(int(e["index"]), "train")
        if splits is not None and split not in splits:
            continue
        out.append(load_corpus_sequence(folder, e, split))
        if limit is not None and len(out) >= limit:
            break
    return out
