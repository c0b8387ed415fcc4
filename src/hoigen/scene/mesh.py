"""Mesh utilities shared by the planner, grasp optimisation and metrics.

Surface sampling, signed distance (positive outside), floor footprints, and loading user meshes
into the object frame (bottom-centre origin, front +y).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import shapely
import trimesh
from shapely.geometry import MultiPolygon, Polygon

from hoigen.conventions import OBJECT_FRONT
from hoigen.errors import SceneError

# Closing radius that removes float-rounding slivers between the projected triangles.
_FOOTPRINT_WELD_M = 1e-5
_FOOTPRINT_SIMPLIFY_M = 1e-4
_MIN_TRIANGLE_AREA_M2 = 1e-12


def sample_surface(mesh: trimesh.Trimesh, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform surface samples, deterministic for a given seed.

    Returns points (n, 3) on the surface and their unit outward face normals (n, 3).
    """
    points, face_index = trimesh.sample.sample_surface(mesh, int(n), seed=int(seed))
    normals = np.asarray(mesh.face_normals)[face_index]
    return np.asarray(points, dtype=float), np.asarray(normals, dtype=float)


def signed_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Signed distance (...,) in metres from `points` (..., 3) to the surface of `mesh`.

    **Positive outside, negative inside** (trimesh's own convention is the opposite). Exact
    closest-feature distance (MeshSDF); the sign comes from angle-weighted pseudo-normals, which
    is reliable for watertight meshes (every catalog mesh is). For repeated queries against one
    mesh, build a MeshSDF once (ObjectGeometry.sdf holds one per scene object).
    """
    pts = np.asarray(points, dtype=float)
    if pts.reshape(-1, 3).shape[0] == 0:
        return np.zeros(pts.shape[:-1])
    if len(mesh.faces) > _MESH_SDF_MAX_FACES:
        # trimesh's r-tree query scales better on big meshes; it returns positive inside.
        flat = pts.reshape(-1, 3)
        return -trimesh.proximity.ProximityQuery(mesh).signed_distance(flat).reshape(pts.shape[:-1])
    return MeshSDF(mesh)(pts)


_MESH_SDF_MAX_FACES = 5000
# Slack (metres) taken off the per-triangle lower bounds, far above their float rounding: a
# looser bound only adds pairs to test exactly, so the answer does not depend on it.
_LOWER_BOUND_SLACK_M = 1e-9
# Closer than this a point's normal is its closest feature's pseudonormal (the offset is noise).
_ON_SURFACE_M = 1e-9


class MeshSDF:
    """Exact signed distance (positive outside) to a watertight mesh, in the mesh's frame.

    Brute force over the triangles, pruned per point: the distance to a triangle's bounding box
    and to its plane bound it from below, the exact distance to the few most promising triangles
    bounds the answer from above, and only the triangles whose lower bound is under it are tested
    exactly (Ericson's closest point). The sign comes from angle-weighted pseudonormals
    (Baerentzen & Aanaes 2005), so it is right at edges and corners too. `centre`, `radius_m`
    (or `restricted`) keep only the triangles near a point of interest, e.g. a hand.
    """

    _CHUNK_PAIRS = 200_000  # points x triangles per vectorised block
    _PROBE = 3  # triangles per point whose exact distance gives the upper bound
    _PER_TRIANGLE = ("tri", "face_normal", "vertex_normal", "edge_normal", "_centre", "_radius",
                     "_box_mid", "_box_half", "_plane_offset")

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
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        self._box_mid, self._box_half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        self._plane_offset = (tri[:, 0] * fn).sum(-1)
        if centre is not None and radius_m is not None:
            self._keep(self._near(centre, radius_m))

    def _near(self, centre, radius_m: float) -> np.ndarray:
        keep = np.linalg.norm(self._centre - np.asarray(centre, float), axis=1) - self._radius <= radius_m
        return keep if keep.any() else np.ones(len(keep), bool)

    def _keep(self, keep: np.ndarray) -> None:
        for name in self._PER_TRIANGLE:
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
        return self.nearest(points)[0]

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (...,) of points (..., 3) and the outward unit normals (..., 3) there:
        the gradient of the signed distance (the direction from the closest surface point, or the
        closest feature's pseudonormal for a point on the surface)."""
        p = np.asarray(points, dtype=float)
        flat = p.reshape(-1, 3)
        out, normal = np.empty(len(flat)), np.empty((len(flat), 3))
        step = max(1, self._CHUNK_PAIRS // max(len(self.tri), 1))
        for s in range(0, len(flat), step):
            out[s:s + step], normal[s:s + step] = self._query(flat[s:s + step])
        return out.reshape(p.shape[:-1]), normal.reshape(p.shape)

    def _lower_bounds(self, p: np.ndarray) -> np.ndarray:
        """(N, F) lower bounds of the distance from points p (N, 3) to each triangle: the larger
        of the distances to its bounding box and to its plane."""
        box2 = np.zeros((len(p), len(self.tri)))
        gap = np.empty_like(box2)
        for k in range(3):  # in place: these arrays are the bulk of a whole-mesh query
            np.subtract(p[:, k, None], self._box_mid[None, :, k], out=gap)
            np.abs(gap, out=gap)
            gap -= self._box_half[None, :, k]
            np.maximum(gap, 0.0, out=gap)
            gap *= gap
            box2 += gap
        np.sqrt(box2, out=box2)
        plane = np.matmul(p, self.face_normal.T, out=gap)
        plane -= self._plane_offset[None]
        np.abs(plane, out=plane)
        np.maximum(box2, plane, out=box2)
        box2 -= _LOWER_BOUND_SLACK_M
        return box2

    def _query(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lower = self._lower_bounds(p)
        k = min(self._PROBE, lower.shape[1])
        probe = np.argpartition(lower, k - 1, axis=1)[:, :k] if k < lower.shape[1] else \
            np.broadcast_to(np.arange(lower.shape[1]), lower.shape)
        rows0 = np.repeat(np.arange(len(p)), probe.shape[1])
        d2_probe, _, _ = self._pairs(p[rows0], probe.reshape(-1))
        upper = np.sqrt(d2_probe.reshape(len(p), -1).min(axis=1))
        rows, cols = np.nonzero(lower <= upper[:, None])
        dist2, diff, feat = self._pairs(p[rows], cols)
        order = np.lexsort((dist2, rows))  # per point (rows ascending), nearest pair first
        first = order[np.r_[0, np.flatnonzero(np.diff(rows[order])) + 1]]
        f, face = feat[first], cols[first]
        n = np.where((f < 3)[:, None], self.vertex_normal[face, np.minimum(f, 2)],
                     np.where((f < 6)[:, None], self.edge_normal[face, np.clip(f - 3, 0, 2)],
                              self.face_normal[face]))
        sign = np.where((diff[first] * n).sum(-1) >= 0, 1.0, -1.0)
        dist = np.sqrt(dist2[first])
        on_surface = dist < _ON_SURFACE_M
        normal = np.where(on_surface[:, None], n, sign[:, None] * diff[first])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
        return sign * dist, normal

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


def footprint_polygon(mesh: trimesh.Trimesh, single: bool = True) -> Polygon:
    """The mesh's shadow on the floor (xy plane): union of its projected triangles, holes filled.

    single: a mesh made of separate parts whose shadows do not touch gets the convex hull of the
    parts (one Polygon); with single=False the parts are kept (Polygon or MultiPolygon).
    """
    tri = np.asarray(mesh.triangles)[:, :, :2]
    # For a closed mesh the upward-facing triangles alone cover the whole shadow.
    normals_z = np.asarray(mesh.face_normals)[:, 2]
    keep = normals_z > 1e-9 if mesh.is_watertight else np.abs(normals_z) > 1e-9
    tri = tri[keep]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    tri = tri[area > _MIN_TRIANGLE_AREA_M2]
    if len(tri) == 0:
        hull = shapely.MultiPoint(np.asarray(mesh.vertices)[:, :2]).convex_hull
        if isinstance(hull, Polygon) and hull.area > 0:
            return hull
        raise ValueError("mesh has no floor footprint (it is flat in x or y)")
    shadow = shapely.union_all(shapely.polygons(tri))
    shadow = shadow.buffer(_FOOTPRINT_WELD_M, join_style="mitre").buffer(
        -_FOOTPRINT_WELD_M, join_style="mitre")
    parts = list(shadow.geoms) if isinstance(shadow, MultiPolygon) else [shadow]
    parts = [p for p in parts if p.area > _FOOTPRINT_WELD_M**2]
    parts = [shapely.geometry.polygon.orient(
        Polygon(p.exterior).simplify(_FOOTPRINT_SIMPLIFY_M, preserve_topology=True)) for p in parts]
    if len(parts) == 1:
        return parts[0]
    if single:
        return shapely.geometry.polygon.orient(MultiPolygon(parts).convex_hull)
    return MultiPolygon(parts)


def front_rotation(front) -> np.ndarray:
    """4x4 rotation about z that turns a declared horizontal `front` (3,) into +y."""
    f = np.asarray(front, dtype=float)
    angle = np.arctan2(f[1], f[0]) - np.arctan2(OBJECT_FRONT[1], OBJECT_FRONT[0])
    return trimesh.transformations.rotation_matrix(-angle, [0.0, 0.0, 1.0])


def fit_to_size(mesh: trimesh.Trimesh, size) -> np.ndarray:
    """Move `mesh` in place to bottom-centre origin and scale its bbox anisotropically to `size`.

    size: (3,) width x, depth y, height z in metres. Returns the 4x4 transform applied.
    """
    lo, hi = mesh.bounds
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    scale = np.asarray(size, dtype=float) / (hi - lo)
    m = np.diag([*scale, 1.0])
    m[:3, 3] = -centre * scale
    mesh.apply_transform(m)
    return m


def recentre(mesh: trimesh.Trimesh) -> np.ndarray:
    """Translate `mesh` in place so its bbox has bottom-centre origin; returns the 4x4 applied."""
    lo, hi = mesh.bounds
    m = np.eye(4)
    m[:3, 3] = -np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    mesh.apply_transform(m)
    return m


def load_user_mesh(path: str | os.PathLike, front=None) -> trimesh.Trimesh:
    """Load an OBJ/PLY/GLB/STL (z up, metres) into the object frame.

    The result has bottom-centre origin, and the declared `front` (3,) horizontal direction in
    the file's frame is turned to +y. Raises SceneError if the file cannot be read or is empty.
    """
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"mesh file {path} not found; check the path.")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=True)
    except Exception as err:  # trimesh raises many kinds for unreadable files
        raise SceneError(f"mesh file {path} could not be read ({type(err).__name__}: {err}); "
                         "check that it is a valid OBJ, PLY, STL or GLB file.") from err
    if isinstance(loaded, trimesh.Scene):  # force="mesh" on an empty scene
        loaded = loaded.to_mesh() if loaded.geometry else None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise SceneError(f"mesh file {path} contains no triangles; export the object as a "
                         "triangle mesh.")
    mesh = loaded
    if not np.all(np.isfinite(mesh.vertices)):
        raise SceneError(f"mesh file {path} has non-finite vertex coordinates; re-export it.")
    if front is not None:
        mesh.apply_transform(front_rotation(front))
    recentre(mesh)
    if np.any(mesh.extents <= 0):
        raise SceneError(f"mesh file {path} is flat (zero extent along an axis); "
                         "give the object some thickness.")
    return mesh
