"""The relation program an LLM answers with (DESIGN §3), the direct-placement baseline's answer,
their JSON schemas for structured output, lenient parsing of chatty answers, and validation.

Validation errors are sentences that name the objects involved and say what to change, because
they are fed back to the LLM verbatim (and shown to a person when the LLM gives up).
"""

from __future__ import annotations

import difflib
import json
import math
import re
from typing import TYPE_CHECKING, Any, Literal

import networkx as nx
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hoigen.conventions import LOCAL_DIRECTIONS, WORLD_DIRECTIONS, action_text
from hoigen.errors import PlanError
from hoigen.io import jsontext
from hoigen.usertext import cap

if TYPE_CHECKING:
    from hoigen.scene import Scene

RelationKind = Literal["on", "adjacent", "against", "facing"]
Direction = Literal["north", "south", "east", "west", "front", "behind", "left", "right"]
DIRECTIONS: tuple[str, ...] = tuple(WORLD_DIRECTIONS) + tuple(LOCAL_DIRECTIONS)
ProgramKind = Literal["relations", "placements"]

# Position relations fix where an object goes; `facing` only turns it.
POSITION_RELATIONS = ("on", "adjacent", "against")
# The reference of every `against` relation: the room's walls, not a scene object.
WALL = "wall"
_OPPOSITE = {"north": "south", "south": "north", "east": "west", "west": "east"}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Relation(_Strict):
    """One spatial relation: `object` is placed (or turned) relative to `reference`.

    adjacent: `direction` is a world direction (north|south|east|west) or one in the reference's
    own frame (front|behind|left|right); `distance` is the free gap in metres between the two
    footprints along it (0 = touching). on/facing take neither.
    """

    relation: RelationKind
    object: str
    reference: str
    direction: Direction | None = None
    distance: float | None = Field(default=None, ge=0.0)

    @model_validator(mode="after")
    def _check_arguments(self) -> Relation:
        if self.relation == "against":
            if self.reference != WALL or self.direction not in WORLD_DIRECTIONS:
                raise ValueError(
                    f"against {self.object} needs reference 'wall' and the wall's direction, one "
                    f"of {', '.join(WORLD_DIRECTIONS)}"
                )
        if self.relation in ("adjacent", "against"):
            if self.direction is None:
                raise ValueError(
                    f"adjacent {self.object} → {self.reference} needs a direction, one of "
                    f"{', '.join(DIRECTIONS)}"
                )
            if self.distance is None:
                self.distance = 0.0
        else:
            if self.direction is not None:
                raise ValueError(
                    f"{self.relation} {self.object} → {self.reference} takes no direction; set it "
                    "to null"
                )
            if self.distance is not None:
                raise ValueError(
                    f"{self.relation} {self.object} → {self.reference} takes no distance; set it "
                    "to null"
                )
        return self

    def describe(self) -> str:
        """Short human form, e.g. 'adjacent(chair, desk, south, 0.2)'."""
        if self.relation in ("adjacent", "against"):
            return (
                f"{self.relation}({self.object}, {self.reference}, {self.direction}, "
                f"{self.distance:g})"
            )
        return f"{self.relation}({self.object}, {self.reference})"


class PlanItem(_Strict):
    """One step of the execution plan: the object to handle and the action text for it."""

    object: str
    action: str


class RelationProgram(_Strict):
    """Our planner's answer: relations from which the solver computes the scene map, plus the plan.

    notes: optional sentences about choices the planner made that a person should see (e.g. a
    taken side replaced by another); they go into plan.json's notes.
    """

    reasoning: str = ""
    relations: list[Relation]
    plan: list[PlanItem]
    notes: list[str] = Field(default_factory=list)


class Placement(_Strict):
    """A target pose given directly: position [x, y, z] in metres (bottom centre), yaw in degrees."""

    object: str
    position: tuple[float, float, float]
    yaw: float

    @model_validator(mode="after")
    def _finite(self) -> Placement:
        if not all(math.isfinite(v) for v in (*self.position, self.yaw)):
            raise ValueError(f"placement of {self.object} has a non-finite number")
        return self


class PlacementProgram(_Strict):
    """The baseline's answer (paper §6.1): target positions and orientations given directly."""

    reasoning: str = ""
    placements: list[Placement]
    plan: list[PlanItem]


# --- JSON schemas for structured output -----------------------------------------------------------
# Written out by hand: OpenAI's strict mode wants every property required, additionalProperties
# false and no `default`/`title` noise; optional fields are nullable instead.

_PLAN_SCHEMA: dict[str, Any] = {
    "type": "array",
    "description": "Execution plan in interaction order: things on top of a mover first.",
    "items": {
        "type": "object",
        "properties": {
            "object": {"type": "string", "description": "Name of a movable scene object."},
            "action": {
                "type": "string",
                "description": "e.g. 'lift the box, move the box, put down the box'",
            },
        },
        "required": ["object", "action"],
        "additionalProperties": False,
    },
}


def relation_program_schema() -> dict[str, Any]:
    """JSON schema (OpenAI strict structured output) of a RelationProgram."""
    relation = {
        "type": "object",
        "properties": {
            "relation": {"type": "string", "enum": ["on", "adjacent", "against", "facing"]},
            "object": {"type": "string", "description": "The movable object being placed."},
            "reference": {
                "type": "string",
                "description": "The object it is placed relative to; 'wall' for against.",
            },
            "direction": {
                "type": ["string", "null"],
                "enum": [*DIRECTIONS, None],
                "description": "adjacent: world north|south|east|west or front|behind|left|right "
                "in the reference's frame; against: which wall (north|south|east|west); null "
                "otherwise.",
            },
            "distance": {
                "type": ["number", "null"],
                "description": "adjacent / against (null otherwise): free gap in metres between "
                "the footprints, or to the wall; 0 = touching.",
            },
        },
        "required": ["relation", "object", "reference", "direction", "distance"],
        "additionalProperties": False,
    }
    return {
        "type": "object",
        "properties": {
            "reasoning": {"type": "string"},
            "relations": {"type": "array", "items": relation},
            "plan": _PLAN_SCHEMA,
            "notes": {
                "type": "array",
                "items": {"type": "string"},
                "description": "Choices a person should know about, e.g. a side used because the "
                "asked one is taken; usually empty.",
            },
        },
        "required": ["reasoning", "relations", "plan", "notes"],
        "additionalProperties": False,
    }


def placement_program_schema() -> dict[str, Any]:
    """JSON schema (OpenAI strict structured output) of a PlacementProgram."""
    placement = {
        "type": "object",
        "properties": {
            "object": {"type": "string"},
            "position": {
                "type": "array",
                "items": {"type": "number"},
                "description": "[x, y, z] in metres: centre of the object's bottom face.",
            },
            "yaw": {"type": "number", "description": "Degrees, counter-clockwise, 0 = north."},
        },
        "required": ["object", "position", "yaw"],
        "additionalProperties": False,
    }
    return {
        "type": "object",
        "properties": {
            "reasoning": {"type": "string"},
            "placements": {"type": "array", "items": placement},
            "plan": _PLAN_SCHEMA,
        },
        "required": ["reasoning", "placements", "plan"],
        "additionalProperties": False,
    }


def program_schema(kind: ProgramKind) -> dict[str, Any]:
    """The schema for `kind` ('relations' or 'placements')."""
    return relation_program_schema() if kind == "relations" else placement_program_schema()


# --- parsing ----------------------------------------------------------------------------------------

_FENCE = re.compile(r"```(?:json|JSON)?\s*\n?(.*?)```", re.DOTALL)


def _first_balanced_object(text: str) -> str | None:
    """The first balanced {...} in `text`, skipping braces inside JSON strings."""
    start = text.find("{")
    while start != -1:
        depth, in_string, escaped = 0, False, False
        for i in range(start, len(text)):
            ch = text[i]
            if in_string:
                if escaped:
                    escaped = False
                elif ch == "\\":
                    escaped = True
                elif ch == '"':
                    in_string = False
            elif ch == '"':
                in_string = True
            elif ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
                if depth == 0:
                    return text[start : i + 1]
        start = text.find("{", start + 1)
    return None


def _load_json(text: str) -> Any:
    stripped = text.strip()
    if not stripped:
        raise PlanError("The planner's answer is empty; answer with one JSON object.")
    try:
        return jsontext.loads(stripped)
    except json.JSONDecodeError as first_error:
        candidates = [m.group(1) for m in _FENCE.finditer(stripped)]
        balanced = _first_balanced_object(stripped)
        if balanced is not None:
            candidates.append(balanced)
        last_error = first_error
        for candidate in candidates:
            try:
                return jsontext.loads(candidate)
            except json.JSONDecodeError as err:
                last_error = err
        raise PlanError(
            f"The planner's answer is not valid JSON ({last_error.msg} at line {last_error.lineno} "
            f"column {last_error.colno}); answer with one JSON object and nothing else."
        ) from None


def _format_validation_error(err: ValidationError, kind: str) -> str:
    parts = []
    for e in err.errors():
        loc = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e["loc"]).lstrip(".")
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "is not a field of the program; remove it"
        elif e["type"] in ("literal_error", "enum") and isinstance(e.get("input"), str):
            msg = f"{msg.rstrip('.')}, not {cap(e['input'], 40)!r}"
        parts.append(f"{loc or 'program'}: {msg}" if loc else msg)
    noun = "relation program" if kind == "relations" else "placement program"
    return f"The {noun} has wrong fields: {'; '.join(parts)}."


def parse_program(
    text: str | dict, kind: ProgramKind = "relations"
) -> RelationProgram | PlacementProgram:
    """Parse an LLM answer (JSON text, possibly fenced or wrapped in prose, or a dict).

    Raises PlanError with one sentence on malformed JSON or wrong fields.
    """
    if kind not in ("relations", "placements"):
        raise ValueError(f"kind must be 'relations' or 'placements', not {kind!r}")
    data = _load_json(text) if isinstance(text, str) else text
    if not isinstance(data, dict):
        raise PlanError(
            f"The planner's answer is a JSON {type(data).__name__}, not an object; answer with one "
            "JSON object with the keys reasoning, "
            + ("relations and plan." if kind == "relations" else "placements and plan.")
        )
    model = RelationProgram if kind == "relations" else PlacementProgram
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise PlanError(_format_validation_error(err, kind)) from None


# --- validation -------------------------------------------------------------------------------------


class _SceneFacts:
    """What validation needs to know about each scene object (static flag, top surface)."""

    def __init__(self, scene: Scene):
        from hoigen.scene.objects import object_geometry

        self.names: list[str] = [obj.name for obj in scene.objects]
        x0, y0, x1, y1 = scene.room.outline().bounds
        self.room_span_m = math.hypot(x1 - x0, y1 - y0)
        self.static: dict[str, bool] = {}
        self.has_top: dict[str, bool] = {}
        self.category: dict[str, str] = {}
        for obj in scene.objects:
            geometry = object_geometry(scene, obj)
            self.static[obj.name] = bool(geometry.static)
            self.has_top[obj.name] = geometry.support is not None
            self.category[obj.name] = str(geometry.category)

    def __contains__(self, name: str) -> bool:
        return name in self.static

    def unknown(self, name: str, role: str) -> str:
        lowered = {n.lower(): n for n in self.names}
        close = difflib.get_close_matches(name.lower(), list(lowered), n=3, cutoff=0.5)
        if close:
            hint = "did you mean " + " or ".join(f"'{lowered[c]}'" for c in close) + "?"
        else:
            hint = "the scene's objects are " + ", ".join(self.names) + "."
        return f"{role} names '{name}', which is not an object in the scene; {hint}"

    def supports(self) -> list[str]:
        return [n for n in self.names if self.has_top[n]]


def _plan_errors(plan: list[PlanItem], facts: _SceneFacts, movers: list[str]) -> list[str]:
    errors: list[str] = []
    seen: set[str] = set()
    for i, item in enumerate(plan):
        if item.object not in facts:
            errors.append(facts.unknown(item.object, f"Plan step {i + 1}"))
            continue
        if item.object in seen:
            errors.append(
                f"Plan step {i + 1} handles '{item.object}' again; list each object once in the plan."
            )
        seen.add(item.object)
        if facts.static[item.object]:
            errors.append(
                f"Plan step {i + 1} moves '{item.object}', which is static and cannot be moved; "
                "remove it from the plan."
            )
        if not item.action.strip():
            errors.append(
                f"Plan step {i + 1} for '{item.object}' has no action text; use "
                f"'{action_text(item.object)}'."
            )
    for name in movers:
        if name not in seen:
            errors.append(
                f"'{name}' is moved by the relations but is missing from the plan; add a plan step "
                "for it."
            )
    return errors


def validate_program(program: RelationProgram, scene: Scene) -> list[str]:
    """Every structural problem of `program` against `scene`, as sentences naming the objects.

    Empty when the program can be handed to the layout solver. The solver adds its own checks
    (e.g. objects in the plan that end up not moving).
    """
    facts = _SceneFacts(scene)
    errors: list[str] = []
    if not program.relations:
        errors.append(
            "The program has no relations, so nothing would move; add relations that place the "
            "objects the instruction is about."
        )
    known: list[Relation] = []
    for i, rel in enumerate(program.relations):
        label = f"Relation {i + 1} ({rel.describe()})"
        bad = False
        for name in (rel.object,) if rel.relation == "against" else (rel.object, rel.reference):
            if name not in facts:
                errors.append(facts.unknown(name, label))
                bad = True
        if bad:
            continue
        if rel.object == rel.reference:
            what = {"on": "on", "adjacent": "adjacent to", "facing": "facing"}[rel.relation]
            errors.append(
                f"{label} puts '{rel.object}' {what} itself; use a different reference object."
            )
            continue
        if facts.static[rel.object]:
            if rel.relation == "facing":
                errors.append(
                    f"{label}: '{rel.object}' is static and cannot be turned; only movable objects "
                    f"can face something (make another object face '{rel.object}' instead)."
                )
            else:
                errors.append(
                    f"{label}: '{rel.object}' is static and cannot be moved; only movable objects "
                    f"can be placed (use '{rel.object}' as the reference instead)."
                )
            continue
        if rel.relation in ("adjacent", "against") and rel.distance > facts.room_span_m:
            errors.append(
                f"{label}: a gap of {rel.distance:g} m is larger than the room "
                f"({facts.room_span_m:.1f} m across); use the free gap between the two objects in "
                "metres, usually under 2 m."
            )
            continue
        if rel.relation == "on" and not facts.has_top[rel.reference]:
            tops = [n for n in facts.supports() if n != rel.object]
            choice = (
                ("objects with a top surface: " + ", ".join(tops))
                if tops
                else ("this scene has no object with a top surface")
            )
            errors.append(
                f"{label}: '{rel.reference}' ({facts.category[rel.reference]}) has no top surface "
                f"to put '{rel.object}' on; {choice}."
            )
            continue
        known.append(rel)

    by_object: dict[str, dict[str, list[Relation]]] = {}
    for rel in known:
        by_object.setdefault(rel.object, {}).setdefault(rel.relation, []).append(rel)
    for name, kinds in by_object.items():
        ons = kinds.get("on", [])
        if len(ons) > 1:
            refs = " and ".join(f"'{r.reference}'" for r in ons)
            errors.append(
                f"'{name}' is on {refs}; an object stands on one support, keep one 'on' relation."
            )
        facings = kinds.get("facing", [])
        if len(facings) > 1:
            refs = " and ".join(f"'{r.reference}'" for r in facings)
            errors.append(
                f"'{name}' faces {refs}; it can face one thing, keep one 'facing' relation."
            )
        walls = [r.direction for r in kinds.get("against", [])]
        if ons and walls:
            errors.append(
                f"'{name}' is both on '{ons[0].reference}' and against the {walls[0]} wall; an "
                "object on a support stays on it, keep one of the two relations."
            )
        for k, wall in enumerate(walls):
            clash = next((w for w in walls[:k] if w in (wall, _OPPOSITE[wall])), None)
            if clash is not None:
                errors.append(
                    f"'{name}' is against the {clash} wall and the {wall} wall; keep one wall, or "
                    "two that meet in a corner."
                )
        adjacents = kinds.get("adjacent", [])
        supports = {r.reference for r in ons}
        for rel in adjacents:
            if rel.reference in supports:
                errors.append(
                    f"'{name}' is both on '{rel.reference}' and adjacent to it; keep only one of the "
                    "two relations."
                )
        per_reference: dict[str, list[Relation]] = {}
        for rel in adjacents:
            per_reference.setdefault(rel.reference, []).append(rel)
        for ref, rels in per_reference.items():
            if len(rels) > 1:
                sides = " and ".join(f"{r.direction} at {r.distance:g} m" for r in rels)
                errors.append(
                    f"'{name}' is adjacent to '{ref}' {len(rels)} times ({sides}); it can only be "
                    "in one place, keep one of them."
                )

    graph = nx.DiGraph()
    for rel in known:
        if rel.relation in ("on", "adjacent"):
            graph.add_edge(rel.object, rel.reference)
    for cycle in sorted(nx.simple_cycles(graph), key=lambda c: (len(c), c)):
        start = cycle.index(min(cycle))
        cycle = cycle[start:] + cycle[:start]
        chain = " → ".join([*cycle, cycle[0]])
        errors.append(
            f"The on/adjacent relations form a cycle {chain} (each placed relative to the next), "
            "so no position can be computed; place one of them relative to a static or unmoved "
            "object instead."
        )

    movers = list(dict.fromkeys(rel.object for rel in known if not facts.static[rel.object]))
    errors.extend(_plan_errors(program.plan, facts, movers))
    relation_objects = {rel.object for rel in program.relations}
    for item in program.plan:
        if item.object in facts and not facts.static[item.object]:
            if item.object not in relation_objects:
                errors.append(
                    f"'{item.object}' is in the plan but no relation says where it goes; add a "
                    "relation for it or remove it from the plan."
                )
    return errors


def validate_placements(program: PlacementProgram, scene: Scene) -> list[str]:
    """Structural problems of the baseline's direct placements (unknown, static, missing, twice)."""
    facts = _SceneFacts(scene)
    errors: list[str] = []
    if not program.placements:
        errors.append("The program has no placements, so nothing would move; add placements.")
    seen: set[str] = set()
    movers: list[str] = []
    for i, placement in enumerate(program.placements):
        label = f"Placement {i + 1}"
        if placement.object not in facts:
            errors.append(facts.unknown(placement.object, label))
            continue
        if placement.object in seen:
            errors.append(
                f"{label} places '{placement.object}' again; give each object one placement."
            )
            continue
        seen.add(placement.object)
        if facts.static[placement.object]:
            errors.append(
                f"{label}: '{placement.object}' is static and cannot be moved; remove its placement."
            )
            continue
        movers.append(placement.object)
    errors.extend(_plan_errors(program.plan, facts, movers))
    for item in program.plan:
        if item.object in facts and not facts.static[item.object] and item.object not in seen:
            errors.append(
                f"'{item.object}' is in the plan but has no placement; add one or remove it from "
                "the plan."
            )
    return errors


def validate_any(program: RelationProgram | PlacementProgram, scene: Scene) -> list[str]:
    """validate_program or validate_placements, whichever fits the program."""
    if isinstance(program, PlacementProgram):
        return validate_placements(program, scene)
    return validate_program(program, scene)
