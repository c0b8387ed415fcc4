"""Checkpoint folders of the motion models: safetensors + JSON, never pickle.

A model folder holds `config.json` (the model name, the denoiser's sizes, how it was trained:
data, steps, validation loss, the command) and `model.safetensors` (the EMA weights as
`denoiser.*` and the feature normalization as `stats.mean` / `stats.std`). A training folder
adds `state/train_state.safetensors` + `state/train_state.json` (online weights, optimizer,
EMA, step, RNG state, loss history) for `hoigen train --resume`.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import torch

from hoigen.diffusion.denoiser import Denoiser, DenoiserConfig
from hoigen.errors import HoigenError

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
STATE_DIR = "state"
STATE_WEIGHTS = "train_state.safetensors"
STATE_FILE = "train_state.json"
FORMAT = "hoigen-motion-diffusion"
FORMAT_VERSION = 1


class CheckpointError(HoigenError):
    """A checkpoint folder is missing, incomplete or does not match its config."""


@dataclasses.dataclass
class TensorStats:
    """Per-column feature mean and std (D,) as tensors: normalize / denormalize on torch."""

    mean: torch.Tensor
    std: torch.Tensor

    @classmethod
    def of(cls, stats) -> TensorStats:
        return cls(torch.as_tensor(np.asarray(stats.mean), dtype=torch.float32),
                   torch.as_tensor(np.asarray(stats.std), dtype=torch.float32))

    def to(self, device) -> TensorStats:
        return TensorStats(self.mean.to(device), self.std.to(device))

    def normalize(self, x):
        if isinstance(x, np.ndarray):
            return (x - self.mean.numpy()) / self.std.numpy()
        return (x - self.mean.to(x)) / self.std.to(x)

    def denormalize(self, z):
        if isinstance(z, np.ndarray):
            return z * self.std.numpy() + self.mean.numpy()
        return z * self.std.to(z) + self.mean.to(z)


@dataclasses.dataclass
class LoadedModel:
    """A motion model read from a folder: its spec name, denoiser (EMA weights, eval mode),
    normalization and the config document."""

    name: str
    denoiser: Denoiser
    stats: TensorStats
    config: dict
    folder: Path


def _write_safetensors(path: Path, tensors: dict[str, torch.Tensor], metadata: dict | None = None) -> None:
    from safetensors.torch import save

    from hoigen.io.atomic import write_bytes

    data = save({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, metadata=metadata)
    write_bytes(path, data, force=True)


def _write_json(path: Path, doc: dict) -> None:
    from hoigen.io.atomic import write_text

    write_text(path, json.dumps(doc, indent=1) + "\n", force=True)


def save_model(folder: str | os.PathLike, name: str, denoiser: torch.nn.Module, stats: TensorStats,
               config: dict, dtype: str = "float32") -> Path:
    """Write `folder`/model.safetensors (weights in `dtype`, stats in float32) and config.json."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    dt = {"float32": torch.float32, "float16": torch.float16}[dtype]
    tensors = {f"denoiser.{k}": v.to(dt) if v.is_floating_point() else v for k, v in denoiser.state_dict().items()}
    tensors["stats.mean"] = stats.mean.float()
    tensors["stats.std"] = stats.std.float()
    _write_safetensors(folder / WEIGHTS_FILE, tensors, {"format": FORMAT, "model": name})
    doc = {"format": FORMAT, "version": FORMAT_VERSION, "model": name, "dtype": dtype, **config}
    doc["size_bytes"] = (folder / WEIGHTS_FILE).stat().st_size
    _write_json(folder / CONFIG_FILE, doc)
    return folder


def read_config(folder: str | os.PathLike) -> dict:
    folder = Path(folder)
    path = folder / CONFIG_FILE
    if not path.is_file():
        raise CheckpointError(f"{folder} is not a motion model folder (no {CONFIG_FILE}); pass a folder written by "
                              "`hoigen train` or a shipped model name (see `hoigen models`).")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{path} is not readable JSON ({e}); retrain the model with `hoigen train`.") from None
    if doc.get("format") != FORMAT or "denoiser" not in doc or "model" not in doc:
        raise CheckpointError(f"{path} is not a hoigen motion model config (format {doc.get('format')!r}); "
                              "retrain the model with `hoigen train`.")
    return doc


def _read_tensors(path: Path) -> dict[str, torch.Tensor]:
    from safetensors import SafetensorError
    from safetensors.torch import load

    if not path.is_file():
        raise CheckpointError(f"{path} is missing; the checkpoint folder is incomplete, retrain it with `hoigen train`.")
    try:
        return load(path.read_bytes())
    except (SafetensorError, OSError, ValueError) as e:
        raise CheckpointError(f"{path} is not a readable safetensors file ({e}); retrain it with `hoigen train`.") from None


def check_state_dict(path: Path, expected: dict[str, torch.Tensor], found: dict[str, torch.Tensor], what: str) -> None:
    """One clear sentence for the first missing, unexpected or mis-shaped tensor."""
    for k, v in expected.items():
        if k not in found:
            raise CheckpointError(f"{path} has no tensor {k!r} that {what} needs; the file is incomplete or from "
                                  "another model, so retrain it with `hoigen train`.")
        if tuple(found[k].shape) != tuple(v.shape):
            raise CheckpointError(f"tensor {k!r} in {path} has shape {tuple(found[k].shape)} but {what} needs "
                                  f"{tuple(v.shape)}; the weights do not match their config.json, so retrain it "
                                  "with `hoigen train`.")
    extra = sorted(set(found) - set(expected))
    if extra:
        raise CheckpointError(f"{path} holds tensor {extra[0]!r} that {what} does not have; the weights do not "
                              "match their config.json, so retrain it with `hoigen train`.")


def load_model(folder: str | os.PathLike, device: str | torch.device = "cpu") -> LoadedModel:
    """The model in `folder` (config.json + model.safetensors), weights checked tensor by
    tensor against the config; float32 on `device`, in eval mode."""
    from hoigen.diffusion.models import spec

    folder = Path(folder)
    doc = read_config(folder)
    spec(doc["model"])  # a known model name
    cfg = DenoiserConfig.from_json(doc["denoiser"])
    net = Denoiser(cfg)
    path = folder / WEIGHTS_FILE
    tensors = _read_tensors(path)
    weights = {k[len("denoiser."):]: v for k, v in tensors.items() if k.startswith("denoiser.")}
    check_state_dict(path, net.state_dict(), weights, f"the {doc['model']} model of {folder / CONFIG_FILE}")
    for k in ("stats.mean", "stats.std"):
        if k not in tensors or tuple(tensors[k].shape) != (cfg.x_dim,):
            raise CheckpointError(f"{path} has no {cfg.x_dim}-column tensor {k!r} (the feature normalization); "
                                  "retrain it with `hoigen train`.")
    net.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in weights.items()})
    net.to(device).eval()
    stats = TensorStats(tensors["stats.mean"].float(), tensors["stats.std"].float()).to(device)
    return LoadedModel(doc["model"], net, stats, doc, folder)


# --- training state ---------------------------------------------------------------------------


def save_train_state(folder: str | os.PathLike, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
                     ema: torch.nn.Module, doc: dict) -> None:
    """`folder`/state/: online weights, optimizer state, EMA state (safetensors) and `doc`
    (step, config, history, RNG) plus the optimizer's param groups (JSON)."""
    folder = Path(folder) / STATE_DIR
    folder.mkdir(parents=True, exist_ok=True)
    tensors = {f"model.{k}": v for k, v in model.state_dict().items()}
    tensors.update({f"ema.{k}": v for k, v in ema.state_dict().items()})
    opt = optimizer.state_dict()
    for pid, st in opt["state"].items():
        for key, v in st.items():
            tensors[f"optim.{pid}.{key}"] = v if torch.is_tensor(v) else torch.tensor(v)
    tensors["rng.torch"] = torch.get_rng_state()
    _write_safetensors(folder / STATE_WEIGHTS, tensors)
    _write_json(folder / STATE_FILE, {**doc, "param_groups": opt["param_groups"]})


def has_train_state(folder: str | os.PathLike) -> bool:
    return (Path(folder) / STATE_DIR / STATE_FILE).is_file()


def load_train_state(folder: str | os.PathLike, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
                     ema: torch.nn.Module) -> dict:
    """Restore what save_train_state wrote into `model`, `optimizer` and `ema`; returns the doc."""
    folder = Path(folder) / STATE_DIR
    path = folder / STATE_WEIGHTS
    try:
        doc = json.loads((folder / STATE_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{folder / STATE_FILE} is not readable ({e}); start the training again without "
                              "--resume (with --force).") from None
    tensors = _read_tensors(path)
    what = "the training state of this model"
    sub = lambda prefix: {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}
    weights, ema_state = sub("model."), sub("ema.")
    check_state_dict(path, model.state_dict(), weights, what)
    check_state_dict(path, ema.state_dict(), ema_state, what)
    model.load_state_dict(weights)
    ema.load_state_dict(ema_state)
    opt = optimizer.state_dict()
    state: dict = {}
    for pid in range(sum(len(g["params"]) for g in opt["param_groups"])):
        st = {key.split(".", 2)[2]: v for key, v in tensors.items() if key.startswith(f"optim.{pid}.")}
        if st:
            state[pid] = st
    optimizer.load_state_dict({"state": state, "param_groups": doc["param_groups"]})
    if "rng.torch" in tensors:
        torch.set_rng_state(tensors["rng.torch"])
    return doc


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in (Path(folder) / WEIGHTS_FILE, Path(folder) / CONFIG_FILE) if p.is_file())

