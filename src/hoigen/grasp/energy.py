"""The grasp energy of the paper (§5.2.2, after DexGraspNet): pure, batched, differentiable terms
on tensors, and their weighted sum.

E = w_fc E_fc + w_dis E_dis + w_pen E_pen + w_spen E_spen + w_prior E_prior + w_wrist E_wrist,
weights 1, 100, 100, 10, 1, 1 (REFERENCE "Grasp optimization"); E_fc is left out of two-handed
grasps, as the paper does. Distances are metres, angles radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

ENERGY_TERMS = ("fc", "dis", "pen", "spen", "prior", "wrist")


@dataclass(frozen=True)
class EnergyWeights:
    fc: float = 1.0
    dis: float = 100.0
    pen: float = 100.0
    spen: float = 10.0
    prior: float = 1.0
    wrist: float = 1.0


def contact_distance_energy(distance: torch.Tensor) -> torch.Tensor:
    """E_dis (...,): the sum of |signed distance| (..., K) of the contact points to the surface."""
    return distance.abs().sum(-1)


def force_closure_energy(points: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
    """E_fc (...,): the squared norm of the net wrench of unit forces along the contact normals,
    |sum n_i|^2 + |sum x_i x n_i|^2 (DexGraspNet's |G n|^2 with the grasp matrix G of the contact
    points (..., K, 3) about the origin; normals (..., K, 3)). Zero when the forces balance."""
    force = normals.sum(-2)
    torque = torch.linalg.cross(points, normals, dim=-1).sum(-2)
    return (force * force).sum(-1) + (torque * torque).sum(-1)


def segment_distance(points: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Distances (..., M, C) of points (..., M, 3) to segments a-b (..., C, 3)."""
    ab = (b - a)[..., None, :, :]  # (..., 1, C, 3)
    ap = points[..., :, None, :] - a[..., None, :, :]  # (..., M, C, 3)
    w = ((ap * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(0.0, 1.0)
    return (ap - w[..., None] * ab).norm(dim=-1)


def capsule_depth(points: torch.Tensor, capsules: torch.Tensor, radius: torch.Tensor) -> torch.Tensor:
    """How deep (..., M) each point (..., M, 3) lies inside a set of capsules (..., C, 2, 3) of
    radii (C,): max over capsules of radius - distance to the axis, 0 outside them all."""
    d = segment_distance(points, capsules[..., 0, :], capsules[..., 1, :])
    return (radius - d).amax(-1).clamp_min(0.0)


def penetration_energy(samples: torch.Tensor, capsules: torch.Tensor, radius: torch.Tensor) -> torch.Tensor:
    """E_pen (...,): the summed depth of object surface samples (M, 3) inside the hand's
    capsules (..., C, 2, 3), radii (C,)."""
    return capsule_depth(samples, capsules, radius).sum(-1)


def self_penetration_energy(centres: torch.Tensor, radius: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
    """E_spen (...,): the summed overlap r_i + r_j - |c_i - c_j| (> 0) of sphere pairs (P, 2) on
    different fingers; centres (..., S, 3), radii (S,)."""
    i, j = pairs[:, 0], pairs[:, 1]
    gap = (centres[..., i, :] - centres[..., j, :]).norm(dim=-1)
    return (radius[i] + radius[j] - gap).clamp_min(0.0).sum(-1)


def pose_prior_energy(angles: torch.Tensor, mean: torch.Tensor, std: torch.Tensor,
                      lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """E_prior (...,): the mean squared z-score of the flexion angles (..., 15) around a natural
    grasp (mean, std (15,)) plus the summed joint-limit violation (radians) outside [lower, upper]."""
    z = (angles - mean) / std
    limits = (lower - angles).clamp_min(0.0) + (angles - upper).clamp_min(0.0)
    return (z * z).mean(-1) + limits.sum(-1)


def wrist_move_energy(delta_t: torch.Tensor, delta_rotvec: torch.Tensor, scale_m: float, scale_rad: float
                      ) -> torch.Tensor:
    """E_wrist (...,): (|delta_t| / scale_m)^2 + (|delta_rot| / scale_rad)^2 for the wrist's move
    (..., 3) and turn (axis-angle, (..., 3)) away from its start pose."""
    return (delta_t * delta_t).sum(-1) / scale_m**2 + (delta_rotvec * delta_rotvec).sum(-1) / scale_rad**2


def total_energy(terms: dict[str, torch.Tensor], weights: EnergyWeights) -> torch.Tensor:
    """The weighted sum of the terms present (a missing term, e.g. fc of two hands, counts 0)."""
    return sum(getattr(weights, k) * v for k, v in terms.items())
