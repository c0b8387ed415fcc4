"""Planner evaluation (paper §5.1): geometric accuracy of ours (relations + solver) against the
direct-position baseline over a file of instructions.

PE_p: share of moved objects at a wrong height, penetrating another object (real meshes) or
sticking out of the room. PE_o: share of objects with a facing target that face more than 30°
away from it. Facing targets come from our relation program for the same instruction, so both
methods are judged against the same intent.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from hoigen.errors import HoigenError, PlanError
from hoigen.planner.solver import FACING_TOLERANCE_RAD, facing_error_rad, layout_errors

POSITION_KINDS = ("height", "penetration", "outside")
# The paper's numbers (25 instructions, GPT-4o), for reference in the table.
PAPER_PE = {"ours": (3.1, 1.6), "baseline": (21.9, 12.5)}
METHODS = ("ours", "baseline")


@dataclass
class InstructionRecord:
    """One method on one instruction."""

    scene: str
    instruction: str
    method: str
    ok: bool
    error: str | None = None
    moved: list[str] = field(default_factory=list)
    position_errors: list[str] = field(default_factory=list)  # messages
    facing_objects: list[str] = field(default_factory=list)
    orientation_errors: list[str] = field(default_factory=list)
    attempts: int = 0


@dataclass
class MethodScore:
    method: str
    instructions: int = 0
    failures: int = 0
    objects: int = 0
    position_errors: int = 0
    facing_objects: int = 0
    orientation_errors: int = 0

    @property
    def pe_p(self) -> float:
        """PE_p in percent (nan when no object moved)."""
        return 100.0 * self.position_errors / self.objects if self.objects else math.nan

    @property
    def pe_o(self) -> float:
        """PE_o in percent (nan when no object had a facing target)."""
        return 100.0 * self.orientation_errors / self.facing_objects if self.facing_objects else math.nan


@dataclass
class EvalResult:
    scores: dict[str, MethodScore]
    records: list[InstructionRecord]
    llm: str


def load_instructions(path: str | Path) -> list[tuple[Path, str]]:
    """(scene path, instruction) per line of a JSONL file; scene paths are relative to the file."""
    path = Path(path)
    if not path.is_file():
        raise HoigenError(f"Instruction file {path} does not exist; give a JSONL file with lines "
                          '{"scene": "office.json", "instruction": "..."}.')
    out = []
    for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            entry = json.loads(line)
            scene, instruction = entry["scene"], entry["instruction"]
            if not isinstance(scene, str) or not isinstance(instruction, str) or not instruction.strip():
                raise TypeError
        except (ValueError, KeyError, TypeError):
            raise HoigenError(
                f"{path} line {lineno} is not a JSON object with a 'scene' and an 'instruction' "
                "string; fix or remove that line."
            ) from None
        scene_path = Path(scene)
        if not scene_path.is_absolute():
            scene_path = path.parent / scene_path
        out.append((scene_path, instruction))
    if not out:
        raise HoigenError(f"Instruction file {path} has no instructions.")
    return out


def _score_layout(record: InstructionRecord, scene, result, facing_targets) -> None:
    smap = result.scene_map
    record.moved = smap.moved()
    problems = layout_errors(scene, smap.poses, (), objects=record.moved)
    bad = {p.object: str(p) for p in problems if p.kind in POSITION_KINDS and p.object in record.moved}
    record.position_errors = [f"{n}: {m}" for n, m in bad.items()]
    for obj, ref in facing_targets:
        record.facing_objects.append(obj)
        err = facing_error_rad(smap.poses[obj], smap.poses[ref])
        if err is not None and err > FACING_TOLERANCE_RAD:
            record.orientation_errors.append(
                f"{obj} faces {math.degrees(err):.0f}° away from {ref}"
            )


def evaluate_planner(
    instructions_path: str | Path,
    llm: str = "offline",
    llm_base_url: str | None = None,
    seed: int = 0,
    progress: Callable[[int, int, str], None] | None = None,
) -> EvalResult:
    """Run ours and the baseline on every instruction and score their layouts (paths are not
    needed for the scores and are skipped)."""
    from hoigen.planner.llm import make_backend
    from hoigen.planner.pipeline import make_plan
    from hoigen.scene import load_scene

    items = load_instructions(instructions_path)
    scores = {m: MethodScore(m) for m in METHODS}
    records: list[InstructionRecord] = []
    scenes: dict[Path, object] = {}
    for k, (scene_path, instruction) in enumerate(items):
        if progress is not None:
            progress(k, len(items), instruction)
        if scene_path not in scenes:
            scenes[scene_path] = load_scene(scene_path)
        scene = scenes[scene_path]
        results = {}
        errors = {}
        for method in METHODS:
            try:
                backend = make_backend(llm, base_url=llm_base_url)
                results[method] = make_plan(
                    scene, instruction, backend, baseline=(method == "baseline"), seed=seed,
                    with_paths=False,
                )
            except PlanError as err:
                errors[method] = str(err)
        facing_targets = []
        if "ours" in results:
            facing_targets = [
                (r.object, r.reference) for r in results["ours"].relations if r.relation == "facing"
            ]
        for method in METHODS:
            score = scores[method]
            score.instructions += 1
            record = InstructionRecord(scene_path.name, instruction, method, ok=method in results)
            if method in results:
                record.attempts = results[method].attempts
                _score_layout(record, scene, results[method], facing_targets)
                score.objects += len(record.moved)
                score.position_errors += len(record.position_errors)
                score.facing_objects += len(record.facing_objects)
                score.orientation_errors += len(record.orientation_errors)
            else:
                record.error = errors[method]
                score.failures += 1
            records.append(record)
    if progress is not None:
        progress(len(items), len(items), "")
    return EvalResult(scores=scores, records=records, llm=llm)


def eval_table(result: EvalResult):
    """A rich Table of the scores, with the paper's numbers for reference."""
    from rich.table import Table

    def pct(v: float) -> str:
        return "—" if math.isnan(v) else f"{v:.1f}"

    table = Table(title=f"planner geometric accuracy ({result.llm})")
    for col in ("method", "instructions", "objects", "PE_p %", "PE_o %", "failures",
                "paper PE_p / PE_o (GPT-4o)"):
        table.add_column(col, justify="left" if col == "method" else "right")
    label = {"ours": "ours (relations + solver)", "baseline": "baseline (direct positions)"}
    for method in METHODS:
        s = result.scores[method]
        paper = PAPER_PE[method]
        table.add_row(label[method], str(s.instructions), str(s.objects), pct(s.pe_p), pct(s.pe_o),
                      str(s.failures), f"{paper[0]:.1f} / {paper[1]:.1f}")
    return table


def failure_lines(result: EvalResult, limit: int = 10) -> list[str]:
    """One line per failed or erroneous instruction (for the CLI to print under the table)."""
    lines = []
    for r in result.records:
        if not r.ok:
            lines.append(f"{r.method}: {r.scene} '{r.instruction}': {r.error}")
        elif r.position_errors or r.orientation_errors:
            lines.append(f"{r.method}: {r.scene} '{r.instruction}': "
                         + "; ".join(r.position_errors + r.orientation_errors))
    return lines[:limit] + ([f"… and {len(lines) - limit} more"] if len(lines) > limit else [])
