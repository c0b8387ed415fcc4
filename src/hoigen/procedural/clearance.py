"""Body-scene clearance of the procedural generator: how deep the body's capsules reach into the
furniture around them, so that the standing spot, the reach pose and the put-down keep every
body part out of tables, shelves and chairs (leaning over a table rather than into it).

The body is its capsules (body.skeleton.Capsules) sampled along their axes; the furniture is the
scene's other objects at their current poses, each with its exact mesh SDF (scene.mesh.MeshSDF)
and an axis-aligned box in its own frame that prunes the points far from it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from hoigen.body.skeleton import BodyModel
from hoigen.conventions import FINGER_CHAINS, SIDES, WRIST
from hoigen.geometry.rotations import rot_z
from hoigen.scene.mesh import MeshSDF

# Points per capsule axis (both ends included): with capsule radii of 3-9 cm, 4 samples leave
# at most a few millimetres of the surface between the sample spheres uncovered against a flat
# face, but a forearm crossing an edge or corner can reach ~2 cm past it between two samples
# (8 cm apart on a forearm) ...
AXIS_SAMPLES = 4
# ... which FINE_AXIS_SAMPLES (~2.5 cm apart on a forearm) sees, for the few poses checked that way.
FINE_AXIS_SAMPLES = 10
# A body part this close to furniture counts as touching it; deeper is in the way.
CLEARANCE_MARGIN_M = 0.01


@dataclass(frozen=True)
class Obstacle:
    """One piece of furniture: its SDF (object frame) and pose (rotation (3, 3), translation (3,)),
    and its object-frame bounds lo, hi (3,)."""

    name: str
    sdf: MeshSDF
    R: np.ndarray
    t: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def posed(cls, name: str, mesh, sdf: MeshSDF, position, yaw_rad: float) -> "Obstacle":
        """`mesh` (object frame) with its SDF, upright at position (3,) and yaw."""
        lo, hi = np.asarray(mesh.bounds, float)
        return cls(name, sdf, rot_z(float(yaw_rad)), np.asarray(position, float)[:3], lo, hi)

    @classmethod
    def of(cls, geometry, position, yaw_rad: float) -> "Obstacle":
        """From a scene.objects.ObjectGeometry at an upright pose (position (3,), yaw)."""
        return cls.posed(geometry.name, geometry.mesh, geometry.sdf, position, yaw_rad)


WALL_HEIGHT_M = 3.0
# (points further inside the room than this are not measured against a wall that is not straight)
_WALL_NEAR_M = 0.5


def wall_obstacles(room) -> tuple[Obstacle, ...]:
    """The walls of `room` (a shapely Polygon, the floor outline) as one obstacle: everything
    outside the outline up to WALL_HEIGHT_M, however far out (a point 1 m beyond the wall is 1 m
    deep; a slab of some thickness outside each edge would let a table swung far enough through
    the wall come out on the slab's other side, and reach into the room past a corner that points
    in)."""
    from shapely.geometry.polygon import orient

    ring = np.asarray(orient(room, 1.0).exterior.coords, float)[:, :2]  # counter-clockwise
    return _walls(tuple(map(tuple, ring)))


class OutlineSDF:
    """Signed distance (metres, > 0 inside the room) of points (N, 3) to the walls of a floor
    outline `ring` (closed, counter-clockwise): a convex outline by its edges' lines, any other
    by shapely (points deeper inside than _WALL_NEAR_M read as that far); above WALL_HEIGHT_M
    nothing is a wall."""

    def __init__(self, ring: np.ndarray):
        import shapely

        ring = np.asarray(ring, float)
        self.polygon = shapely.Polygon(ring)
        a, b = ring[:-1], ring[1:]
        keep = np.linalg.norm(b - a, axis=1) > 1e-9
        a, b = a[keep], b[keep]
        along = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
        self.inward = np.stack([-along[:, 1], along[:, 0]], axis=1)  # left of a counter-clockwise edge
        self.offset = np.sum(self.inward * a, axis=1)
        self.convex = bool(abs(self.polygon.convex_hull.area - self.polygon.area) <= 1e-9 * max(self.polygon.area, 1.0))
        if not self.convex:
            shapely.prepare(self.polygon)
            self.inner = self.polygon.buffer(-_WALL_NEAR_M)
            shapely.prepare(self.inner)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, float)
        if self.convex:
            d = (p[:, :2] @ self.inward.T - self.offset).min(axis=1)
        else:
            import shapely

            d = np.full(len(p), _WALL_NEAR_M)
            near = ~shapely.contains_xy(self.inner, p[:, 0], p[:, 1])
            if near.any():
                x, y = p[near, 0], p[near, 1]
                dist = shapely.distance(self.polygon.exterior, shapely.points(x, y))
                d[near] = np.where(shapely.contains_xy(self.polygon, x, y), dist, -dist)
        # above the walls: as far from them as it is above their top
        return np.where(p[:, 2] > WALL_HEIGHT_M, np.maximum(d, p[:, 2] - WALL_HEIGHT_M), d)


@functools.cache
def _walls(ring: tuple[tuple[float, float], ...]) -> tuple[Obstacle, ...]:
    """wall_obstacles of a counter-clockwise closed ring, built once per room (every step asks)."""
    big = np.full(3, 1e6)
    return (Obstacle("walls", OutlineSDF(np.asarray(ring, float)), np.eye(3), np.zeros(3), -big, big),)


@dataclass(frozen=True)
class Furniture:
    """The obstacles a body must stay out of (possibly none)."""

    obstacles: tuple[Obstacle, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.obstacles)

    def plus(self, name: str, mesh, sdf: MeshSDF | None, position, yaw_rad: float) -> "Furniture":
        """These obstacles and one more: `mesh` (object frame; its SDF, built if None) upright at
        `position` (3,), `yaw_rad` (e.g. the object being picked up, for the legs and trunk)."""
        return Furniture(self.obstacles + (Obstacle.posed(name, mesh, sdf if sdf is not None else MeshSDF(mesh),
                                                          position, yaw_rad),))

    def depth(self, points: np.ndarray, radius: np.ndarray | float = 0.0) -> np.ndarray:
        """How deep (metres, > 0 inside) spheres at `points` (..., 3) of `radius` (...) reach into
        the nearest obstacle: radius minus the signed distance; -inf far from everything."""
        pts = np.asarray(points, float)
        shape = pts.shape[:-1]
        flat = pts.reshape(-1, 3)
        rad = np.broadcast_to(np.asarray(radius, float), shape).reshape(-1)
        out = np.full(len(flat), -np.inf)
        reach = float(rad.max()) if len(rad) else 0.0
        for ob in self.obstacles:
            local = (flat - ob.t) @ ob.R
            near = np.all((local > ob.lo - reach) & (local < ob.hi + reach), axis=1)
            if near.any():
                out[near] = np.maximum(out[near], rad[near] - ob.sdf(local[near]))
        return out.reshape(shape)


@dataclass(frozen=True)
class BodySamples:
    """Sample spheres on the body's capsules: joint (S,) whose frame holds each, local (S, 3)
    point in that frame, radius (S,), capsule (S,) index, and per capsule whether it belongs to
    each hand (hand (2, L) bool, SIDES order)."""

    joint: np.ndarray
    local: np.ndarray
    radius: np.ndarray
    capsule: np.ndarray
    hand: np.ndarray

    def world(self, joints: np.ndarray, global_R: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Sample centres (..., S, 3) for FK joints (..., 55, 3) and rotations (..., 55, 3, 3);
        of the samples of `mask` (S,) alone if given (..., M, 3)."""
        joint, local = (self.joint, self.local) if mask is None else (self.joint[mask], self.local[mask])
        return joints[..., joint, :] + np.einsum("...sij,sj->...si", global_R[..., joint, :, :], local)


def body_samples(body: BodyModel, per_axis: int = AXIS_SAMPLES) -> BodySamples:
    """The body's BodySamples, `per_axis` per capsule (built once per count, kept on the body)."""
    key = "clearance_samples" if per_axis == AXIS_SAMPLES else ("clearance_samples", int(per_axis))
    return body.derived(key, lambda: _build_samples(body, int(per_axis)))


def _build_samples(body: BodyModel, per_axis: int) -> BodySamples:
    caps = body.capsules
    start = caps.start.detach().cpu().double().numpy()
    end = caps.end.detach().cpu().double().numpy()
    joint = caps.joint.detach().cpu().numpy()
    radius = caps.radius.detach().cpu().double().numpy()
    w = np.linspace(0.0, 1.0, per_axis)
    local = start[:, None] + (end - start)[:, None] * w[None, :, None]  # (L, A, 3)
    L = len(radius)
    hand = np.zeros((2, L), bool)
    for k, side in enumerate(SIDES):
        js = {WRIST[side], *(j for chain in FINGER_CHAINS[side].values() for j in chain)}
        hand[k] = np.isin(joint, sorted(js))
    return BodySamples(np.repeat(joint, per_axis), local.reshape(-1, 3), np.repeat(radius, per_axis),
                       np.repeat(np.arange(L), per_axis), hand)


def body_depth(body: BodyModel, furniture: Furniture, joints: np.ndarray, global_R: np.ndarray,
               skip_hands: tuple[str, ...] = (), skip_joints: tuple[int, ...] = (),
               per_axis: int = AXIS_SAMPLES) -> np.ndarray:
    """Deepest penetration (T,) (metres; <= 0 clear) of the body posed by FK output joints
    (T, 55, 3), global_R (T, 55, 3, 3) into `furniture`, sampled `per_axis` times along each
    capsule. Not counted: the capsules of the hands in `skip_hands` (they are meant to touch what
    they hold or lean on) and those held by the joints in `skip_joints`."""
    T = len(joints)
    if not furniture:
        return np.full(T, -np.inf)
    smp = body_samples(body, per_axis)
    keep = ~np.isin(smp.joint, list(skip_joints))
    for side in skip_hands:
        keep &= ~smp.hand[SIDES.index(side)][smp.capsule]
    pts = smp.world(np.asarray(joints, float), np.asarray(global_R, float), keep)
    return furniture.depth(pts, np.broadcast_to(smp.radius[keep], pts.shape[:-1])).max(axis=1)


# A carried object is checked at its vertices and at area-uniform surface points, one per this
# spacing squared of its area (at most CARRY_SURFACE_POINTS): a table's edge pushing into a
# monitor's face has no vertex of the monitor inside the table.
CARRY_SURFACE_SPACING_M = 0.04
CARRY_SURFACE_POINTS = 400


def surface_points(mesh) -> np.ndarray:
    """Object-frame points (P, 3) to check a carried object's clearance at: its vertices and
    area-uniform surface points (CARRY_SURFACE_SPACING_M apart on average). Kept with the mesh."""
    cached = mesh.metadata.get("hoigen_carry_surface_points")
    if cached is None:
        from hoigen.scene.mesh import sample_surface

        n = int(min(CARRY_SURFACE_POINTS, np.ceil(float(mesh.area) / CARRY_SURFACE_SPACING_M ** 2)))
        spread, _ = sample_surface(mesh, n, seed=1)
        cached = np.concatenate([np.asarray(mesh.vertices, float), spread])
        mesh.metadata["hoigen_carry_surface_points"] = cached
    return cached


def object_depth(furniture: Furniture, points_local: np.ndarray, obj_t: np.ndarray, obj_R: np.ndarray) -> np.ndarray:
    """Deepest penetration (T,) of an object's surface points (P, 3) (object frame) posed at
    obj_t (T, 3), obj_R (T, 3, 3) into `furniture`."""
    if not furniture:
        return np.full(len(obj_t), -np.inf)
    pts = np.asarray(obj_t, float)[:, None] + np.einsum("tij,pj->tpi", np.asarray(obj_R, float), points_local)
    return furniture.depth(pts).max(axis=1)


# Walking swings each thigh forward by up to ~30 deg of hip flexion with the knee bent ~40 deg
# (Winter's gait data); a carried object must stay clear of the legs in that pose.
SWING_HIP_FLEXION_RAD = np.radians(32.0)
SWING_KNEE_FLEXION_RAD = np.radians(40.0)


def swing_leg_points(body: BodyModel) -> tuple[np.ndarray, np.ndarray]:
    """Sample centres (S, 3) on both thighs and shanks at the front of a walking swing, in the
    pelvis' heading frame (pelvis at the origin at standing height, facing +y, z up), and their
    radii (S,). Built once per body."""
    return body.derived("swing_leg_points", lambda: _build_swing(body))


def _build_swing(body: BodyModel) -> tuple[np.ndarray, np.ndarray]:
    from hoigen.conventions import JOINT_INDEX
    from hoigen.geometry.rotations import matrix_to_axis_angle
    from hoigen.procedural.posture import rx, standing_state

    c = standing_state(body, np.zeros(2), 0.0)
    smp = body_samples(body)
    pts, rad = [], []
    for side in SIDES:
        p = c.pose_body[0].reshape(-1, 3).copy()
        hip, knee = JOINT_INDEX[f"{side}_hip"], JOINT_INDEX[f"{side}_knee"]
        p[hip - 1] = matrix_to_axis_angle(rx(-SWING_HIP_FLEXION_RAD))
        p[knee - 1] = matrix_to_axis_angle(rx(SWING_KNEE_FLEXION_RAD))
        joints, G = body.fk(c.trans, c.root_orient, p.reshape(1, -1), None)
        w = smp.world(np.asarray(joints, float), np.asarray(G, float))[0]
        legs = np.isin(smp.joint, [hip, knee])
        pts.append(w[legs])
        rad.append(smp.radius[legs])
    pts = np.concatenate(pts)
    pts[:, :2] -= c.trans[0, :2]
    return pts, np.concatenate(rad)
