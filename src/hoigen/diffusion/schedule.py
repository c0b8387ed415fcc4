"""The paper's diffusion objective and the diffusers schedulers that sample it: 1000 steps,
squared-cosine betas, x0 prediction, L1 loss. The schedule lives here; the denoiser and the
motion meaning live elsewhere.
"""

from __future__ import annotations

import torch

TRAIN_STEPS = 1000  # the paper's N
BETA_SCHEDULE = "squaredcos_cap_v2"  # the cosine schedule
SCHEDULERS = ("ddpm", "ddim")


def make_scheduler(kind: str = "ddim"):
    """A diffusers DDPMScheduler or DDIMScheduler on the paper's schedule, predicting x0,
    unclipped (features are normalized, not in [-1, 1]), trailing timesteps (start at t = 999)."""
    from diffusers import DDIMScheduler, DDPMScheduler

    kw = {"num_train_timesteps": TRAIN_STEPS, "beta_schedule": BETA_SCHEDULE, "prediction_type": "sample",
              "clip_sample": False, "timestep_spacing": "trailing"}
    if kind == "ddpm":
        return DDPMScheduler(**kw)
    if kind == "ddim":
        return DDIMScheduler(**kw)
    raise ValueError(f"unknown scheduler {kind!r}; choose one of {', '.join(SCHEDULERS)}")


def check_steps(kind: str, steps: int) -> int:
    """The number of sampling steps, checked: DDPM runs all 1000; DDIM needs a divisor of 1000
    (diffusers steps t -> t - 1000 // n)."""
    from hoigen.errors import HoigenError

    steps = int(steps)
    if kind == "ddpm" and steps != TRAIN_STEPS:
        raise HoigenError(f"DDPM samples with all {TRAIN_STEPS} steps, not {steps}; use --scheduler ddim for fewer.")
    if kind == "ddim" and (steps < 1 or TRAIN_STEPS % steps):
        raise HoigenError(f"DDIM needs a step count that divides {TRAIN_STEPS} (10, 20, 50, 100, ...), not {steps}.")
    return steps


class NoiseSchedule:
    """Forward process q(x_t | x0) of the training objective (the DDPM scheduler's add_noise)."""

    def __init__(self):
        self.scheduler = make_scheduler("ddpm")

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return self.scheduler.add_noise(x0, noise, t.long())


def l1_loss(pred: torch.Tensor, target: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
    """Mean absolute error; `weight` (broadcastable to pred) weights entries, normalized by its sum."""
    err = (pred - target).abs()
    if weight is None:
        return err.mean()
    w = weight.expand_as(err)
    return (err * w).sum() / w.sum().clamp_min(1.0)
