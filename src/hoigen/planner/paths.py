"""Collision-free 2D paths for the execution plan (paper §4.2): an occupancy grid of the room and
the objects on the floor, inflated by a clearance, and A* (8-connected, octile heuristic).

Each step gets an approach path (the human walks to a standing point within reach of the object)
and a carry path (the object's centre from its start to its goal); the grid is updated after each
step. Paths are shortcut by line of sight and resampled to at most 1 m between waypoints.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import shapely
from scipy import ndimage
from shapely.geometry import Polygon

from hoigen.conventions import MAX_WAYPOINT_SPACING_M
from hoigen.errors import PlanError
from hoigen.planner.solver import (
    RESTING_TOLERANCE_M,
    Body,
    Pose,
    human_start,
    room_polygon,
    scene_bodies,
    standing_on,
)

if TYPE_CHECKING:
    from hoigen.planner.relations import PlanItem
    from hoigen.planner.solver import SceneMap
    from hoigen.scene import Scene

GRID_RESOLUTION_M = 0.05
HUMAN_RADIUS_M = 0.30  # body clearance for walking
CARRY_MARGIN_M = 0.05  # extra clearance around a carried object
# Standing points: this far (m) from the object's footprint edge; wider bands are tried when
# the first has no free cell (an object in the middle of a table is reached over it).
REACH_BANDS_M = ((0.35, 0.55), (0.30, 0.80), (0.20, 1.00))
SNAP_RADIUS_M = 0.50  # start/goal inside an obstacle: nearest free cell this close
CARRY_SNAP_EXTRA_M = 0.60  # carry goals on a support lie inside its inflated footprint
MIN_OBSTACLE_HEIGHT_M = 0.05  # flatter things (a yoga mat) can be walked over
# The largest grid the planner builds (cells): 1000 x 1000 at 5 cm is a 50 m x 50 m room, a few
# tens of MB; the scene schema's MAX_ROOM_SIDE_M keeps rooms within it.
MAX_GRID_CELLS = 1_000_000
WALL = -2
FREE = -1

_SQRT2 = math.sqrt(2.0)
_NEIGHBOURS = (
    (0, 1, 1.0), (1, 0, 1.0), (0, -1, 1.0), (-1, 0, 1.0),
    (1, 1, _SQRT2), (1, -1, _SQRT2), (-1, 1, _SQRT2), (-1, -1, _SQRT2),
)


@dataclass
class OccupancyGrid:
    """Blocked cells of the floor. Arrays are (ny, nx), row = y; cell (iy, ix) has its centre at
    origin + ((ix + 0.5) * resolution, (iy + 0.5) * resolution).

    owner: FREE, WALL, or the index in `names` of the object that blocks the cell.
    """

    origin: np.ndarray
    resolution: float
    blocked: np.ndarray
    owner: np.ndarray
    names: list[str]
    clearance_m: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape  # type: ignore[return-value]

    def cell(self, xy: Sequence[float]) -> tuple[int, int]:
        ix = int(math.floor((xy[0] - self.origin[0]) / self.resolution))
        iy = int(math.floor((xy[1] - self.origin[1]) / self.resolution))
        ny, nx = self.shape
        return min(max(iy, 0), ny - 1), min(max(ix, 0), nx - 1)

    def centre(self, iy: int, ix: int) -> np.ndarray:
        return self.origin + (np.array([ix, iy], dtype=float) + 0.5) * self.resolution

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates X, Y (ny, nx)."""
        ny, nx = self.shape
        xs = self.origin[0] + (np.arange(nx) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(ny) + 0.5) * self.resolution
        return np.meshgrid(xs, ys)

    def is_free_xy(self, xy: Sequence[float]) -> bool:
        iy, ix = self.cell(xy)
        inside = (
            0 <= xy[0] - self.origin[0] < self.shape[1] * self.resolution
            and 0 <= xy[1] - self.origin[1] < self.shape[0] * self.resolution
        )
        return inside and not self.blocked[iy, ix]

    def owners(self, mask: np.ndarray) -> list[str]:
        """Names of what blocks the cells in `mask` (objects in scene order, then the walls)."""
        ids = set(np.unique(self.owner[mask]).tolist())
        out = [self.names[i] for i in sorted(i for i in ids if i >= 0)]
        if WALL in ids:
            out.append("the walls")
        return out


def build_grid(
    scene: Scene,
    poses: Mapping[str, Pose],
    clearance_m: float,
    exclude: Sequence[str] = (),
    resolution: float = GRID_RESOLUTION_M,
) -> OccupancyGrid:
    """The occupancy grid of `scene` with objects at `poses`, every obstacle inflated by
    `clearance_m` (walls included). Objects standing on others are left out (their support is
    in), and so are flat ones and those in `exclude`."""
    bodies = scene_bodies(scene)
    room = room_polygon(scene)
    x0, y0, x1, y1 = room.bounds
    nx = max(1, int(math.ceil((x1 - x0) / resolution)))
    ny = max(1, int(math.ceil((y1 - y0) / resolution)))
    if nx * ny > MAX_GRID_CELLS:
        raise PlanError(f"the room of scene {scene.label} spans {x1 - x0:.0f} m x {y1 - y0:.0f} m, more than the "
                        f"path planner's grid holds ({MAX_GRID_CELLS} cells of {resolution * 100:g} cm); "
                        "make the room smaller.")
    origin = np.array([x0, y0])
    xs = x0 + (np.arange(nx) + 0.5) * resolution
    ys = y0 + (np.arange(ny) + 0.5) * resolution
    X, Y = np.meshgrid(xs, ys)
    owner = np.full((ny, nx), FREE, dtype=np.int32)
    inner = room.buffer(-clearance_m, join_style="mitre")
    walls = ~shapely.contains_xy(inner, X, Y) if not inner.is_empty else np.ones_like(X, bool)
    owner[walls] = WALL
    names = [o.name for o in scene.objects]
    for k, name in enumerate(names):
        body = bodies[name]
        pose = poses[name]
        if name in exclude or pose.z > RESTING_TOLERANCE_M or body.height < MIN_OBSTACLE_HEIGHT_M:
            continue
        inflated = body.footprint_at(pose.xy, pose.yaw_rad).buffer(clearance_m, quad_segs=4)
        bx0, by0, bx1, by1 = inflated.bounds
        i0 = max(0, int((bx0 - x0) / resolution))
        i1 = min(nx, int(math.ceil((bx1 - x0) / resolution)) + 1)
        j0 = max(0, int((by0 - y0) / resolution))
        j1 = min(ny, int(math.ceil((by1 - y0) / resolution)) + 1)
        if i0 >= i1 or j0 >= j1:
            continue
        sub = shapely.contains_xy(inflated, X[j0:j1, i0:i1], Y[j0:j1, i0:i1])
        window = owner[j0:j1, i0:i1]
        window[sub & (window == FREE)] = k
    return OccupancyGrid(origin, resolution, owner != FREE, owner, names, clearance_m)


# --- A* -----------------------------------------------------------------------------------------


def astar(
    blocked: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int] | None = None,
    goal_mask: np.ndarray | None = None,
    goal_centre: tuple[float, float] | None = None,
    goal_radius: float = 0.0,
) -> list[tuple[int, int]] | None:
    """Shortest 8-connected path of free cells (no corner cutting) from `start` to `goal`, or to
    any cell of `goal_mask`; None when unreachable. Costs are in cells (1 and √2).

    With a mask, the heuristic is the distance to `goal_centre` (cells, (iy, ix)) less
    `goal_radius`, which stays admissible when every goal cell lies within that disc.
    """
    ny, nx = blocked.shape
    n = nx * ny
    free = (~blocked).ravel().tolist()
    s = start[0] * nx + start[1]
    if not free[s]:
        return None
    iy, ix = np.divmod(np.arange(n), nx)
    if goal_mask is None:
        if goal is None:
            raise ValueError("astar needs a goal cell or a goal mask")
        goal_mask = np.zeros((ny, nx), dtype=bool)
        goal_mask[goal] = True
        dy, dx = np.abs(iy - goal[0]), np.abs(ix - goal[1])
        h = (np.maximum(dx, dy) + (_SQRT2 - 1.0) * np.minimum(dx, dy)).tolist()
    else:
        if goal_centre is None:
            h = [0.0] * n
        else:
            d = np.hypot(iy - goal_centre[0], ix - goal_centre[1]) - goal_radius
            h = np.maximum(d, 0.0).tolist()
    is_goal = (goal_mask & ~blocked).ravel().tolist()
    g = [math.inf] * n
    parent = [-1] * n
    closed = bytearray(n)
    g[s] = 0.0
    heap = [(h[s], 0.0, s)]
    push, pop = heapq.heappush, heapq.heappop
    while heap:
        _, gc, c = pop(heap)
        if closed[c]:
            continue
        if is_goal[c]:
            path = [c]
            while parent[path[-1]] != -1:
                path.append(parent[path[-1]])
            path.reverse()
            return [divmod(p, nx) for p in path]
        closed[c] = 1
        cy, cx = divmod(c, nx)
        for dy, dx, cost in _NEIGHBOURS:
            yy, xx = cy + dy, cx + dx
            if yy < 0 or yy >= ny or xx < 0 or xx >= nx:
                continue
            m = yy * nx + xx
            if closed[m] or not free[m]:
                continue
            if dy and dx and not (free[cy * nx + xx] and free[yy * nx + cx]):
                continue
            ng = gc + cost
            if ng < g[m]:
                g[m] = ng
                parent[m] = c
                push(heap, (ng + h[m], ng, m))
    return None


# --- path post-processing -------------------------------------------------------------------------


def line_of_sight(grid: OccupancyGrid, a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether the segment a→b (world xy) crosses only free cells."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = float(np.linalg.norm(b - a))
    k = max(2, int(math.ceil(length / (grid.resolution * 0.25))) + 1)
    t = np.linspace(0.0, 1.0, k)[:, None]
    pts = a + t * (b - a)
    ix = np.floor((pts[:, 0] - grid.origin[0]) / grid.resolution).astype(int)
    iy = np.floor((pts[:, 1] - grid.origin[1]) / grid.resolution).astype(int)
    ny, nx = grid.shape
    if ix.min() < 0 or iy.min() < 0 or ix.max() >= nx or iy.max() >= ny:
        return False
    return not bool(grid.blocked[iy, ix].any())


def _corners(cells: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The cells where the path changes direction (plus both ends)."""
    if len(cells) <= 2:
        return list(cells)
    out = [cells[0]]
    for prev, cur, nxt in zip(cells, cells[1:], cells[2:]):
        if (cur[0] - prev[0], cur[1] - prev[1]) != (nxt[0] - cur[0], nxt[1] - cur[1]):
            out.append(cur)
    out.append(cells[-1])
    return out


def shortcut(grid: OccupancyGrid, points: list[np.ndarray]) -> list[np.ndarray]:
    """Greedy line-of-sight simplification: from each kept point, jump to the farthest point in
    view."""
    if len(points) <= 2:
        return list(points)
    out = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not line_of_sight(grid, points[i], points[j]):
            j -= 1
        out.append(points[j])
        i = j
    return out


def resample(points: Sequence[Sequence[float]], max_spacing_m: float = MAX_WAYPOINT_SPACING_M) -> np.ndarray:
    """Insert evenly spaced points so that consecutive waypoints are at most `max_spacing_m` apart.
    Returns (N, 2)."""
    pts = [np.asarray(p, float) for p in points]
    out = [pts[0]]
    for a, b in zip(pts, pts[1:]):
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            continue
        k = max(1, int(math.ceil(length / max_spacing_m - 1e-9)))
        for t in np.arange(1, k + 1) / k:
            out.append(a + t * (b - a))
    return np.array(out)


def path_length(points: np.ndarray) -> float:
    p = np.asarray(points, float)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def _cells_to_points(grid: OccupancyGrid, cells: list[tuple[int, int]]) -> list[np.ndarray]:
    return [grid.centre(*c) for c in _corners(cells)]


def _candidates(grid: OccupancyGrid, xy: Sequence[float], radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Free cells (K, 2) as (iy, ix) within `radius_m` of `xy`, and their distances (K,), nearest
    first. The cell holding `xy` counts at distance 0 when it is free."""
    iy, ix = grid.cell(xy)
    if grid.is_free_xy(xy):
        return np.array([[iy, ix]]), np.zeros(1)
    r = int(math.ceil(radius_m / grid.resolution))
    ny, nx = grid.shape
    j0, j1, i0, i1 = max(0, iy - r), min(ny, iy + r + 1), max(0, ix - r), min(nx, ix + r + 1)
    jj, ii = np.nonzero(~grid.blocked[j0:j1, i0:i1])
    jj, ii = jj + j0, ii + i0
    cx = grid.origin[0] + (ii + 0.5) * grid.resolution
    cy = grid.origin[1] + (jj + 0.5) * grid.resolution
    d = np.hypot(cx - xy[0], cy - xy[1])
    keep = d <= radius_m + grid.resolution
    order = np.argsort(d[keep], kind="stable")
    return np.stack([jj[keep], ii[keep]], axis=1)[order], d[keep][order]


def snap_to_free(grid: OccupancyGrid, xy: Sequence[float], radius_m: float,
                 within: np.ndarray | None = None) -> tuple[int, int] | None:
    """The free cell nearest to `xy` within `radius_m` (and inside the mask `within`, if given),
    or None."""
    cells, _ = _candidates(grid, xy, radius_m)
    if within is not None and len(cells):
        cells = cells[within[cells[:, 0], cells[:, 1]]]
    return (int(cells[0, 0]), int(cells[0, 1])) if len(cells) else None


def _labels(grid: OccupancyGrid) -> np.ndarray:
    """Connected free regions (4-connected, which is what 8-connected moves without corner
    cutting can reach); 0 = blocked."""
    return ndimage.label(~grid.blocked)[0]


def snap_pair(
    grid: OccupancyGrid, start_xy, goal_xy, radius_m: float, goal_radius_m: float | None = None
) -> tuple[tuple[int, int] | None, tuple[int, int] | None]:
    """Free cells for both ends, preferring the nearest pair that lies in one connected region
    (so a snapped end is never a pocket cut off from the other)."""
    sc, sd = _candidates(grid, start_xy, radius_m)
    gc, gd = _candidates(grid, goal_xy, radius_m if goal_radius_m is None else goal_radius_m)
    if not len(sc) or not len(gc):
        first = lambda c: (int(c[0, 0]), int(c[0, 1])) if len(c) else None  # noqa: E731
        return first(sc), first(gc)
    labels = _labels(grid)
    ls, lg = labels[sc[:, 0], sc[:, 1]], labels[gc[:, 0], gc[:, 1]]
    best, pair = math.inf, (tuple(int(v) for v in sc[0]), tuple(int(v) for v in gc[0]))
    for comp in set(ls.tolist()) & set(lg.tolist()):
        i, j = int(np.argmax(ls == comp)), int(np.argmax(lg == comp))  # nearest first
        if sd[i] + gd[j] < best:
            best, pair = sd[i] + gd[j], (tuple(int(v) for v in sc[i]), tuple(int(v) for v in gc[j]))
    return pair  # type: ignore[return-value]


def _finish(grid: OccupancyGrid, cells, start_xy, end_xy=None) -> np.ndarray:
    """World waypoints: exact start, shortcut cell path, exact end (if given), ≤ 1 m apart."""
    pts = _cells_to_points(grid, cells)
    start_xy = np.asarray(start_xy, float)
    if grid.cell(start_xy) == tuple(cells[0]):
        pts[0] = start_xy
    else:
        pts.insert(0, start_xy)
    if end_xy is not None:
        end_xy = np.asarray(end_xy, float)
        if grid.cell(end_xy) == tuple(cells[-1]) and len(pts) > 1:
            pts[-1] = end_xy
        else:
            pts.append(end_xy)
    # Shortcut only between free interior points; a snapped end stays attached to its cell.
    head = [pts[0]] if not grid.is_free_xy(pts[0]) else []
    tail = [pts[-1]] if not grid.is_free_xy(pts[-1]) and len(pts) > 1 else []
    core = pts[len(head): len(pts) - len(tail)]
    simplified = head + (shortcut(grid, core) if core else []) + tail
    out = resample(simplified)
    if len(out) == 1:  # turned in place: a path still has a start and an end
        out = np.concatenate([out, out])
    return out


def _reach_mask(grid: OccupancyGrid, footprint: Polygon, band: tuple[float, float]) -> np.ndarray:
    """Free cells whose centre is within `band` (m) of the footprint's edge."""
    X, Y = grid.centres()
    x0, y0, x1, y1 = footprint.bounds
    near = (X > x0 - band[1]) & (X < x1 + band[1]) & (Y > y0 - band[1]) & (Y < y1 + band[1])
    mask = np.zeros(grid.shape, dtype=bool)
    if not near.any():
        return mask
    d = shapely.distance(footprint, shapely.points(X[near], Y[near]))
    mask[near] = (d >= band[0]) & (d <= band[1])
    return mask & ~grid.blocked


class _NoPath(Exception):
    def __init__(self, message: str):
        super().__init__(message)
        self.message = message


def _enclosure(grid: OccupancyGrid, start: tuple[int, int], goal_mask: np.ndarray,
               ignore: Sequence[str] = ()) -> str:
    """'the goal is enclosed by …' or 'the start is enclosed by …' for an unreachable goal."""
    labels, _ = ndimage.label(~grid.blocked)
    start_comp = labels == labels[start]
    goal_ids = [i for i in np.unique(labels[goal_mask & ~grid.blocked]) if i > 0]
    goal_comp = np.isin(labels, goal_ids) if goal_ids else goal_mask
    which, comp = ("goal", goal_comp) if goal_comp.sum() <= start_comp.sum() else ("start", start_comp)
    border = ndimage.binary_dilation(comp) & grid.blocked
    names = [n for n in grid.owners(border) if n not in ignore]
    listed = ", ".join(names[:-1]) + (" and " if len(names) > 1 else "") + names[-1] if names else "obstacles"
    return f"the {which} is enclosed by {listed}"


def _fmt(xy) -> str:
    return f"({float(xy[0]):.2f}, {float(xy[1]):.2f})"


def approach_path(
    grid: OccupancyGrid,
    start_xy: Sequence[float],
    body: Body,
    pose: Pose,
    bands: Sequence[tuple[float, float]] = REACH_BANDS_M,
) -> tuple[np.ndarray, np.ndarray]:
    """Walk from `start_xy` to the nearest free standing point within reach of the object at
    `pose` (the A* picks the side reached first). Returns (waypoints (N, 2), standing point (2,)).
    Raises _NoPath with the reason."""
    if snap_to_free(grid, start_xy, SNAP_RADIUS_M) is None:
        raise _NoPath(
            f"no collision-free approach path from {_fmt(start_xy)}: the start is inside "
            f"{', '.join(grid.owners(_disc(grid, start_xy, SNAP_RADIUS_M))) or 'an obstacle'}"
        )
    footprint = body.footprint_at(pose.xy, pose.yaw_rad)
    centre = grid.cell(pose.xy)
    labels = _labels(grid)
    last_mask = None
    start = None
    for band in bands:
        mask = _reach_mask(grid, footprint, band)
        if not mask.any():
            continue
        last_mask = mask
        reaching = np.isin(labels, np.unique(labels[mask]))
        start = snap_to_free(grid, start_xy, SNAP_RADIUS_M, within=reaching)
        if start is None:
            start = snap_to_free(grid, start_xy, SNAP_RADIUS_M)
        radius = (body.radius() + band[1]) / grid.resolution + 1.0
        cells = astar(grid.blocked, start, goal_mask=mask, goal_centre=centre, goal_radius=radius)
        if cells is not None:
            stand = grid.centre(*cells[-1])
            return _finish(grid, cells, start_xy, stand), stand
    if last_mask is None:
        near = _reach_mask_all(grid, footprint, bands[-1])
        raise _NoPath(
            f"no free standing point within {bands[-1][1]:.1f} m of {body.name} at "
            f"{_fmt(pose.xy)}; it is hemmed in by {', '.join(grid.owners(near)) or 'obstacles'}"
        )
    raise _NoPath(
        f"no collision-free approach path from {_fmt(start_xy)} to {body.name} at "
        f"{_fmt(pose.xy)}; {_enclosure(grid, start, last_mask, ignore=[body.name])}"
    )


def _reach_mask_all(grid: OccupancyGrid, footprint: Polygon, band) -> np.ndarray:
    X, Y = grid.centres()
    d = shapely.distance(footprint, shapely.points(X.ravel(), Y.ravel())).reshape(grid.shape)
    return d <= band[1]


def _disc(grid: OccupancyGrid, xy, radius: float) -> np.ndarray:
    X, Y = grid.centres()
    return np.hypot(X - xy[0], Y - xy[1]) <= radius


def carry_path(
    grid: OccupancyGrid,
    start_xy: Sequence[float],
    goal_xy: Sequence[float],
    snap_radius_m: float,
    goal_snap_radius_m: float | None = None,
) -> np.ndarray:
    """The carried object's centre from `start_xy` to `goal_xy` (grid built without the object).
    Ends that lie in an inflated obstacle (a goal on a table top) are joined to the nearest free
    cell within the snap radius. Returns waypoints (N, 2); raises _NoPath."""
    goal_snap_radius_m = snap_radius_m if goal_snap_radius_m is None else goal_snap_radius_m
    start, goal = snap_pair(grid, start_xy, goal_xy, snap_radius_m, goal_snap_radius_m)
    if start is None or goal is None:
        which, xy, r = (("start", start_xy, snap_radius_m) if start is None
                        else ("goal", goal_xy, goal_snap_radius_m))
        raise _NoPath(
            f"no collision-free carry path from {_fmt(start_xy)} to {_fmt(goal_xy)}; the {which} "
            f"is enclosed by {', '.join(grid.owners(_disc(grid, xy, r))) or 'obstacles'}"
        )
    cells = astar(grid.blocked, start, goal=goal)
    if cells is None:
        mask = np.zeros(grid.shape, bool)
        mask[goal] = True
        raise _NoPath(
            f"no collision-free carry path from {_fmt(start_xy)} to {_fmt(goal_xy)}; "
            f"{_enclosure(grid, start, mask)}"
        )
    return _finish(grid, cells, start_xy, goal_xy)


# --- the whole plan -------------------------------------------------------------------------------


@dataclass
class StepPaths:
    """Paths of one step: waypoints (N, 2) in metres, world frame."""

    approach_path: np.ndarray
    carry_path: np.ndarray
    stand_start: np.ndarray  # where the human stands to pick the object up
    stand_end: np.ndarray  # where the human stands when letting go at the goal
    notes: list[str] = field(default_factory=list)


def carry_clearance(body: Body, human_radius_m: float = HUMAN_RADIUS_M) -> float:
    """Obstacle inflation for carrying `body`: its footprint's radius, at least the human's."""
    return max(human_radius_m, body.radius()) + CARRY_MARGIN_M


def plan_paths(
    scene: Scene,
    scene_map: SceneMap,
    steps: Sequence[PlanItem],
    resolution: float = GRID_RESOLUTION_M,
    human_radius_m: float = HUMAN_RADIUS_M,
) -> list[StepPaths]:
    """Approach and carry paths for every step, the grid updated as objects reach their goals.

    Raises PlanError naming the step and object when a path cannot be found.
    """
    bodies = scene_bodies(scene)
    poses = dict(scene_map.start)
    human = human_start(scene)
    out: list[StepPaths] = []
    for k, item in enumerate(steps, start=1):
        name = item.object
        body = bodies[name]
        start_pose, goal_pose = scene_map.start[name], scene_map.poses[name]
        notes: list[str] = []
        # An end on a support top is reached over the support: snap that far.
        over = [_support_reach(bodies, poses, name, start_pose),
                _support_reach(bodies, {**poses, name: goal_pose}, name, goal_pose)]
        try:
            walk = build_grid(scene, poses, human_radius_m, resolution=resolution)
            approach, stand_start = approach_path(walk, human, body, poses[name])
            clearance = carry_clearance(body, human_radius_m)
            try:
                grid = build_grid(scene, poses, clearance, exclude=[name], resolution=resolution)
                carry = carry_path(grid, start_pose.xy, goal_pose.xy,
                                   clearance + CARRY_SNAP_EXTRA_M + over[0],
                                   clearance + CARRY_SNAP_EXTRA_M + over[1])
            except _NoPath:
                # A long object is carried turned along the way: fall back to its half-width.
                narrow = max(human_radius_m, float(np.min(np.ptp(body.footprint, axis=0))) / 2)
                narrow += CARRY_MARGIN_M
                if narrow >= clearance:
                    raise
                grid = build_grid(scene, poses, narrow, exclude=[name], resolution=resolution)
                carry = carry_path(grid, start_pose.xy, goal_pose.xy,
                                   narrow + CARRY_SNAP_EXTRA_M + over[0],
                                   narrow + CARRY_SNAP_EXTRA_M + over[1])
                notes.append(
                    f"step {k} ({name}): the carry path assumes the {name} is turned lengthwise "
                    "to pass a narrow gap."
                )
            poses[name] = goal_pose
            walk_after = build_grid(scene, poses, human_radius_m, resolution=resolution)
            stand_end = release_point(walk_after, body, goal_pose, carry)
        except _NoPath as err:
            raise PlanError(f"Step {k} ({name}): {err.message}.") from None
        out.append(StepPaths(approach, carry, stand_start, stand_end, notes))
        human = stand_end
    return out


def _support_reach(bodies, poses, name: str, pose: Pose) -> float:
    """How far an end at `pose` may lie inside its support: the support's radius, or 0 on the
    floor."""
    support = standing_on(bodies, poses, name)
    return bodies[support].radius() if support is not None else 0.0


def release_point(grid: OccupancyGrid, body: Body, pose: Pose, carry: np.ndarray) -> np.ndarray:
    """Where the human stands when putting the object down: a free point within reach of it at
    `pose`, on the side the carry path came from."""
    footprint = body.footprint_at(pose.xy, pose.yaw_rad)
    came_from = np.asarray(carry[-2] if len(carry) > 1 else carry[-1], float)
    direction = pose.xy - came_from
    norm = np.linalg.norm(direction)
    behind = pose.xy - (direction / norm if norm > 1e-9 else np.zeros(2)) * (body.radius() + 0.45)
    X, Y = grid.centres()
    # Only standing points the human can walk to from where the carry ended.
    labels, _ = ndimage.label(~grid.blocked)
    here = snap_to_free(grid, came_from, 2 * SNAP_RADIUS_M)
    for band in REACH_BANDS_M:
        mask = _reach_mask(grid, footprint, band)
        if here is not None and (mask & (labels == labels[here])).any():
            mask &= labels == labels[here]
        if mask.any():
            d = np.hypot(X[mask] - behind[0], Y[mask] - behind[1])
            k = int(np.argmin(d))
            return np.array([X[mask][k], Y[mask][k]])
    raise _NoPath(
        f"no free standing point within {REACH_BANDS_M[-1][1]:.1f} m of {body.name} at its goal "
        f"{_fmt(pose.xy)}"
    )


def walk_path(
    scene: Scene,
    poses: Mapping[str, Pose],
    start_xy: Sequence[float],
    end_xy: Sequence[float],
    clearance_m: float = HUMAN_RADIUS_M,
    exclude: Sequence[str] = (),
    resolution: float = GRID_RESOLUTION_M,
) -> np.ndarray | None:
    """A collision-free walk (waypoints (N, 2), world) from `start_xy` to `end_xy` around the
    scene with its objects at `poses` (every object's current pose), each obstacle inflated by
    `clearance_m` (those in `exclude` left out: an object being carried); ends inside an inflated
    obstacle (standing next to a table) are snapped to the nearest free cell and joined straight.
    None when no such walk exists."""
    grid = build_grid(scene, poses, clearance_m, exclude=exclude, resolution=resolution)
    a = snap_to_free(grid, start_xy, SNAP_RADIUS_M)
    b = snap_to_free(grid, end_xy, SNAP_RADIUS_M)
    if a is None or b is None:
        return None
    labels = _labels(grid)
    if labels[a] != labels[b]:
        return None
    cells = astar(grid.blocked, a, goal=b)
    return None if cells is None else _finish(grid, cells, start_xy, end_xy)
