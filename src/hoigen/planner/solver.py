"""Scene-map solver: from a relation program to the target pose of every object.

The paper's Algorithm 1 (supplement §A), made robust: a scene graph with edges reference →
object for `on`/`adjacent`, visited in topological order from the static and unmoved objects;
`on` samples a free spot on the support's top, `adjacent` keeps the free gap between the two
footprints, `against` slides an object to its gap from a wall (two walls: a corner), several
predecessors are averaged, and a leftover overlap is resolved by the smallest move that keeps
the relations. `facing` turns objects once all positions are known.
`layout_errors` checks a finished layout against the real meshes (used by tests and evaluation).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import networkx as nx
import numpy as np
import shapely
import shapely.affinity
import shapely.ops
from shapely.geometry import Point, Polygon, box

from hoigen.conventions import (
    FLOOR_Z,
    LOCAL_DIRECTIONS,
    WORLD_DIRECTIONS,
    facing_vector,
    yaw_of_vector,
)
from hoigen.errors import PlanError
from hoigen.geometry.rotations import wrap_angle

if TYPE_CHECKING:
    import trimesh

    from hoigen.scene import Scene

# --- tolerances (metres, radians) -----------------------------------------------------------------
POSITION_TOLERANCE_M = 0.01  # a pose "did not change" within 1 cm ...
YAW_TOLERANCE_RAD = math.radians(1.0)  # ... and 1 degree
HEIGHT_TOLERANCE_M = 0.01  # on the floor / on a support top within 1 cm
# Scenes as authored: an object counts as standing on a support within 5 cm of its top
# (the same tolerance planner.describe tells the LLM about).
RESTING_TOLERANCE_M = 0.05
OVERLAP_AREA_M2 = 1e-4  # footprints overlapping by more than 1 cm² ...
VERTICAL_OVERLAP_M = 0.01  # ... whose height ranges overlap by more than 1 cm collide
ROOM_TOLERANCE_M = 1e-6
ADJACENT_GAP_TOLERANCE_M = 0.10  # overlap resolution may change an adjacent gap by this much
RING_STEP_M = 0.05  # overlap resolution: rings of displacements this far apart ...
MAX_DISPLACEMENT_M = 1.5  # ... up to this far
ON_GRID_SAMPLES = 15  # candidate spots on a support top: a 15 x 15 grid ...
ON_RANDOM_SAMPLES = 64  # ... plus random ones drawn with the seed
FACING_TOLERANCE_RAD = math.radians(30.0)  # layout check: front within 30° of the target
PENETRATION_VOLUME_M3 = 1e-6  # layout check: 1 cm³ of intersection ...
PENETRATION_DEPTH_M = 0.01  # ... or 1 cm deep (fallback when a boolean is impossible)
FACING_ITERATIONS = 4
SAME_SUPPORT_CLEARANCE_M = 0.05  # free gap between things on one top, where the top has room
# Within reach on a large top (a bed, a long table): a person stands this far out from a free
# edge of it (a body's radius of floor clear of walls and furniture there) and puts an object's
# centre at most REACH_ONTO_M in from that edge; a spot deeper in only where none is free.
STAND_PROBE_M = 0.30
STAND_FREE_RADIUS_M = 0.15
REACH_ONTO_M = 0.40
EDGE_SAMPLE_M = 0.05
# Kinds whose front means nothing (a box is put down by whichever side is handy); a monitor,
# a chair or a kind the catalog does not know keeps its yaw.
TURNABLE_CATEGORIES = frozenset({"large_box", "small_box", "plastic_box", "trash_can", "floor_lamp",
                                 "clothes_stand", "tripod"})
EDGE_TIE_M = 0.05  # free edges this much further than the nearest are as near
# Kinds lined up with what they are put next to by the quarter turn nearest to how they stand
# (a table with no front of its own is not turned round a quarter to match a sideboard's yaw).
LINE_UP_CATEGORIES = frozenset({"large_table", "small_table"})
LOW_OBSTACLE_M = 0.30  # lower things (a mat, a rug) do not keep a person from an edge


def _quarter_turns(angle_rad: float) -> float:
    """`angle_rad` rounded to a whole number of quarter turns (radians)."""
    return round(angle_rad / (math.pi / 2)) * (math.pi / 2)


@dataclass(frozen=True)
class Pose:
    """An upright scene pose: position (3,) of the bottom-face centre, metres; yaw about +z."""

    position: tuple[float, float, float]
    yaw_rad: float

    @property
    def xy(self) -> np.ndarray:
        return np.array(self.position[:2], dtype=float)

    @property
    def z(self) -> float:
        return float(self.position[2])

    def changed_from(self, other: Pose) -> bool:
        """Whether this pose differs from `other` by more than 1 cm or 1°."""
        moved = np.linalg.norm(np.subtract(self.position, other.position)) > POSITION_TOLERANCE_M
        return moved or abs(wrap_angle(self.yaw_rad - other.yaw_rad)) > YAW_TOLERANCE_RAD

    def yaw_deg(self) -> float:
        return float(np.degrees(wrap_angle(self.yaw_rad)))


def heights_overlap(a0: float, a1: float, b0: float, b1: float) -> bool:
    """Whether two height ranges (m) overlap enough to collide: by 1 cm, or by half the thinner
    object (a 6 mm yoga mat is still in the way)."""
    tolerance = min(VERTICAL_OVERLAP_M, 0.5 * (a1 - a0), 0.5 * (b1 - b0))
    return min(a1, b1) - max(a0, b0) > tolerance


def make_pose(xy: Sequence[float], z: float, yaw_rad: float) -> Pose:
    return Pose((float(xy[0]), float(xy[1]), float(z)), float(wrap_angle(yaw_rad)))


@dataclass
class SceneMap:
    """The solver's answer: every object's pose after the plan, its start pose, and notes.

    poses/start: name → Pose for every scene object (unmoved objects keep their start pose).
    notes: sentences for plan.json about choices the solver made (clamping, rotations).
    """

    poses: dict[str, Pose]
    start: dict[str, Pose]
    notes: list[str] = field(default_factory=list)

    def moved(self) -> list[str]:
        """Names whose pose changes (more than 1 cm or 1°), in scene order."""
        return [n for n, p in self.poses.items() if p.changed_from(self.start[n])]


# --- scene access ---------------------------------------------------------------------------------


def room_polygon(scene: Scene) -> Polygon:
    """The room's floor polygon (world, metres): `room.polygon`, else the box (0,0)–size."""
    room = scene.room
    polygon = getattr(room, "polygon", None)
    if polygon:
        return Polygon([(float(p[0]), float(p[1])) for p in polygon])
    sx, sy = (float(v) for v in room.size)
    return box(0.0, 0.0, sx, sy)


def start_poses(scene: Scene) -> dict[str, Pose]:
    """Every object's pose as the scene file gives it (yaw converted from degrees)."""
    out = {}
    for obj in scene.objects:
        pos = [float(v) for v in obj.position] + [0.0] * (3 - len(obj.position))
        out[obj.name] = make_pose(pos[:2], pos[2], math.radians(float(obj.yaw)))
    return out


def human_start(scene: Scene) -> np.ndarray:
    """The human's start position (2,), metres."""
    return np.array([float(v) for v in scene.human.position[:2]])


def rotate_xy(points: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Rotate 2D points (..., 2) by yaw about the origin (counter-clockwise)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    p = np.asarray(points, dtype=float)
    return np.stack([c * p[..., 0] - s * p[..., 1], s * p[..., 0] + c * p[..., 1]], axis=-1)


@dataclass
class Body:
    """What the solver needs of one object, in its own frame, computed once per scene.

    footprint: (N, 2) exterior of the floor shadow; support: (z_m, (M, 2) exterior) or None.
    """

    name: str
    static: bool
    height: float
    footprint: np.ndarray
    support: tuple[float, np.ndarray] | None
    geometry: Any

    def footprint_at(self, xy: Sequence[float], yaw_rad: float) -> Polygon:
        return Polygon(rotate_xy(self.footprint, yaw_rad) + np.asarray(xy[:2], dtype=float))

    def footprints_at(self, xys: np.ndarray, yaw_rad: float) -> np.ndarray:
        """Footprints (K,) of shapely polygons at centres xys (K, 2)."""
        ring = rotate_xy(self.footprint, yaw_rad)
        return shapely.polygons(ring[None, :, :] + np.asarray(xys, dtype=float)[:, None, :])

    def support_at(self, pose: Pose) -> tuple[float, Polygon] | None:
        """World height and polygon of the top surface at `pose`, or None."""
        if self.support is None:
            return None
        z, ring = self.support
        return pose.z + z, Polygon(rotate_xy(ring, pose.yaw_rad) + pose.xy)

    def z_range(self, pose: Pose) -> tuple[float, float]:
        return pose.z, pose.z + self.height

    def radius(self) -> float:
        """Distance from the origin to the farthest footprint vertex."""
        return float(np.max(np.linalg.norm(self.footprint, axis=1)))


def _exterior(polygon) -> np.ndarray:
    if not isinstance(polygon, Polygon):
        polygon = polygon.convex_hull
    return np.asarray(polygon.exterior.coords, dtype=float)[:-1, :2]


def _local_footprint(geometry) -> Polygon:
    local = getattr(geometry, "footprint_local", None)
    return local if local is not None else geometry.footprint((0.0, 0.0, 0.0), 0.0)


def _body(geom) -> Body:
    """The solver's view of an ObjectGeometry, kept on the geometry (which the scene caches per
    object and rebuilds when an entry changes)."""

    def build() -> Body:
        support = None
        if geom.support is not None:
            support = (float(geom.support.z_m), _exterior(geom.support.polygon))
        return Body(name=geom.name, static=bool(geom.static), height=float(geom.size[2]),
                    footprint=_exterior(_local_footprint(geom)), support=support, geometry=geom)

    return geom.derived("planner.body", build)


def scene_bodies(scene: Scene) -> dict[str, Body]:
    """Body per object name, in scene order."""
    from hoigen.scene import object_geometry

    return {obj.name: _body(object_geometry(scene, obj)) for obj in scene.objects}


def standing_on(
    bodies: Mapping[str, Body],
    poses: Mapping[str, Pose],
    name: str,
    tolerance_m: float = RESTING_TOLERANCE_M,
) -> str | None:
    """The object whose top `name` stands on (its centre over the top, bottom at the top's
    height within `tolerance_m`), or None when on the floor or floating."""
    pose = poses[name]
    if pose.z <= FLOOR_Z + HEIGHT_TOLERANCE_M:
        return None
    best, best_dz = None, tolerance_m
    point = Point(pose.xy)
    for other, body in bodies.items():
        if other == name or body.support is None:
            continue
        z_top, poly = body.support_at(poses[other])
        dz = abs(z_top - pose.z)
        if dz <= best_dz and poly.buffer(HEIGHT_TOLERANCE_M).contains(point):
            best, best_dz = other, dz
    return best


def direction_vector(direction: str, reference_yaw_rad: float) -> np.ndarray:
    """Unit 2D vector of a relation direction: world, or in the reference's frame."""
    if direction in WORLD_DIRECTIONS:
        return np.array(WORLD_DIRECTIONS[direction], dtype=float)
    if direction in LOCAL_DIRECTIONS:
        return rotate_xy(np.array(LOCAL_DIRECTIONS[direction], dtype=float), reference_yaw_rad)
    raise PlanError(
        f"Unknown direction '{direction}'; use north, south, east, west, front, behind, left or right."
    )


_WALL_SLACK_M = 1e-7


def wall_gaps(room: Polygon, rings: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(K,) free gap (m) from each footprint to the room's boundary along unit direction d (2,).

    rings: (K, N, 2) footprint vertices, world frame. A vertex's gap is how far it can travel
    along d inside the room (sliding along a wall parallel to d is free); a vertex outside the
    room has gap 0. A footprint's gap is its vertices' smallest.
    """
    rings = np.asarray(rings, dtype=float)
    starts = rings.reshape(-1, 2)
    x0, y0, x1, y1 = room.bounds
    ends = starts + np.asarray(d, dtype=float) * (math.hypot(x1 - x0, y1 - y0) + 1.0)
    points = shapely.points(starts)
    # A hair of slack, so that a vertex on a wall (after rounding) still slides along it.
    grown = room.buffer(_WALL_SLACK_M, join_style="mitre")
    free = shapely.intersection(shapely.linestrings(np.stack([starts, ends], axis=1)), grown)
    gaps = np.where(shapely.get_num_geometries(free) == 1, shapely.length(free), 0.0)
    gaps[shapely.distance(points, free) > _WALL_SLACK_M] = 0.0  # outside the room (or empty)
    for i in np.nonzero(shapely.get_num_geometries(free) > 1)[0]:  # a room that is not convex
        gaps[i] = max(
            (p.length for p in free[i].geoms if p.distance(points[i]) <= _WALL_SLACK_M), default=0.0
        )
    return np.maximum(gaps - _WALL_SLACK_M, 0.0).reshape(rings.shape[:2]).min(axis=1)


def footprint_gap(ref_poly: Polygon, obj_poly: Polygon, d: np.ndarray) -> float:
    """Free gap along unit direction d from the reference footprint to the object's (m)."""
    ref = np.asarray(ref_poly.exterior.coords)[:, :2] @ d
    obj = np.asarray(obj_poly.exterior.coords)[:, :2] @ d
    return float(obj.min() - ref.max())


# --- the solver -----------------------------------------------------------------------------------


class _Solver:
    def __init__(self, scene: Scene, program, seed: int):
        self.scene = scene
        self.bodies = scene_bodies(scene)
        self.names = [obj.name for obj in scene.objects]
        self.index = {n: i for i, n in enumerate(self.names)}
        self.room = room_polygon(scene)
        self.room_check = self.room.buffer(ROOM_TOLERANCE_M, join_style="mitre")
        self.start = start_poses(scene)
        self.poses = dict(self.start)
        self.notes: list[str] = []
        self.seed = int(seed)
        self.relations = list(program.relations)
        self.position_rels: dict[str, list] = {}
        self.facing: dict[str, Any] = {}
        for rel in self.relations:
            for n in (rel.object,) if rel.relation == "against" else (rel.object, rel.reference):
                if n not in self.bodies:
                    raise PlanError(f"Relation {_describe(rel)} names '{n}', which is not in the scene.")
            if rel.object == rel.reference:
                raise PlanError(f"Relation {_describe(rel)} relates '{rel.object}' to itself.")
            if self.bodies[rel.object].static:
                raise PlanError(
                    f"Relation {_describe(rel)} moves '{rel.object}', which is static; use it as "
                    "the reference instead."
                )
            if rel.relation == "facing":
                if rel.object in self.facing:
                    self.notes.append(
                        f"{rel.object} has several facing relations; it faces "
                        f"{self.facing[rel.object].reference}."
                    )
                    continue
                self.facing[rel.object] = rel
            else:
                self.position_rels.setdefault(rel.object, []).append(rel)
        self.movers = set(self.position_rels)
        # Objects whose position is final: everything that is not placed by a relation.
        self.settled = set(self.names) - self.movers
        # An object that keeps its spot but is turned must stay on what it stands on.
        self.kept_on: dict[str, str] = {}
        for name in self.facing:
            if name not in self.movers:
                support = standing_on(self.bodies, self.start, name)
                if support is not None:
                    self.kept_on[name] = support

    def constraints(self, name: str) -> list:
        if name in self.kept_on:
            return [_OnRelation(name, self.kept_on[name])]
        return self.position_rels.get(name, [])

    # -- helpers --
    def rng(self, name: str) -> np.random.Generator:
        return np.random.default_rng([self.seed, self.index[name]])

    def obstacles(self, name: str) -> list[str]:
        """Objects with final poses that `name` must not collide with; its own support is not one
        (a seat's backrest makes the sofa's box taller than what stands on the seat)."""
        below = {r.reference for r in self.constraints(name) if r.relation == "on"}
        return [n for n in self.names if n != name and n in self.settled and n not in below]

    def blocked(self, name: str, polys: np.ndarray, z0: float, obstacles: Iterable[str]) -> np.ndarray:
        """(K,) whether each candidate footprint collides with an obstacle (3D box test)."""
        body = self.bodies[name]
        z1 = z0 + body.height
        out = np.zeros(len(polys), dtype=bool)
        bounds = shapely.bounds(polys)
        for other in obstacles:
            ob = self.bodies[other]
            op = self.poses[other]
            oz0, oz1 = ob.z_range(op)
            if not heights_overlap(z0, z1, oz0, oz1):
                continue
            opoly = ob.footprint_at(op.xy, op.yaw_rad)
            ox0, oy0, ox1, oy1 = opoly.bounds
            near = (
                (bounds[:, 0] < ox1) & (bounds[:, 2] > ox0) & (bounds[:, 1] < oy1) & (bounds[:, 3] > oy0)
            ) & ~out
            if not near.any():
                continue
            idx = np.nonzero(near)[0]
            area = shapely.area(shapely.intersection(polys[idx], opoly))
            out[idx[area > OVERLAP_AREA_M2]] = True
        return out

    def blockers(self, name: str, pose: Pose) -> list[str]:
        poly = np.array([self.bodies[name].footprint_at(pose.xy, pose.yaw_rad)])
        return [o for o in self.obstacles(name) if self.blocked(name, poly, pose.z, [o])[0]]

    def inside_room(self, polys: np.ndarray) -> np.ndarray:
        return shapely.contains(self.room_check, polys)

    def support_of(self, name: str) -> str | None:
        """The object whose top `name` goes on (None: the floor)."""
        return next((r.reference for r in self.constraints(name) if r.relation == "on"), None)

    def neighbours(self, name: str) -> list[str]:
        """Settled objects standing on the top `name` goes on (none for the floor)."""
        support = self.support_of(name)
        if support is None:
            return []
        return [o for o in self.obstacles(name)
                if standing_on(self.bodies, self.poses, o, HEIGHT_TOLERANCE_M) == support]

    def crowded(self, name: str, polys: np.ndarray, clearance_m: float) -> np.ndarray:
        """(K,) whether each candidate footprint comes closer than `clearance_m` to something
        on the same top."""
        others = [self.bodies[o].footprint_at(self.poses[o].xy, self.poses[o].yaw_rad)
                  for o in self.neighbours(name)]
        if not others or clearance_m <= 0:
            return np.zeros(len(polys), dtype=bool)
        gaps = shapely.distance(np.asarray(polys)[:, None], np.asarray(others, dtype=object)[None])
        return gaps.min(axis=1) < clearance_m

    def adjacent_target(self, rel, yaw_rad: float) -> np.ndarray:
        """Centre (2,) that puts the object at the relation's gap, centred on the reference."""
        ref_body, ref_pose = self.bodies[rel.reference], self.poses[rel.reference]
        d = direction_vector(rel.direction, ref_pose.yaw_rad)
        lateral = np.array([-d[1], d[0]])
        ref_pts = rotate_xy(ref_body.footprint, ref_pose.yaw_rad) + ref_pose.xy
        obj_pts = rotate_xy(self.bodies[rel.object].footprint, yaw_rad)  # about its own centre
        along = ref_pts @ d
        lat = ref_pts @ lateral
        obj_along = obj_pts @ d
        obj_lat = obj_pts @ lateral
        s = along.max() + float(rel.distance or 0.0) - obj_along.min()
        t = 0.5 * (lat.min() + lat.max()) - 0.5 * (obj_lat.min() + obj_lat.max())
        return s * d + t * lateral

    def facing_yaw(self, name: str, xy: np.ndarray, fallback: float) -> float:
        rel = self.facing.get(name)
        if rel is None:
            return fallback
        v = self.poses[rel.reference].xy - np.asarray(xy, dtype=float)
        if np.linalg.norm(v) < 1e-6:
            return fallback
        return float(yaw_of_vector(v))

    def relation_errors(self, name: str, xys: np.ndarray, yaw_rad: float, polys: np.ndarray) -> np.ndarray:
        """(K, R) deviation of each candidate from each position relation (0 = exact, inf = broken)."""
        rels = self.constraints(name)
        out = np.zeros((len(xys), len(rels)))
        for j, rel in enumerate(rels):
            if rel.relation == "against":
                d = direction_vector(rel.direction, 0.0)
                rings = rotate_xy(self.bodies[name].footprint, yaw_rad)[None] + xys[:, None, :]
                out[:, j] = np.abs(wall_gaps(self.room, rings, d) - float(rel.distance or 0.0))
                continue
            ref_body, ref_pose = self.bodies[rel.reference], self.poses[rel.reference]
            if rel.relation == "on":
                _, top = ref_body.support_at(ref_pose)
                ok = shapely.contains(top.buffer(ROOM_TOLERANCE_M, join_style="mitre"), polys)
                out[:, j] = np.where(ok, 0.0, np.inf)
                continue
            d = direction_vector(rel.direction, ref_pose.yaw_rad)
            lateral = np.array([-d[1], d[0]])
            ref_pts = rotate_xy(ref_body.footprint, ref_pose.yaw_rad) + ref_pose.xy
            obj_pts = rotate_xy(self.bodies[name].footprint, yaw_rad)
            gap = (xys @ d + (obj_pts @ d).min()) - (ref_pts @ d).max()
            ref_lat, obj_lat = ref_pts @ lateral, obj_pts @ lateral
            ref_mid = 0.5 * (ref_lat.min() + ref_lat.max())
            obj_mid = xys @ lateral + 0.5 * (obj_lat.min() + obj_lat.max())
            half = max(np.ptp(ref_lat), np.ptp(obj_lat)) / 2
            lat_err = np.maximum(0.0, np.abs(obj_mid - ref_mid) - half)
            err = np.abs(gap - float(rel.distance or 0.0)) + lat_err
            out[:, j] = np.where(gap < -POSITION_TOLERANCE_M, np.inf, err)
        return out

    def feasible(
        self, name: str, pose: Pose, allowed: np.ndarray | None = None,
        clearance_m: float = SAME_SUPPORT_CLEARANCE_M,
    ) -> bool:
        """Inside the room, free of obstacles, `clearance_m` from the things on the same top and,
        given `allowed` (R,), within those deviations from the relations."""
        poly = np.array([self.bodies[name].footprint_at(pose.xy, pose.yaw_rad)])
        if not self.inside_room(poly)[0] or self.crowded(name, poly, clearance_m)[0]:
            return False
        if allowed is not None:
            errs = self.relation_errors(name, pose.xy[None], pose.yaw_rad, poly)[0]
            if np.any(errs > allowed + 1e-9):
                return False
        return not bool(self.blocked(name, poly, pose.z, self.obstacles(name))[0])

    def allowed_errors(self, name: str, pose: Pose) -> np.ndarray:
        poly = np.array([self.bodies[name].footprint_at(pose.xy, pose.yaw_rad)])
        base = self.relation_errors(name, pose.xy[None], pose.yaw_rad, poly)[0]
        return np.where(np.isfinite(base), base, 0.0) + ADJACENT_GAP_TOLERANCE_M

    # -- placement --
    def place(self, name: str) -> Pose:
        rels = self.position_rels[name]
        ons = [r for r in rels if r.relation == "on"]
        adjacents = [r for r in rels if r.relation == "adjacent"]
        walls = [r for r in rels if r.relation == "against"]
        current = self.poses[name]
        yaw = self.poses[adjacents[0].reference].yaw_rad if adjacents else current.yaw_rad
        if adjacents and not ons and name not in self.facing and \
                getattr(self.bodies[name].geometry, "category", None) in LINE_UP_CATEGORIES:
            # Lined up with it by the quarter turn nearest to how it stands now: a table put
            # beside a sideboard is pushed there, not also turned a quarter round on the way
            # (its far end swinging out through the wall).
            yaw = wrap_angle(yaw + _quarter_turns(wrap_angle(current.yaw_rad - yaw)))
        preferred = None
        if adjacents:
            for _ in range(2):  # a facing yaw changes the footprint, and so the gap
                preferred = np.mean([self.adjacent_target(r, yaw) for r in adjacents], axis=0)
                yaw = self.facing_yaw(name, preferred, yaw)
            if len(adjacents) > 1:
                self.notes.append(
                    f"{name}: averaged the positions from {len(adjacents)} adjacent relations."
                )
        if ons:
            return self.place_on(name, ons[0], preferred, yaw)
        z = FLOOR_Z
        for r in adjacents:
            if self.poses[r.reference].z > HEIGHT_TOLERANCE_M:
                self.notes.append(
                    f"{name} is adjacent to {r.reference}, which stands above the floor; {name} is "
                    f"placed on the floor (add on({name}, …) to put it up there)."
                )
        if preferred is None:  # only walls: slide it from where it stands
            yaw = self.facing_yaw(name, current.xy, yaw)
            preferred = current.xy
        pose = self.clamp_into_room(name, make_pose(preferred, z, yaw))
        if walls:
            pose = self.push_to_walls(name, pose, walls)
        elif len(adjacents) == 1:
            self.check_gap_kept(name, pose, adjacents[0])
        if self.feasible(name, pose):
            return pose
        return self.resolve(name, pose, describe=", ".join(_describe(r) for r in rels))

    def push_to_walls(self, name: str, pose: Pose, walls: Sequence) -> Pose:
        """`pose` slid along each `against` relation's direction to its gap from that wall (the
        second pass settles a corner of a room that is not a rectangle)."""
        ring = rotate_xy(self.bodies[name].footprint, pose.yaw_rad)
        xy = pose.xy
        for _ in range(2):
            for rel in walls:
                d = direction_vector(rel.direction, 0.0)
                gap = wall_gaps(self.room, (ring + xy)[None], d)[0]
                xy = xy + d * (gap - float(rel.distance or 0.0))
        return make_pose(xy, pose.z, pose.yaw_rad)

    def clamp_into_room(self, name: str, pose: Pose) -> Pose:
        body = self.bodies[name]
        poly = body.footprint_at(pose.xy, pose.yaw_rad)
        if self.room_check.contains(poly):
            return pose
        ring = rotate_xy(body.footprint, pose.yaw_rad)
        region = _erode(self.room, ring)
        if region.is_empty:
            raise PlanError(f"'{name}' does not fit inside the room at yaw {pose.yaw_deg():.0f}°.")
        nearest = shapely.ops.nearest_points(region, Point(pose.xy))[0]
        xy = np.array([nearest.x, nearest.y])
        # Nudge inwards by a hair so that the containment test passes despite rounding.
        centroid = np.array(region.centroid.coords[0])
        step = centroid - xy
        if np.linalg.norm(step) > 1e-9:
            xy = xy + step / np.linalg.norm(step) * 1e-6
        moved = float(np.linalg.norm(xy - pose.xy))
        self.notes.append(f"{name}: moved {moved:.2f} m to keep it inside the room.")
        return make_pose(xy, pose.z, pose.yaw_rad)

    def check_gap_kept(self, name: str, pose: Pose, rel) -> None:
        """PlanError when keeping `name` inside the room broke its one adjacent relation's gap
        by more than ADJACENT_GAP_TOLERANCE_M (the room cannot hold that gap on that side)."""
        rels = self.constraints(name)
        if rel not in rels:
            return
        poly = np.array([self.bodies[name].footprint_at(pose.xy, pose.yaw_rad)])
        err = float(self.relation_errors(name, pose.xy[None], pose.yaw_rad, poly)[0][rels.index(rel)])
        if err > ADJACENT_GAP_TOLERANCE_M:
            raise PlanError(
                f"The room has no space for '{name}' at {float(rel.distance or 0):g} m {rel.direction} of "
                f"'{rel.reference}' ({_describe(rel)}): inside the walls the gap would be off by "
                f"{err:.2f} m; choose a smaller distance or another direction."
            )

    def place_on(self, name: str, rel, preferred: np.ndarray | None, yaw: float) -> Pose:
        support = rel.reference
        sb, sp = self.bodies[support], self.poses[support]
        if sb.support is None:
            raise PlanError(f"'{support}' has no top surface to put '{name}' on.")
        z_top, top = sb.support_at(sp)
        body = self.bodies[name]
        yaws = [yaw]
        if name not in self.facing:  # may turn to fit: a quarter turn, or square to the support
            for y in (yaw + math.pi / 2, sp.yaw_rad, sp.yaw_rad + math.pi / 2):
                if all(abs(wrap_angle(y - o)) > 1e-6 for o in yaws):
                    yaws.append(wrap_angle(y))
        region = Polygon()
        for candidate_yaw in yaws:
            region = _erode(top, rotate_xy(body.footprint, candidate_yaw))
            if not region.is_empty:
                if candidate_yaw != yaw:
                    self.notes.append(f"{name}: turned to fit on top of {support}.")
                yaw = candidate_yaw
                break
        if region.is_empty:
            w, d = np.ptp(body.footprint, axis=0)
            tw, td = np.ptp(sb.support[1], axis=0)
            raise PlanError(
                f"'{name}' ({w:.2f} x {d:.2f} m) does not fit on top of '{support}' "
                f"({tw:.2f} x {td:.2f} m); put it on a larger support or next to '{support}'."
            )
        user_preferred = preferred is not None
        if preferred is None:
            on_it = (
                abs(self.start[name].z - z_top) <= RESTING_TOLERANCE_M
                and top.contains(Point(self.start[name].xy))
            )
            preferred = self.start[name].xy if on_it else np.array(top.centroid.coords[0])
            user_preferred = on_it  # staying where it is needs no reach
        cands = _sample_region(region, self.rng(name), preferred)
        far = np.zeros(len(cands), dtype=bool)
        edge, normals = np.zeros((0, 2)), np.zeros((0, 2))
        if not user_preferred:
            edge, normals = self.free_edge(name, support, top)
            far = ~self.within_reach(name, edge, cands)
        free_yaw = (name not in self.facing and not user_preferred
                    and getattr(body.geometry, "category", None) in TURNABLE_CATEGORIES)
        n_start = self.pick_side(name) if free_yaw and len(edge) else None
        order = np.lexsort((np.linalg.norm(cands - preferred, axis=1), far))
        cands = cands[order]
        obstacles = self.obstacles(name)
        taken = self.neighbours(name)
        inside_top = top.buffer(ROOM_TOLERANCE_M, join_style="mitre")
        # First with room to spare between things on the same top, then touching if need be.
        for clearance in (SAME_SUPPORT_CLEARANCE_M, 0.0) if taken else (0.0,):
            for xy in cands:
                yaws = [self.facing_yaw(name, xy, yaw)]
                turn = self.reach_turn(n_start, edge, normals, xy, self.start[name].xy - xy)
                if turn:  # turned so that it is put down by the side it was picked up by, if it fits
                    yaws.insert(0, wrap_angle(yaw + turn))
                for cyaw in yaws:
                    poly = np.array([body.footprint_at(xy, cyaw)])
                    if not inside_top.contains(poly[0]) or not self.inside_room(poly)[0]:
                        continue
                    if self.crowded(name, poly, clearance)[0]:
                        continue
                    if self.blocked(name, poly, z_top, obstacles)[0]:
                        continue
                    if taken and not clearance:
                        self.notes.append(self._crowded_note(name, support, taken))
                    if cyaw != yaws[-1]:
                        self.notes.append(f"{name}: turned {math.degrees(turn):+.0f}° so that the side it is "
                                          f"picked up by faces the free edge of {support}.")
                    return make_pose(xy, z_top, cyaw)
        what = f"it is taken by {_join(taken)}" if taken else "nothing free is large enough"
        raise PlanError(
            f"There is no free spot for '{name}' on top of '{support}': {what}; put '{name}' "
            "somewhere else or move those first."
        )

    def free_edge(self, name: str, support: str, top: Polygon) -> tuple[np.ndarray, np.ndarray]:
        """Points (E, 2) along the edge of `support`'s top `top`, every EDGE_SAMPLE_M, in front of
        which (STAND_PROBE_M out) a person has STAND_FREE_RADIUS_M of floor inside the room and
        clear of every object but `name` taller than LOW_OBSTACLE_M (at its pose now), and their
        outward normals (E, 2)."""
        ring = np.asarray(shapely.geometry.polygon.orient(top, 1.0).exterior.coords, float)
        points, normals = [], []
        for a, b in zip(ring[:-1], ring[1:]):
            length = float(np.linalg.norm(b - a))
            if length < 1e-9:
                continue
            k = max(int(math.ceil(length / EDGE_SAMPLE_M)), 1)
            u = (np.arange(k) + 0.5) / k
            points.append(a + u[:, None] * (b - a))
            d = (b - a) / length
            normals.append(np.broadcast_to(np.array([d[1], -d[0]]), (k, 2)))  # outward for a CCW ring
        if not points:
            return np.zeros((0, 2)), np.zeros((0, 2))
        edge, out = np.concatenate(points), np.concatenate(normals)
        feet = shapely.buffer(shapely.points(edge + STAND_PROBE_M * out), STAND_FREE_RADIUS_M, quad_segs=4)
        free = shapely.contains(self.room_check, feet)
        for other in self.names:
            if other in (name, support) or not free.any():
                continue
            ob, op = self.bodies[other], self.poses[other]
            if ob.z_range(op)[1] < LOW_OBSTACLE_M:
                continue
            free &= ~shapely.intersects(feet, ob.footprint_at(op.xy, op.yaw_rad))
        return edge[free], out[free]

    def within_reach(self, name: str, edge: np.ndarray, centres: np.ndarray) -> np.ndarray:
        """(K,) whether `name`'s centre at each of `centres` (K, 2) is within REACH_ONTO_M of a
        free edge point `edge` (E, 2) (free_edge); all True when no edge is free (the top is
        walled in: reach is not what decides then)."""
        if len(edge) == 0:
            return np.ones(len(centres), dtype=bool)
        d = np.linalg.norm(np.asarray(centres, float)[:, None] - edge[None], axis=-1).min(axis=1)
        return d <= REACH_ONTO_M

    def pick_side(self, name: str) -> np.ndarray | None:
        """The outward normal (2,) of the free edge `name` is picked up from: it starts on a
        support top, within REACH_ONTO_M of that top's free edge nearest to it (of those about as
        near, the one facing where the person starts); None when it starts on the floor or
        further in."""
        start_on = standing_on(self.bodies, self.start, name)
        if start_on is None:
            return None
        sb, sp = self.bodies[start_on], self.start[start_on]
        e0, n0 = self.free_edge(name, start_on, sb.support_at(sp)[1])
        if len(e0) == 0:
            return None
        d0 = np.linalg.norm(e0 - self.start[name].xy, axis=1)
        if d0.min() > REACH_ONTO_M:  # out in the middle of its top: which side it is taken by is not known
            return None
        near = np.flatnonzero(d0 <= d0.min() + EDGE_TIE_M)
        toward = human_start(self.scene)[:2] - self.start[name].xy
        return n0[near[int(np.argmax(n0[near] @ toward))]]

    @staticmethod
    def reach_turn(n_start: np.ndarray | None, edge: np.ndarray, normals: np.ndarray, xy: np.ndarray,
                   toward: np.ndarray | None = None) -> float:
        """The quarter turns (radians) that keep the side an object was picked up by (pick_side's
        normal `n_start`) facing the person putting it down at `xy` from the free edge `edge`
        (normals `normals`) nearest to it (of those about as near, the one facing `toward`, the
        way the person comes from: a box put in the middle of a small table is put down from the
        side the carry reaches first, not from the far side walked round to); 0 when either side
        is unknown."""
        if n_start is None or len(edge) == 0:
            return 0.0
        d = np.linalg.norm(edge - np.asarray(xy, float), axis=1)
        pick = int(np.argmin(d))
        if toward is not None:
            near = np.flatnonzero(d <= d[pick] + EDGE_TIE_M)
            pick = int(near[np.argmax(normals[near] @ toward)])
        n_goal = normals[pick]
        return wrap_angle(_quarter_turns(math.atan2(n_goal[1], n_goal[0]) - math.atan2(n_start[1], n_start[0])))

    def _crowded_note(self, name: str, support: str, others: Sequence[str]) -> str:
        return (f"{name}: '{support}' has no room to keep {SAME_SUPPORT_CLEARANCE_M * 100:.0f} cm "
                f"from {_join(others)}, so they stand closer.")

    def resolve(self, name: str, pose: Pose, describe: str, allowed: np.ndarray | None = None) -> Pose:
        """The smallest move (rings of growing radius) to a free spot that keeps the relations,
        first keeping clear of the things on the same top, then (if need be) touching them."""
        allowed = self.allowed_errors(name, pose) if allowed is None else allowed
        crowd = self.neighbours(name)
        for clearance in (SAME_SUPPORT_CLEARANCE_M, 0.0) if crowd else (0.0,):
            if crowd and not clearance and self.feasible(name, pose, allowed, clearance_m=0.0):
                self.notes.append(self._crowded_note(name, self.support_of(name), crowd))
                return pose
            found = self._ring_search(name, pose, allowed, clearance)
            if found is not None:
                return found
        body = self.bodies[name]
        blockers = self.blockers(name, pose)
        poly = body.footprint_at(pose.xy, pose.yaw_rad)
        if not self.room_check.contains(poly):
            blockers.append("the walls")
        raise PlanError(
            f"There is no free spot for '{name}' ({describe}): the space is taken by "
            f"{_join(blockers) or 'other objects'}; choose another direction, distance or "
            "reference, or move those objects too."
        )

    def _ring_search(self, name: str, pose: Pose, allowed: np.ndarray, clearance_m: float):
        """The nearest free pose on rings around `pose` within `allowed`, or None."""
        body = self.bodies[name]
        obstacles = self.obstacles(name)
        n_rings = int(round(MAX_DISPLACEMENT_M / RING_STEP_M))
        for k in range(1, n_rings + 1):
            r = k * RING_STEP_M
            n = max(8, int(math.ceil(2 * math.pi * r / RING_STEP_M)))
            angles = np.arange(n) * (2 * math.pi / n)
            xys = pose.xy + r * np.stack([np.cos(angles), np.sin(angles)], axis=1)
            polys = body.footprints_at(xys, pose.yaw_rad)
            ok = self.inside_room(polys)
            if not ok.any():
                continue
            errs = self.relation_errors(name, xys, pose.yaw_rad, polys)
            ok &= np.all(errs <= allowed[None, :] + 1e-9, axis=1)
            if not ok.any():
                continue
            idx = np.nonzero(ok)[0]
            free = ~self.blocked(name, polys[idx], pose.z, obstacles)
            free &= ~self.crowded(name, polys[idx], clearance_m)
            if free.any():
                # Among the ring's free spots, the one that keeps the relations best.
                cand = idx[free]
                best = cand[int(np.argmin(errs[cand].sum(axis=1)))]
                self.notes.append(
                    f"{name}: moved {r:.2f} m from its computed spot to avoid "
                    f"{_join(self.blockers(name, pose)) or 'a collision'}."
                )
                return make_pose(xys[best], pose.z, pose.yaw_rad)
        return None

    # -- facing --
    def apply_facing(self) -> None:
        for _ in range(FACING_ITERATIONS):
            changed = False
            for name, rel in self.facing.items():
                pose = self.poses[name]
                v = self.poses[rel.reference].xy - pose.xy
                if np.linalg.norm(v) < 1e-6:
                    self.notes.append(
                        f"{name} stands at the position of {rel.reference}, so it keeps its yaw."
                    )
                    continue
                yaw = float(yaw_of_vector(v))
                if abs(wrap_angle(yaw - pose.yaw_rad)) < 1e-5:
                    continue
                changed = True
                allowed = self.allowed_errors(name, pose)
                turned = make_pose(pose.xy, pose.z, yaw)
                if not self.feasible(name, turned, allowed):
                    turned = self.resolve(
                        name, turned, describe=f"turned to face '{rel.reference}'", allowed=allowed
                    )
                self.poses[name] = turned
            if not changed:
                return

    def run(self) -> SceneMap:
        graph = nx.MultiDiGraph()
        graph.add_nodes_from(self.names)
        for name, rels in self.position_rels.items():
            for rel in rels:
                if rel.relation != "against":  # the walls are no node: they never move
                    graph.add_edge(rel.reference, name, relation=rel.relation)
        try:
            order = list(nx.lexicographical_topological_sort(graph, key=self.index.__getitem__))
        except nx.NetworkXUnfeasible:
            cycle = [u for u, _, *_ in nx.find_cycle(graph)]
            chain = " → ".join([*cycle, cycle[0]])
            raise PlanError(
                f"The on/adjacent relations form a cycle {chain}, so no position can be computed; "
                "place one of them relative to a static or unmoved object instead."
            ) from None
        for name in order:
            if name in self.movers:
                self.poses[name] = self.place(name)
                self.settled.add(name)
        self.apply_facing()
        self.check_riders()
        return SceneMap(poses=dict(self.poses), start=dict(self.start), notes=_dedupe(self.notes))

    def check_riders(self) -> None:
        problems = []
        for name in self.names:
            if name in self.movers:
                continue
            support = standing_on(self.bodies, self.start, name)
            if support is None or not self.poses[support].changed_from(self.start[support]):
                continue
            problems.append(
                f"'{name}' stands on '{support}', which moves, but no relation says where "
                f"'{name}' goes; add a relation for '{name}' (e.g. on '{support}' again or "
                f"adjacent to another object) or leave '{support}' in place."
            )
        if problems:
            raise PlanError(" ".join(problems))


@dataclass(frozen=True)
class _OnRelation:
    """An implicit `on` keeping a turned object on what it stands on."""

    object: str
    reference: str
    relation: str = "on"
    direction: str | None = None
    distance: float | None = None


def solve_scene_map(scene: Scene, program, seed: int = 0) -> SceneMap:
    """Target poses for every object from a relation program (Algorithm 1, made robust).

    Raises PlanError with one sentence (fed back to the LLM) when the relations cannot be met:
    a cycle, an object too large for its support, no free spot, or an object left standing on
    a support that moves.
    """
    return _Solver(scene, program, seed).run()


def placements_scene_map(scene: Scene, program) -> SceneMap:
    """The baseline's scene map: its placements taken as they are (no solver)."""
    start = start_poses(scene)
    poses = dict(start)
    for p in program.placements:
        poses[p.object] = make_pose(p.position[:2], p.position[2], math.radians(float(p.yaw)))
    return SceneMap(poses=poses, start=start, notes=[])


# --- geometry helpers -----------------------------------------------------------------------------


def _erode(region: Polygon, ring: np.ndarray) -> Polygon:
    """Centres c such that ring + c lies in `region` (exact for a convex ring and region)."""
    hull = np.asarray(shapely.MultiPoint(ring).convex_hull.exterior.coords)[:-1]
    out = region
    for v in hull:
        out = out.intersection(shapely.affinity.translate(region, -v[0], -v[1]))
        if out.is_empty:
            return Polygon()
    if not isinstance(out, Polygon):
        parts = [g for g in getattr(out, "geoms", []) if isinstance(g, Polygon) and g.area > 0]
        if parts:
            return max(parts, key=lambda g: g.area)
        # A degenerate region (a line or point: the object exactly fits); keep a point of it.
        point = out.representative_point()
        return point.buffer(1e-7, quad_segs=1)
    return out


def _sample_region(region: Polygon, rng: np.random.Generator, preferred: np.ndarray) -> np.ndarray:
    """Candidate centres (K, 2) inside `region`: centre, nearest point to `preferred`, grid, random."""
    x0, y0, x1, y1 = region.bounds
    gx, gy = np.meshgrid(np.linspace(x0, x1, ON_GRID_SAMPLES), np.linspace(y0, y1, ON_GRID_SAMPLES))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    rand = rng.uniform([x0, y0], [x1, y1], size=(ON_RANDOM_SAMPLES, 2))
    special = [np.array(region.centroid.coords[0]), np.array(region.representative_point().coords[0])]
    nearest = shapely.ops.nearest_points(region, Point(preferred))[0]
    special.append(np.array([nearest.x, nearest.y]))
    pts = np.concatenate([np.array(special), grid, rand])
    inside = shapely.contains_xy(region.buffer(1e-9), pts[:, 0], pts[:, 1])
    return pts[inside]


def _describe(rel) -> str:
    if getattr(rel, "relation", None) in ("adjacent", "against"):
        return (
            f"{rel.relation}({rel.object}, {rel.reference}, {rel.direction}, "
            f"{float(rel.distance or 0):g})"
        )
    return f"{rel.relation}({rel.object}, {rel.reference})"


def _join(names: Sequence[str]) -> str:
    names = list(dict.fromkeys(names))
    if len(names) <= 1:
        return "".join(f"'{n}'" if n != "the walls" else n for n in names)
    quoted = [f"'{n}'" if n != "the walls" else n for n in names]
    return ", ".join(quoted[:-1]) + " and " + quoted[-1]


def _dedupe(notes: list[str]) -> list[str]:
    return list(dict.fromkeys(notes))


# --- layout check on real geometry -----------------------------------------------------------------


@dataclass(frozen=True)
class LayoutError:
    """One geometric problem of a layout: kind is 'penetration', 'height', 'outside' or 'facing'."""

    object: str
    kind: str
    message: str
    other: str | None = None

    def __str__(self) -> str:
        return self.message


def posed_mesh(body: Body, pose: Pose) -> trimesh.Trimesh:
    """The object's mesh at `pose` (world frame)."""
    mesh = body.geometry.mesh.copy()
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:3, 3] = pose.position
    mesh.apply_transform(m)
    return mesh


def _intersection_volume(a: trimesh.Trimesh, b: trimesh.Trimesh) -> float | None:
    """Volume (m³) of a ∩ b by a manifold boolean, or None when a mesh is not a closed solid."""
    try:
        import manifold3d

        def to_manifold(m):
            return manifold3d.Manifold(
                manifold3d.Mesh(
                    vert_properties=np.asarray(m.vertices, dtype=np.float32),
                    tri_verts=np.asarray(m.faces, dtype=np.uint32),
                )
            )

        ma, mb = to_manifold(a), to_manifold(b)
        if ma.status() != manifold3d.Error.NoError or mb.status() != manifold3d.Error.NoError:
            return None
        if ma.is_empty() or mb.is_empty():
            return None
        return float((ma ^ mb).volume())
    except Exception:  # noqa: BLE001 - fall back to the SDF test
        return None


def _penetration_depth(a: trimesh.Trimesh, b: trimesh.Trimesh, n: int = 2000) -> float:
    """Deepest point of a's surface inside b or of b's inside a (m), by SDF sampling."""
    from hoigen.scene.mesh import sample_surface, signed_distance

    depth = 0.0
    for p, q in ((a, b), (b, a)):
        pts, _ = sample_surface(p, n, seed=0)
        depth = max(depth, float(-np.min(signed_distance(q, pts), initial=0.0)))
    return depth


def layout_errors(
    scene: Scene,
    poses: Mapping[str, Pose],
    relations: Sequence[Any] = (),
    objects: Iterable[str] | None = None,
) -> list[LayoutError]:
    """Geometric problems of a layout on the real meshes.

    objects: the names to check (default: every movable object); penetration is checked between
    each of them and every other object. Checks: interpenetration (≥ 1 cm³ of intersection, or
    1 cm deep where a boolean is impossible), wrong height (neither on the floor nor on a support
    top within 1 cm), outside the room, and — for the `facing` relations given — a front more
    than 30° off the direction to the reference.
    """
    bodies = scene_bodies(scene)
    names = [o.name for o in scene.objects]
    check = [n for n in names if not bodies[n].static] if objects is None else list(objects)
    room = room_polygon(scene).buffer(HEIGHT_TOLERANCE_M, join_style="mitre")
    errors: list[LayoutError] = []
    meshes: dict[str, trimesh.Trimesh] = {}

    def mesh_of(n: str):
        if n not in meshes:
            meshes[n] = posed_mesh(bodies[n], poses[n])
        return meshes[n]

    for n in check:
        pose = poses[n]
        if pose.z > FLOOR_Z + HEIGHT_TOLERANCE_M or pose.z < FLOOR_Z - HEIGHT_TOLERANCE_M:
            if standing_on(bodies, poses, n, HEIGHT_TOLERANCE_M) is None:
                errors.append(LayoutError(
                    n, "height",
                    f"'{n}' is at height {pose.z:.2f} m, neither on the floor nor on a top surface.",
                ))
        if not room.contains(bodies[n].footprint_at(pose.xy, pose.yaw_rad)):
            errors.append(LayoutError(n, "outside", f"'{n}' sticks out of the room."))

    done: set[frozenset] = set()
    for n in check:
        for other in names:
            pair = frozenset((n, other))
            if other == n or pair in done:
                continue
            done.add(pair)
            a, b = mesh_of(n), mesh_of(other)
            lo = np.maximum(a.bounds[0], b.bounds[0])
            hi = np.minimum(a.bounds[1], b.bounds[1])
            if np.any(hi - lo <= 1e-6):
                continue
            volume = _intersection_volume(a, b)
            if volume is None:
                bad = _penetration_depth(a, b) > PENETRATION_DEPTH_M
                amount = "more than 1 cm deep"
            else:
                bad = volume > PENETRATION_VOLUME_M3
                amount = f"{volume * 1e6:.0f} cm³"
            if bad:
                msg = f"'{n}' penetrates '{other}' ({amount})."
                errors.append(LayoutError(n, "penetration", msg, other))
                if other in check:
                    errors.append(LayoutError(other, "penetration", msg, n))

    for rel in relations:
        if getattr(rel, "relation", None) != "facing":
            continue
        err = facing_error_rad(poses[rel.object], poses[rel.reference])
        if err is not None and err > FACING_TOLERANCE_RAD:
            errors.append(LayoutError(
                rel.object, "facing",
                f"'{rel.object}' faces {math.degrees(err):.0f}° away from '{rel.reference}'.",
                rel.reference,
            ))
    return errors


def facing_error_rad(pose: Pose, target: Pose) -> float | None:
    """Angle between the front of `pose` and the direction to `target` (None if coincident)."""
    v = target.xy - pose.xy
    if np.linalg.norm(v) < 1e-6:
        return None
    f = facing_vector(pose.yaw_rad)
    cos = float(np.dot(f, v) / np.linalg.norm(v))
    return math.acos(max(-1.0, min(1.0, cos)))
