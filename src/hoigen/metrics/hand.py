"""Hand-object metrics of the paper's interaction table after ContactOpt: contact coverage (CC,
the share of hand surface points within +-2 mm of the object surface) and intersection volume
(IV, cm^3 of hand inside the object), plus the exact point-to-mesh distance they rest on.

Written apart from the generator's signed distance (scene.mesh) on purpose: a metric must not
share code with what made or filtered the motion it judges. Distances are exact point-triangle
distances; volumes are exact booleans of closed meshes (manifold3d), the hand being the union of
its capsules tessellated at HAND_CAPSULE_SEGMENTS segments around.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

# ContactOpt's contact band: a hand point counts as touching within this of the surface, inside
# or outside.
CONTACT_COVERAGE_BAND_M = 0.002
# Circular segments of each hand capsule's mesh for IV: the polygon's inscribed area is
# (n / 2pi) sin(2pi / n) of the circle's, 1.1 % short at 24.
HAND_CAPSULE_SEGMENTS = 24
CM3_PER_M3 = 1e6
# Points per distance query batch (bounds the point-triangle pairs held at once).
QUERY_CHUNK_POINTS = 4096
# Nearest triangle centroids tried first per query point (the rest only when they could be closer).
NEAREST_CANDIDATES = 12
# Longest triangle edge kept by SurfaceDistance's subdivision.
SURFACE_MAX_EDGE_M = 0.01


# --- distance to a mesh surface ----------------------------------------------------------------


def point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance (M,) from points p (M, 3) to triangles (a, b, c) (M, 3) each
    (Ericson, Real-Time Collision Detection 5.1.5: the closest point by Voronoi region)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v_in = vb / denom
        w_in = vc / denom
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    q = a + v_in[:, None] * ab + w_in[:, None] * ac  # inside the face
    edge_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    q = np.where(edge_bc[:, None], b + t_bc[:, None] * (c - b), q)
    edge_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    q = np.where(edge_ac[:, None], a + t_ac[:, None] * ac, q)
    edge_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    q = np.where(edge_ab[:, None], a + t_ab[:, None] * ab, q)
    q = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, q)
    q = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, q)
    q = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, q)
    return np.linalg.norm(p - q, axis=-1)


class SurfaceDistance:
    """Unsigned distance from points to one mesh's surface, exact, for queries up to a radius.

    The mesh is subdivided to triangles of edges under `max_edge_m` (the same surface) and
    their centroids go into a KD-tree once; a query looks only at triangles whose centroid
    lies within `within_m` + the largest centroid-to-vertex distance, so points further than
    `within_m` from the surface get +inf instead of their distance.
    """

    def __init__(self, mesh: trimesh.Trimesh, max_edge_m: float = SURFACE_MAX_EDGE_M):
        from trimesh.remesh import subdivide_to_size

        # Small triangles keep each query's candidate list short (a box face is two triangles).
        v, f = subdivide_to_size(np.asarray(mesh.vertices, float), np.asarray(mesh.faces), max_edge=max_edge_m)
        tri = np.asarray(v, dtype=float)[np.asarray(f)]  # (F, 3, 3)
        self.triangles = tri
        centres = tri.mean(axis=1)
        self.reach_m = float(np.linalg.norm(tri - centres[:, None], axis=-1).max())
        self.tree = cKDTree(centres)
        self.bounds = np.asarray(mesh.bounds, dtype=float)

    def __call__(self, points: np.ndarray, within_m: float) -> np.ndarray:
        """Distance (M,) metres of points (M, 3) in the mesh's frame; +inf beyond `within_m`."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        out = np.full(len(p), np.inf)
        near = self._candidates(p, within_m)
        for chunk in np.array_split(near, max(1, len(near) // QUERY_CHUNK_POINTS)):
            out[chunk] = self._exact(p[chunk], within_m)
        out[out > within_m] = np.inf
        return out

    def any_within(self, points: np.ndarray, within_m: float) -> np.ndarray:
        """(T,) bool: some point of each frame's (T, N, 3) lies within `within_m` of the surface."""
        p = np.asarray(points, dtype=float)
        T, N, _ = p.shape
        flat = p.reshape(-1, 3)
        upper = np.full(len(flat), np.inf)
        near = self._box_filter(flat, within_m)
        if len(near):
            # a centroid is on the surface: an upper bound (inf beyond the search radius)
            upper[near] = self.tree.query(flat[near], k=1, distance_upper_bound=within_m + self.reach_m)[0]
        upper = upper.reshape(T, N)
        hit = (upper <= within_m).any(axis=1)
        unsure = np.flatnonzero(~hit & (upper - self.reach_m <= within_m).any(axis=1))
        for t in unsure:
            hit[t] = bool(np.isfinite(self(p[t], within_m)).any())
        return hit

    def _box_filter(self, p: np.ndarray, within_m: float) -> np.ndarray:
        lo, hi = self.bounds
        return np.flatnonzero(np.all((p >= lo - within_m) & (p <= hi + within_m), axis=1))

    def _candidates(self, p: np.ndarray, within_m: float) -> np.ndarray:
        """Indices of points that may lie within `within_m`: the nearest centroid (on the surface)
        is at most `reach_m` further than the surface is."""
        near = self._box_filter(p, within_m)
        if not len(near):
            return near
        d1 = self.tree.query(p[near], k=1, distance_upper_bound=within_m + self.reach_m)[0]
        return near[d1 <= within_m + self.reach_m]

    def _exact(self, q: np.ndarray, within_m: float) -> np.ndarray:
        radius = within_m + self.reach_m
        n_tri = len(self.triangles)
        k = min(NEAREST_CANDIDATES, n_tri)
        dist_c, idx_c = self.tree.query(q, k=k, distance_upper_bound=radius)
        dist_c, idx_c = dist_c.reshape(len(q), k), idx_c.reshape(len(q), k)
        valid = idx_c < n_tri
        d = np.full(idx_c.shape, np.inf)
        r, c = np.nonzero(valid)
        tri = self.triangles[idx_c[r, c]]
        d[r, c] = point_triangle_distance(q[r], tri[:, 0], tri[:, 1], tri[:, 2])
        best = d.min(axis=1)
        # Exact unless a triangle beyond the k nearest centroids could still be closer: its
        # centroid is at least the k-th's distance away, so its distance at least that - reach.
        unsure = np.flatnonzero(valid[:, -1] & (dist_c[:, -1] - self.reach_m < np.minimum(best, within_m)))
        if len(unsure):
            lists = self.tree.query_ball_point(q[unsure], radius)
            counts = np.fromiter((len(x) for x in lists), int, len(lists))
            rows = np.repeat(unsure, counts)
            faces = np.concatenate([np.asarray(x, int) for x in lists])
            tri = self.triangles[faces]
            np.minimum.at(best, rows, point_triangle_distance(q[rows], tri[:, 0], tri[:, 1], tri[:, 2]))
        return best


# --- contact coverage ----------------------------------------------------------------------------


def contact_coverage(points_local: np.ndarray, surface: SurfaceDistance,
                     band_m: float = CONTACT_COVERAGE_BAND_M) -> np.ndarray:
    """CC per frame (T,): the fraction of hand surface points within `band_m` of the object's
    surface (-2 mm ... +2 mm, inside or outside).

    points_local: (T, N, 3) hand surface points in the object's frame (metrics.contact
    .to_object_frame); surface: the object's SurfaceDistance.
    """
    p = np.asarray(points_local, dtype=float)
    T, N, _ = p.shape
    return coverage_of_distances(surface(p.reshape(-1, 3), band_m).reshape(T, N), band_m)


def coverage_of_distances(distances: np.ndarray, band_m: float = CONTACT_COVERAGE_BAND_M) -> np.ndarray:
    """CC per frame (T,) from the hand points' unsigned distances (T, N) to the object surface."""
    return (np.asarray(distances, float) <= band_m).mean(axis=1)


# --- intersection volume -------------------------------------------------------------------------


def to_manifold(mesh: trimesh.Trimesh):
    """A closed trimesh as a manifold3d.Manifold; ValueError when it is not a closed volume."""
    import manifold3d

    m = manifold3d.Manifold(manifold3d.Mesh(vert_properties=np.asarray(mesh.vertices, np.float32),
                                            tri_verts=np.asarray(mesh.faces, np.uint32)))
    if m.status() != manifold3d.Error.NoError:
        raise ValueError(f"mesh is not a closed manifold volume ({m.status()})")
    return m


def mesh_intersection_volume_m3(mesh_a: trimesh.Trimesh, mesh_b: trimesh.Trimesh) -> float:
    """Exact volume (m^3) of the intersection of two closed meshes in the same frame."""
    return float((to_manifold(mesh_a) ^ to_manifold(mesh_b)).volume())


def _unit_capsule(radius: float, length: float, segments: int):
    """A capsule mesh along +z from 0 to `length` of `radius` (manifold3d)."""
    import manifold3d

    s = manifold3d.Manifold.sphere(radius, segments)
    return manifold3d.Manifold.batch_hull([s, s.translate((0.0, 0.0, length))])


def _frame_to(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3x4 affine taking +z from the origin to the segment a -> b (rotation + translation)."""
    d = b - a
    n = float(np.linalg.norm(d))
    z = d / n if n > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z, a])


class CapsuleHand:
    """The union of a hand's capsules as a solid, posed per frame, for intersection volumes.

    radii (C,) metres, lengths (C,) of the capsules' axes; each capsule's mesh is built once.
    """

    def __init__(self, radii: np.ndarray, lengths: np.ndarray, segments: int = HAND_CAPSULE_SEGMENTS):
        self.radii = np.asarray(radii, dtype=float)
        self.lengths = np.asarray(lengths, dtype=float)
        self.meshes = [_unit_capsule(float(r), float(max(length, 1e-6)), segments)
                       for r, length in zip(self.radii, self.lengths)]

    def intersection_volume_m3(self, starts: np.ndarray, ends: np.ndarray, solid, solid_bounds: np.ndarray,
                               only: np.ndarray | None = None) -> float:
        """Volume (m^3) of the posed hand inside `solid` (a manifold3d.Manifold).

        starts, ends: (C, 3) capsule axis end points in the solid's frame; solid_bounds (2, 3)
        its box; only: (C,) bool, the capsules that may touch it (default all). Capsules whose
        box misses the solid's box are skipped too (they add nothing).
        """
        import manifold3d

        lo = np.minimum(starts, ends) - self.radii[:, None]
        hi = np.maximum(starts, ends) + self.radii[:, None]
        touch = np.all((hi >= solid_bounds[0]) & (lo <= solid_bounds[1]), axis=1)
        if only is not None:
            touch &= np.asarray(only, bool)
        if not touch.any():
            return 0.0
        parts = [self.meshes[i].transform(_frame_to(starts[i], ends[i])) for i in np.flatnonzero(touch)]
        hand = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add) if len(parts) > 1 else parts[0]
        return float((hand ^ solid).volume())


def hand_capsule_indices(body, side: str) -> list[int]:
    """Indices into body.capsules of one hand's capsules (the wrist's palm and every finger's)."""
    from hoigen.conventions import FINGER_CHAINS, WRIST

    hand = {WRIST[side], *(j for chain in FINGER_CHAINS[side].values() for j in chain)}
    return [i for i, j in enumerate(body.capsules.joint.tolist()) if j in hand]


def capsule_hand(body, side: str, segments: int = HAND_CAPSULE_SEGMENTS) -> tuple[CapsuleHand, list[int]]:
    """One hand of `body` as a CapsuleHand, and its capsule indices (kept on the body)."""

    def build():
        idx = hand_capsule_indices(body, side)
        caps = body.capsules
        start = caps.start.detach().cpu().double().numpy()[idx]
        end = caps.end.detach().cpu().double().numpy()[idx]
        radius = caps.radius.detach().cpu().double().numpy()[idx]
        return CapsuleHand(radius, np.linalg.norm(end - start, axis=-1), segments), idx

    return body.derived(("metrics_capsule_hand", side, int(segments)), build)
