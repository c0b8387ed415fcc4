"""Layout accuracy of a written plan (the paper's PE_p / PE_o, §5.1), judged from the scene and
plan.json alone against what the instruction is expected to do.

It shares nothing with the planner's solver: heights, overlaps (full 3D, on the posed meshes),
the room and the expected relations are measured here from `hoigen.scene` geometry, so a plan
from any planner (offline, an OpenAI-compatible server, a hand-written file) is scored alike.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import trimesh

from hoigen.conventions import (
    FLOOR_Z,
    LOCAL_DIRECTIONS,
    WORLD_DIRECTIONS,
    facing_vector,
)
from hoigen.errors import HoigenError
from hoigen.geometry.rotations import wrap_angle

if TYPE_CHECKING:
    from hoigen.scene import Scene

# An object stands on the floor or on a support top when its bottom is within 1 cm of it ...
HEIGHT_TOLERANCE_M = 0.01
# ... and two objects overlap when their posed meshes share more than 10 cm³ (a 2.2 cm cube, or
# 1 mm over 100 cm²): well above plan.json's 0.1 mm rounding over a resting face, far below any
# real collision; touching is fine.
OVERLAP_VOLUME_CM3 = 10.0
ROOM_TOLERANCE_M = 0.01  # a footprint may reach 1 cm past the walls
FACING_TOLERANCE_DEG = 30.0  # the front within 30° of the direction to the reference's centre
ADJACENT_MAX_GAP_M = 0.5  # "adjacent": footprints at most 0.5 m apart ...
DIRECTION_SECTOR_DEG = 90.0  # ... and, given a direction, in its 90° sector seen from the reference
MOVED_TOLERANCE_M = 0.01  # an object moved when its pose changed by more than 1 cm ...
MOVED_TOLERANCE_DEG = 1.0  # ... or 1°

EXPECTED_RELATIONS = ("on", "adjacent", "facing")
_CM3_PER_M3 = 1e6


# --- what an instruction is expected to do ------------------------------------------------------


@dataclass(frozen=True)
class ExpectedRelation:
    """One relation the layout should show. objects / references: alternatives, any one of which
    satisfies it ("object": ["chair_a", "chair_b"]); direction only for adjacent, optional."""

    relation: str
    objects: tuple[str, ...]
    references: tuple[str, ...]
    direction: str | None = None

    def describe(self) -> str:
        what = f"{self.relation}({_alternatives(self.objects)}, {_alternatives(self.references)}"
        return what + (f", {self.direction})" if self.direction else ")")


@dataclass(frozen=True)
class Expectation:
    """What an instruction should do: objects that must move (each entry a tuple of
    alternatives), relations the final layout must show, and objects that must not move."""

    move: tuple[tuple[str, ...], ...] = ()
    relations: tuple[ExpectedRelation, ...] = ()
    stay: tuple[str, ...] = ()

    @classmethod
    def from_json(cls, data: Any) -> Expectation:
        """The `expect` object of an evaluation line; ValueError (one sentence) when malformed."""
        if data is None:
            return cls()
        if not isinstance(data, dict):
            raise ValueError("'expect' must be an object with 'move', 'relations' and 'stay'")
        unknown = set(data) - {"move", "relations", "stay"}
        if unknown:
            raise ValueError(f"'expect' has unknown keys {sorted(unknown)}; use move, relations, stay")
        move = tuple(_names(entry, "expect.move") for entry in _list(data, "move"))
        relations = []
        for k, rel in enumerate(_list(data, "relations")):
            where = f"expect.relations[{k}]"
            if not isinstance(rel, dict) or rel.get("relation") not in EXPECTED_RELATIONS:
                raise ValueError(f"{where} needs 'relation' set to on, adjacent or facing")
            direction = rel.get("direction")
            if direction is not None and (
                rel["relation"] != "adjacent"
                or direction not in (*WORLD_DIRECTIONS, *LOCAL_DIRECTIONS)
            ):
                raise ValueError(
                    f"{where} has direction {direction!r}; only adjacent takes one, and it is "
                    "north, south, east, west, front, behind, left or right"
                )
            relations.append(ExpectedRelation(
                rel["relation"], _names(rel.get("object"), f"{where}.object"),
                _names(rel.get("reference"), f"{where}.reference"), direction,
            ))
        stay = tuple(_name(n, "expect.stay") for n in _list(data, "stay"))
        return cls(move, tuple(relations), stay)

    def names(self) -> list[str]:
        """Every object name it mentions."""
        out = [n for group in self.move for n in group] + list(self.stay)
        for rel in self.relations:
            out += [*rel.objects, *rel.references]
        return list(dict.fromkeys(out))


def _list(data: dict, key: str) -> list:
    value = data.get(key, [])
    if not isinstance(value, list):
        raise ValueError(f"'expect.{key}' must be a list")
    return value


def _name(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{where} must hold object names (strings)")
    return value


def _names(value: Any, where: str) -> tuple[str, ...]:
    """A name, or a non-empty list of alternative names."""
    if isinstance(value, list):
        if not value:
            raise ValueError(f"{where} is an empty list; give at least one object name")
        return tuple(_name(v, where) for v in value)
    return (_name(value, where),)


def _alternatives(names: Sequence[str]) -> str:
    return names[0] if len(names) == 1 else "one of " + "/".join(names)


# --- reading the layout of a plan.json ----------------------------------------------------------


@dataclass(frozen=True)
class ObjectPose:
    """An upright pose: position (3,) metres, bottom-face centre; yaw radians about +z."""

    position: np.ndarray
    yaw_rad: float

    @property
    def xy(self) -> np.ndarray:
        return self.position[:2]


def _pose(entry: Any, where: str) -> ObjectPose:
    """A plan.json pose entry, validated by the typed plan's pose model (hoigen.io.plan)."""
    import pydantic

    from hoigen.io.plan import PlanPose

    try:
        pose = PlanPose.model_validate(entry)
    except pydantic.ValidationError:
        raise HoigenError(
            f"{where} needs a position [x, y, z] and a yaw in degrees; fix the plan file."
        ) from None
    return ObjectPose(pose.t, pose.yaw_rad)


def start_layout(scene: Scene) -> dict[str, ObjectPose]:
    """Every object's pose as the scene file gives it."""
    out = {}
    for obj in scene.objects:
        position = [float(v) for v in obj.position] + [0.0] * (3 - len(obj.position))
        out[obj.name] = ObjectPose(np.array(position), math.radians(float(obj.yaw)))
    return out


def final_layout(scene: Scene, plan: Mapping[str, Any]) -> dict[str, ObjectPose]:
    """Every object's pose after the plan: the scene's poses, replaced by plan.json's `scene_map`
    entries and its steps' goals (a later entry for the same object wins)."""
    poses = start_layout(scene)
    entries = [(f"plan.json scene_map[{k}]", e) for k, e in enumerate(plan.get("scene_map") or [])]
    entries += [
        (f"plan.json steps[{k}].goal", {"object": s.get("object"), **(s.get("goal") or {})})
        for k, s in enumerate(plan.get("steps") or []) if isinstance(s, dict)
    ]
    for where, entry in entries:
        name = entry.get("object") if isinstance(entry, dict) else None
        if name not in poses:
            raise HoigenError(
                f"{where} names {name!r}, which is not an object of scene '{scene.name}'; score "
                "the plan against the scene it was made for."
            )
        poses[name] = _pose(entry, where)
    return poses


def moved_objects(start: Mapping[str, ObjectPose], final: Mapping[str, ObjectPose]) -> list[str]:
    """Names whose pose changed by more than 1 cm or 1°, in scene order."""
    out = []
    for name, before in start.items():
        after = final[name]
        turn = math.degrees(abs(wrap_angle(after.yaw_rad - before.yaw_rad)))
        if np.linalg.norm(after.position - before.position) > MOVED_TOLERANCE_M or (
            turn > MOVED_TOLERANCE_DEG
        ):
            out.append(name)
    return out


# --- geometry -----------------------------------------------------------------------------------


class _Layout:
    """The scene's objects at their final poses: footprints, support tops, posed meshes."""

    def __init__(self, scene: Scene, poses: Mapping[str, ObjectPose]):
        from hoigen.scene import object_geometry

        self.scene = scene
        self.poses = poses
        self.geometry = {obj.name: object_geometry(scene, obj) for obj in scene.objects}
        self.room = scene.room.outline()
        self._meshes: dict[tuple[str, float], trimesh.Trimesh] = {}

    def footprint(self, name: str):
        pose = self.poses[name]
        return self.geometry[name].footprint(pose.position, pose.yaw_rad)

    def support_top(self, name: str):
        """(world height, world polygon) of `name`'s top at its final pose, or None."""
        pose = self.poses[name]
        return self.geometry[name].world_support(pose.position, pose.yaw_rad)

    def rests_on(self, name: str, support: str) -> bool:
        """Whether `name`'s bottom is within 1 cm of `support`'s top, its footprint centre over it."""
        top = None if support == name else self.support_top(support)
        if top is None:
            return False
        z_top, polygon = top
        centre = self.footprint(name).centroid
        return abs(self.poses[name].position[2] - z_top) <= HEIGHT_TOLERANCE_M and bool(
            polygon.buffer(HEIGHT_TOLERANCE_M).contains(centre)
        )

    def support_of(self, name: str) -> str | None:
        """The object `name` rests on (None: nothing; the floor is checked separately)."""
        return next((o for o in self.geometry if self.rests_on(name, o)), None)

    def on_floor(self, name: str) -> bool:
        return abs(self.poses[name].position[2] - FLOOR_Z) <= HEIGHT_TOLERANCE_M

    def mesh(self, name: str, z: float | None = None) -> trimesh.Trimesh:
        """The mesh at its final pose (bottom at height `z` when given)."""
        pose = self.poses[name]
        height = float(pose.position[2]) if z is None else z
        key = (name, height)
        if key not in self._meshes:
            position = np.array([pose.position[0], pose.position[1], height])
            self._meshes[key] = self.geometry[name].posed_mesh(position, pose.yaw_rad)
        return self._meshes[key]

    def overlap_cm3(self, a: str, b: str) -> float:
        """Intersection volume (cm³) of the two posed meshes. An object resting on the other is
        set exactly on its top first: the height check judges that offset, not this one."""
        za = zb = None
        if self.rests_on(a, b):
            za = float(self.support_top(b)[0])
        elif self.rests_on(b, a):
            zb = float(self.support_top(a)[0])
        ma, mb = self.mesh(a, za), self.mesh(b, zb)
        lo = np.maximum(ma.bounds[0], mb.bounds[0])
        hi = np.minimum(ma.bounds[1], mb.bounds[1])
        if np.any(hi <= lo):
            return 0.0
        return intersection_volume_m3(ma, mb) * _CM3_PER_M3


def intersection_volume_m3(a: trimesh.Trimesh, b: trimesh.Trimesh) -> float:
    """Volume (m³) shared by two closed meshes (a manifold boolean). A mesh that is not a closed
    solid is measured by its convex hull, which can only overstate an overlap."""
    solids = [m if m.is_volume else m.convex_hull for m in (a, b)]
    common = trimesh.boolean.intersection(solids, engine="manifold")
    if not len(common.faces):
        return 0.0
    with np.errstate(invalid="ignore", divide="ignore"):  # a sliver of zero volume
        volume = float(common.volume)
    return volume if math.isfinite(volume) and volume > 0.0 else 0.0


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float | None:
    """Angle between two 2D vectors in degrees (None when one of them is zero)."""
    nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if nu < 1e-9 or nv < 1e-9:
        return None
    return math.degrees(math.acos(max(-1.0, min(1.0, float(np.dot(u, v)) / (nu * nv)))))


def _direction_xy(direction: str, reference_yaw_rad: float) -> np.ndarray:
    """World unit vector of a relation direction (world, or in the reference's frame)."""
    if direction in WORLD_DIRECTIONS:
        return np.array(WORLD_DIRECTIONS[direction], dtype=float)
    lx, ly = LOCAL_DIRECTIONS[direction]
    c, s = math.cos(reference_yaw_rad), math.sin(reference_yaw_rad)
    return np.array([c * lx - s * ly, s * lx + c * ly])


# --- scoring ------------------------------------------------------------------------------------


@dataclass
class LayoutScore:
    """One plan judged against one expectation. object_errors: per scored object (expected
    movers ∪ objects the plan moved) its problems, empty when it is fine; an expected choice
    that nothing moved is scored once under its alternatives joined by '/'."""

    failed: bool
    moved: list[str] = field(default_factory=list)
    object_errors: dict[str, list[str]] = field(default_factory=dict)
    facing_total: int = 0
    facing_errors: list[str] = field(default_factory=list)
    relations_total: int = 0
    relation_misses: list[str] = field(default_factory=list)
    stay_moved: list[str] = field(default_factory=list)

    @property
    def scored(self) -> int:
        return len(self.object_errors)

    @property
    def position_errors(self) -> int:
        """Scored objects with at least one problem."""
        return sum(1 for problems in self.object_errors.values() if problems)

    def messages(self) -> list[str]:
        """Every problem, one sentence each."""
        out = [m for problems in self.object_errors.values() for m in problems]
        return out + self.facing_errors + self.relation_misses + [
            f"'{n}' should stay but moved." for n in self.stay_moved
        ]


def check_names(scene: Scene, expect: Expectation) -> list[str]:
    """Names in `expect` that are not objects of `scene`."""
    known = set(scene.object_names)
    return [n for n in expect.names() if n not in known]


def score_layout(scene: Scene, plan: Mapping[str, Any] | None, expect: Expectation) -> LayoutScore:
    """Judge plan.json (as a dict; None for a failed or refused plan) against `expect`.

    A failed plan is an error of every object it should have moved, of every expected facing and
    of every expected on/adjacent relation. Otherwise each scored object is checked for its
    height (on the floor or resting on a support top), overlaps with every other object (posed
    meshes, more than OVERLAP_VOLUME_CM3) and the room; an expected mover that did not move is
    an error too. Raises HoigenError when `expect` or the plan names an object not in the scene.
    """
    unknown = check_names(scene, expect)
    if unknown:
        raise HoigenError(
            f"The expectation names {', '.join(map(repr, unknown))}, not in scene '{scene.name}'; "
            f"its objects are {', '.join(scene.object_names)}."
        )
    if plan is not None and not isinstance(plan, Mapping):
        raise HoigenError("A plan.json must hold one JSON object; score the file `hoigen plan` wrote.")
    score = LayoutScore(failed=plan is None)
    score.facing_total = sum(r.relation == "facing" for r in expect.relations)
    score.relations_total = len(expect.relations) - score.facing_total
    if plan is None:
        for group in expect.move:
            score.object_errors["/".join(group)] = [
                f"'{_alternatives(group)}' should move, but the plan failed."
            ]
        for rel in expect.relations:
            missed = score.facing_errors if rel.relation == "facing" else score.relation_misses
            missed.append(f"{rel.describe()} is not met: the plan failed.")
        return score

    start = start_layout(scene)
    final = final_layout(scene, plan)
    layout = _Layout(scene, final)
    score.moved = moved_objects(start, final)
    for group in expect.move:
        if not any(n in score.moved for n in group):
            score.object_errors["/".join(group)] = [
                f"'{_alternatives(group)}' should move, but the plan leaves it in place."
            ]
    for name in score.moved:
        score.object_errors[name] = _object_problems(layout, name)
    _add_overlaps(layout, score)
    for rel in expect.relations:
        problem = _relation_problem(layout, rel)
        if problem is not None:
            (score.facing_errors if rel.relation == "facing" else score.relation_misses).append(
                problem
            )
    score.stay_moved = [n for n in expect.stay if n in score.moved]
    return score


def _object_problems(layout: _Layout, name: str) -> list[str]:
    problems = []
    z = float(layout.poses[name].position[2])
    if not layout.on_floor(name) and layout.support_of(name) is None:
        problems.append(
            f"'{name}' is at height {z:.3f} m, neither on the floor nor on a support top."
        )
    if not layout.room.buffer(ROOM_TOLERANCE_M, join_style="mitre").contains(
        layout.footprint(name)
    ):
        problems.append(f"'{name}' sticks out of the room.")
    return problems


def _add_overlaps(layout: _Layout, score: LayoutScore) -> None:
    """Add an overlap problem to each scored object that shares volume with another object."""
    names = list(layout.geometry)
    done: set[frozenset] = set()
    for name in score.moved:
        for other in names:
            pair = frozenset((name, other))
            if other == name or pair in done:
                continue
            done.add(pair)
            volume = layout.overlap_cm3(name, other)
            if volume <= OVERLAP_VOLUME_CM3:
                continue
            for a, b in ((name, other), (other, name)):
                if a in score.object_errors:
                    score.object_errors[a].append(f"'{a}' overlaps '{b}' by {volume:.0f} cm³.")


def _relation_problem(layout: _Layout, rel: ExpectedRelation) -> str | None:
    """Why `rel` does not hold in the layout (None when one of its alternatives holds)."""
    reasons = []
    for obj in rel.objects:
        for ref in rel.references:
            reason = _pair_problem(layout, rel, obj, ref)
            if reason is None:
                return None
            reasons.append(reason)
    return f"{rel.describe()} is not met: " + "; ".join(reasons) + "."


def _pair_problem(layout: _Layout, rel: ExpectedRelation, obj: str, ref: str) -> str | None:
    pose, ref_pose = layout.poses[obj], layout.poses[ref]
    if rel.relation == "on":
        return None if layout.rests_on(obj, ref) else f"'{obj}' does not rest on '{ref}'"
    if rel.relation == "facing":
        angle = _angle_deg(facing_vector(pose.yaw_rad), ref_pose.xy - pose.xy)
        if angle is None:
            return f"'{obj}' stands where '{ref}' is"
        return None if angle <= FACING_TOLERANCE_DEG else f"'{obj}' faces {angle:.0f}° away from '{ref}'"
    gap = float(layout.footprint(obj).distance(layout.footprint(ref)))
    if gap > ADJACENT_MAX_GAP_M:
        return f"'{obj}' is {gap:.2f} m from '{ref}'"
    if rel.direction is not None:
        wanted = _direction_xy(rel.direction, ref_pose.yaw_rad)
        angle = _angle_deg(wanted, pose.xy - ref_pose.xy)
        if angle is None or angle > DIRECTION_SECTOR_DEG / 2:
            where = {"front": "in front of", "behind": "behind"}.get(rel.direction,
                                                                    f"{rel.direction} of")
            return f"'{obj}' is not {where} '{ref}'"
    return None


__all__ = [
    "ADJACENT_MAX_GAP_M", "DIRECTION_SECTOR_DEG", "FACING_TOLERANCE_DEG", "HEIGHT_TOLERANCE_M",
    "OVERLAP_VOLUME_CM3", "ROOM_TOLERANCE_M", "Expectation", "ExpectedRelation", "LayoutScore",
    "ObjectPose", "check_names", "final_layout", "intersection_volume_m3", "moved_objects",
    "score_layout", "start_layout",
]
