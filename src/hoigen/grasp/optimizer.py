"""The grasp optimizer of the paper (§5.2.2, supplement §B.2, after DexGraspNet): annealed
gradient steps on the grasp energy of a batch of candidate hand poses, one or two hands at once,
from a start wrist pose (the rule provider's, or a predicted one) with the flat hand and, for
every other candidate, the fingers wrapped around what the palm faces (`grasp.wrap`).

Each iteration takes an RMSProp-scaled gradient step on every candidate's wrist pose and finger
angles, resamples its contact points (each with probability 0.5) among the palm-side points
within reach of the surface in a start pose (on a pole: the wrapped finger pads), and keeps the
proposal by Metropolis acceptance at a temperature that decays. The object's signed distance at
the contact points is the exact one (`scene.mesh.MeshSDF.nearest`, value and gradient),
linearised for autograd: only 4 points per hand are asked per step, so no SDF grid (and its
interpolation error at edges) is needed. Penetration counts object surface samples near each
hand (20,000 over the triangles in reach, redrawn denser where they lie over 4 mm apart) inside
the hand's capsules. A candidate passes when every contact lies within 5 mm of the surface and
nothing penetrates by more than 2 mm (hand surface points inside the object by the exact SDF,
object samples inside the hand's capsules); the run stops early once the lowest-energy candidate
passes; the lowest-energy passing candidate wins, else the best one with a warning.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from hoigen.body.hand import hand_model
from hoigen.body.skeleton import BodyModel
from hoigen.conventions import SIDES
from hoigen.errors import NoGraspError
from hoigen.geometry.rotations import axis_angle_to_matrix
from hoigen.grasp.energy import (
    EnergyWeights,
    capsule_depth,
    contact_distance_energy,
    force_closure_energy,
    pose_prior_energy,
    self_penetration_energy,
    total_energy,
    wrist_move_energy,
)
from hoigen.grasp.hand import GraspHand, HandPose, grasp_hand, pose_hand, surface_points
from hoigen.grasp.provider import GraspRequest
from hoigen.grasp.types import Grasp, HandGrasp
from hoigen.grasp.wrap import wrap_angles
from hoigen.scene.mesh import MeshSDF, sample_surface

CONTACT_TOL_M = 0.005  # success: every contact point this close to the surface
PENETRATION_TOL_M = 0.002  # success: nothing deeper than this inside the other
REACH_MARGIN_M = 0.05  # object samples and triangles kept within the hand's reach plus this
# Object samples near a hand lie at most this far apart (a finger capsule is ~8 mm thick): the
# paper's 20,000 over a whole table would be one per 12 mm, and fingers slip between them.
MAX_SAMPLE_SPACING_M = 0.004
WRAP_REACH_M = 0.2
START_CLEAR_TRIES = 3  # moves of a start wrist out of the object (`clear_start`)
START_CLEARANCE_M = 0.002  # ... each by the deepest point's depth plus this  # the wrap start looks at the surface this far around the hand's middle
MAX_SURFACE_DRAWS = 2_000_000  # surface points drawn at most to reach that spacing
# Contacts are drawn among the palm-side points this close to the surface in a start pose: on a
# thin pole most of the palm is out of reach (the wrist end of the palm lies ~7 cm from it), and
# contacts drawn there are either rejected or drag the hand off; the finger pads wrapped around
# it are the ones the contact energy can pull onto the surface.
CONTACT_REACH_M = 0.008


class GraspWarning(UserWarning):
    """No optimized candidate met the success thresholds; the best one was returned."""


@dataclass(frozen=True)
class OptimizerConfig:
    """The annealing schedule and batch. The paper runs 6000 iterations of 128 candidates on a
    GPU (~3 min); the defaults here fit ~10 s on 2 CPU cores from a good start pose: the step
    size keeps the paper's schedule, the temperature's is compressed to the run's length so it
    cools as far as the paper's does."""

    candidates: int = 12
    iterations: int = 200
    contacts: int = 4
    surface_samples: int = 20_000
    # RMSProp-scaled steps per parameter group (each parameter moves about this far per step):
    # wrist position (m), wrist turn (rad), finger angles (rad). The paper's one step of 0.005
    # over 6000 iterations lets a finger travel ~5 rad; 200 iterations need larger finger steps,
    # and the wrist's must stay well under the 2 mm penetration threshold.
    step_m: float = 0.002
    step_rad: float = 0.01
    step_finger_rad: float = 0.02
    step_decay: float = 0.95
    final_step_fraction: float = 0.1  # the steps decay x0.95 per period down to this at the end
    rmsprop_mu: float = 0.98
    temperature: float = 18.0
    temperature_decay: float = 0.95
    temperature_period: float | None = None  # None: 30 steps of the paper's 6000, scaled
    switch_probability: float = 0.5
    switch_until: float = 0.75  # contacts are resampled in this first share of the run, then settle
    init_jitter_m: float = 0.01  # start wrist positions of candidates 1.. scattered this much
    init_jitter_rad: float = 0.08
    wrist_scale_m: float = 0.05  # E_wrist = 1 for a 5 cm move ...
    wrist_scale_rad: float = 0.35  # ... or a 20 deg turn
    weights: EnergyWeights = field(default_factory=EnergyWeights)
    # Early stop: from this share of the run on, every `check_every` iterations the lowest-energy
    # candidate is checked against the success thresholds (exactly), and the run ends once it
    # passes. None runs every iteration.
    stop_check_from: float | None = 0.4
    check_every: int = 10
    # CPU threads while optimizing: the tensors are small, so one thread beats several (and on a
    # shared machine by far); None keeps torch's setting.
    threads: int | None = 1

    def temperature_at(self, it: int) -> float:
        period = self.temperature_period or 30.0 * self.iterations / 6000.0
        return self.temperature * self.temperature_decay ** (it / period)

    def step_scale_at(self, it: int) -> float:
        """The steps' decay factor at iteration `it`: x step_decay every period, the period set
        so that it reaches final_step_fraction at the end."""
        period = self.iterations * np.log(self.step_decay) / np.log(self.final_step_fraction)
        return self.step_decay ** (it // max(period, 1.0))

    def steps(self) -> np.ndarray:
        """(21,) base step per parameter of one hand: move (3), turn (3), fingers (15)."""
        return np.r_[np.full(3, self.step_m), np.full(3, self.step_rad), np.full(15, self.step_finger_rad)]


@dataclass
class HandOutcome:
    """One optimized hand, object frame: contacts (K, 3), their signed distances (K,) metres,
    penetration_m (the deeper of hand-in-object and object-in-hand)."""

    side: str
    contacts: np.ndarray
    contact_distance_m: np.ndarray
    penetration_m: float


@dataclass
class GraspResult:
    """What the optimizer found: the grasp, whether it passed the thresholds, its energy terms
    (unweighted) and total, per-hand outcomes, how many candidates passed, the minimum energy
    per iteration, and the wall time in seconds."""

    grasp: Grasp
    passed: bool
    energy: float
    terms: dict[str, float]
    start_energy: float
    hands: list[HandOutcome]
    candidates_passed: int
    history: np.ndarray  # (iterations run,): an early stop ends it before config.iterations
    wall_s: float

    @property
    def max_contact_m(self) -> float:
        return max(float(np.abs(h.contact_distance_m).max()) for h in self.hands)

    @property
    def mean_contact_m(self) -> float:
        return float(np.mean([np.abs(h.contact_distance_m).mean() for h in self.hands]))

    @property
    def penetration_m(self) -> float:
        return max(h.penetration_m for h in self.hands)


class _Problem:
    """The object-side data of one optimization: per hand the exact SDF near its start, and the
    object surface samples within its reach.

    The paper raises DexGraspNet's 2,000 samples to 20,000 to keep them dense on large objects;
    over a whole table that is still one per 12 mm, and a finger (8 mm radius) slips between
    them. So the 20,000 are drawn within each hand's reach (`_samples_in_ball`)."""

    def __init__(self, mesh, sdf: MeshSDF, hands: list[tuple[np.ndarray, float]], samples: int, seed: int,
                 device, dtype):
        self.sdf, self.samples = [], []
        tri = np.asarray(mesh.vertices, float)[np.asarray(mesh.faces)]
        centroid = tri.mean(1)
        extent = np.linalg.norm(tri - centroid[:, None], axis=-1).max(1)
        for centre, radius in hands:
            radius = radius + REACH_MARGIN_M
            self.sdf.append(sdf.restricted(centre, radius))
            faces = np.flatnonzero(np.linalg.norm(centroid - centre, axis=1) - extent <= radius)
            near = np.zeros((0, 3))
            if len(faces):
                near = _samples_in_ball(mesh.submesh([faces], append=True), centre, radius, samples, seed)
            self.samples.append(SurfaceSamples(near, device, dtype))


def _samples_in_ball(mesh, centre: np.ndarray, radius: float, samples: int, seed: int) -> np.ndarray:
    """Area-uniform surface points (M, 3) of `mesh` inside the ball (centre (3,), radius m):
    `samples` drawn over the mesh and kept inside, redrawn denser where the kept ones are further
    apart than MAX_SAMPLE_SPACING_M (a hand on one big triangle, a table top, keeps few of them)."""
    pts, _ = sample_surface(mesh, samples, seed)
    near = pts[np.linalg.norm(pts - centre, axis=1) < radius]
    area_m2 = mesh.area * len(near) / samples  # of the surface inside the ball
    wanted = int(np.ceil(area_m2 / MAX_SAMPLE_SPACING_M**2))
    if len(near) and wanted > len(near):
        n = min(MAX_SURFACE_DRAWS, int(samples * wanted / len(near)))
        pts, _ = sample_surface(mesh, n, seed)
        near = pts[np.linalg.norm(pts - centre, axis=1) < radius]
    return near


def _hand_ball(hand: GraspHand, wrist_R: np.ndarray, wrist_t: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (3,) and radius of a ball around the hand at a wrist pose: the flat hand's
    bounding ball (bent fingers stay inside it)."""
    with torch.no_grad():
        eye = torch.eye(3, dtype=hand.points.dtype, device=hand.points.device)
        flat = pose_hand(hand, eye, torch.zeros_like(eye[0]), torch.zeros_like(hand.rest))
        pts = surface_points(hand, flat).cpu().double().numpy()
    centre = 0.5 * (pts.min(0) + pts.max(0))
    return wrist_t + wrist_R @ centre, float(np.linalg.norm(pts - centre, axis=1).max())


def clear_start(hand: GraspHand, sdf: MeshSDF, wrist_R: np.ndarray, wrist_t: np.ndarray) -> np.ndarray:
    """The start wrist position (3,) moved out of the object where the flat hand at wrist_R (3, 3),
    wrist_t (3,) has points inside it deeper than PENETRATION_TOL_M: along the mean outward
    normal of those points, by their depth (up to START_CLEAR_TRIES times). A fingertip sunk
    whole into a thin part (a screen seen from the back) is out of the penetration energy's
    sight: the object's surface samples around it pull it sideways, not back out."""
    t = np.asarray(wrist_t, float)
    R = torch.as_tensor(wrist_R, dtype=hand.points.dtype, device=hand.points.device)
    for _ in range(START_CLEAR_TRIES):
        with torch.no_grad():
            pose = pose_hand(hand, R, torch.as_tensor(t, dtype=R.dtype, device=R.device), torch.zeros_like(hand.rest))
            pts = surface_points(hand, pose).cpu().double().numpy()
        d, normal = sdf.nearest(pts)
        inside = d < -PENETRATION_TOL_M
        if not inside.any():
            break
        out = normal[inside].mean(0)
        if np.linalg.norm(out) < 1e-6:
            break
        t = t + out / np.linalg.norm(out) * (float(-d[inside].min()) + START_CLEARANCE_M)
    return t


def _reachable_candidates(hand: GraspHand, sdf: MeshSDF, wrist_R: torch.Tensor, wrist_t: torch.Tensor,
                          start_angles: torch.Tensor, contacts: int) -> torch.Tensor:
    """Indices (k,) into hand.candidates of the palm-side points within CONTACT_REACH_M of the
    surface in any of the start finger poses start_angles (B, 15) at the start wrist (3, 3), (3,);
    all candidates where fewer than `contacts` are that close (a start away from the surface)."""
    with torch.no_grad():
        angles = torch.unique(start_angles, dim=0)
        pose = pose_hand(hand, wrist_R, wrist_t, angles)
        x = surface_points(hand, pose, hand.candidates.expand(len(angles), -1))  # (A, K, 3)
    d = np.abs(sdf(x.cpu().double().numpy().reshape(-1, 3))).reshape(len(angles), -1).min(0)
    near = np.flatnonzero(d <= CONTACT_REACH_M)
    if len(near) < contacts:
        return torch.arange(len(hand.candidates), device=hand.candidates.device)
    return torch.as_tensor(near, dtype=torch.long, device=hand.candidates.device)


def _signed_distance(sdf: MeshSDF, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Signed distance (...,) of points x (..., 3) with its exact gradient for autograd (the
    value at x, linear in x around it), and the outward normals (..., 3) (no gradient)."""
    d0, n0 = sdf.nearest(x.detach().cpu().double().numpy())
    d0 = torch.as_tensor(d0, dtype=x.dtype, device=x.device)
    n = torch.as_tensor(n0, dtype=x.dtype, device=x.device)
    return d0 + ((x - x.detach()) * n).sum(-1), n


class SurfaceSamples:
    """Object surface samples (M, 3) near one hand, with a k-d tree (scipy) to find the few
    that can lie inside a capsule."""

    def __init__(self, points: np.ndarray, device, dtype):
        from scipy.spatial import cKDTree

        self.points = torch.as_tensor(points, dtype=dtype, device=device)
        self.tree = cKDTree(points) if len(points) else None

    def __len__(self) -> int:
        return len(self.points)

    def depth(self, capsules: torch.Tensor, radius: torch.Tensor) -> torch.Tensor:
        """Summed depth (B,) of the samples inside each candidate's hand capsules (B, C, 2, 3),
        radii (C,): `penetration_energy` over all samples, computed only for the samples within
        each capsule's bounding ball."""
        B, C = capsules.shape[:2]
        out = torch.zeros(B, dtype=capsules.dtype, device=capsules.device)
        if self.tree is None:
            return out
        ends = capsules.detach().cpu().double().numpy().reshape(B * C, 2, 3)
        r = np.tile(radius.detach().cpu().double().numpy(), B)
        centre = ends.mean(1)
        ball = 0.5 * np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1) + r
        hits = self.tree.query_ball_point(centre, ball)
        counts = np.fromiter((len(h) for h in hits), int, len(hits))
        if not counts.any():
            return out
        cap = torch.as_tensor(np.repeat(np.arange(B * C), counts), device=capsules.device)
        sample = torch.as_tensor(np.concatenate([h for h in hits if h]).astype(np.int64), device=capsules.device)
        rad = radius.repeat(B)
        with torch.no_grad():  # only the pairs with the sample inside add value or gradient
            inside = torch.nonzero(self._pair_depth(capsules.reshape(B * C, 2, 3)[cap], self.points[sample],
                                                    rad[cap]) > 0)[:, 0]
        if not len(inside):
            return out
        cap, sample = cap[inside], sample[inside]
        depth = self._pair_depth(capsules.reshape(B * C, 2, 3)[cap], self.points[sample], rad[cap])
        # A sample inside several capsules counts once, at its deepest (as capsule_depth).
        key = torch.div(cap, C, rounding_mode="floor") * len(self.points) + sample
        unique, which = torch.unique(key, return_inverse=True)
        deepest = torch.zeros(len(unique), dtype=depth.dtype, device=depth.device)
        deepest = deepest.scatter_reduce(0, which, depth, reduce="amax", include_self=True)
        return out.index_add(0, torch.div(unique, len(self.points), rounding_mode="floor"), deepest)

    @staticmethod
    def _pair_depth(seg: torch.Tensor, x: torch.Tensor, radius: torch.Tensor) -> torch.Tensor:
        """Depth (P,) of points x (P, 3) inside capsules seg (P, 2, 3) of radii (P,), 0 outside."""
        ab, ax = seg[:, 1] - seg[:, 0], x - seg[:, 0]
        w = ((ax * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(0.0, 1.0)
        return (radius - (ax - w[:, None] * ab).norm(dim=-1)).clamp_min(0.0)


def grasp_terms(hands: list[GraspHand], problem: _Problem, wrist_R0: torch.Tensor, wrist_t0: torch.Tensor,
                params: torch.Tensor, contact_idx: torch.Tensor, config: OptimizerConfig,
                ) -> tuple[dict[str, torch.Tensor], list[HandPose], torch.Tensor]:
    """Energy terms (B,) of candidates params (B, H, 21) = wrist move (3), wrist turn (3,
    axis-angle, applied in the start wrist's frame), finger angles (15), contacts (B, H, K) indices
    into each hand's candidates; starts wrist_R0 (H, 3, 3), wrist_t0 (H, 3). Also the posed hands
    and the contact points (B, H, K, 3)."""
    terms = {k: 0.0 for k in ("dis", "pen", "spen", "prior", "wrist")}
    posed, contacts, normals = [], [], []
    for h, hand in enumerate(hands):
        p = params[:, h]
        R = wrist_R0[h] @ axis_angle_to_matrix(p[:, 3:6])
        pose = pose_hand(hand, R, wrist_t0[h] + p[:, :3], p[:, 6:])
        x = surface_points(hand, pose, hand.candidates[contact_idx[:, h]])  # (B, K, 3)
        d, n = _signed_distance(problem.sdf[h], x)
        terms["dis"] = terms["dis"] + contact_distance_energy(d)
        terms["pen"] = terms["pen"] + problem.samples[h].depth(pose.capsules, hand.capsule_radius)
        terms["spen"] = terms["spen"] + self_penetration_energy(pose.spheres, hand.sphere_radius, hand.sphere_pairs)
        terms["prior"] = terms["prior"] + pose_prior_energy(p[:, 6:], hand.prior_mean, hand.prior_std,
                                                            hand.lower, hand.upper)
        terms["wrist"] = terms["wrist"] + wrist_move_energy(p[:, :3], p[:, 3:6], config.wrist_scale_m,
                                                            config.wrist_scale_rad)
        posed.append(pose)
        contacts.append(x)
        normals.append(n)
    if len(hands) == 1:  # force closure of one hand; two hands share the load (the paper drops it)
        terms["fc"] = force_closure_energy(contacts[0], normals[0])
    return terms, posed, torch.stack(contacts, 1)


def optimize_grasp(body: BodyModel, request: GraspRequest, starts: dict[str, tuple[np.ndarray, np.ndarray]],
                   config: OptimizerConfig | None = None, seed: int = 0, device=None,
                   start_angles: dict[str, np.ndarray] | None = None) -> dict:
    """Optimize a grasp of `request.mesh` by the hands in `starts` (side -> start wrist R (3, 3),
    t (3,), object frame), from the flat hand and, for every other candidate, from
    `start_angles` (side -> 15 flexion angles) where given.

    Returns a dict: sides, hands, the chosen candidate's wrist_R (H, 3, 3), wrist_t (H, 3),
    angles (H, 15), palm (H, 3), and the GraspResult figures; `OptimizedGraspProvider` wraps it.
    """
    config = config or OptimizerConfig()
    device = torch.device(device or "cpu")
    threads = torch.get_num_threads()
    if config.threads and device.type == "cpu":
        torch.set_num_threads(config.threads)
    try:
        return _optimize(body, request, starts, config, seed, device, start_angles or {})
    finally:
        torch.set_num_threads(threads)


def _optimize(body, request, starts, config, seed, device, start_angles) -> dict:
    dtype = torch.float32
    t_start = time.perf_counter()
    sides = [s for s in SIDES if s in starts]
    hands = [grasp_hand(body, s, device, dtype) for s in sides]
    sdf = request.sdf if isinstance(request.sdf, MeshSDF) else MeshSDF(request.mesh)
    problem = _Problem(request.mesh, sdf, [_hand_ball(h, *starts[s]) for h, s in zip(hands, sides)],
                       config.surface_samples, seed, device, dtype)
    R0 = torch.as_tensor(np.stack([starts[s][0] for s in sides]), dtype=dtype, device=device)
    t0 = torch.as_tensor(np.stack([starts[s][1] for s in sides]), dtype=dtype, device=device)
    B, H, K = config.candidates, len(hands), config.contacts
    gen = torch.Generator(device=device).manual_seed(seed)

    def rand(*shape):
        return torch.rand(*shape, generator=gen, device=device, dtype=dtype)

    def randn(*shape):
        return torch.randn(*shape, generator=gen, device=device, dtype=dtype)

    params = torch.zeros(B, H, 21, dtype=dtype, device=device)
    params[1:, :, :3] = config.init_jitter_m * randn(B - 1, H, 3)
    params[1:, :, 3:6] = config.init_jitter_rad * randn(B - 1, H, 3)
    params[:, :, 6:] = torch.stack([h.rest for h in hands])
    for h, side in enumerate(sides):  # every other candidate from the given fingers, if any
        if side in start_angles:
            params[1::2, h, 6:] = torch.as_tensor(start_angles[side], dtype=dtype, device=device)
    reach = [_reachable_candidates(hand, problem.sdf[h], R0[h], t0[h], params[:, h, 6:], K)
             for h, hand in enumerate(hands)]
    n_cand = torch.tensor([len(r) for r in reach], device=device)
    table = torch.zeros(H, int(n_cand.max()), dtype=torch.long, device=device)
    for h, r in enumerate(reach):
        table[h, :len(r)] = r
    hand_of = torch.arange(H, device=device)[None, :, None].expand(B, H, K)

    def draw():
        """Contact indices (B, H, K) into each hand's candidates, uniform over its reachable ones."""
        return table[hand_of, (rand(B, H, K) * n_cand[None, :, None]).long()]

    contact_idx = draw()

    def evaluate(p, idx):
        p = p.detach().requires_grad_(True)
        terms, _, _ = grasp_terms(hands, problem, R0, t0, p, idx, config)
        energy = total_energy(terms, config.weights)
        (grad,) = torch.autograd.grad(energy.sum(), p)
        return energy.detach(), grad

    energy, grad = evaluate(params, contact_idx)
    start_energy = float(energy.min())
    ema = torch.zeros(H, 21, dtype=dtype, device=device)
    steps = torch.as_tensor(config.steps(), dtype=dtype, device=device)
    history = np.empty(config.iterations)
    for it in range(config.iterations):
        ema = config.rmsprop_mu * ema + (1 - config.rmsprop_mu) * (grad * grad).mean(0)
        # Bias-corrected (Adam's correction): the paper's zero-started average makes the first
        # steps ~7x the step size, enough to push a finger through a thin part.
        scale = (ema / (1 - config.rmsprop_mu ** (it + 1))).sqrt() + 1e-6
        proposal = params - config.step_scale_at(it) * steps * grad / scale
        resample = config.switch_probability if it < config.switch_until * config.iterations else 0.0
        switch = rand(B, H, K) < resample
        new_idx = torch.where(switch, draw(), contact_idx)
        new_energy, new_grad = evaluate(proposal, new_idx)
        accept = rand(B) < torch.exp((energy - new_energy) / config.temperature_at(it))
        params = torch.where(accept[:, None, None], proposal, params)
        contact_idx = torch.where(accept[:, None, None], new_idx, contact_idx)
        grad = torch.where(accept[:, None, None], new_grad, grad)
        energy = torch.where(accept, new_energy, energy)
        history[it] = float(energy.min())
        if config.stop_check_from is not None and it + 1 >= config.stop_check_from * config.iterations \
                and (it + 1) % config.check_every == 0 and _lowest_passes(hands, problem, R0, t0, params,
                                                                         contact_idx, energy, config):
            history = history[:it + 1]
            break

    with torch.no_grad():
        terms, posed, contacts = grasp_terms(hands, problem, R0, t0, params, contact_idx, config)
    order = torch.argsort(energy).tolist()
    outcomes = [_outcome(hands, problem, posed, contacts, b) for b in range(B)]
    passing = [b for b in order if _passes(outcomes[b])]
    best = passing[0] if passing else order[0]
    p = params[best]
    wrist_R = (R0 @ axis_angle_to_matrix(p[:, 3:6])).cpu().double().numpy()
    wrist_t = (t0 + p[:, :3]).cpu().double().numpy()
    return {
        "sides": sides, "hands": hands, "wrist_R": wrist_R, "wrist_t": wrist_t, "angles": p[:, 6:].cpu().double().numpy(),
        "palm": np.stack([pose.palm[best].cpu().double().numpy() for pose in posed]),
        "passed": bool(passing), "energy": float(energy[best]),
        "terms": {k: float(v[best]) if torch.is_tensor(v) else float(v) for k, v in terms.items()},
        "start_energy": start_energy, "outcomes": outcomes[best], "candidates_passed": len(passing),
        "history": history, "wall_s": time.perf_counter() - t_start, "sdf": sdf,
    }


def _outcome(hands, problem: _Problem, posed: list[HandPose], contacts: torch.Tensor, b: int) -> list[HandOutcome]:
    """Exact success figures of candidate b: contact distances and penetration per hand."""
    out = []
    for h, hand in enumerate(hands):
        x = contacts[b, h].cpu().double().numpy()
        d_contact = problem.sdf[h](x)
        d_hand = problem.sdf[h](surface_points(hand, posed[h])[b].cpu().double().numpy())
        obj_in_hand = capsule_depth(problem.samples[h].points, posed[h].capsules[b], hand.capsule_radius)
        pen = max(float(-d_hand.min()), float(obj_in_hand.max()) if len(obj_in_hand) else 0.0, 0.0)
        out.append(HandOutcome(hand.side, x, d_contact, pen))
    return out


def _lowest_passes(hands, problem: _Problem, R0, t0, params, contact_idx, energy, config) -> bool:
    """Whether the lowest-energy candidate meets the success thresholds now."""
    b = int(torch.argmin(energy))
    with torch.no_grad():
        _, posed, contacts = grasp_terms(hands, problem, R0, t0, params[b:b + 1], contact_idx[b:b + 1], config)
    return _passes(_outcome(hands, problem, posed, contacts, 0))


def _passes(outcome: list[HandOutcome]) -> bool:
    return all(float(np.abs(h.contact_distance_m).max()) <= CONTACT_TOL_M and h.penetration_m < PENETRATION_TOL_M
               for h in outcome)


class OptimizedGraspProvider:
    """The paper's grasp optimization as a grasp provider ("optimized"): starts from
    `request.wrist_start` where given, else from the rule provider's wrists (which also supply
    the stance, and are first moved out of the object where the flat hand sinks into it:
    `clear_start`), and optimizes wrist poses and finger angles of those hands together."""

    name = "optimized"

    def __init__(self, config: OptimizerConfig | None = None, seed: int = 0, device=None):
        self.config = config or OptimizerConfig()
        self.seed = seed
        self.device = device
        self.last_result: GraspResult | None = None

    def grasp(self, body: BodyModel, request: GraspRequest) -> Grasp:
        return self.optimize(body, request).grasp

    def optimize(self, body: BodyModel, request: GraspRequest) -> GraspResult:
        """The full result (energies, contacts, success); warns (GraspWarning) when no candidate
        met the thresholds."""
        from hoigen.procedural.interaction import RuleGraspProvider

        try:
            rule = RuleGraspProvider().grasp(body, request)
        except NoGraspError:
            if not request.wrist_start:
                raise
            rule = None
        starts = dict(request.wrist_start) if request.wrist_start else \
            {h.side: (h.wrist_R, h.wrist_t) for h in rule.hands}
        # Fingers wrapped around what the palm faces are a second start (a pole needs them
        # curled around it, which flat fingers rarely reach in 200 iterations).
        sdf = request.sdf if isinstance(request.sdf, MeshSDF) else MeshSDF(request.mesh)
        angles = {}
        for side, (R, t) in list(starts.items()):
            hand = grasp_hand(body, side)
            if not request.wrist_start:  # a given start is the caller's to keep
                t = clear_start(hand, sdf, R, t)
                starts[side] = (R, t)
            angles[side] = wrap_angles(hand, sdf.restricted(_hand_ball(hand, R, t)[0], WRAP_REACH_M), R, t,
                                       hand_model(body, side).closed_rad)
        request = replace(request, sdf=sdf)
        out = optimize_grasp(body, request, starts, self.config, self.seed, self.device, angles)
        hands = []
        for h, side in enumerate(out["sides"]):
            _d, normal = out["sdf"].nearest(out["palm"][h])
            oc = out["outcomes"][h]
            pose = out["hands"][h].pose_axis_angle(torch.as_tensor(out["angles"][h])).numpy()
            hands.append(HandGrasp(side, out["wrist_R"][h], out["wrist_t"][h], pose.astype(float), normal,
                                   oc.penetration_m, float(np.abs(oc.contact_distance_m).max())))
        style = "two_hand" if len(hands) == 2 else "one_hand"
        if rule is not None:
            grasp = Grasp(tuple(hands), rule.facing_rad, rule.lateral_m, rule.near_face_m, style, self.name)
        else:
            toward = np.asarray(request.toward_local_xy, float)
            grasp = Grasp(tuple(hands), float(np.arctan2(toward[0], -toward[1])), 0.0, 0.0, style, self.name)
        result = GraspResult(grasp, out["passed"], out["energy"], out["terms"], out["start_energy"],
                             out["outcomes"], out["candidates_passed"], out["history"], out["wall_s"])
        if not result.passed:
            warnings.warn(
                f"no optimized grasp of the {request.category} met the thresholds (contacts within "
                f"{CONTACT_TOL_M * 1000:.0f} mm, penetration under {PENETRATION_TOL_M * 1000:.0f} mm); using the "
                f"best one: contacts within {result.max_contact_m * 1000:.1f} mm, penetration "
                f"{result.penetration_m * 1000:.1f} mm", GraspWarning, stacklevel=2)
        self.last_result = result
        return result
