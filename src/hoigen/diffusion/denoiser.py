"""The one transformer denoiser of the four motion models (supplement §B.1): a noisy window x_t,
its masked known values, per-frame and per-window conditions, the timestep and the text
embedding in; the clean window x0 out. It knows nothing about the noise schedule.
"""

from __future__ import annotations

import dataclasses
import math

import torch
from torch import nn


@dataclasses.dataclass(frozen=True)
class DenoiserConfig:
    """Sizes of one denoiser. x_dim: feature columns D; frames: window length L; frame_cond_dim:
    per-frame condition columns (0: none); geometry_dim: flattened per-window geometry (object
    BPS, 0: none); text_dim: text embedding size (0: no text)."""

    x_dim: int
    frames: int
    frame_cond_dim: int = 0
    geometry_dim: int = 0
    text_dim: int = 0
    d_model: int = 128
    layers: int = 4
    heads: int = 4
    ff_mult: int = 2
    geometry_hidden: int = 256
    dropout: float = 0.0  # dropout's random masks cost ~15 % of a CPU step; the noise regularizes
    known_interpolation: bool = False  # feed known entries interpolated over time (see interpolate_known)
    residual_on_known: bool = False  # predict x0 as interpolate_known(known) + the network's output

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, doc: dict) -> DenoiserConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in doc.items() if k in names})


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding (B, dim) of integer timesteps t (B,)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = t.float()[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], -1)
    return torch.nn.functional.pad(emb, (0, dim % 2))


def interpolate_known(known: torch.Tensor, known_mask: torch.Tensor) -> torch.Tensor:
    """(B, L, D): each column's known values linearly interpolated over time between its known
    frames, held before the first and after the last, 0 in a column with none. A waypoint every
    30 frames becomes a path through them and a first and last object pose a straight move:
    a dense form of the same condition that a small, briefly trained network follows at once."""
    _B, L, _D = known.shape
    # computed time-last (B, D, L): torch's cummax is ~3x faster along a contiguous last axis
    m = (known_mask > 0.5).transpose(1, 2)
    t = torch.arange(L, device=known.device, dtype=torch.int32)
    prev = torch.cummax(torch.where(m, t, -1), -1).values  # the last known frame at or before t, -1: none
    nxt = (L - 1) - torch.cummax(torch.where(m, (L - 1) - t, -1).flip(-1), -1).values.flip(-1)  # L: none
    has_prev, has_next = prev >= 0, nxt < L
    values = known.transpose(1, 2).contiguous()
    v_prev = torch.gather(values, -1, prev.clamp(min=0).long())
    v_next = torch.gather(values, -1, nxt.clamp(max=L - 1).long())
    w = (t - prev).to(known.dtype) / (nxt - prev).clamp(min=1).to(known.dtype)
    both = v_prev + w * (v_next - v_prev)
    out = torch.where(has_prev & has_next, both, torch.where(has_prev, v_prev, torch.where(has_next, v_next, 0.0)))
    return out.transpose(1, 2)


class Denoiser(nn.Module):
    """x0-predicting transformer encoder.

    forward(x_t (B, L, D), t (B,) int, known (B, L, D), known_mask (B, L, D) in {0, 1},
    frame_cond (B, L, F) | None, geometry (B, G) | None, text (B, E) | None,
    prior: known_prior(known, known_mask) if the caller has it) -> x0 (B, L, D).

    Each frame token is a projection of [x_t, known · mask (or interpolate_known(known, mask) with
    config.known_interpolation), mask, frame_cond] plus a learned
    position embedding; the window's condition (timestep embedding + text projection + object
    geometry MLP, as in CHOIS the text is added to the timestep embedding) is one prefix token
    and is also added to every frame token.
    """

    def __init__(self, config: DenoiserConfig):
        super().__init__()
        self.config = c = config
        d = c.d_model
        self.inp = nn.Linear(3 * c.x_dim + c.frame_cond_dim, d)
        self.pos = nn.Parameter(torch.zeros(1, c.frames + 1, d))
        nn.init.normal_(self.pos, std=0.02)
        self.time = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        self.text = nn.Linear(c.text_dim, d) if c.text_dim else None
        self.geometry = (nn.Sequential(nn.Linear(c.geometry_dim, c.geometry_hidden), nn.SiLU(),
                                       nn.Linear(c.geometry_hidden, d)) if c.geometry_dim else None)
        layer = nn.TransformerEncoderLayer(d, c.heads, c.ff_mult * d, c.dropout, activation="gelu",
                                           batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, c.layers, enable_nested_tensor=False)
        self.out = nn.Sequential(nn.LayerNorm(d), nn.Linear(d, c.x_dim))

    def condition(self, t, geometry=None, text=None) -> torch.Tensor:
        """(B, d_model): the window's condition embedding."""
        c = self.time(timestep_embedding(t, self.config.d_model))
        if self.text is not None and text is not None:
            c = c + self.text(text)
        if self.geometry is not None and geometry is not None:
            c = c + self.geometry(geometry)
        return c

    def known_prior(self, known, known_mask) -> torch.Tensor | None:
        """interpolate_known(known, known_mask) where this denoiser reads it, else None: a sampler
        computes it once for all its steps and passes it to forward as `prior`."""
        c = self.config
        return interpolate_known(known, known_mask) if c.known_interpolation or c.residual_on_known else None

    def forward(self, x_t, t, known, known_mask, frame_cond=None, geometry=None, text=None, prior=None):
        _B, L, D = x_t.shape
        if L > self.config.frames or D != self.config.x_dim:
            raise ValueError(f"the denoiser takes up to {self.config.frames} frames of {self.config.x_dim} columns, "
                             f"got {L} x {D}")
        if prior is None:
            prior = self.known_prior(known, known_mask)
        given = prior if self.config.known_interpolation else known * known_mask
        parts = [x_t, given, known_mask]
        if self.config.frame_cond_dim:
            parts.append(frame_cond)
        h = self.inp(torch.cat(parts, -1))
        c = self.condition(t, geometry, text)
        h = torch.cat([c[:, None], h + c[:, None]], 1) + self.pos[:, :L + 1]
        h = self.encoder(h)
        out = self.out(h[:, 1:])
        if self.config.residual_on_known:  # the conditions' interpolation is the prior; the net adds the rest
            out = out + prior
        return out
