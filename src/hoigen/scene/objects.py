"""The geometry of one scene object: mesh in its object frame, footprint, support top, mass.

`object_geometry(scene, name)` builds it once per object (catalog mesh, plain box, or the user's
mesh file) and poses it anywhere: footprints and support tops in the world for a position and yaw.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
import shapely.affinity
import trimesh
from shapely.geometry import Point, Polygon

from hoigen.conventions import OBJECT_FRONT
from hoigen.derived import Derived
from hoigen.errors import SceneError
from hoigen.scene.catalog import (
    BOX_CATEGORY,
    CATEGORIES,
    SupportTop,
    catalog_mesh,
    support_top,
)
from hoigen.scene.mesh import (
    MeshSDF,
    fit_to_size,
    footprint_polygon,
    front_rotation,
    load_user_mesh,
    recentre,
)
from hoigen.scene.schema import STACK_TOLERANCE_M, Scene, SceneObject, _where_object

# Mass of an object of unknown kind: a light piece of furniture, per m^3 of solid.
FALLBACK_DENSITY_KG_M3 = 100.0


@dataclass(frozen=True)
class Support:
    """A flat top other objects can stand on: height `z_m` above the object's bottom and its
    usable `polygon`, both in the object frame (metres)."""

    z_m: float
    polygon: Polygon


def _rot_z(yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose_matrix(position, yaw_rad: float) -> np.ndarray:
    """4x4 object-to-world transform of an upright pose; position (2,) or (3,) metres."""
    p = np.zeros(3)
    p[: len(position)] = np.asarray(position, dtype=float)[:3]
    m = np.eye(4)
    m[:3, :3] = _rot_z(yaw_rad)
    m[:3, 3] = p
    return m


def _pose_polygon(poly: Polygon, position, yaw_rad: float) -> Polygon:
    x, y = float(position[0]), float(position[1])
    rotated = shapely.affinity.rotate(poly, yaw_rad, origin=(0.0, 0.0), use_radians=True)
    return shapely.affinity.translate(rotated, x, y)


@dataclass(eq=False)
class ObjectGeometry(Derived):
    """One scene entry's geometry. Everything here is in the object frame (bottom-centre origin,
    front +y); pose it with the methods. size: (3,) bbox width x, depth y, height z in metres."""

    name: str
    category: str
    size: np.ndarray
    mass_kg: float
    static: bool
    mesh: trimesh.Trimesh
    support: Support | None
    footprint_local: Polygon
    source: str  # "catalog", "box" or the mesh file path
    _band_cache: dict = field(default_factory=dict, repr=False)

    @property
    def height(self) -> float:
        return float(self.size[2])

    @functools.cached_property
    def sdf(self) -> MeshSDF:
        """Signed distance to `mesh` (object frame, positive outside), built on first use."""
        return MeshSDF(self.mesh)

    def transform(self, position, yaw_rad: float) -> np.ndarray:
        """4x4 object-to-world transform for `position` (3,) and `yaw_rad`."""
        return pose_matrix(position, yaw_rad)

    def footprint(self, position, yaw_rad: float, z_range: tuple[float, float] | None = None) -> Polygon:
        """World floor footprint (shapely Polygon) at `position` (2,) or (3,) and `yaw_rad`.

        z_range: optional world heights (lo, hi); then only the part of the object between them
        is projected, e.g. to see what a table blocks at knee height; the result may then be a
        MultiPolygon (table legs), or empty if nothing is there. Needs position[2] when given.
        """
        if z_range is None:
            return _pose_polygon(self.footprint_local, position, yaw_rad)
        z0 = float(position[2]) if len(position) > 2 else 0.0
        local = self._band_footprint(z_range[0] - z0, z_range[1] - z0)
        return _pose_polygon(local, position, yaw_rad) if not local.is_empty else local

    def posed_mesh(self, position, yaw_rad: float) -> trimesh.Trimesh:
        """A copy of the mesh in the world at `position` (3,) and `yaw_rad`."""
        mesh = self.mesh.copy()
        mesh.apply_transform(pose_matrix(position, yaw_rad))
        return mesh

    def world_support(self, position, yaw_rad: float) -> tuple[float, Polygon] | None:
        """(height of the top in the world, its Polygon in the world), or None without a top."""
        if self.support is None:
            return None
        z0 = float(position[2]) if len(position) > 2 else 0.0
        return z0 + self.support.z_m, _pose_polygon(self.support.polygon, position, yaw_rad)

    def _band_footprint(self, z_lo: float, z_hi: float):
        key = (round(z_lo, 6), round(z_hi, 6))
        if key not in self._band_cache:
            self._band_cache[key] = self._compute_band(z_lo, z_hi)
        return self._band_cache[key]

    def _compute_band(self, z_lo: float, z_hi: float):
        if z_hi <= 0.0 or z_lo >= self.height or z_hi <= z_lo:
            return Polygon()
        if z_lo <= 0.0 and z_hi >= self.height:
            return self.footprint_local
        if not self.mesh.is_watertight:  # cannot clip reliably: be conservative
            return self.footprint_local
        big = 10.0 * float(np.max(self.size)) + 1.0
        slab = trimesh.creation.box(bounds=[[-big, -big, max(z_lo, -1.0)], [big, big, min(z_hi, big)]])
        part = trimesh.boolean.intersection([self.mesh, slab], engine="manifold")
        if part.is_empty or len(part.faces) == 0:
            return Polygon()
        return footprint_polygon(part, single=False)


# --- building -----------------------------------------------------------------------------------


def _transform_support(sup: Support | None, m: np.ndarray) -> Support | None:
    """Apply a 4x4 made of z-rotations, translations and axis scalings to a support top."""
    if sup is None:
        return None
    poly = shapely.affinity.affine_transform(
        sup.polygon, [m[0, 0], m[0, 1], m[1, 0], m[1, 1], m[0, 3], m[1, 3]])
    return Support(z_m=float(m[2, 2] * sup.z_m + m[2, 3]), polygon=poly)


def _as_support(top: SupportTop | None) -> Support | None:
    return None if top is None else Support(z_m=float(top.height_m), polygon=top.extent)


def _is_plus_y(front) -> bool:
    f = np.asarray(front, dtype=float)[:2]
    f = f / np.linalg.norm(f)
    return bool(np.dot(f, OBJECT_FRONT[:2]) > 1.0 - 1e-12)


@functools.lru_cache(maxsize=64)
def _cached_user_mesh(path: str, mtime_ns: int, front: tuple | None) -> trimesh.Trimesh:
    return load_user_mesh(path, front=front)


def _user_mesh(path: Path, front) -> trimesh.Trimesh:
    if not path.is_file():  # load_user_mesh words it
        return load_user_mesh(path, front)
    key_front = None if front is None else tuple(float(c) for c in front)
    return _cached_user_mesh(str(path.resolve()), os.stat(path).st_mtime_ns, key_front).copy()


def _build(scene: Scene, obj: SceneObject) -> ObjectGeometry:
    cat = CATEGORIES.get(obj.category)
    if obj.mesh is not None:
        path = scene.resolve_mesh_path(obj)
        try:
            mesh = _user_mesh(path, obj.front)
        except SceneError as err:
            where = _where_object(scene, scene.index(obj.name)) if obj.name in scene.object_names \
                else repr(obj.name)
            raise SceneError(f"scene {scene.label}: {where}: {err}") from None
        if obj.size is not None:
            fit_to_size(mesh, obj.size)
        size = np.array(mesh.extents, dtype=float)
        support = _as_support(support_top(cat.name, size)) if cat is not None else None
        source = str(path)
    else:
        category = cat.name if cat is not None else BOX_CATEGORY
        base_size = obj.size if obj.size is not None else cat.default_size
        if obj.front is None or _is_plus_y(obj.front):
            mesh = catalog_mesh(category, base_size)
            support = _as_support(support_top(category, base_size))
        else:
            # The declared front becomes +y: turn the catalog shape, then fit the bbox again.
            mesh = catalog_mesh(category, cat.default_size if cat is not None else base_size)
            support = _as_support(support_top(category, None if cat is not None else base_size))
            turn = front_rotation(obj.front)
            mesh.apply_transform(turn)
            support = _transform_support(support, turn)
            support = _transform_support(support, recentre(mesh))
            target = obj.size if obj.size is not None else mesh.extents
            support = _transform_support(support, fit_to_size(mesh, target))
        size = np.array(mesh.extents, dtype=float)
        source = "catalog" if cat is not None else "box"
    size = np.array(obj.size, dtype=float) if obj.size is not None else size
    if obj.mass_kg is not None:
        mass = float(obj.mass_kg)
    elif cat is not None:
        mass = cat.mass_kg * float(np.prod(size) / np.prod(cat.default_size))
    else:
        solid = mesh.volume if mesh.is_watertight and mesh.volume > 0 else float(np.prod(size))
        mass = FALLBACK_DENSITY_KG_M3 * float(solid)
    return ObjectGeometry(
        name=obj.name, category=obj.category, size=size, mass_kg=mass, static=obj.static,
        mesh=mesh, support=support, footprint_local=footprint_polygon(mesh), source=source)


def object_geometry(scene: Scene, name_or_obj: str | SceneObject) -> ObjectGeometry:
    """The ObjectGeometry of a scene object (by name or entry), cached on the scene.

    Pose does not enter the geometry, so moving an object keeps its cache entry.
    """
    obj = scene.object(name_or_obj) if isinstance(name_or_obj, str) else name_or_obj
    signature = obj.model_dump_json(exclude={"position", "yaw"})
    cache = scene._geometry_cache
    hit = cache.get(obj.name)
    if hit is not None and hit[0] == signature:
        return hit[1]
    geo = _build(scene, obj)
    cache[obj.name] = (signature, geo)
    return geo


# --- stacking -----------------------------------------------------------------------------------


def support_under(scene: Scene, name: str, position=None, yaw_deg: float | None = None,
                  poses: dict | None = None) -> str | None:
    """Name of the object whose top `name` stands on (None: the floor).

    position (3,), yaw_deg: pose to test (default: the scene's). poses: optional
    {name: (x, y, z, yaw_deg)} overrides for the other objects. Raises SceneError if the object
    is above the floor with no support top under it.
    """
    obj = scene.object(name)
    pos = tuple(position) if position is not None else obj.position
    yaw = math.radians(yaw_deg if yaw_deg is not None else obj.yaw)
    if pos[2] <= STACK_TOLERANCE_M:
        return None
    geo = object_geometry(scene, obj)
    fp = geo.footprint(pos, yaw)
    centre = fp.centroid
    best, best_key, under = None, None, []
    for other in scene.objects:
        if other.name == obj.name:
            continue
        o_pose = (poses or {}).get(other.name)
        o_pos = tuple(o_pose[:3]) if o_pose is not None else other.position
        o_yaw = math.radians(o_pose[3] if o_pose is not None else other.yaw)
        top = object_geometry(scene, other).world_support(o_pos, o_yaw)
        if top is None:
            continue
        z_top, poly = top
        if not poly.buffer(STACK_TOLERANCE_M).contains(centre):
            continue
        under.append((other.name, z_top))
        gap = abs(pos[2] - z_top)
        if gap <= STACK_TOLERANCE_M:
            key = (gap, -poly.intersection(fp).area)
            if best_key is None or key < best_key:
                best, best_key = other.name, key
    if best is not None:
        return best
    where = f"scene {scene.label}: {_where_object(scene, scene.index(obj.name))}"
    if under:
        tops = ", ".join(f"{n} top at {z:.3g} m" for n, z in under)
        hint = f"set position[2] to 0 for the floor or to the top it stands on ({tops})"
    else:
        hint = ("no object's top is under its centre; set position[2] to 0 for the floor, or move "
                "it over the object it should stand on")
    raise SceneError(f"{where} floats at z = {pos[2]:g} m with nothing under it; {hint}.")


def resting_on(scene: Scene) -> dict[str, str | None]:
    """{object name: name of the object it stands on, or None for the floor} at the start."""
    return {obj.name: support_under(scene, obj.name) for obj in scene.objects}


def stacking_order(scene: Scene) -> list[str]:
    """Object names with every object after the one it stands on (bottom-up)."""
    on = resting_on(scene)
    done: list[str] = []

    def visit(n: str, trail: tuple = ()) -> None:
        if n in done or n in trail:
            return
        if on[n] is not None:
            visit(on[n], trail + (n,))
        done.append(n)

    for n in scene.object_names:
        visit(n)
    return done


def point_in_object(scene: Scene, xy) -> str | None:
    """Name of the first object whose footprint contains the floor point `xy`, or None."""
    p = Point(float(xy[0]), float(xy[1]))
    for obj in scene.objects:
        if object_geometry(scene, obj).footprint(obj.position, obj.yaw_rad).contains(p):
            return obj.name
    return None
