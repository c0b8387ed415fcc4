"""The sampling surface the diffusion generator calls: load a motion model by shipped name or
folder, build its conditions from feature-unit windows, sample windows in feature units.

    model = load("coarse")                      # or load("path/to/my_ckpt")
    known = np.zeros((120, 214)); known[0] = first_frame_features; ...
    x = model.sample(known, text=embedding, geometry=bps_and_position, steps=50)  # (1, 120, 214)

Features are those of hoigen.data.features in a window's canonical frame
(hoigen.data.windows); which entries are conditions follows ModelSpec.known_mask, or an
explicit `known_mask`.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from hoigen.diffusion.checkpoint import CheckpointError, LoadedModel, load_model
from hoigen.diffusion.models import ModelSpec, spec
from hoigen.diffusion.sampler import Conditions, Guidance, sample

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"  # the shipped checkpoints


def shipped_models() -> dict[str, Path]:
    """Name -> folder of every model shipped in hoigen/models (those with a config.json)."""
    if not MODELS_DIR.is_dir():
        return {}
    return {p.name: p for p in sorted(MODELS_DIR.iterdir()) if (p / "config.json").is_file()}


def model_folder(name_or_path: str | os.PathLike) -> Path:
    """The folder of a shipped model name or of a user's checkpoint folder."""
    p = Path(name_or_path)
    if p.is_dir():
        return p
    ships = shipped_models()
    if str(name_or_path) in ships:
        return ships[str(name_or_path)]
    have = ", ".join(ships) or "none"
    raise CheckpointError(f"{name_or_path} is neither a shipped motion model (shipped: {have}) nor a checkpoint "
                          "folder; pass a folder written by `hoigen train` or see `hoigen models`.")


def _batch(a, dims: int) -> torch.Tensor | None:
    if a is None:
        return None
    t = torch.as_tensor(np.asarray(a, np.float32))
    return t[None] if t.dim() == dims - 1 else t


class MotionModel:
    """A loaded model with its spec: `sample` takes and returns feature units."""

    def __init__(self, loaded: LoadedModel):
        self.loaded = loaded
        self.spec: ModelSpec = spec(loaded.name)
        self.denoiser = loaded.denoiser
        self.stats = loaded.stats
        self.device = next(self.denoiser.parameters()).device

    @property
    def name(self) -> str:
        return self.loaded.name

    def known_mask(self, known) -> torch.Tensor:
        """The model's condition mask (B, L, D) for windows `known` (B, L, D) in feature units."""
        return self.spec.known_mask(_batch(known, 3))

    def conditions(self, known, known_mask=None, text=None, geometry=None, frame_cond=None) -> Conditions:
        """Conditions from feature-unit `known` (L, D) or (B, L, D); geometry: (1024, 3) BPS deltas
        and the first object position (3,) as a tuple, or the flat (3075,); frame_cond: FingerNet's
        (hand_distances (L, 100), hand_bps (L, 256, 3)) tuple or the flat (L, 868)."""
        raw = _batch(known, 3)
        mask = self.spec.known_mask(raw) if known_mask is None else _batch(known_mask, 3).float()
        B = raw.shape[0]
        if isinstance(geometry, tuple):
            geometry = self.spec.geometry_condition({"bps": _batch(geometry[0], 3), "object_position0": _batch(geometry[1], 2)})
        if isinstance(frame_cond, tuple):
            frame_cond = self.spec.frame_condition({"hand_distances": _batch(frame_cond[0], 3),
                                                    "hand_bps": _batch(frame_cond[1], 4)})
        expand = lambda t, d: None if t is None else _batch(t, d).expand(B, *_batch(t, d).shape[1:])
        cond = Conditions(known=self.stats.normalize(raw) * mask, known_mask=mask,
                          frame_cond=expand(frame_cond, 3), geometry=expand(geometry, 2),
                          text=expand(text, 2) if self.spec.text else None)
        if self.spec.geometry and cond.geometry is None:
            raise ValueError(f"the {self.name} model needs the object geometry (BPS deltas and first position)")
        if self.spec.frame_cond_dim and cond.frame_cond is None:
            raise ValueError(f"the {self.name} model needs its per-frame hand condition")
        if self.spec.text and cond.text is None:
            cond.text = torch.zeros(B, self.denoiser.config.text_dim)
        return cond.to(self.device)

    def sample(self, known, known_mask=None, text=None, geometry=None, frame_cond=None, scheduler: str = "ddim",
               steps: int = 50, seed: int = 0, inpaint: bool = True, guidance: Guidance | None = None,
               guidance_scale: float = 1.0) -> np.ndarray:
        """Windows (B, L, D) in feature units sampled under the conditions (see `conditions`);
        entries under the mask equal `known` exactly when inpaint is on. Same seed, same motion."""
        cond = self.conditions(known, known_mask, text, geometry, frame_cond)
        z = sample(self.denoiser, cond, scheduler=scheduler, steps=steps, seed=seed, inpaint=inpaint,
                   guidance=guidance, guidance_scale=guidance_scale)
        x = self.stats.denormalize(z).cpu().numpy().astype(np.float64)
        if inpaint:  # exact in feature units too (denormalize(normalize(v)) is off by float rounding)
            raw = _batch(known, 3).numpy().astype(np.float64)
            m = cond.known_mask.cpu().numpy() > 0.5
            x = np.where(m, np.broadcast_to(raw, x.shape), x)
        return x


def load(name_or_path: str | os.PathLike, device: str | torch.device = "cpu") -> MotionModel:
    """A shipped model by name ("coarse", "refine", "finger", "nav") or a user's checkpoint folder."""
    return MotionModel(load_model(model_folder(name_or_path), device))
