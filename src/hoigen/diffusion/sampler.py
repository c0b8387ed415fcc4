"""Sampling a denoiser with a diffusers scheduler (DDPM 1000 steps or DDIM n steps), the known
entries hard-masked at every step (inpainting) so a sample meets them exactly, and optional
guidance on the predicted x0. It knows nothing about what the columns mean.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import torch

from hoigen.diffusion.schedule import check_steps, make_scheduler

# guidance(x0 (B, L, D) normalized, t) -> cost (B,); its gradient w.r.t. x0 is subtracted
Guidance = Callable[[torch.Tensor, int], torch.Tensor]


@dataclasses.dataclass
class Conditions:
    """What a denoiser is conditioned on, batched, in normalized feature units.

    known (B, L, D): known values (anything where known_mask is 0); known_mask (B, L, D) 1 where
    the value is given; frame_cond (B, L, F) | None; geometry (B, G) | None; text (B, E) | None."""

    known: torch.Tensor
    known_mask: torch.Tensor
    frame_cond: torch.Tensor | None = None
    geometry: torch.Tensor | None = None
    text: torch.Tensor | None = None

    @property
    def shape(self) -> torch.Size:
        return self.known.shape

    def to(self, device) -> Conditions:
        return Conditions(**{f.name: None if getattr(self, f.name) is None else getattr(self, f.name).to(device)
                             for f in dataclasses.fields(self)})

    def model_kwargs(self, model=None) -> dict:
        """The denoiser's keyword arguments; with `model` (a Denoiser or its DDP wrapper), also
        its known_prior of these conditions, so that a caller computes it once."""
        kw = {"known": self.known, "known_mask": self.known_mask, "frame_cond": self.frame_cond,
              "geometry": self.geometry, "text": self.text}
        core = getattr(model, "module", model)
        if hasattr(core, "known_prior"):
            kw["prior"] = core.known_prior(self.known, self.known_mask)
        return kw


def target_guidance(frames, columns, values) -> Guidance:
    """A guidance cost: squared distance of x0[:, frames, columns] to `values` (B, len(frames),
    len(columns)) (normalized units) — a soft waypoint or object-goal term for entries that are
    not hard-masked."""
    f = torch.as_tensor(frames, dtype=torch.long)
    c = torch.as_tensor(columns, dtype=torch.long)

    def cost(x0: torch.Tensor, t: int) -> torch.Tensor:
        v = torch.as_tensor(values, dtype=x0.dtype, device=x0.device)
        return ((x0[:, f][:, :, c] - v) ** 2).sum((1, 2))

    return cost


@torch.no_grad()
def sample(model, cond: Conditions, scheduler: str = "ddim", steps: int = 50, seed: int = 0,
           inpaint: bool = True, guidance: Guidance | None = None, guidance_scale: float = 1.0,
           generator: torch.Generator | None = None) -> torch.Tensor:
    """x0 (B, L, D) sampled from `model` under `cond`.

    scheduler: "ddpm" (steps must be 1000) or "ddim" (deterministic, eta 0; steps divide 1000).
    inpaint: each step the known entries of x_t are replaced by the known values noised to t
    (RePaint's formula) and those of the predicted x0 by the known values; after the last step
    they are set exactly. guidance: a cost on the predicted x0 whose gradient (times
    guidance_scale) is subtracted from it before the scheduler step. The same seed gives the
    same sample."""
    steps = check_steps(scheduler, steps)
    sched = make_scheduler(scheduler)
    sched.set_timesteps(steps)
    device = cond.known.device
    gen = generator if generator is not None else torch.Generator(device="cpu").manual_seed(int(seed))
    randn = lambda: torch.randn(cond.shape, generator=gen, dtype=cond.known.dtype).to(device)
    m, known = cond.known_mask, cond.known
    x = randn()
    kw = cond.model_kwargs(model)  # the known prior is the same for every step: computed once
    B = x.shape[0]
    was_training = model.training
    model.eval()
    try:
        for t in sched.timesteps:
            ti = int(t)
            tt = torch.full((B,), ti, dtype=torch.long, device=device)
            if inpaint:
                x = m * sched.add_noise(known, randn(), tt) + (1 - m) * x
            x0 = model(x, tt, **kw)
            if guidance is not None:
                with torch.enable_grad():
                    g = x0.detach().requires_grad_(True)
                    grad, = torch.autograd.grad(guidance(g, ti).sum(), g)
                x0 = x0 - guidance_scale * grad
            if inpaint:
                x0 = m * known + (1 - m) * x0
            x = sched.step(x0, ti, x, generator=gen).prev_sample if scheduler == "ddpm" else \
                sched.step(x0, ti, x, eta=0.0).prev_sample
    finally:
        model.train(was_training)
    if inpaint:
        x = m * known + (1 - m) * x
    return x
