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
    closest-feature distance; the sign comes from angle-weighted pseudo-normals, which is
    reliable for watertight meshes (every catalog mesh is).
    """
    pts = np.asarray(points, dtype=float)
    flat = pts.reshape(-1, 3)
    if flat.shape[0] == 0:
        return np.zeros(pts.shape[:-1])
    if len(mesh.faces) > _DENSE_SDF_MAX_FACES:
        # trimesh's r-tree query scales better on big meshes; it returns positive inside.
        sd = -trimesh.proximity.ProximityQuery(mesh).signed_distance(flat)
    else:
        sd = _dense_signed_distance(mesh, flat)
    return sd.reshape(pts.shape[:-1])


_DENSE_SDF_MAX_FACES = 5000
_DENSE_SDF_CHUNK = 100_000  # point x feature pairs per block: small blocks stay in cache


def _dot(points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """(n, 3) x (m, 3) -> (n, m) dot products; einsum beats BLAS threads at this shape."""
    return np.einsum("nk,mk->nm", points, vectors)


def _dense_signed_distance(mesh: trimesh.Trimesh, pts: np.ndarray) -> np.ndarray:
    """Brute force over all faces and edges, vectorised in blocks of points: fast for small meshes."""
    V = np.asarray(mesh.vertices, dtype=float)
    F = np.asarray(mesh.faces)
    fn = np.asarray(mesh.face_normals, dtype=float)
    edges = np.asarray(mesh.edges_unique)
    # pseudo-normals (Baerentzen & Aanaes): edge = sum of its faces, vertex = angle-weighted
    edge_pn = np.zeros((len(edges), 3))
    np.add.at(edge_pn, np.asarray(mesh.edges_unique_inverse), fn[np.asarray(mesh.edges_face)])
    vert_pn = np.zeros_like(V)
    np.add.at(vert_pn, F, fn[:, None, :] * np.asarray(mesh.face_angles)[..., None])
    v0, v1, v2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    # a point projects inside a face when it is on the inner side of all three edge planes
    c0, c1, c2 = np.cross(fn, v1 - v0), np.cross(fn, v2 - v1), np.cross(fn, v0 - v2)
    o0, o1, o2, od = (v0 * c0).sum(1), (v1 * c1).sum(1), (v2 * c2).sum(1), (v0 * fn).sum(1)
    a = V[edges[:, 0]]
    ab = V[edges[:, 1]] - a
    ab2 = np.maximum((ab * ab).sum(1), 1e-300)
    a_ab, a_a = (a * ab).sum(1), (a * a).sum(1)
    out = np.empty(len(pts))
    step = max(1, _DENSE_SDF_CHUNK // max(len(F), len(edges)))
    for s in range(0, len(pts), step):
        P = pts[s:s + step]
        rows = np.arange(len(P))
        d = _dot(P, fn) - od
        inside = (_dot(P, c0) >= o0) & (_dot(P, c1) >= o1) & (_dot(P, c2) >= o2)
        face_d = np.where(inside, np.abs(d), np.inf)
        fi = face_d.argmin(1)
        face_best = face_d[rows, fi]
        face_sign = np.sign(d[rows, fi])
        p_ab = _dot(P, ab) - a_ab
        t = np.clip(p_ab / ab2, 0.0, 1.0)
        pa2 = (P * P).sum(1)[:, None] - 2.0 * _dot(P, a) + a_a
        e2 = np.maximum(pa2 - 2.0 * t * p_ab + t * t * ab2, 0.0)
        ei = e2.argmin(1)
        edge_best = np.sqrt(e2[rows, ei])
        te = t[rows, ei]
        closest = a[ei] + te[:, None] * ab[ei]
        pn = np.where((te <= 0.0)[:, None], vert_pn[edges[ei, 0]],
                      np.where((te >= 1.0)[:, None], vert_pn[edges[ei, 1]], edge_pn[ei]))
        edge_sign = np.sign(((P - closest) * pn).sum(1))
        use_face = face_best <= edge_best
        with np.errstate(invalid="ignore"):  # inf * 0 where no face is nearest; not selected
            out[s:s + step] = np.where(use_face, face_best * face_sign, edge_best * edge_sign)
    return out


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
