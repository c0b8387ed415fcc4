"""torch Datasets over a feature cache (`hoigen data features`), one per model, and a seeded
DataLoader: batches of normalized features, condition tensors and masks."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from hoigen.data.cache import MANIFEST, MODELS
from hoigen.data.features import load_stats
from hoigen.data.sequence import SPLITS, DataError

_FILE = {"interaction": "interaction", "refine": "interaction", "finger": "finger", "navigation": "navigation"}
_CONDITIONS = {"interaction": ("bps", "object_position0"), "refine": ("bps", "object_position0", "object_points"),
               "finger": ("hand_distances", "hand_bps"), "navigation": ("waypoints",)}


def _torch_dataset_base():
    from torch.utils.data import Dataset

    return Dataset


class FeatureDataset(_torch_dataset_base()):
    """Windows of one model and split from a feature cache folder.

    Each item: "x" (L, D) features normalized by the training split's statistics, "mask" (L,)
    1 for real frames, "text" (E,) the instruction's embedding (zeros where there is none),
    and the model's conditions: interaction / refine "bps" (1024, 3) and "object_position0"
    (3,), refine also "object_points" (100, 3) (object-frame surface samples for the wrist-object
    loss); finger "hand_distances" (L, 100) and "hand_bps" (L, 256, 3); navigation "waypoints"
    (4, 4) (x, y, cos, sin of the facing at frames 29, 59, 89, 119).
    """

    def __init__(self, cache_dir: str | os.PathLike, model: str, split: str = "train", normalize: bool = True):
        if model not in MODELS:
            raise DataError(f"unknown model {model!r}; choose one of {', '.join(MODELS)}.")
        if split not in SPLITS:
            raise DataError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}.")
        folder = Path(cache_dir)
        if not (folder / MANIFEST).is_file():
            raise DataError(f"{folder} is not a feature cache (no {MANIFEST}); run `hoigen data features CORPUS "
                            f"--out {folder}` first.")
        path = folder / f"{_FILE[model]}.npz"
        try:
            with np.load(path, allow_pickle=False) as d:
                missing = [k for k in _CONDITIONS[model] if k not in d.files]
                if missing:
                    raise DataError(f"{path} has no {', '.join(missing)} (made by an older `hoigen data features`); "
                                    f"rerun `hoigen data features` into {folder}.")
                keep = d["split"] == split
                x = d["features"][keep]
                if model == "refine":
                    x = np.concatenate([x, d["refine_extra"][keep]], -1)
                self.conditions = {k: d[k][keep].astype(np.float32) for k in _CONDITIONS[model]}
                self.mask = d["mask"][keep].astype(np.float32)
                self.text_index = d["text_index"][keep]
                self.sequence = d["sequence"][keep]
                self.start = d["start"][keep]
            self.texts = np.load(folder / "text_embeddings.npy", allow_pickle=False)
        except FileNotFoundError as e:
            raise DataError(f"{e.filename} is missing; rerun `hoigen data features`.") from None
        except (OSError, ValueError, KeyError) as e:
            raise DataError(f"{path} is not a readable feature file ({e}); rerun `hoigen data features`.") from None
        self.model, self.split = model, split
        self.stats = load_stats(folder, model)
        self.x = (self.stats.normalize(x) if normalize else x).astype(np.float32)
        self.manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))

    def __len__(self) -> int:
        return len(self.x)

    def __getitem__(self, i: int) -> dict:
        import torch

        t = int(self.text_index[i])
        dim = self.texts.shape[1] if self.texts.ndim == 2 else 0
        text = self.texts[t] if t >= 0 else np.zeros(dim, np.float32)
        item = {"x": torch.from_numpy(self.x[i]), "mask": torch.from_numpy(self.mask[i]),
                "text": torch.from_numpy(np.asarray(text, np.float32))}
        for k, v in self.conditions.items():
            item[k] = torch.from_numpy(v[i])
        return item


def _seed_worker(worker_id: int) -> None:
    import torch

    np.random.seed(torch.initial_seed() % 2**32)


def make_loader(cache_dir: str | os.PathLike, model: str, split: str = "train", batch_size: int = 32,
                seed: int = 0, workers: int = 0, shuffle: bool | None = None, drop_last: bool = False):
    """A DataLoader over FeatureDataset(cache_dir, model, split): the same seed gives the same
    batches in the same order, whatever the number of worker processes. Shuffles the training
    split by default."""
    import torch
    from torch.utils.data import DataLoader

    ds = FeatureDataset(cache_dir, model, split)
    if len(ds) == 0:
        raise DataError(f"{cache_dir} has no {split} windows for the {model} model.")
    g = torch.Generator()
    g.manual_seed(int(seed))
    return DataLoader(ds, batch_size=batch_size, shuffle=(split == "train") if shuffle is None else shuffle,
                      num_workers=workers, generator=g, worker_init_fn=_seed_worker, drop_last=drop_last,
                      persistent_workers=False)
