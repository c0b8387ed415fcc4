"""Procedural fingers: close each finger from the open hand onto an object's surface, phalanx by
phalanx, and blend between the rest pose and that grasp pose before contact and after release.

The grasp search works in the object frame on a hand posed by its wrist alone (a local hand FK),
against a fast signed distance restricted to the triangles near the hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from hoigen.body.hand import HAND_POSES_DEG, flexion_axes, hand_points, hand_pose
from hoigen.body.skeleton import BodyModel
from hoigen.conventions import FINGER_CHAINS, FINGER_NAMES, FPS, JOINTS_PER_FINGER, WRIST
from hoigen.geometry.interpolation import minimum_jerk
from hoigen.geometry.rotations import axis_angle_to_matrix

# A phalanx "touches" the object once its closest surface point is this far from the surface.
FINGER_CONTACT_MARGIN_M = 0.001
# Flexion search: candidate angles per joint between a slight hyper-extension and the closed pose,
# then bisection steps between the last free and the first touching candidate.
FINGER_SEARCH_STEPS = 10
FINGER_BISECTION_STEPS = 4
FINGER_HYPEREXTENSION_DEG = 10.0
THUMB_HYPEREXTENSION_DEG = 40.0  # the thumb can swing well away from the palm
# Fingers blend between rest and grasp over this long before contact and after release.
FINGER_BLEND_S = 0.4
# The hand pose fingers rest in when nothing is held.
REST_HAND_POSE = "relaxed"
# Points whose rest normal has a y component above this (dorsal side) are skipped in the search.
SEARCH_NORMAL_MAX_Y = 0.3
# A pole is held this far along the palm toward the knuckles (fraction of the wrist-knuckle distance).
KNUCKLE_CONTACT_FRACTION = 0.85
# Triangles further than this from the wrist cannot touch the hand (hand length ~0.19 m).
HAND_REACH_M = 0.26


# --- signed distance near the hand ---------------------------------------------------------------


class MeshSDF:
    """Exact signed distance (positive outside) to a watertight mesh, brute force over the
    triangles near a point of interest; the sign comes from angle-weighted pseudonormals
    (Baerentzen & Aanaes 2005), so it is right at edges and corners too.

    `mesh` is in the frame the query points are given in (the object frame here).
    """

    _CHUNK_PAIRS = 400_000  # points x triangles per vectorised block
    _PROBE = 3  # triangles per point whose exact distance gives the upper bound

    def __init__(self, mesh: trimesh.Trimesh, centre=None, radius_m: float | None = None):
        faces = np.asarray(mesh.faces)
        verts = np.asarray(mesh.vertices, dtype=float)
        tri = verts[faces]  # (F, 3, 3)
        fn = np.asarray(mesh.face_normals, dtype=float)
        # Vertex pseudonormals: face normals weighted by the face's angle at the vertex.
        vn = np.zeros_like(verts)
        for k in range(3):
            e1 = tri[:, (k + 1) % 3] - tri[:, k]
            e2 = tri[:, (k + 2) % 3] - tri[:, k]
            cos = np.einsum("fi,fi->f", e1, e2) / np.maximum(
                np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1), 1e-300)
            np.add.at(vn, faces[:, k], fn * np.arccos(np.clip(cos, -1.0, 1.0))[:, None])
        # Edge pseudonormals: sum of the normals of the faces sharing the edge.
        edges = np.sort(np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], 1), axis=-1)
        _, inverse = np.unique(edges.reshape(-1, 2), axis=0, return_inverse=True)
        inverse = inverse.reshape(-1, 3)
        en = np.zeros((int(inverse.max()) + 1, 3))
        np.add.at(en, inverse, np.repeat(fn[:, None], 3, axis=1))
        self.tri = tri
        self.face_normal = fn
        self.vertex_normal = vn[faces]  # (F, 3 vertices, 3)
        self.edge_normal = en[inverse]  # (F, 3 edges ab bc ca, 3)
        self._centre = tri.mean(axis=1)
        self._radius = np.linalg.norm(tri - self._centre[:, None], axis=-1).max(axis=1)
        if centre is not None and radius_m is not None:
            self._keep(self._near(centre, radius_m))

    def _near(self, centre, radius_m: float) -> np.ndarray:
        keep = np.linalg.norm(self._centre - np.asarray(centre, float), axis=1) - self._radius <= radius_m
        return keep if keep.any() else np.ones(len(keep), bool)

    def _keep(self, keep: np.ndarray) -> None:
        for name in ("tri", "face_normal", "vertex_normal", "edge_normal", "_centre", "_radius"):
            setattr(self, name, getattr(self, name)[keep])

    def restricted(self, centre, radius_m: float) -> "MeshSDF":
        """The same SDF over only the triangles within `radius_m` of `centre` (exact for points
        whose closest surface point lies within that ball)."""
        out = object.__new__(MeshSDF)
        out.__dict__.update(self.__dict__)
        out._keep(self._near(centre, radius_m))
        return out

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Signed distances (...,) of points (..., 3)."""
        p = np.asarray(points, dtype=float)
        flat = p.reshape(-1, 3)
        out = np.empty(len(flat))
        step = max(1, self._CHUNK_PAIRS // max(len(self.tri), 1))
        for s in range(0, len(flat), step):
            out[s:s + step] = self._query(flat[s:s + step])
        return out.reshape(p.shape[:-1])

    def _query(self, p: np.ndarray) -> np.ndarray:
        # Lower bounds per (point, triangle): distance to the bounding sphere and to the plane.
        # The exact distance to the few most promising triangles bounds the answer from above;
        # only pairs whose lower bound is below it are tested exactly.
        dc = np.linalg.norm(p[:, None] - self._centre[None], axis=-1)  # (N, F)
        plane = np.abs(np.einsum("nfi,fi->nf", p[:, None] - self.tri[None, :, 0], self.face_normal))
        lower = np.maximum(dc - self._radius[None], plane)
        k = min(self._PROBE, lower.shape[1])
        probe = np.argpartition(lower, k - 1, axis=1)[:, :k] if k < lower.shape[1] else \
            np.broadcast_to(np.arange(lower.shape[1]), lower.shape)
        rows0 = np.repeat(np.arange(len(p)), probe.shape[1])
        d2_probe, _, _ = self._pairs(p[rows0], probe.reshape(-1))
        upper = np.sqrt(d2_probe.reshape(len(p), -1).min(axis=1))
        rows, cols = np.nonzero(lower <= upper[:, None] + 1e-12)
        dist2, diff, feat = self._pairs(p[rows], cols)
        order = np.lexsort((dist2, rows))  # per point (rows ascending), nearest pair first
        first = order[np.r_[0, np.flatnonzero(np.diff(rows[order])) + 1]]
        f, face = feat[first], cols[first]
        n = np.where((f < 3)[:, None], self.vertex_normal[face, np.minimum(f, 2)],
                     np.where((f < 6)[:, None], self.edge_normal[face, np.clip(f - 3, 0, 2)],
                              self.face_normal[face]))
        sign = np.where((diff[first] * n).sum(-1) >= 0, 1.0, -1.0)
        return sign * np.sqrt(dist2[first])

    def _pairs(self, q: np.ndarray, cols: np.ndarray):
        """Squared distance (P,), offset from the closest point (P, 3) and its feature code (P,)
        for points q (P, 3) against triangles cols (P,)."""
        a, b, c = self.tri[cols, 0], self.tri[cols, 1], self.tri[cols, 2]
        ab, ac, ap = b - a, c - a, q - a
        d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
        bp = q - b
        d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
        cp = q - c
        d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
        va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
        # Closest-point regions of Ericson, "Real-Time Collision Detection" 5.1.5, as barycentrics
        # (v, w) of b, c and a feature code: 0-2 vertex a/b/c, 3-5 edge ab/bc/ca, 6 face.
        denom = va + vb + vc
        safe = np.where(np.abs(denom) > 1e-300, denom, 1.0)
        v, w = vb / safe, vc / safe
        feat = np.full(d1.shape, 6)
        t_ab = d1 / np.where(np.abs(d1 - d3) > 1e-300, d1 - d3, 1.0)
        t_ca = d2 / np.where(np.abs(d2 - d6) > 1e-300, d2 - d6, 1.0)
        num_bc, den_bc = d4 - d3, (d4 - d3) + (d5 - d6)
        t_bc = num_bc / np.where(np.abs(den_bc) > 1e-300, den_bc, 1.0)
        # The regions are tested in reverse priority so the earlier tests of Ericson win.
        m = (va <= 0) & (num_bc >= 0) & ((d5 - d6) >= 0)
        feat[m], v[m], w[m] = 4, 1 - t_bc[m], t_bc[m]
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        feat[m], v[m], w[m] = 5, 0.0, t_ca[m]
        m = (d6 >= 0) & (d5 <= d6)
        feat[m], v[m], w[m] = 2, 0.0, 1.0
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        feat[m], v[m], w[m] = 3, t_ab[m], 0.0
        m = (d3 >= 0) & (d4 <= d3)
        feat[m], v[m], w[m] = 1, 1.0, 0.0
        m = (d1 <= 0) & (d2 <= 0)
        feat[m], v[m], w[m] = 0, 0.0, 0.0
        diff = q - (a + v[:, None] * ab + w[:, None] * ac)
        dist2 = (diff * diff).sum(-1)
        return dist2, diff, feat


# --- a hand posed by its wrist -----------------------------------------------------------------


@dataclass
class HandModel:
    """What the finger search needs of one hand of a body: rest offsets of its 15 finger joints
    (wrist frame), flexion axes (15, 3), reference angles (15,) and surface points by joint."""

    side: str
    offsets: np.ndarray  # (15, 3) child minus parent, rest frame
    axes: np.ndarray  # (15, 3) flexion axes, local
    closed_rad: np.ndarray  # (15,) flexion of the "closed" reference pose
    rest_pose: np.ndarray  # (45,) REST_HAND_POSE
    points: np.ndarray  # (N, 3) hand surface points, local to point_joint
    point_joint: np.ndarray  # (N,) 0 = wrist, 1 + k = finger joint k (FINGER_NAMES order x 3)
    palm: np.ndarray  # (N,) bool
    search: np.ndarray  # (N,) bool: points that can touch first when a finger closes


_HAND_MODEL_CACHE: dict[tuple, HandModel] = {}


def hand_model(body: BodyModel, side: str) -> HandModel:
    """The HandModel of `side` for `body` (cached per body)."""
    key = (id(body), side)
    cached = _HAND_MODEL_CACHE.get(key)
    if cached is not None and cached.side == side:
        return cached
    chain = [j for f in FINGER_NAMES for j in FINGER_CHAINS[side][f]]
    offsets = body.rest_offsets.detach().cpu().double().numpy()[chain]
    hp = hand_points(body, side)
    joint_to_local = {WRIST[side]: 0, **{j: 1 + k for k, j in enumerate(chain)}}
    pj = np.array([joint_to_local[int(j)] for j in hp.joint.tolist()])
    closed = np.radians([a for f in FINGER_NAMES for a in HAND_POSES_DEG["closed"][f]])
    normals = hp.normals.detach().cpu().double().numpy()
    thumb = np.isin(pj, [1 + 3 * FINGER_NAMES.index("thumb") + k for k in range(JOINTS_PER_FINGER)])
    # A closing finger leads with its palmar side (rest normals toward -y); the thumb also
    # swings sideways, so all of its points count.
    search = thumb | (normals[:, 1] < SEARCH_NORMAL_MAX_Y)
    model = HandModel(side, offsets, flexion_axes(body, side), closed,
                      hand_pose(body, side, REST_HAND_POSE), hp.points.detach().cpu().double().numpy(),
                      pj, hp.palm.cpu().numpy().astype(bool), search)
    if len(_HAND_MODEL_CACHE) > 64:
        _HAND_MODEL_CACHE.clear()
    _HAND_MODEL_CACHE[key] = model
    model._body_ref = body  # keep the body alive so its id is not reused while cached
    return model


def hand_frames(model: HandModel, angles: np.ndarray, wrist_R: np.ndarray, wrist_t: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations (..., 16, 3, 3) and positions (..., 16, 3) of the wrist (0) and the 15
    finger joints for flexion angles (..., 15) and a wrist pose wrist_R (3, 3), wrist_t (3,)."""
    angles = np.asarray(angles, dtype=float)
    batch = angles.shape[:-1]
    R_loc = axis_angle_to_matrix(model.axes * angles[..., None])  # (..., 15, 3, 3)
    G = np.empty(batch + (16, 3, 3))
    P = np.empty(batch + (16, 3))
    G[..., 0, :, :] = wrist_R
    P[..., 0, :] = wrist_t
    for f in range(len(FINGER_NAMES)):
        parent_G, parent_P = G[..., 0, :, :], P[..., 0, :]
        for k in range(JOINTS_PER_FINGER):
            j = 3 * f + k
            P[..., 1 + j, :] = parent_P + parent_G @ model.offsets[j]
            G[..., 1 + j, :, :] = parent_G @ R_loc[..., j, :, :]
            parent_G, parent_P = G[..., 1 + j, :, :], P[..., 1 + j, :]
    return G, P


def hand_points_from_angles(model: HandModel, angles: np.ndarray, wrist_R: np.ndarray,
                            wrist_t: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
    """Hand surface points (..., N, 3) (or only those in `idx`) for flexion angles (..., 15)
    and a wrist pose wrist_R (3, 3), wrist_t (3,) (global rotation and position in any frame)."""
    G, P = hand_frames(model, angles, wrist_R, wrist_t)
    pj = model.point_joint if idx is None else model.point_joint[idx]
    pts = model.points if idx is None else model.points[idx]
    return P[..., pj, :] + (G[..., pj, :, :] @ pts[..., None])[..., 0]


def palm_contact_point(model: HandModel, where: str = "centre") -> np.ndarray:
    """The point of the palm (3,), wrist frame, that goes against the object: the middle of the
    palm ("centre", for flat faces) or the knuckle line ("knuckles", for a pole the fingers
    wrap around). Its depth is the palm surface (the deepest palmar point of the wrist)."""
    local = model.points[(model.point_joint == 0) & model.palm]
    depth = local[:, 1].min()
    if where == "centre":
        return np.array([local[:, 0].mean(), depth, local[:, 2].mean()])
    if where == "knuckles":
        roots = model.offsets[[3 * f for f in range(len(FINGER_NAMES)) if FINGER_NAMES[f] != "thumb"]]
        return np.array([KNUCKLE_CONTACT_FRACTION * roots[:, 0].mean(), depth, roots[:, 2].mean()])
    raise ValueError(f"where must be 'centre' or 'knuckles', got {where!r}")


# --- the grasp search --------------------------------------------------------------------------


def close_fingers(body: BodyModel, side: str, wrist_R: np.ndarray, wrist_t: np.ndarray,
                  mesh: trimesh.Trimesh, sdf: MeshSDF | None = None,
                  margin_m: float = FINGER_CONTACT_MARGIN_M) -> np.ndarray:
    """Grasp pose (45,) axis-angle of one hand closed onto `mesh`.

    wrist_R (3, 3), wrist_t (3,): the wrist's global rotation and position in the mesh's frame.
    Finger by finger and joint by joint from the knuckle out, the joint's flexion angle is swept
    from slightly open toward the closed reference pose until the phalanx (or one beyond it)
    comes within `margin_m` of the surface; a phalanx that never touches stays at its rest
    (relaxed) angle, so a finger beyond the object's edge does not make a fist in the air.
    """
    model = hand_model(body, side)
    sdf = sdf or MeshSDF(mesh, centre=wrist_t, radius_m=HAND_REACH_M)
    n_fingers = len(FINGER_NAMES)
    rest_angles = np.linalg.norm(model.rest_pose.reshape(15, 3), axis=1)
    angles = np.zeros(15)
    lo = -np.radians([THUMB_HYPEREXTENSION_DEG if f == "thumb" else FINGER_HYPEREXTENSION_DEG
                      for f in FINGER_NAMES])
    for k in range(JOINTS_PER_FINGER):
        joints_k = np.array([3 * f + k for f in range(n_fingers)])
        # Points that move when joint k turns: the phalanx of joint k and those beyond it.
        moved = np.zeros((n_fingers, len(model.point_joint)), bool)
        for f in range(n_fingers):
            moved[f] = model.search & np.isin(model.point_joint,
                                              [1 + 3 * f + kk for kk in range(k, JOINTS_PER_FINGER)])

        idx_f = [np.flatnonzero(moved[f]) for f in range(n_fingers)]

        def clearance(cand: np.ndarray) -> np.ndarray:
            """Min signed distance (5, C) of each finger's moved points at candidate angles (5, C)."""
            C = cand.shape[1]
            a = np.broadcast_to(angles, (n_fingers, C, 15)).copy()
            for f in range(n_fingers):
                a[f, :, joints_k[f]] = cand[f]
            G, P = hand_frames(model, a, wrist_R, wrist_t)  # (5, C, 16, ...)
            pts = []
            for f in range(n_fingers):
                pj = model.point_joint[idx_f[f]]
                pts.append((P[f][:, pj] + (G[f][:, pj] @ model.points[idx_f[f]][..., None])[..., 0]).reshape(-1, 3))
            d = sdf(np.concatenate(pts))
            out = np.empty((n_fingers, C))
            o = 0
            for f in range(n_fingers):
                n = C * len(idx_f[f])
                out[f] = d[o:o + n].reshape(C, -1).min(axis=1)
                o += n
            return out

        hi = model.closed_rad[joints_k]
        cand = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, FINGER_SEARCH_STEPS)[None]
        clear = clearance(cand)
        touching = clear <= margin_m
        for f in range(n_fingers):
            j = joints_k[f]
            if not touching[f].any():
                angles[j] = rest_angles[j]
            elif touching[f, 0]:
                # Already touching when open: flex as far as the phalanx stays outside the
                # surface; if it is inside even then, take the least penetrating angle.
                free = clear[f] >= -margin_m
                if free[0]:
                    i = len(free) - 1 if free.all() else int(np.argmin(free)) - 1
                    angles[j] = cand[f, i]
                else:
                    angles[j] = cand[f, np.argmax(clear[f])]
            else:
                i = int(np.argmax(touching[f]))
                angles[j] = cand[f, i - 1]
        # Bisection between the last free and first touching candidate, all fingers at once.
        lo_b = np.array([angles[j] for j in joints_k])
        hi_b = np.array([cand[f, min(int(np.argmax(touching[f])), FINGER_SEARCH_STEPS - 1)]
                         for f in range(n_fingers)])
        active = np.array([touching[f].any() and not touching[f, 0] for f in range(n_fingers)])
        if active.any():
            for _ in range(FINGER_BISECTION_STEPS):
                mid = 0.5 * (lo_b + hi_b)
                c = clearance(mid[:, None])[:, 0]
                ok = c > margin_m
                lo_b = np.where(active & ok, mid, lo_b)
                hi_b = np.where(active & ~ok, mid, hi_b)
            for f in np.flatnonzero(active):
                angles[joints_k[f]] = lo_b[f]
    return (model.axes * angles[:, None]).reshape(-1)


def grasp_clearance(body: BodyModel, side: str, pose45: np.ndarray, wrist_R, wrist_t,
                    sdf: MeshSDF) -> tuple[float, float]:
    """(penetration >= 0, palm gap >= 0) in metres of a hand pose against the object, as
    metrics.contact.hand_object_distances measures them (all points / palm points)."""
    model = hand_model(body, side)
    angles = _angles_of_pose(model, pose45)
    pts = hand_points_from_angles(model, angles, wrist_R, wrist_t)
    d = sdf(pts)
    return float(max(-d.min(), 0.0)), float(max(d[model.palm].min(), 0.0))


def _angles_of_pose(model: HandModel, pose45: np.ndarray) -> np.ndarray:
    """Signed flexion angles (15,) of a pose made of flexion-axis rotations."""
    aa = np.asarray(pose45, dtype=float).reshape(15, 3)
    return (aa * model.axes).sum(-1)


# --- over time ---------------------------------------------------------------------------------


def blend_hand(pose_from: np.ndarray, pose_to: np.ndarray, num_frames: int) -> np.ndarray:
    """(num_frames, 45) poses easing from pose_from (first frame) to pose_to (last frame) with a
    minimum-jerk profile. Both poses are flexion-axis rotations, so a linear blend of the
    axis-angle vectors is the rotation blend."""
    if num_frames <= 1:
        return np.asarray(pose_to, float)[None].copy()
    w = minimum_jerk(np.linspace(0.0, 1.0, num_frames))[:, None]
    return (1.0 - w) * np.asarray(pose_from, float)[None] + w * np.asarray(pose_to, float)[None]


def finger_track(num_frames: int, rest_pose: np.ndarray, grasp_pose: np.ndarray, grasp_frame: int,
                 release_frame: int | None, blend_frames: int = int(round(FINGER_BLEND_S * FPS))) -> np.ndarray:
    """(num_frames, 45) finger poses of one hand: rest, closing over `blend_frames` to reach the
    grasp pose exactly at `grasp_frame`, held, then opening from `release_frame` back to rest.
    `release_frame=None` keeps the grasp to the end."""
    out = np.repeat(np.asarray(rest_pose, float)[None], num_frames, axis=0)
    g0 = max(0, grasp_frame - blend_frames)
    if grasp_frame >= 0:
        n = grasp_frame - g0 + 1
        out[g0:grasp_frame + 1] = blend_hand(rest_pose, grasp_pose, n)
        end = num_frames if release_frame is None else release_frame + 1
        out[grasp_frame:end] = grasp_pose
    if release_frame is not None:
        r1 = min(num_frames - 1, release_frame + blend_frames)
        out[release_frame:r1 + 1] = blend_hand(grasp_pose, rest_pose, r1 - release_frame + 1)
        out[r1 + 1:] = rest_pose
    return out
