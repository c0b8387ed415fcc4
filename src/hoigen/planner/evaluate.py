"""Planner evaluation (paper §5.1): ours (relations + solver) and the direct-position baseline on
every line of an evaluation file. Each plan is written as plan.json and scored from that file by
`hoigen.metrics.layout` against the line's expectations, which are written independently of the
planner; a failed or refused plan counts against everything it should have done.

Evaluation file: JSON lines `{"scene": "office.json", "instruction": "...", "split": "seen" |
"held_out", "kind": "explicit" | "paraphrase" | "goal", "expect": {"move": [...], "relations":
[...], "stay": [...]}, "note": "..."}`; lines starting with '#' are comments. Only scene and
instruction are required (split defaults to "seen", no expectations beyond what was moved).
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from hoigen.errors import HoigenError, OutputExistsError, PlanError
from hoigen.metrics.layout import Expectation, LayoutScore, check_names, score_layout

SPLITS = ("seen", "held_out")
KINDS = ("explicit", "paraphrase", "goal")
METHODS = ("ours", "baseline")
# The paper's Table (25 instructions, GPT-4o): (method, PE_p %, PE_o %).
PAPER_ROWS = (("relations + solver (the paper's method)", 3.1, 1.6),
              ("direct positions (the paper's baseline)", 21.9, 12.5))
PAPER_TITLE = "paper (GPT-4o, 25 instructions, not measured here)"
_LINE_KEYS = {"scene", "instruction", "split", "kind", "expect", "note"}


@dataclass(frozen=True)
class EvalItem:
    """One line of an evaluation file; scene_path is resolved against the file's folder."""

    line: int
    scene_path: Path
    instruction: str
    split: str = "seen"
    kind: str | None = None
    expect: Expectation = field(default_factory=Expectation)
    note: str = ""


def _item(entry: object, lineno: int, folder: Path) -> EvalItem:
    """An EvalItem from one parsed line; ValueError (one phrase) when malformed."""
    if not isinstance(entry, dict):
        raise ValueError("is not a JSON object")
    scene, instruction = entry.get("scene"), entry.get("instruction")
    if not isinstance(scene, str) or not isinstance(instruction, str) or not instruction.strip():
        raise ValueError("needs a 'scene' and an 'instruction' string")
    unknown = set(entry) - _LINE_KEYS
    if unknown:
        raise ValueError(f"has unknown keys {sorted(unknown)}; use {', '.join(sorted(_LINE_KEYS))}")
    split = entry.get("split", "seen")
    if split not in SPLITS:
        raise ValueError(f"has split {split!r}; use 'seen' or 'held_out'")
    kind = entry.get("kind")
    if kind is not None and kind not in KINDS:
        raise ValueError(f"has kind {kind!r}; use explicit, paraphrase or goal")
    scene_path = Path(scene) if Path(scene).is_absolute() else folder / scene
    return EvalItem(lineno, scene_path, instruction, split, kind,
                    Expectation.from_json(entry.get("expect")), str(entry.get("note", "")))


def load_instructions(path: str | Path) -> list[EvalItem]:
    """The lines of an evaluation file (see the module docstring); HoigenError naming the line
    when one is malformed."""
    path = Path(path)
    if not path.is_file():
        raise HoigenError(f"Instruction file {path} does not exist; give a JSONL file with lines "
                          '{"scene": "office.json", "instruction": "..."}.')
    items = []
    for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            items.append(_item(json.loads(line), lineno, path.parent))
        except ValueError as err:  # json.JSONDecodeError is a ValueError too
            reason = "is not valid JSON" if isinstance(err, json.JSONDecodeError) else str(err)
            raise HoigenError(f"{path} line {lineno} {reason}; fix or remove that line.") from None
    if not items:
        raise HoigenError(f"Instruction file {path} has no instructions.")
    return items


# --- records and scores -------------------------------------------------------------------------


@dataclass
class InstructionRecord:
    """One method on one line: the written plan (or the error) and its score."""

    line: int
    scene: str
    instruction: str
    split: str
    kind: str | None
    method: str
    score: LayoutScore
    error: str | None = None
    plan_path: str | None = None
    attempts: int = 0

    @property
    def ok(self) -> bool:
        return self.error is None

    def problems(self) -> list[str]:
        return [self.error] if self.error else self.score.messages()

    def to_json(self) -> dict:
        data = asdict(self)
        data["score"] |= {"scored": self.score.scored, "position_errors": self.score.position_errors}
        return data


@dataclass
class MethodScore:
    """Totals of one method over the lines of one split."""

    method: str
    split: str
    instructions: int = 0
    failures: int = 0
    scored: int = 0
    position_errors: int = 0
    facing_total: int = 0
    facing_errors: int = 0
    relations_total: int = 0
    relation_misses: int = 0
    stay_moved: int = 0

    def add(self, record: InstructionRecord) -> None:
        s = record.score
        self.instructions += 1
        self.failures += not record.ok
        self.scored += s.scored
        self.position_errors += s.position_errors
        self.facing_total += s.facing_total
        self.facing_errors += len(s.facing_errors)
        self.relations_total += s.relations_total
        self.relation_misses += len(s.relation_misses)
        self.stay_moved += len(s.stay_moved)

    @property
    def pe_p(self) -> float:
        """Scored objects at a wrong height, overlapping, outside or not moved, in % (nan: none)."""
        return _percent(self.position_errors, self.scored)

    @property
    def pe_o(self) -> float:
        """Expected facing relations violated, in % (nan: none expected)."""
        return _percent(self.facing_errors, self.facing_total)

    @property
    def r_miss(self) -> float:
        """Expected on/adjacent relations not met, in % (nan: none expected)."""
        return _percent(self.relation_misses, self.relations_total)


def _percent(part: int, whole: int) -> float:
    return 100.0 * part / whole if whole else math.nan


@dataclass
class EvalResult:
    records: list[InstructionRecord]
    llm: str

    def scores(self) -> dict[tuple[str, str], MethodScore]:
        """MethodScore per (method, split), for the splits the file has."""
        out: dict[tuple[str, str], MethodScore] = {}
        for split in SPLITS:
            for method in METHODS:
                for record in self.records:
                    if record.method == method and record.split == split:
                        out.setdefault((method, split), MethodScore(method, split)).add(record)
        return out


def method_label(method: str, llm: str) -> str:
    """What a row is, in words: the offline baseline is a rule-based stand-in, not GPT-4o."""
    if method == "ours":
        return f"ours: relations + solver ({llm})"
    if llm.strip().lower() == "offline":
        return "offline rule-based direct-position stand-in (not GPT-4o)"
    return f"direct-position baseline ({llm})"


# --- running ------------------------------------------------------------------------------------


def _check_expectations(items: list[EvalItem], scenes: dict) -> None:
    for item in items:
        unknown = check_names(scenes[item.scene_path], item.expect)
        if unknown:
            raise HoigenError(
                f"Line {item.line} expects {', '.join(map(repr, unknown))}, not objects of "
                f"{item.scene_path.name} ({', '.join(scenes[item.scene_path].object_names)}); "
                "fix the names on that line."
            )


def _plan_once(item: EvalItem, scene, method: str, llm: str, llm_base_url: str | None, seed: int,
               folder: Path) -> InstructionRecord:
    """Plan `item` with `method`, write its plan.json into `folder`, and score that file."""
    from hoigen.conventions import PLAN_FILE
    from hoigen.io.atomic import write_text
    from hoigen.planner.llm import make_backend
    from hoigen.planner.pipeline import make_plan, plan_document

    record = dict(line=item.line, scene=item.scene_path.name, instruction=item.instruction,
                  split=item.split, kind=item.kind, method=method)
    try:
        result = make_plan(scene, item.instruction, make_backend(llm, base_url=llm_base_url),
                           baseline=(method == "baseline"), seed=seed)
    except PlanError as err:
        return InstructionRecord(**record, score=score_layout(scene, None, item.expect),
                                 error=str(err))
    path = write_text(folder / PLAN_FILE, json.dumps(plan_document(result), indent=2) + "\n",
                      force=True)
    written = json.loads(path.read_text(encoding="utf-8"))
    return InstructionRecord(**record, score=score_layout(scene, written, item.expect),
                             plan_path=str(path), attempts=result.attempts)


def evaluate_planner(
    instructions_path: str | Path,
    out_dir: str | Path | None = None,
    llm: str = "offline",
    llm_base_url: str | None = None,
    seed: int = 0,
    force: bool = False,
    progress: Callable[[int, int, str], None] | None = None,
) -> EvalResult:
    """Run ours and the baseline on every line with the full `plan` stage (solver, order, paths),
    write each plan to out_dir/<method>/<NNN-scene>/plan.json (a temporary folder when out_dir
    is None) and score the written file. An out_dir that already holds files needs `force`."""
    from hoigen.scene import load_scene

    items = load_instructions(instructions_path)
    scenes: dict[Path, object] = {}
    for item in items:
        if item.scene_path not in scenes:
            scenes[item.scene_path] = load_scene(item.scene_path)
    _check_expectations(items, scenes)
    if out_dir is not None:
        out_dir = Path(out_dir)
        if out_dir.is_dir() and any(out_dir.iterdir()) and not force:
            raise OutputExistsError(
                f"{out_dir} already holds files; pass --force to overwrite its plans or choose "
                "another --out."
            )
    with tempfile.TemporaryDirectory(prefix="hoigen-eval-") as tmp:
        root = Path(tmp) if out_dir is None else out_dir
        records = []
        for k, item in enumerate(items):
            if progress is not None:
                progress(k, len(items), item.instruction)
            for method in METHODS:
                folder = root / method / f"{k + 1:03d}-{item.scene_path.stem}"
                record = _plan_once(item, scenes[item.scene_path], method, llm, llm_base_url,
                                    seed, folder)
                if out_dir is None:
                    record.plan_path = None  # the temporary folder is gone afterwards
                records.append(record)
    if progress is not None:
        progress(len(items), len(items), "")
    return EvalResult(records=records, llm=llm)


# --- reporting ----------------------------------------------------------------------------------


def _pct(value: float) -> str:
    return "—" if math.isnan(value) else f"{value:.1f}"


def eval_table(result: EvalResult):
    """A rich Table: one row per (method, split) of this run."""
    from rich.table import Table

    table = Table(title=f"planner layout accuracy, measured here ({result.llm})")
    columns = ("method", "split", "instructions", "scored objects", "PE_p %", "PE_o %",
               "R_miss %", "stay moved", "failures")
    for col in columns:
        table.add_column(col, justify="left" if col in ("method", "split") else "right")
    for (method, split), s in result.scores().items():
        table.add_row(method_label(method, result.llm), split, str(s.instructions), str(s.scored),
                      _pct(s.pe_p), _pct(s.pe_o), _pct(s.r_miss), str(s.stay_moved),
                      str(s.failures))
    return table


def paper_table():
    """A rich Table of the paper's numbers, apart from ours: they were not measured here."""
    from rich.table import Table

    table = Table(title=PAPER_TITLE)
    for col in ("method", "PE_p %", "PE_o %"):
        table.add_column(col, justify="left" if col == "method" else "right")
    for method, pe_p, pe_o in PAPER_ROWS:
        table.add_row(method, f"{pe_p:.1f}", f"{pe_o:.1f}")
    return table


def problem_lines(result: EvalResult, limit: int | None = None) -> list[str]:
    """One line per failed plan or plan with errors, all of them unless `limit` is given."""
    lines = [
        f"{r.method} [{r.split}] {r.scene} line {r.line} '{r.instruction}': "
        + ("FAILED: " if not r.ok else "") + " ".join(r.problems())
        for r in result.records
        if r.problems()
    ]
    if limit is not None and len(lines) > limit:
        return lines[:limit] + [f"… and {len(lines) - limit} more (without --limit: all)"]
    return lines


def records_json(result: EvalResult) -> str:
    """Every per-instruction record and the table's rows, as JSON text."""
    rows = [
        {"label": method_label(method, result.llm), **asdict(s),
         **{k: None if math.isnan(v) else v for k, v in
            (("pe_p", s.pe_p), ("pe_o", s.pe_o), ("r_miss", s.r_miss))}}
        for (method, _), s in result.scores().items()
    ]
    doc = {"llm": result.llm, "rows": rows, "records": [r.to_json() for r in result.records],
           "paper": [{"method": m, "pe_p": p, "pe_o": o} for m, p, o in PAPER_ROWS]}
    return json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
