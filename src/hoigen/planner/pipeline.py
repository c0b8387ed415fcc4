"""The `plan` stage: scene + instruction → plan.json (+ plan.png), DESIGN §3.

Ask the LLM backend for a relation program (or, for the baseline, direct placements), validate
it structurally and by solving it (re-asking with the errors), compute the scene map, order the
steps and find the paths. Outputs are written atomically, and only when everything succeeded.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hoigen.conventions import PLAN_FILE, PLAN_PICTURE, SCENE_FILE
from hoigen.errors import OutputExistsError, PlanError
from hoigen.io import jsontext
from hoigen.io.atomic import atomic_path, check_out_dir, check_writable, write_text
from hoigen.planner.llm.base import DEFAULT_DEADLINE_S
from hoigen.planner.ordering import order_steps, unchanged_error, unchanged_objects
from hoigen.planner.paths import StepPaths, plan_paths
from hoigen.planner.solver import (
    Pose,
    SceneMap,
    layout_errors,
    placements_scene_map,
    solve_scene_map,
)
from hoigen.usertext import plain, redact

if TYPE_CHECKING:
    from hoigen.planner.relations import PlanItem
    from hoigen.scene import Scene

PLAN_FORMAT_VERSION = 1
_DECIMALS_M = 4
_DECIMALS_DEG = 3


@dataclass
class PlanResult:
    """Everything the planner decided for one instruction (before it is written out)."""

    scene: Scene
    instruction: str
    program: Any  # RelationProgram or PlacementProgram
    scene_map: SceneMap
    steps: list[PlanItem]
    paths: list[StepPaths] | None
    notes: list[str]
    attempts: int
    backend: str
    model: str | None
    mode: str
    seed: int = 0

    @property
    def relations(self) -> list:
        return list(getattr(self.program, "relations", []))


def _solver_checks(scene: Scene, program, seed: int, with_paths: bool, last_attempt: bool = False):
    """Solve, order and (optionally) route `program`; returns (errors, solution or None).

    Plan steps for objects that do not move are an error to re-ask about, except on the last
    attempt, where they are dropped with a note (harmless, and better than no plan)."""
    try:
        scene_map = solve_scene_map(scene, program, seed=seed)
    except PlanError as err:
        return [str(err)], None
    if not scene_map.moved():
        return [
            "The relations leave every object where it already is, so nothing would change; "
            "give relations that move the objects the instruction is about."
        ], None
    unchanged = unchanged_objects(list(program.plan), scene_map)
    if unchanged and not last_attempt:
        return [unchanged_error(unchanged)], None
    problems = layout_errors(scene, scene_map.poses, program.relations, objects=scene_map.moved())
    if problems:
        return [
            f"{p} Change the relations so that the objects do not collide and stand on the floor "
            "or on a top surface." for p in problems
        ], None
    try:
        steps, notes = order_steps(scene, program, scene_map)
        paths = plan_paths(scene, scene_map, steps) if with_paths else None
    except PlanError as err:
        return [str(err)], None
    return [], (scene_map, steps, notes, paths)


def make_plan(
    scene: Scene,
    instruction: str,
    backend,
    baseline: bool = False,
    seed: int = 0,
    with_paths: bool = True,
) -> PlanResult:
    """Plan `instruction` in `scene` with `backend` (an LLM backend from make_backend).

    Ours: the relation program is validated structurally and by the solver (no collisions,
    correct heights, objects that move, an orderable plan, paths), re-asking on errors.
    Baseline: the placements are validated structurally only and used as they are.
    Raises PlanError when no usable plan results.
    """
    from hoigen.planner.llm import PlannerRequest, ask
    from hoigen.planner.llm.base import attempt_limit
    from hoigen.planner.relations import validate_placements, validate_program

    mode = "placements" if baseline else "relations"
    request = PlannerRequest(scene=scene, instruction=instruction, mode=mode)
    solved: dict[int, tuple] = {}
    calls = [0]
    last = attempt_limit(backend)

    def validate(program) -> list[str]:
        calls[0] += 1
        if baseline:
            return validate_placements(program, scene)
        errors = validate_program(program, scene)
        if errors:
            return errors
        errors, solution = _solver_checks(
            scene, program, seed, with_paths, last_attempt=calls[0] >= last
        )
        if solution is not None:
            solved[id(program)] = solution
        return errors

    program, attempts = ask(backend, request, validate)
    if baseline:
        scene_map = placements_scene_map(scene, program)
        steps, notes = order_steps(scene, program, scene_map)
        paths = None
        if with_paths:
            try:
                paths = plan_paths(scene, scene_map, steps)
            except PlanError as err:
                raise PlanError(f"The baseline's placements cannot be executed: {err}") from None
    else:
        scene_map, steps, notes, paths = solved[id(program)]
    notes = list(getattr(program, "notes", [])) + list(scene_map.notes) + list(notes)
    for sp in paths or []:
        notes.extend(sp.notes)
    return PlanResult(
        scene=scene,
        instruction=instruction,
        program=program,
        scene_map=scene_map,
        steps=steps,
        paths=paths,
        notes=notes,
        attempts=attempts,
        backend=str(getattr(backend, "name", "unknown")),
        model=getattr(backend, "model", None),
        mode=mode,
        seed=seed,
    )


# --- plan.json ----------------------------------------------------------------------------------


def _pose_json(pose: Pose) -> dict:
    return {
        "position": [round(float(v), _DECIMALS_M) + 0.0 for v in pose.position],
        "yaw": round(float(np.degrees(pose.yaw_rad)), _DECIMALS_DEG) + 0.0,
    }


def _path_json(points: np.ndarray) -> list[list[float]]:
    return [[round(float(x), _DECIMALS_M) + 0.0, round(float(y), _DECIMALS_M) + 0.0] for x, y in points]


def _model_json(model) -> dict:
    data = model.model_dump() if hasattr(model, "model_dump") else dict(vars(model))
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in data.items() if v is not None}


def plan_document(result: PlanResult, input_hash: str | None = None) -> dict:
    """plan.json (DESIGN §3) as a dict: scene_map and step poses with yaw in degrees."""
    smap = result.scene_map
    names = [o.name for o in result.scene.objects]
    doc: dict[str, Any] = {
        "instruction": result.instruction,
        "scene": result.scene.name,
        "reasoning": getattr(result.program, "reasoning", ""),
        "relations": [_model_json(r) for r in result.relations],
    }
    if result.mode == "placements":
        doc["placements"] = [_model_json(p) for p in result.program.placements]
    moved = set(smap.moved())
    doc["scene_map"] = [
        {"object": n, **_pose_json(smap.poses[n])} for n in names if n in moved
    ]
    steps = []
    for k, item in enumerate(result.steps):
        step = {
            "object": item.object,
            "action": item.action,
            "start": _pose_json(smap.start[item.object]),
            "goal": _pose_json(smap.poses[item.object]),
        }
        if result.paths is not None:
            step["approach_path"] = _path_json(result.paths[k].approach_path)
            step["carry_path"] = _path_json(result.paths[k].carry_path)
        steps.append(step)
    doc["steps"] = steps
    doc["notes"] = list(dict.fromkeys(result.notes))
    doc["llm"] = {
        "backend": result.backend,
        "model": result.model,
        "attempts": result.attempts,
        "mode": result.mode,
    }
    doc["seed"] = result.seed
    doc["version"] = PLAN_FORMAT_VERSION
    doc["scene_hash"] = result.scene.digest()  # synthesize refuses the plan if the scene changes
    if input_hash is not None:
        doc["input_hash"] = input_hash
    return doc


def plan_input_hash(scene_path: str | Path, instruction: str, llm: str, seed: int, baseline: bool) -> str:
    """sha256 of everything the plan depends on: scene file bytes, instruction, llm spec, seed,
    baseline flag (and, for a replay, the replayed file)."""
    h = hashlib.sha256()
    h.update(Path(scene_path).read_bytes())
    kind, _, arg = (llm or "").partition(":")
    extra = b""
    if kind.strip().lower() == "replay" and Path(arg.strip()).is_file():
        try:
            extra = Path(arg.strip()).read_bytes()
        except OSError as err:
            raise PlanError(f"Replay file {plain(arg.strip())} cannot be read ({err.strerror or err}); give a "
                            "JSON relation program, e.g. --llm replay:program.json.") from None
    for part in (instruction.strip(), llm.strip(), str(int(seed)), str(bool(baseline))):
        h.update(b"\0" + part.encode("utf-8"))
    h.update(b"\0" + extra)
    return h.hexdigest()


def existing_plan_hash(out_dir: str | Path) -> str | None:
    """input_hash of the plan.json in `out_dir`, or None when there is none (or it is unreadable)."""
    path = Path(out_dir) / PLAN_FILE
    try:
        return jsontext.loads(path.read_text(encoding="utf-8")).get("input_hash")
    except (OSError, ValueError, AttributeError):
        return None


def scene_copy_text(scene_path: Path) -> str:
    """The scene file as JSON text with mesh paths made absolute, so that a plan folder is
    self-contained for `hoigen synthesize` and the output commands wherever the scene lives."""
    data = json.loads(Path(scene_path).read_text(encoding="utf-8-sig"))
    for obj in data.get("objects", []):
        if isinstance(obj, dict) and obj.get("mesh"):
            obj["mesh"] = str((Path(scene_path).parent / obj["mesh"]).resolve())
    return json.dumps(data, indent=2, ensure_ascii=False) + "\n"


def check_llm_timeout(seconds: float) -> None:
    """PlanError unless `seconds` (--llm-timeout) is a positive finite number."""
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise PlanError(f"--llm-timeout must be a positive number of seconds, not {seconds}; e.g. "
                        f"--llm-timeout {DEFAULT_DEADLINE_S:g}.")


def plan_scene(
    scene_path: str | Path,
    instruction: str,
    llm: str = "offline",
    llm_base_url: str | None = None,
    out_dir: str | Path = ".",
    baseline: bool = False,
    seed: int = 0,
    force: bool = False,
    llm_timeout_s: float = DEFAULT_DEADLINE_S,
) -> Path:
    """Plan `instruction` in the scene file and write out_dir/plan.json, plan.png and scene.json
    (a copy of the scene, which `hoigen synthesize` and the exporters read). llm_timeout_s: how
    long an LLM server may take in all (requests, retries, re-asks).

    A plan.json with the same input hash (and its picture) is kept as it is (resume). An existing
    output with other inputs is only replaced with `force`. On any error nothing is written.
    Returns the path of plan.json.
    """
    from hoigen.planner.llm import make_backend
    from hoigen.planner.plot import draw_plan
    from hoigen.scene import load_scene

    out_dir = check_out_dir(out_dir)
    json_path, png_path = out_dir / PLAN_FILE, out_dir / PLAN_PICTURE
    scene_copy = out_dir / SCENE_FILE
    scene_path = Path(scene_path)
    if not instruction or not instruction.strip():
        raise PlanError("The instruction is empty; say what should happen, e.g. --instruction "
                        "\"set up a workspace\".")
    check_llm_timeout(llm_timeout_s)
    scene = load_scene(scene_path)
    digest = plan_input_hash(scene_path, instruction, llm, seed, baseline)
    same_inputs = existing_plan_hash(out_dir) == digest
    copy_needed = not (scene_copy.exists() and scene_copy.resolve() == scene_path.resolve())
    if not force and same_inputs and png_path.exists() and scene_copy.exists():
        return json_path
    # Our own plan of the same inputs (its picture lost) may be redone without --force.
    guarded = (json_path, png_path) + ((scene_copy,) if copy_needed else ())
    for path in guarded if not same_inputs else ():
        try:
            check_writable(path, force)
        except OutputExistsError:
            raise OutputExistsError(
                f"{path} already exists (from other inputs); pass --force to overwrite it or "
                "choose another --out."
            ) from None
    backend = make_backend(llm, base_url=llm_base_url, deadline_s=llm_timeout_s)
    result = make_plan(scene, instruction, backend, baseline=baseline, seed=seed)
    doc = plan_document(result, input_hash=digest)
    text = json.dumps(doc, indent=2, ensure_ascii=False) + "\n"
    scene_text = scene_copy_text(scene_path) if copy_needed else None
    with atomic_path(png_path, force=True) as tmp_png:
        draw_plan(result, tmp_png)
        if scene_text is not None:
            write_text(scene_copy, scene_text, force=True)
        with atomic_path(json_path, force=True) as tmp_json:
            tmp_json.write_text(redact(text), encoding="utf-8")
    return json_path


# --- checking a plan.json -------------------------------------------------------------------------


def check_plan_document(doc: dict) -> list[str]:
    """Problems of a plan.json as `hoigen plan` writes it (empty when it is well formed): the
    typed plan's checks (hoigen.io.plan) and, since the plan stage always finds paths, both
    paths of every step."""
    from hoigen.io.plan import plan_problems

    problems = plan_problems(doc)
    for k, step in enumerate(doc.get("steps", []) if isinstance(doc, dict) else []):
        for key in ("approach_path", "carry_path"):
            if isinstance(step, dict) and step.get(key) is None:
                problems.append(f"steps[{k}].{key} is missing")
    return problems
