"""The paper's tracking reward (supplement §C) as pure batched torch functions:
r = 0.8 r_body + 0.2 r_hand + 0.05 r_energy."""

from __future__ import annotations

import torch

from hoigen.physics.constants import (
    BODY_ERROR_SCALE,
    ENERGY_SCALE_M2_S4,
    HAND_ERROR_SCALE,
    HAND_FAR_M,
    HAND_NEAR_M,
    REWARD_BODY_WEIGHT,
    REWARD_ENERGY_WEIGHT,
    REWARD_HAND_WEIGHT,
)

# The most one control step can earn (every term at 1): 1.05.
MAX_REWARD = REWARD_BODY_WEIGHT + REWARD_HAND_WEIGHT + REWARD_ENERGY_WEIGHT


def rotation_error(R_sim: torch.Tensor, R_ref: torch.Tensor) -> torch.Tensor:
    """Angle (...) in radians of the rotation between R_sim and R_ref (..., 3, 3)."""
    rel = R_sim.transpose(-1, -2) @ R_ref
    cos = ((rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0) / 2.0).clamp(-1.0, 1.0)
    return torch.arccos(cos)


def body_reward(rot_err: torch.Tensor, pos_err: torch.Tensor, w_q: torch.Tensor, w_p: torch.Tensor,
                present: torch.Tensor | None = None) -> torch.Tensor:
    """r_body (N,) = 0.5 exp(-15 sum w_q e_q^2) + 0.5 exp(-15 sum w_p e_p^2).

    rot_err (N, L) radians and pos_err (N, L) metres per tracked link (the target object last);
    w_q, w_p (L,) unnormalized weights; present (N, L) bool: links that exist this frame (the
    target object may be absent); the weights are normalized to sum 1 over the present links.
    """
    mask = torch.ones_like(rot_err) if present is None else present.to(rot_err.dtype)
    wq = w_q * mask
    wp = w_p * mask
    wq = wq / wq.sum(-1, keepdim=True)
    wp = wp / wp.sum(-1, keepdim=True)
    return 0.5 * torch.exp(-BODY_ERROR_SCALE * (wq * rot_err**2).sum(-1)) + 0.5 * torch.exp(
        -BODY_ERROR_SCALE * (wp * pos_err**2).sum(-1)
    )


def hand_alpha(distance_m: torch.Tensor) -> torch.Tensor:
    """The blend alpha (...) of a hand at `distance_m` from the object: 1 within HAND_NEAR_M,
    0 beyond HAND_FAR_M, linear between."""
    return ((HAND_FAR_M - distance_m) / (HAND_FAR_M - HAND_NEAR_M)).clamp(0.0, 1.0)


def hand_reward(err_object: torch.Tensor, err_wrist: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """r_hand (N,) = exp(-5/|F| sum_f (alpha |e_f,o| + (1 - alpha) |e_f,w|)).

    err_object (N, F): finger-joint position errors (metres) in the object frame; err_wrist
    (N, F): the same in the finger's wrist frame; alpha (N, F) the blend of each finger's hand.
    """
    F = err_object.shape[-1]
    mixed = alpha * err_object + (1.0 - alpha) * err_wrist
    return torch.exp(-HAND_ERROR_SCALE / F * mixed.sum(-1))


def energy_reward(accel: torch.Tensor) -> torch.Tensor:
    """r_energy (N,) = exp(-sum_e |a_e|^2 / 900) over links' accelerations accel (N, E, 3), m/s^2."""
    return torch.exp(-(accel**2).sum((-1, -2)) / ENERGY_SCALE_M2_S4)


def total_reward(r_body: torch.Tensor, r_hand: torch.Tensor, r_energy: torch.Tensor) -> torch.Tensor:
    """r (N,) = 0.8 r_body + 0.2 r_hand + 0.05 r_energy."""
    return REWARD_BODY_WEIGHT * r_body + REWARD_HAND_WEIGHT * r_hand + REWARD_ENERGY_WEIGHT * r_energy
