"""A tiny feature cache in the format of `hoigen data features` (smooth random windows, all
four models), so that training tests run in seconds without building a corpus."""

import json

import numpy as np
import pytest

from hoigen.data.features import compute_stats, feature_size
from hoigen.diffusion.models import FINGER_FRAMES, TEXT_DIM

WINDOWS = 8  # per file: 6 train, 2 val


def smooth_windows(rng, n: int, frames: int, dim: int) -> np.ndarray:
    """(n, frames, dim) sums of two low-frequency sines per column: motion-like, learnable."""
    t = np.linspace(0, 1, frames)[None, :, None]
    a = rng.normal(size=(n, 1, dim, 2))
    f = rng.uniform(0.3, 1.5, size=(1, 1, dim, 2))
    p = rng.uniform(0, 2 * np.pi, size=(n, 1, dim, 2))
    return (a * np.sin(2 * np.pi * f * t[..., None] + p)).sum(-1).astype(np.float32)


def write_cache(folder, n: int = WINDOWS, seed: int = 0, val: int = 2):
    from hoigen.io.atomic import write_text

    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    split = np.array(["train"] * (n - val) + ["val"] * val)
    common = {"split": split, "sequence": np.array([f"seq_{i}" for i in range(n)]), "start": np.zeros(n, np.int64),
              "mask": np.ones((n, 120), np.float32), "text_index": np.arange(n, dtype=np.int64) % 3}
    x = smooth_windows(rng, n, 120, feature_size("refine"))
    contacts = slice(210, 214)
    x[:, :, contacts] = (rng.random((n, 1, 4)) < 0.5) * (np.arange(120)[None, :, None] > 40)  # held from frame 41
    files = {
        "interaction": {**common, "features": x[:, :, :214], "refine_extra": x[:, :, 214:],
                        "bps": rng.normal(size=(n, 1024, 3)).astype(np.float32) * 0.3,
                        "object_position0": rng.normal(size=(n, 3)).astype(np.float32),
                        "object_points": rng.normal(size=(n, 100, 3)).astype(np.float32) * 0.2},
        "navigation": {**common, "features": smooth_windows(rng, n, 120, feature_size("navigation")),
                       "waypoints": rng.normal(size=(n, 4, 4)).astype(np.float32), "text_index": -np.ones(n, np.int64)},
        "finger": {**common, "mask": np.ones((n, FINGER_FRAMES), np.float32), "side": np.array(["right"] * n),
                   "features": smooth_windows(rng, n, FINGER_FRAMES, feature_size("finger")),
                   "hand_distances": rng.random((n, FINGER_FRAMES, 100)).astype(np.float32) * 0.1,
                   "hand_bps": (rng.normal(size=(n, FINGER_FRAMES, 256, 3)) * 0.05).astype(np.float16),
                   "text_index": -np.ones(n, np.int64)},
    }
    for name, arrays in files.items():
        np.savez(folder / f"{name}.npz", **arrays)
        train = arrays["split"] == "train"
        compute_stats(name, arrays["features"][train]).save(folder)
        if name == "interaction":
            compute_stats("refine", np.concatenate([arrays["features"], arrays["refine_extra"]], -1)[train]).save(folder)
    np.save(folder / "text_embeddings.npy", rng.normal(size=(3, TEXT_DIM)).astype(np.float32))
    members = {"train": list(range(n - val)), "val": list(range(n - val, n)), "test": [], "test_unseen": []}
    windows = {m: {"train": n - val, "val": val} for m in ("interaction", "refine", "navigation", "finger")}
    write_text(folder / "manifest.json", json.dumps({"version": 1, "corpus": "synthetic", "corpus_seed": seed,
                                                     "splits": {"members": members}, "windows": windows,
                                                     "text_encoder": "minilm"}))
    return folder


@pytest.fixture(scope="session")
def tiny_cache(tmp_path_factory):
    return write_cache(tmp_path_factory.mktemp("tiny_cache"))
