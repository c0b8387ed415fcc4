"""plan.json (DESIGN §3) as one typed model, loaded and validated once for every reader
(synthesize, the exporters, the viewer, `hoigen eval motion`).

The planner writes the file; everything downstream reads it through `load_plan` and gets a
`Plan`: poses as numbers it can trust (finite, the right lengths), paths as (N, 2) arrays, and
one sentence naming the first bad field when the file is not a plan.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import pydantic
from pydantic import BaseModel, ConfigDict, Field, Strict

from hoigen.conventions import PLAN_FILE
from hoigen.errors import PlanError
from hoigen.io import jsontext

if TYPE_CHECKING:
    from hoigen.scene import Scene

Num = Annotated[float, Strict()]  # a JSON number, not a string or a bool
Point2 = tuple[Num, Num]
# A path needs a start and an end; the planner writes at least two waypoints.
MIN_PATH_POINTS = 2
# A step's start must be the object's pose in the scene within these (the planner rounds to 0.1 mm).
START_TOLERANCE_M = 0.01
START_TOLERANCE_DEG = 1.0
# Waypoints and goals may touch the wall within this.
ROOM_TOLERANCE_M = 0.01


class PlanPose(BaseModel):
    """An upright object pose: bottom-centre `position` [x, y, z] metres, `yaw` degrees."""

    model_config = ConfigDict(extra="ignore", allow_inf_nan=False, frozen=True)

    position: tuple[Num, Num, Num]
    yaw: Num

    @property
    def t(self) -> np.ndarray:
        """Position (3,) metres."""
        return np.asarray(self.position, dtype=float)

    @property
    def yaw_rad(self) -> float:
        return math.radians(float(self.yaw))


class PlanStep(BaseModel):
    """One object moved from `start` to `goal`: the person walks `approach_path` (floor points,
    ending where they stand to pick it up) and carries it along `carry_path` (the object's
    centre from start to goal). Paths are optional (a plan made without paths)."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)

    object: str = Field(min_length=1)
    action: str = ""
    start: PlanPose
    goal: PlanPose
    approach_path: list[Point2] | None = Field(default=None, min_length=MIN_PATH_POINTS)
    carry_path: list[Point2] | None = Field(default=None, min_length=MIN_PATH_POINTS)

    def path(self, kind: str) -> np.ndarray | None:
        """The `kind` ('approach' or 'carry') path as (N, 2) metres, or None."""
        pts = getattr(self, f"{kind}_path")
        return None if pts is None else np.asarray(pts, dtype=float).reshape(-1, 2)


class SceneMapEntry(PlanPose):
    """A target pose of one moved object."""

    object: str


class PlanLLM(BaseModel):
    """Which planner answered: backend, model, attempts and mode ('relations' / 'placements')."""

    model_config = ConfigDict(extra="allow")

    backend: str
    model: str | None = None
    attempts: int = Field(ge=0)
    mode: str | None = None


class Plan(BaseModel):
    """A whole plan.json; keys beyond DESIGN §3's (reasoning, notes, seed, ...) are kept."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)

    instruction: str
    scene: str
    relations: list[dict[str, Any]]
    scene_map: list[SceneMapEntry]
    steps: list[PlanStep]
    llm: PlanLLM
    notes: list[str] = Field(default_factory=list)
    reasoning: str = ""
    scene_hash: str | None = None  # Scene.digest() of the scene planned in (absent in older plans)

    def goals(self) -> dict[str, PlanPose]:
        """Each moved object's final pose (the last step that moves it wins)."""
        return {s.object: s.goal for s in self.steps}

    def paths(self) -> list[tuple[str, np.ndarray]]:
        """Planned paths as (kind, (N, 2) metres), kind 'approach' or 'carry', in step order."""
        out = []
        for step in self.steps:
            for kind in ("approach", "carry"):
                pts = step.path(kind)
                if pts is not None:
                    out.append((kind, pts))
        return out


def _where(loc: tuple) -> str:
    """A pydantic error location as a path: ("steps", 0, "goal") -> "steps[0].goal"."""
    out = ""
    for p in loc:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "the file"


def _explain(error: dict) -> str:
    """One pydantic error as "steps[0].goal.position: field required"."""
    loc = tuple(x for x in error["loc"] if not (isinstance(x, str) and x.startswith(("function-", "tuple["))))
    return f"{_where(loc)}: {error['msg'].rstrip('.').lower()}"


def plan_problems(doc: Any) -> list[str]:
    """Problems of a parsed plan.json against DESIGN §3 (empty when it is well formed)."""
    if not isinstance(doc, dict):
        return ["the plan is not a JSON object"]
    try:
        Plan.model_validate(doc)
    except pydantic.ValidationError as err:
        return [_explain(e) for e in err.errors()]
    return []


def parse_plan(doc: Any, label: str = "plan") -> Plan:
    """Validate a parsed plan.json; PlanError naming the first bad field."""
    if not isinstance(doc, dict):
        raise PlanError(f"{label} is not a JSON object; re-run `hoigen plan`.")
    try:
        return Plan.model_validate(doc)
    except pydantic.ValidationError as err:
        raise PlanError(f"{label} is not a valid plan ({_explain(err.errors()[0])}); re-run `hoigen plan`.") from None


def load_plan(path: str | os.PathLike) -> Plan:
    """Read and validate plan.json (a file, or a folder holding one); PlanError if missing or bad."""
    path = Path(path)
    if path.is_dir():
        path = path / PLAN_FILE
    if not path.is_file():
        raise PlanError(f"{path} not found; run `hoigen plan --out {path.parent}` first or pass the "
                        "folder that holds plan.json.")
    try:
        doc = jsontext.loads(path.read_text(encoding="utf-8-sig"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise PlanError(f"plan file {path} could not be read ({err}); re-run `hoigen plan`.") from None
    return parse_plan(doc, label=f"plan file {path}")


# --- a plan against its scene ---------------------------------------------------------------------


def scene_problems(plan: Plan, scene: Scene) -> list[str]:
    """Why `plan` cannot be carried out in `scene` (empty when it can), cheapest checks first:
    the scene changed since planning (`scene_hash`), steps that move unknown or static objects or
    start elsewhere than the object stands, goals and waypoints outside the room, and a final
    layout (every goal) that floats, sinks below the floor, sticks out or interpenetrates."""
    from shapely.geometry import LineString, Point

    from hoigen.geometry.rotations import wrap_angle
    from hoigen.usertext import plain

    if plan.scene_hash is not None and plan.scene_hash != scene.digest():
        changed = f"the scene {plain(scene.label)} has changed since the plan was made in it (objects, sizes or the room differ)"
        return [changed]
    from hoigen.scene.schema import HUMAN_CLEARANCE_M

    room = scene.room.outline().buffer(ROOM_TOLERANCE_M, join_style="mitre")
    # The person walks the approach path: like the scene's human start, it keeps off the walls.
    walkable = scene.room.outline().buffer(ROOM_TOLERANCE_M - HUMAN_CLEARANCE_M, join_style="mitre")
    problems: list[str] = []
    by_name = {o.name: o for o in scene.objects}
    for k, step in enumerate(plan.steps):
        where = f"steps[{k}] ({plain(step.object, 60)!r})"
        obj = by_name.get(step.object)
        if obj is None:
            problems.append(f"{where} moves an object the scene does not have")
            continue
        if obj.static:
            problems.append(f"{where} moves an object the scene marks static")
            continue
        start_err_m = float(np.linalg.norm(step.start.t - np.asarray(obj.position, float)))
        start_err_deg = abs(math.degrees(wrap_angle(step.start.yaw_rad - obj.yaw_rad)))
        if start_err_m > START_TOLERANCE_M or start_err_deg > START_TOLERANCE_DEG:
            problems.append(f"{where} starts {start_err_m:.2f} m / {start_err_deg:.0f}° away from where "
                            "the object stands in the scene")
        if not room.contains(Point(step.goal.position[:2])):
            problems.append(f"{where} has its goal outside the room")
        for kind in ("approach", "carry"):
            pts = step.path(kind)
            if pts is None:
                continue
            outside = [i for i, p in enumerate(pts) if not room.contains(Point(p))]
            at_wall = [i for i, p in enumerate(pts) if kind == "approach" and not walkable.contains(Point(p))]
            if outside:
                problems.append(f"{where} {kind}_path[{outside[0]}] lies outside the room")
            elif at_wall:
                problems.append(f"{where} approach_path[{at_wall[0]}] is less than {HUMAN_CLEARANCE_M:g} m from a "
                                "wall, where the person cannot walk")
            elif len(pts) > 1 and not room.contains(LineString(pts)):
                problems.append(f"{where} {kind}_path crosses a wall of the room")
    if problems:
        return problems
    from hoigen.planner.solver import Pose, layout_errors

    poses = {o.name: Pose(tuple(float(v) for v in o.position), o.yaw_rad) for o in scene.objects}
    for name, goal in plan.goals().items():
        poses[name] = Pose(tuple(float(v) for v in goal.position), goal.yaw_rad)
    return [f"at the goals, {e.message.rstrip('.')}" for e in layout_errors(scene, poses, objects=list(plan.goals()))]


def check_plan_in_scene(plan: Plan, scene: Scene, label: str = "the plan") -> None:
    """PlanError (one sentence: the first problem and how many more) unless `plan` fits `scene`."""
    from hoigen.usertext import plain

    problems = scene_problems(plan, scene)
    if problems:
        more = f" (and {len(problems) - 1} more problem{'s' if len(problems) > 2 else ''})" if len(problems) > 1 else ""
        raise PlanError(f"{label} cannot be carried out in scene {plain(scene.label)}: {problems[0]}{more}; re-run "
                        "`hoigen plan` in this scene instead of editing plan.json or the scene.")
