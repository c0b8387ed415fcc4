"""The offline planner's goal library: everyday goals that each write a relation program over the
scene's objects, chosen by category (never by name), so they work on scenes they have never seen.

`SceneIndex` is what a goal knows about the scene (kinds, footprints, what stands on what);
`ProgramBuilder` collects relations, predicts roughly where the solver will put each object (the
gap semantics of DESIGN §3) so that goals pick free spots, and orders the plan.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import networkx as nx
import numpy as np
from shapely.affinity import rotate, translate
from shapely.geometry import LineString, Point, Polygon

from hoigen.conventions import (
    LOCAL_DIRECTIONS,
    WORLD_DIRECTIONS,
    action_text,
    object_noun,
    yaw_of_vector,
)
from hoigen.errors import PlanError
from hoigen.scene.schema import STEP_ON_HEIGHT_M
from hoigen.planner.relations import (
    POSITION_RELATIONS,
    WALL,
    PlanItem,
    Relation,
    RelationProgram,
)

if TYPE_CHECKING:
    from hoigen.scene import Scene

# --- categories -> kinds and words --------------------------------------------------------------

# What an object is for the goals; catalog categories map here, unknown ones by their last word.
KIND_OF_CATEGORY: dict[str, str] = {
    "box": "box",
    "large_box": "box",
    "small_box": "box",
    "plastic_box": "box",
    "wood_chair": "chair",
    "white_chair": "chair",
    "large_table": "table",
    "small_table": "side_table",
    "desk": "desk",
    "monitor": "monitor",
    "floor_lamp": "lamp",
    "clothes_stand": "clothes_stand",
    "tripod": "tripod",
    "trash_can": "trash_can",
    "suitcase": "suitcase",
    "tv": "tv",
    "sofa": "sofa",
    "bed": "bed",
    "shelf": "shelf",
    "door": "door",
    "yoga_mat": "mat",
}
# Words people use for each kind (for matching mentions in instructions).
SYNONYMS: dict[str, tuple[str, ...]] = {
    "box": ("box", "boxes", "carton", "crate", "package", "parcel"),
    "chair": ("chair", "chairs", "seat", "stool"),
    "table": ("table", "tables", "dining table", "kitchen table"),
    "side_table": ("side table", "coffee table", "end table", "small table", "nightstand", "table"),
    "desk": ("desk", "workstation", "writing desk", "table"),
    "monitor": ("monitor", "screen", "display", "computer"),
    "lamp": ("lamp", "light", "floor lamp"),
    "clothes_stand": ("clothes stand", "coat rack", "coat stand", "hat stand", "rack"),
    "tripod": ("tripod", "camera stand"),
    "trash_can": (
        "trash can",
        "bin",
        "trash",
        "garbage can",
        "waste bin",
        "wastebasket",
        "dustbin",
    ),
    "suitcase": ("suitcase", "luggage"),
    "tv": ("tv", "television", "telly", "screen"),
    "sofa": ("sofa", "couch", "settee"),
    "bed": ("bed",),
    "shelf": ("shelf", "bookshelf", "bookcase", "shelves", "shelving"),
    "door": ("door", "doorway", "entrance", "exit"),
    "mat": ("mat", "yoga mat", "exercise mat"),
}
ADJECTIVES: dict[str, tuple[str, ...]] = {"large": ("big", "large"), "small": ("small", "little")}

# --- distances (metres) -------------------------------------------------------------------------
CLEARANCE_M = 0.03  # free margin kept between predicted footprints
ROOM_MARGIN_M = 0.02  # predicted footprints stay this far inside the walls
HUMAN_RADIUS_M = 0.35  # keep the human's start spot free
NEXT_TO_GAP_M = 0.1
DEFAULT_GAP_M = 0.2
PUSHED_IN_GAPS_M = (0.05, 0.15, 0.3)  # chairs at desks and tables
RELOCATE_GAPS_M = (0.1, 0.3, 0.6)
EXERCISE_ZONE_DEPTH_M = 2.6  # free floor in front of a screen for yoga / exercise
EXERCISE_ZONE_WIDTH_M = 2.2
EXERCISE_ZONE_OFFSET_M = 0.2
VIEWING_GAPS_M = (2.0, 1.7, 2.3, 1.5, 2.6, 1.2)  # seat in front of a TV
PATH_HALF_WIDTH_M = 0.45  # a walkway for one person
PUT_AWAY_DISTANCE_M = 0.4  # a box this close to the storage spot already counts as put away
PUSHED_IN_MAX_GAP_M = 0.15  # a chair this close to its desk, facing it, is already in place
SEATED_MAX_GAP_M = 0.3  # a chair this close to a dining table, facing it, already has a place
BESIDE_MAX_GAP_M = 0.5  # a lamp or side table this close to a seat is already beside it
CHAIR_PITCH_M = 0.6  # table edge length per chair
WALL_GAP_M = 0.05  # "against the wall": this much free floor to the wall
OVER_FLAT_AREA_M2 = 0.01  # a thing on the floor over this much of a mat's footprint stands on it
SLIDE_STEP_M = 0.05  # a taken side is searched along its edge in these steps
FACING_TOLERANCE_DEG = 20.0
CLUTTER_KINDS = ("box", "suitcase", "trash_can", "tripod", "clothes_stand")


def kind_of(category: str) -> str:
    """The goal kind of a catalog (or user) category; unknown categories use their last word."""
    if category in KIND_OF_CATEGORY:
        return KIND_OF_CATEGORY[category]
    words = category.lower().replace("-", "_").replace(" ", "_").split("_")
    for word in reversed(words):
        for kind, synonyms in SYNONYMS.items():
            if word in synonyms or word == kind:
                return kind
    return category.lower()


# --- the scene as goals see it ------------------------------------------------------------------


@dataclass
class Thing:
    """One scene object: kind, pose, footprint (shapely, world), top height, what it stands on."""

    name: str
    category: str
    kind: str
    word: str
    static: bool
    size: np.ndarray  # (3,) metres
    position: np.ndarray  # (3,) metres, bottom centre
    yaw_deg: float
    footprint: Polygon
    top_z: float | None  # world height of its top surface, None without one
    rests_on: str | None  # the object it stands on, None on the floor
    index: int  # order in the scene file

    @property
    def xy(self) -> np.ndarray:
        return self.position[:2]

    @property
    def on_floor(self) -> bool:
        return self.rests_on is None

    def label(self) -> str:
        """Text for matching: name and category words."""
        name = self.name.replace("_", " ").replace("-", " ")
        return f"{name} ({self.word})" if self.word not in name else name


def room_polygon(scene: Scene) -> Polygon:
    return scene.room.outline()


class SceneIndex:
    """Objects by kind, their footprints and stacking, the room outline and the human's start."""

    def __init__(self, scene: Scene):
        from hoigen.scene.objects import object_geometry, resting_on

        self.scene = scene
        self.room = room_polygon(scene)
        self.human_xy = np.array([float(v) for v in scene.human.position[:2]])
        under = resting_on(scene)
        self.things: list[Thing] = []
        for i, obj in enumerate(scene.objects):
            geometry = object_geometry(scene, obj)
            position = np.array([float(v) for v in obj.position] + [0.0] * (3 - len(obj.position)))
            kind = kind_of(str(geometry.category))
            top = None if geometry.support is None else position[2] + float(geometry.support.z_m)
            self.things.append(
                Thing(
                    name=obj.name,
                    category=str(geometry.category),
                    kind=kind,
                    word=object_noun(str(geometry.category)),
                    static=bool(geometry.static),
                    size=np.asarray(geometry.size, dtype=float),
                    position=position,
                    yaw_deg=float(obj.yaw),
                    footprint=geometry.footprint(position, math.radians(float(obj.yaw))),
                    top_z=top,
                    rests_on=under[obj.name],
                    index=i,
                )
            )
        self.by_name = {t.name: t for t in self.things}

    def __getitem__(self, name: str) -> Thing:
        return self.by_name[name]

    def of_kind(self, *kinds: str, movable: bool | None = None) -> list[Thing]:
        return [
            t
            for t in self.things
            if t.kind in kinds and (movable is None or (not t.static) == movable)
        ]

    def resting_on(self, name: str) -> list[Thing]:
        """Things standing on `name`'s top, or, for something flat on the floor (a mat or a rug,
        no higher than STEP_ON_HEIGHT_M), on the floor over its footprint (a box on the mat)."""
        on = [t for t in self.things if t.rests_on == name]
        flat = self.by_name[name]
        if flat.rests_on is not None or flat.position[2] + flat.size[2] > STEP_ON_HEIGHT_M or flat.footprint is None:
            return on
        return on + [t for t in self.things if t.name != name and t.rests_on is None and t.footprint is not None
                     and t.position[2] + t.size[2] > STEP_ON_HEIGHT_M
                     and t.footprint.intersection(flat.footprint).area > OVER_FLAT_AREA_M2]


# --- building a program ---------------------------------------------------------------------------


# The other sides of a reference, the two beside a side first.
_OTHER_SIDES: dict[str, tuple[str, str, str]] = {
    "front": ("left", "right", "behind"), "behind": ("left", "right", "front"),
    "left": ("front", "behind", "right"), "right": ("front", "behind", "left"),
    "north": ("east", "west", "south"), "south": ("east", "west", "north"),
    "east": ("north", "south", "west"), "west": ("north", "south", "east"),
}
_CORNERS = (("north", "east"), ("north", "west"), ("south", "east"), ("south", "west"))


def _direction_vector(direction: str, reference_yaw_deg: float) -> np.ndarray:
    if direction in WORLD_DIRECTIONS:
        return np.array(WORLD_DIRECTIONS[direction], dtype=float)
    lx, ly = LOCAL_DIRECTIONS[direction]
    yaw = math.radians(reference_yaw_deg)
    return np.array(
        [math.cos(yaw) * lx - math.sin(yaw) * ly, math.sin(yaw) * lx + math.cos(yaw) * ly]
    )


def _extent_along(polygon: Polygon, centre: np.ndarray, d: np.ndarray) -> float:
    """How far `polygon` reaches from `centre` along unit vector `d`."""
    coords = np.asarray(polygon.exterior.coords)[:, :2]
    return float(np.max((coords - centre) @ d))


@dataclass
class Pose:
    """A predicted upright pose: floor position (2,) metres, yaw in degrees, floor footprint."""

    xy: np.ndarray
    yaw_deg: float
    footprint: Polygon | None  # None while it stands on a support (no floor space used)


@dataclass
class ProgramBuilder:
    """Collects relations for a goal and predicts where the objects end up."""

    index: SceneIndex
    relations: list[Relation] = field(default_factory=list)
    movers: list[str] = field(default_factory=list)
    poses: dict[str, Pose] = field(default_factory=dict)
    reasons: list[str] = field(default_factory=list)
    reserved: set[str] = field(default_factory=set)  # will move later: never an anchor
    notes: list[str] = field(default_factory=list)  # choices a person should see in plan.json

    def __post_init__(self) -> None:
        for t in self.index.things:
            self.poses[t.name] = Pose(t.xy.copy(), t.yaw_deg, t.footprint if t.on_floor else None)

    # -- queries --------------------------------------------------------------------------------

    def moved(self, name: str) -> bool:
        return name in self.movers

    def available(self, things: Iterable[Thing]) -> list[Thing]:
        """Movable things not yet used by this program."""
        return [t for t in things if not t.static and not self.moved(t.name)]

    def footprint_at(self, name: str, xy: np.ndarray, yaw_deg: float) -> Polygon:
        t = self.index[name]
        shape = translate(t.footprint, -t.xy[0], -t.xy[1])
        shape = rotate(shape, yaw_deg - t.yaw_deg, origin=(0, 0), use_radians=False)
        return translate(shape, float(xy[0]), float(xy[1]))

    def is_free(self, name: str, shape: Polygon, forbid: Sequence[Polygon] = ()) -> bool:
        """Whether `shape` (the predicted footprint of `name`) fits: in the room, clear of others."""
        if not self.index.room.buffer(-ROOM_MARGIN_M).contains(shape):
            return False
        if shape.intersects(Point(*self.index.human_xy).buffer(HUMAN_RADIUS_M)):
            return False
        if any(shape.intersects(zone) for zone in forbid):
            return False
        for other, pose in self.poses.items():
            if other == name or pose.footprint is None:
                continue
            if shape.intersects(pose.footprint.buffer(CLEARANCE_M)):
                return False
        return True

    def predict_adjacent(
        self, name: str, reference: str, direction: str, gap_m: float, yaw_deg: float | None = None
    ) -> Pose:
        """Where adjacent(name, reference, direction, gap) puts `name`: centred on the reference
        across the direction, its footprint `gap_m` beyond the reference's along it."""
        ref = self.poses[reference]
        ref_shape = ref.footprint or self.footprint_at(reference, ref.xy, ref.yaw_deg)
        d = _direction_vector(direction, ref.yaw_deg)
        own = self.poses[name]
        own_shape = self.footprint_at(name, own.xy, own.yaw_deg)
        reach = _extent_along(ref_shape, ref.xy, d) + gap_m + _extent_along(own_shape, own.xy, -d)
        xy = ref.xy + d * reach
        final_yaw = own.yaw_deg if yaw_deg is None else yaw_deg
        return Pose(xy, final_yaw, self.footprint_at(name, xy, final_yaw))

    def predict_against(self, name: str, walls: Sequence[str], gap_m: float) -> Pose:
        """Where against(name, wall, direction, gap) for each of `walls` puts `name`: slid from
        its predicted spot to `gap_m` from each wall."""
        from hoigen.planner.solver import wall_gaps

        own = self.poses[name]
        xy = own.xy.copy()
        for direction in walls:
            d = _direction_vector(direction, 0.0)
            ring = np.asarray(self.footprint_at(name, xy, own.yaw_deg).exterior.coords)[:-1, :2]
            xy = xy + d * (float(wall_gaps(self.index.room, ring[None], d)[0]) - gap_m)
        return Pose(xy, own.yaw_deg, self.footprint_at(name, xy, own.yaw_deg))

    def facing_yaw(self, xy: np.ndarray, target: str) -> float:
        return float(math.degrees(yaw_of_vector(self.poses[target].xy - xy)))

    def side_of(self, name: str, reference: str) -> tuple[str, float]:
        """Which side of `reference` (front/behind/left/right, its own frame) `name` stands at now,
        and the free gap between their footprints (metres)."""
        ref, own = self.poses[reference], self.poses[name]
        d = own.xy - ref.xy
        a = math.radians(ref.yaw_deg)
        lx = math.cos(a) * d[0] + math.sin(a) * d[1]
        ly = -math.sin(a) * d[0] + math.cos(a) * d[1]
        half = np.maximum(self.index[reference].size[:2] / 2, 0.05)
        if abs(lx) / half[0] >= abs(ly) / half[1]:
            side = "right" if lx > 0 else "left"
        else:
            side = "front" if ly > 0 else "behind"
        shape = own.footprint or self.footprint_at(name, own.xy, own.yaw_deg)
        ref_shape = ref.footprint or self.footprint_at(reference, ref.xy, ref.yaw_deg)
        return side, float(shape.distance(ref_shape))

    def faces(self, name: str, target: str, tolerance_deg: float = FACING_TOLERANCE_DEG) -> bool:
        """Whether `name` already faces `target` (their predicted poses) within the tolerance."""
        pose = self.poses[name]
        wanted = self.facing_yaw(pose.xy, target)
        return abs((pose.yaw_deg - wanted + 180.0) % 360.0 - 180.0) <= tolerance_deg

    # -- adding relations -----------------------------------------------------------------------

    def _mover(self, name: str) -> None:
        if name not in self.movers:
            self.movers.append(name)

    def on(self, name: str, reference: str) -> None:
        self.relations.append(Relation(relation="on", object=name, reference=reference))
        self._mover(name)
        ref = self.poses[reference]
        self.poses[name] = Pose(ref.xy.copy(), self.poses[name].yaw_deg, None)

    def adjacent(self, name: str, reference: str, direction: str, gap_m: float) -> None:
        self.relations.append(
            Relation(
                relation="adjacent",
                object=name,
                reference=reference,
                direction=direction,
                distance=round(float(gap_m), 3),
            )
        )
        self._mover(name)
        self.poses[name] = self.predict_adjacent(name, reference, direction, gap_m)

    def against(self, name: str, walls: Sequence[str], gap_m: float) -> None:
        """`name` goes `gap_m` from each of the walls (world directions; two make a corner)."""
        pose = self.predict_against(name, walls, gap_m)
        for direction in walls:
            self.relations.append(
                Relation(relation="against", object=name, reference=WALL, direction=direction,
                         distance=round(float(gap_m), 3))
            )
        self._mover(name)
        self.poses[name] = pose

    def facing(self, name: str, reference: str) -> None:
        self.relations.append(Relation(relation="facing", object=name, reference=reference))
        self._mover(name)
        pose = self.poses[name]
        yaw = self.facing_yaw(pose.xy, reference)
        shape = None if pose.footprint is None else self.footprint_at(name, pose.xy, yaw)
        self.poses[name] = Pose(pose.xy, yaw, shape)

    def try_adjacent(
        self,
        name: str,
        reference: str,
        directions: Sequence[str],
        gaps_m: Sequence[float],
        face: str | None = None,
        forbid: Sequence[Polygon] = (),
        closest_first: bool = False,
    ) -> str | None:
        """Add adjacent (and facing `face`) at the first free direction/gap; the direction or None.

        Tries directions in order, each with every gap; `closest_first` tries every direction at
        the smallest gap before any larger gap.
        """
        if closest_first:
            candidates = [(d, g) for g in gaps_m for d in directions]
        else:
            candidates = [(d, g) for d in directions for g in gaps_m]
        for direction, gap in candidates:
            pose = self.predict_adjacent(name, reference, direction, gap)
            if face is not None:
                yaw = self.facing_yaw(pose.xy, face)
                pose = Pose(pose.xy, yaw, self.footprint_at(name, pose.xy, yaw))
            if self.is_free(name, pose.footprint, forbid):
                self.adjacent(name, reference, direction, gap)
                if face is not None:
                    self.facing(name, face)
                return direction
        return None

    def free_along(self, name: str, reference: str, direction: str, gap_m: float) -> Pose | None:
        """A free predicted spot for adjacent(name, reference, direction, gap): centred, else
        slid along that side as far as the solver keeps it on that side; None when it is taken."""
        pose = self.predict_adjacent(name, reference, direction, gap_m)
        ref = self.poses[reference]
        d = _direction_vector(direction, ref.yaw_deg)
        across = np.array([-d[1], d[0]])
        ref_shape = ref.footprint or self.footprint_at(reference, ref.xy, ref.yaw_deg)
        reach = max(np.ptp(np.asarray(shape.exterior.coords)[:, :2] @ across)
                    for shape in (ref_shape, pose.footprint)) / 2
        steps = np.arange(SLIDE_STEP_M, reach + 1e-9, SLIDE_STEP_M)
        for offset in (0.0, *(v for step in steps for v in (step, -step))):
            xy = pose.xy + across * offset
            shape = self.footprint_at(name, xy, pose.yaw_deg)
            if self.is_free(name, shape):
                return Pose(xy, pose.yaw_deg, shape)
        return None

    def adjacent_or_other_side(
        self, name: str, reference: str, direction: str, gap_m: float
    ) -> str:
        """adjacent(name, reference, direction, gap); when that side is taken, the free side
        nearest to where `name` stands (the two beside it first, the opposite one last), with a
        note saying which. Returns the side used; with no side free, the asked one (the solver
        then looks for room or says why there is none)."""
        here = self.poses[name].xy
        beside = sorted(
            _OTHER_SIDES[direction][:2],
            key=lambda side: float(np.linalg.norm(
                self.predict_adjacent(name, reference, side, gap_m).xy - here)),
        )
        for side in (direction, *beside, _OTHER_SIDES[direction][2]):
            pose = self.free_along(name, reference, side, gap_m)
            if pose is None:
                continue
            self.adjacent(name, reference, side, gap_m)
            self.poses[name] = pose
            if side != direction:
                self.notes.append(
                    f"The {direction} side of '{reference}' is taken, so '{name}' goes to its "
                    f"{side} side."
                )
            return side
        self.adjacent(name, reference, direction, gap_m)
        return direction

    def against_walls(
        self, name: str, walls: Sequence[str] = (), corner: bool = False, near: str | None = None
    ) -> tuple[str, ...]:
        """Put `name` against the named walls (world sides), or — when they are not named — the
        free wall or corner nearest to `near` (an object), else to where `name` stands; a corner
        named by one side ('the north corner') is one of the two on it. Returns the walls used;
        with none free, the nearest (the solver then looks for room or says why there is none)."""
        if corner:
            options = [c for c in _CORNERS if set(walls) <= set(c)] if len(walls) < 2 else [
                tuple(walls)]
        else:
            options = [tuple(walls)] if walls else [(w,) for w in WORLD_DIRECTIONS]
        origin = self.poses[near if near is not None else name].xy
        predicted = sorted(
            ((self.predict_against(name, option, WALL_GAP_M), option) for option in options),
            key=lambda pair: float(np.linalg.norm(pair[0].xy - origin)),
        )
        chosen = next((o for pose, o in predicted if self.is_free(name, pose.footprint)),
                      predicted[0][1])
        self.against(name, chosen, WALL_GAP_M)
        return chosen

    def relocate(
        self,
        name: str,
        forbid: Sequence[Polygon] = (),
        anchors: Sequence[str] | None = None,
        why: str = "out of the way",
    ) -> None:
        """Move `name` to the free floor spot next to an unmoved object that is closest to where it
        is now (a short carry), outside the `forbid` zones; PlanError when there is none."""
        thing = self.index[name]
        if anchors is None:
            anchors = [
                t.name
                for t in self.index.things
                if t.on_floor
                and t.name != name
                and not self.moved(t.name)
                and t.kind not in ("door", "mat")
                and t.name not in self.reserved
                and not any(t.footprint.intersects(zone) for zone in forbid)
            ]
        best: tuple[float, str, str, float] | None = None
        for anchor in anchors:
            for direction in WORLD_DIRECTIONS:
                for gap in RELOCATE_GAPS_M:
                    pose = self.predict_adjacent(name, anchor, direction, gap)
                    if not self.is_free(name, pose.footprint, forbid):
                        continue
                    cost = float(np.linalg.norm(pose.xy - thing.xy)) + 0.2 * gap
                    if best is None or cost < best[0]:
                        best = (cost, anchor, direction, gap)
                    break  # the smallest free gap in this direction is enough
        if best is None:
            raise PlanError(
                f"The offline planner found no free floor to move '{name}' {why}; say where it "
                f"should go (e.g. 'put the {thing.word} next to the shelf') or use --llm openai:MODEL."
            )
        _, anchor, direction, gap = best
        self.adjacent(name, anchor, direction, gap)

    def clear_zone(
        self, zone: Polygon, keep: Iterable[str] = (), why: str = "out of the way"
    ) -> list[str]:
        """Move every movable floor object that overlaps `zone` (and what stands on it) elsewhere."""
        keep = set(keep)
        moved = []
        blockers = [
            t
            for t in self.index.things
            if t.on_floor
            and t.name not in keep
            and not self.moved(t.name)
            and t.footprint.intersects(zone)
        ]
        for t in blockers:
            if t.static:
                continue
            for top in self.index.resting_on(t.name):
                if not top.static and not self.moved(top.name):
                    self.relocate(top.name, forbid=[zone], why=why)
                    moved.append(top.name)
            self.relocate(t.name, forbid=[zone], why=why)
            moved.append(t.name)
        return moved

    # -- result ---------------------------------------------------------------------------------

    def plan_order(self) -> list[str]:
        """Movers in a doable order: what stands on a mover first, then supports and references
        before the objects placed relative to them, otherwise in the order they were added."""
        rank = {name: i for i, name in enumerate(self.movers)}
        on_top = nx.DiGraph()
        on_top.add_nodes_from(self.movers)
        for name in self.movers:
            for load in self.index.resting_on(name):
                if load.name in rank:
                    on_top.add_edge(load.name, name)
        combined = on_top.copy()
        for rel in self.relations:
            if rel.relation in ("on", "adjacent") and rel.reference in rank:
                combined.add_edge(rel.reference, rel.object)
        for graph in (combined, on_top):
            try:
                return list(nx.lexicographical_topological_sort(graph, key=rank.__getitem__))
            except nx.NetworkXUnfeasible:
                continue
        return list(self.movers)

    def unload(self) -> None:
        """What stands on an object that moves is taken off first (like the paper's vase on a
        table) and put on the floor nearby, clear of where the mover goes."""
        placed = {r.object for r in self.relations if r.relation in POSITION_RELATIONS}
        for name in list(self.movers):
            if name not in placed:
                continue
            for load in self.index.resting_on(name):
                if load.static or self.moved(load.name):
                    continue
                keep_clear = [
                    shape.buffer(0.3)
                    for shape in (self.index[name].footprint, self.poses[name].footprint)
                    if shape is not None
                ]
                self.relocate(load.name, forbid=keep_clear, why=f"off '{name}' before it moves")
                self.reasons.append(f"'{load.name}' comes off '{name}' first.")

    def program(self, reasoning: str) -> RelationProgram:
        self.unload()
        plan = [
            PlanItem(object=n, action=action_text(self.index[n].word)) for n in self.plan_order()
        ]
        text = " ".join([reasoning, *self.reasons]).strip()
        if plan:
            text += " Order: " + ", then ".join(plan_item.object for plan_item in plan) + "."
        return RelationProgram(
            reasoning=text, relations=list(self.relations), plan=plan, notes=list(self.notes)
        )


# --- goals ------------------------------------------------------------------------------------------


@dataclass
class GoalContext:
    """What a goal works with: the scene index, the builder, and the objects the instruction
    mentions (in the order they are mentioned)."""

    index: SceneIndex
    builder: ProgramBuilder
    mentions: list[Thing]
    instruction: str

    def mentioned(self, *kinds: str) -> list[Thing]:
        return [t for t in self.mentions if t.kind in kinds]

    def pick(
        self, kinds: Sequence[str], movable: bool | None = None, near: Thing | None = None
    ) -> Thing | None:
        """A mentioned object of these kinds, else the first (or the nearest to `near`) one;
        kinds earlier in `kinds` are preferred."""
        ok = (lambda t: True) if movable is None else (lambda t: (not t.static) == movable)
        usable = [t for t in self.mentioned(*kinds) if ok(t) and not self.builder.moved(t.name)]
        if usable:
            return usable[0]
        for kind in kinds:
            pool = [
                t
                for t in self.index.of_kind(kind, movable=movable)
                if not self.builder.moved(t.name)
            ]
            if pool:
                if near is not None:
                    pool.sort(key=lambda t: float(np.linalg.norm(t.xy - near.xy)))
                return pool[0]
        return None


@dataclass(frozen=True)
class Goal:
    """An everyday goal: how people say it, and how it becomes relations."""

    name: str
    summary: str
    paraphrases: tuple[str, ...]
    keywords: tuple[str, ...]
    build: Callable[[GoalContext], str]  # adds relations, returns the reasoning


_SIDE_WORDS = {"front": "front", "behind": "back", "left": "left", "right": "right"}


def _already_done(state: str) -> PlanError:
    """The error for an instruction whose goal already holds: `state` says what is in place."""
    return PlanError(f"{state}, so nothing needs to move for this instruction.")


def _missing(what: str, goal: str) -> PlanError:
    return PlanError(
        f"The offline planner cannot {goal} here: the scene has no {what}; add one to the scene or "
        "use --llm openai:MODEL."
    )


def _front_zone(
    index: SceneIndex, thing: Thing, offset: float, depth: float, width: float
) -> Polygon:
    """A rectangle on the floor in front of `thing` (its facing direction), clipped to the room."""
    front = _direction_vector("front", thing.yaw_deg)
    reach = _extent_along(thing.footprint, thing.xy, front)
    near = thing.xy + front * (reach + offset)
    far = near + front * depth
    side = np.array([front[1], -front[0]]) * width / 2
    zone = Polygon([near - side, near + side, far + side, far - side])
    return zone.intersection(index.room)


def goal_workspace(ctx: GoalContext) -> str:
    b = ctx.builder
    surface = ctx.pick(("desk", "table", "side_table"))
    if surface is None:
        raise _missing("desk or table", "set up a workspace")
    chair = ctx.pick(("chair",), movable=True, near=surface)
    monitor = ctx.pick(("monitor",), movable=True, near=surface)
    if chair is None and monitor is None:
        raise _missing("movable chair or monitor", "set up a workspace")
    parts = [
        f"A workspace is a seat pushed in at '{surface.name}' with the screen on it facing the seat"
    ]
    # A desk is used from its front (knee space); a table from whichever side is free.
    sides = ("front", "behind", "left", "right")
    if chair is not None:
        side, gap = b.side_of(chair.name, surface.name)
        in_place = (
            gap <= PUSHED_IN_MAX_GAP_M
            and b.faces(chair.name, surface.name)
            and (side == "front" or surface.kind != "desk")
        )
        if in_place:
            parts.append(f"'{chair.name}' is already at it")
        else:
            side = b.try_adjacent(
                chair.name, surface.name, sides, PUSHED_IN_GAPS_M, face=surface.name
            )
            if side is None:
                raise PlanError(
                    f"The offline planner found no free side of '{surface.name}' for '{chair.name}'; "
                    "clear some floor around it or use --llm openai:MODEL."
                )
            parts.append(f"'{chair.name}' is pushed in at its {_SIDE_WORDS[side]} facing it")
    if monitor is not None:
        on_surface = monitor.rests_on == surface.name and not b.moved(monitor.name)
        turned = chair is None or b.faces(monitor.name, chair.name)
        if not on_surface:
            b.on(monitor.name, surface.name)
        if chair is not None and not (on_surface and turned):
            b.facing(monitor.name, chair.name)
        if not (on_surface and turned):
            parts.append(
                f"'{monitor.name}' stands on '{surface.name}'"
                + (" facing the chair" if chair is not None else "")
            )
    for lamp in (t for t in ctx.mentioned("lamp") if not t.static and not b.moved(t.name)):
        if b.side_of(lamp.name, surface.name)[1] > BESIDE_MAX_GAP_M and b.try_adjacent(
            lamp.name, surface.name, ("left", "right", "behind"), (0.1, 0.3)
        ):
            parts.append(f"'{lamp.name}' lights the {surface.word} from beside it")
        break
    if not b.movers:
        raise _already_done(f"The workspace at '{surface.name}' is already set up")
    return "; ".join(parts) + "."


def goal_exercise_space(ctx: GoalContext) -> str:
    b = ctx.builder
    screen = next((t for t in ctx.mentions if not t.kind == "mat"), None) or ctx.pick(
        ("tv", "monitor")
    )
    if screen is None:
        raise _missing("TV", "make room to exercise in front of the TV")
    zone = _front_zone(
        ctx.index,
        screen,
        EXERCISE_ZONE_OFFSET_M,
        EXERCISE_ZONE_DEPTH_M,
        max(EXERCISE_ZONE_WIDTH_M, float(screen.size[0]) + 0.4),
    )
    mats = b.available(ctx.index.of_kind("mat"))
    b.reserved.update(m.name for m in mats)
    moved = b.clear_zone(
        zone, keep=[m.name for m in mats] + [screen.name], why="off the exercise area"
    )
    parts = [f"Yoga needs free floor in front of '{screen.name}'"]
    if moved:
        parts.append("so " + ", ".join(f"'{n}'" for n in moved) + " move out of that area")
    if mats and not (mats[0].footprint.intersects(zone) and b.faces(mats[0].name, screen.name)):
        mat = mats[0]
        if b.try_adjacent(
            mat.name, screen.name, ("front",), (1.0, 0.8, 1.3, 0.5), face=screen.name
        ):
            parts.append(f"'{mat.name}' is laid out there facing '{screen.name}'")
    if not b.movers:
        raise _already_done(f"The floor in front of '{screen.name}' is already free")
    return "; ".join(parts) + "."


def goal_reading_corner(ctx: GoalContext) -> str:
    b = ctx.builder
    lamp = ctx.pick(("lamp",), movable=True)
    side_table = ctx.pick(("side_table",), movable=True)
    if lamp is None and side_table is None:
        raise _missing("movable floor lamp or side table", "make a reading corner")
    near = lamp or side_table
    seat = ctx.pick(("sofa", "chair"), movable=None, near=near)
    if seat is None:
        raise _missing("chair or sofa", "make a reading corner")
    parts = [f"A reading corner is a seat ('{seat.name}') with light and a surface beside it"]
    shelf = ctx.pick(("shelf",))
    if seat.kind == "chair" and not seat.static and shelf is not None:
        if b.try_adjacent(seat.name, shelf.name, ("left", "right", "front"), (0.3, 0.5, 0.8)):
            parts.append(f"'{seat.name}' goes beside '{shelf.name}' to be near the books")
    sides = ["right", "left", "behind"]
    already = []
    for item in (t for t in (lamp, side_table) if t is not None):
        side, gap = b.side_of(item.name, seat.name)
        if gap <= BESIDE_MAX_GAP_M and not b.moved(seat.name):
            already.append(item.name)
            if side in sides:
                sides.remove(side)
    for item in (t for t in (lamp, side_table) if t is not None and t.name not in already):
        side = b.try_adjacent(item.name, seat.name, sides, (0.1, 0.2, 0.4))
        if side is not None:
            sides.remove(side)
            parts.append(f"'{item.name}' stands at its {_SIDE_WORDS[side]}")
    if not b.movers:
        if already:
            raise _already_done(f"The reading corner at '{seat.name}' is already set up")
        raise PlanError(
            f"The offline planner found no free floor beside '{seat.name}' for a reading corner; "
            "clear some space or use --llm openai:MODEL."
        )
    return "; ".join(parts) + "."


def _side_capacity(table: Thing) -> dict[str, int]:
    """How many chairs fit at each side of a table (front/behind run along its width)."""
    width, depth = float(table.size[0]), float(table.size[1])
    return {
        "front": max(1, int(width // CHAIR_PITCH_M)),
        "behind": max(1, int(width // CHAIR_PITCH_M)),
        "left": max(1, int(depth // CHAIR_PITCH_M)),
        "right": max(1, int(depth // CHAIR_PITCH_M)),
    }


def _storage_top(ctx: GoalContext, item: Thing) -> Thing | None:
    """A shelf whose top is empty (now and in this program) and that `item` fits on."""
    taken = {r.reference for r in ctx.builder.relations if r.relation == "on"}
    for shelf in ctx.index.of_kind("shelf"):
        if shelf.top_z is None or shelf.name in taken or ctx.index.resting_on(shelf.name):
            continue
        if ctx.builder.moved(shelf.name) or shelf.name == item.name:
            continue
        if all(float(item.size[i]) <= float(shelf.size[i]) for i in (0, 1)) or all(
            float(item.size[1 - i]) <= float(shelf.size[i]) for i in (0, 1)
        ):
            return shelf
    return None


def goal_dining(ctx: GoalContext) -> str:
    b = ctx.builder
    table = ctx.pick(("table", "desk", "side_table"))
    if table is None:
        raise _missing("table", "set the table")
    parts = [
        f"Dinner needs a chair at each place around '{table.name}', facing it, and a clear top"
    ]
    capacity = _side_capacity(table)
    seated_at: dict[str, list[str]] = {side: [] for side in capacity}
    chairs = b.available(ctx.index.of_kind("chair"))
    loose = []
    for chair in chairs:
        side, gap = b.side_of(chair.name, table.name)
        if (
            gap <= SEATED_MAX_GAP_M
            and b.faces(chair.name, table.name, 30.0)
            and len(seated_at[side]) < capacity[side]
        ):
            seated_at[side].append(chair.name)
        else:
            loose.append(chair)
    loose.sort(key=lambda t: float(np.linalg.norm(t.xy - table.xy)))
    placed = []
    for chair in loose:
        options = []
        for side, names in seated_at.items():
            if len(names) >= capacity[side]:
                continue
            if names:  # beside the last chair on that side, along the edge
                anchor, directions = names[-1], ("right", "left")
            else:
                anchor, directions = table.name, (side,)
            for direction in directions:
                for gap in PUSHED_IN_GAPS_M if anchor == table.name else (0.15, 0.3):
                    pose = b.predict_adjacent(chair.name, anchor, direction, gap)
                    yaw = b.facing_yaw(pose.xy, table.name)
                    if b.is_free(chair.name, b.footprint_at(chair.name, pose.xy, yaw)):
                        cost = float(np.linalg.norm(pose.xy - chair.xy))
                        options.append((cost, side, anchor, direction, gap))
                        break
        if not options:
            continue
        _, side, anchor, direction, gap = min(options)
        b.adjacent(chair.name, anchor, direction, gap)
        b.facing(chair.name, table.name)
        seated_at[side].append(chair.name)
        placed.append(f"'{chair.name}' at the {_SIDE_WORDS[side]}")
    if placed:
        parts.append(", ".join(placed))
    clutter = [
        t
        for t in ctx.index.resting_on(table.name)
        if not t.static and not b.moved(t.name) and t.kind in (*CLUTTER_KINDS, "monitor")
    ]
    for item in clutter:
        shelf = _storage_top(ctx, item)
        if shelf is not None:
            b.on(item.name, shelf.name)
            parts.append(f"'{item.name}' goes off the table onto '{shelf.name}'")
        else:
            b.relocate(item.name, forbid=[table.footprint.buffer(0.6)], why="off the table")
            parts.append(f"'{item.name}' goes off the table")
    if not b.movers:
        if not any(seated_at.values()):
            raise PlanError(
                f"The offline planner found no movable chair with a free side of '{table.name}' to "
                "stand at; clear some floor around it or use --llm openai:MODEL."
            )
        raise _already_done(f"'{table.name}' is already set with chairs around it")
    return "; ".join(parts) + "."


def goal_clear_path(ctx: GoalContext) -> str:
    b = ctx.builder
    target = ctx.mentions[-1] if ctx.mentions else None
    if target is None:
        raise PlanError(
            "The offline planner needs to know where the path should lead; name the object, e.g. "
            "'clear a path to the door'."
        )
    end = np.asarray(
        target.footprint.exterior.interpolate(
            target.footprint.exterior.project(Point(*ctx.index.human_xy))
        ).coords[0]
    )
    corridor = LineString([tuple(ctx.index.human_xy), tuple(end)]).buffer(PATH_HALF_WIDTH_M)
    moved = b.clear_zone(corridor, keep=[target.name], why="off the path")
    if not moved:
        raise _already_done(f"The way from the human to '{target.name}' is already clear")
    return (
        f"The straight way from the human to '{target.name}' must be free; "
        + ", ".join(f"'{n}'" for n in moved)
        + " move aside."
    )


def goal_tidy(ctx: GoalContext) -> str:
    b = ctx.builder
    wanted = [t for t in ctx.mentions if t.kind in CLUTTER_KINDS]
    pool = wanted or ctx.index.of_kind("box")
    storage = ctx.pick(("shelf",)) or max(
        (t for t in ctx.index.things if t.static and t.on_floor and t.kind != "door"),
        key=lambda t: t.footprint.area,
        default=None,
    )
    if storage is None:
        storage = max(
            (t for t in ctx.index.things if t.on_floor and t.kind != "door" and t not in pool),
            key=lambda t: t.footprint.area,
            default=None,
        )
    if storage is None:
        raise _missing("shelf or furniture to put things beside", "tidy up")
    spot = storage.footprint.buffer(PUT_AWAY_DISTANCE_M)
    items = [  # what stands on a shelf is put away already
        t for t in b.available(pool) if t.rests_on is None or ctx.index[t.rests_on].kind != "shelf"
    ]
    items = [t for t in items if not (t.on_floor and t.footprint.intersects(spot))]
    if not items:
        raise PlanError(
            "There is nothing to tidy: "
            + (
                "no boxes in the scene."
                if not pool
                else f"the boxes are already by '{storage.name}'."
            )
        )
    # Whatever stands on another item goes first; bigger boxes before smaller ones.
    items.sort(key=lambda t: (t.on_floor, -float(t.footprint.area)))
    placed: list[str] = []
    shelved: list[str] = []
    for t in items:
        shelf = _storage_top(ctx, t) if t.kind == "box" else None
        if shelf is not None:
            b.on(t.name, shelf.name)
            shelved.append(f"'{t.name}' onto '{shelf.name}'")
            continue
        anchors = [storage.name, *placed]
        direction = None
        for anchor in anchors:
            dirs = ("left", "right", "front") if anchor == storage.name else tuple(WORLD_DIRECTIONS)
            direction = b.try_adjacent(t.name, anchor, dirs, (0.05, 0.15))
            if direction is not None:
                break
        if direction is None:
            b.relocate(t.name, why="to put it away")
        placed.append(t.name)
    parts = ["Tidying puts loose boxes away"]
    if shelved:
        parts.append(", ".join(shelved))
    if placed:
        parts.append(f"{', '.join(placed)} together beside '{storage.name}'")
    return "; ".join(parts) + "."


def goal_watch_tv(ctx: GoalContext) -> str:
    b = ctx.builder
    tv = ctx.pick(("tv",)) or ctx.pick(("monitor",))
    if tv is None:
        raise _missing("TV", "set up for watching TV")
    viewing = _front_zone(ctx.index, tv, 0.5, max(VIEWING_GAPS_M) + 1.0, float(tv.size[0]) + 1.0)
    watching = [
        t
        for t in ctx.index.of_kind("sofa", "chair")
        if t.footprint.intersects(viewing) and b.faces(t.name, tv.name, 30.0)
    ]
    if watching:
        seat = watching[0]
        parts = [f"'{seat.name}' already faces '{tv.name}'; the view must be free"]
    else:
        seat = ctx.pick(("sofa",), movable=True, near=tv) or ctx.pick(
            ("chair",), movable=True, near=tv
        )
        if seat is None:
            raise _missing("movable chair or sofa", "set up for watching TV")
        parts = [f"Watching TV needs '{seat.name}' in front of '{tv.name}', facing it"]
        if b.try_adjacent(seat.name, tv.name, ("front",), VIEWING_GAPS_M, face=tv.name) is None:
            sofas = [t for t in ctx.index.of_kind("sofa") if t.name != seat.name]
            if (
                not sofas
                or b.try_adjacent(
                    seat.name, sofas[0].name, ("left", "right"), (0.2, 0.4), face=tv.name
                )
                is None
            ):
                raise PlanError(
                    f"The offline planner found no free floor in front of '{tv.name}' for "
                    f"'{seat.name}'; clear some space or use --llm openai:MODEL."
                )
            parts.append(f"next to '{sofas[0].name}'")
    pose = b.poses[seat.name]
    seat_shape = pose.footprint or seat.footprint
    between = (
        LineString([tuple(pose.xy), tuple(tv.xy)])
        .buffer(0.3)
        .difference(seat_shape.buffer(0.05))
        .difference(tv.footprint.buffer(0.05))
    )
    moved = b.clear_zone(between, keep=[seat.name, tv.name], why="out of the view")
    if moved:
        parts.append(", ".join(f"'{n}'" for n in moved) + " move out of the view")
    if not b.movers:
        raise _already_done(f"'{seat.name}' already faces '{tv.name}' with a free view")
    return "; ".join(parts) + "."


GOALS: tuple[Goal, ...] = (
    Goal(
        "workspace",
        "set up a workspace (desk, chair, monitor)",
        (
            "set up a workspace",
            "I want to work at my desk",
            "arrange a home office",
            "prepare the desk for working on the computer",
            "make a place where I can work",
            "I need a place to study",
            "set up my computer desk",
            "get the office ready for work",
        ),
        ("workspace", "work", "office", "study", "computer", "workstation"),
        goal_workspace,
    ),
    Goal(
        "exercise_space",
        "make room for yoga or exercise in front of the TV",
        (
            "I want to do yoga in front of the TV",
            "make space to exercise in front of the television",
            "clear the floor for a workout",
            "make room for stretching",
            "I want to work out",
            "clear space for a yoga session",
            "I want to follow a fitness video on the tv",
        ),
        ("yoga", "exercise", "workout", "stretching", "fitness", "pilates"),
        goal_exercise_space,
    ),
    Goal(
        "reading_corner",
        "make a reading corner (seat, lamp, side table)",
        (
            "make a reading corner",
            "I want to read a book by the lamp",
            "create a cozy reading nook",
            "set up a place to read",
            "I'd like to read in the evening",
        ),
        ("read", "reading", "book", "nook"),
        goal_reading_corner,
    ),
    Goal(
        "dining",
        "set the table for a meal (chairs around the table)",
        (
            "set the table for dinner",
            "arrange the chairs around the dining table",
            "get the dining room ready for a meal",
            "prepare for lunch with friends",
            "we are having a dinner party",
            "let us have breakfast at the table",
        ),
        ("dinner", "dining", "lunch", "breakfast", "meal", "eat"),
        goal_dining,
    ),
    Goal(
        "clear_path",
        "clear a path to an object (e.g. the door)",
        (
            "clear a path to the door",
            "make a way to the bed",
            "remove obstacles between me and the shelf",
            "I need to get to the door",
            "clear the way to the exit",
            "get me to the door",
        ),
        ("path", "way", "walkway", "obstacles", "reach"),
        goal_clear_path,
    ),
    Goal(
        "tidy",
        "tidy up (put the boxes away)",
        (
            "tidy up the room",
            "put the boxes away",
            "clean up the clutter",
            "organize the boxes",
            "clean the room",
            "put everything away",
            "declutter the floor",
        ),
        ("tidy", "clean", "clutter", "declutter", "organize", "organise", "away"),
        goal_tidy,
    ),
    Goal(
        "watch_tv",
        "set up a seat for watching TV",
        (
            "I want to watch TV",
            "set up the room for a movie night",
            "arrange a seat to watch television",
            "I want to watch a film",
            "get ready to watch the game on tv",
        ),
        ("watch", "movie", "film", "show"),
        goal_watch_tv,
    ),
)
GOAL_BY_NAME = {g.name: g for g in GOALS}


def run_goal(goal: Goal, ctx: GoalContext) -> str:
    """Run `goal` on `ctx`'s builder; returns its reasoning."""
    return goal.build(ctx)
