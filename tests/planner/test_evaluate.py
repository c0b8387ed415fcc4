"""`hoigen eval planner`: the evaluation file's format, each method's plans written and scored from
plan.json against the file's expectations, failures counted, and the table as a user reads it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hoigen.errors import HoigenError, OutputExistsError
from hoigen.planner.evaluate import evaluate_planner, load_instructions, problem_lines

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"

LINES = [
    "# explicit placements the offline planner knows",
    {"scene": "office.json", "instruction": "put the moving box next to the shelf",
     "split": "seen", "kind": "explicit",
     "expect": {"move": ["moving_box"], "stay": ["desk"], "relations": [
         {"relation": "adjacent", "object": "moving_box", "reference": "shelf"}]}},
    {"scene": "office.json",
     "instruction": "move the chair to the south of the desk and face it to the desk",
     "split": "seen", "kind": "explicit",
     "expect": {"move": ["chair"], "relations": [
         {"relation": "adjacent", "object": "chair", "reference": "desk", "direction": "south"},
         {"relation": "facing", "object": "chair", "reference": "desk"}]}},
    {"scene": "office.json", "instruction": "paint the ceiling purple", "split": "held_out",
     "kind": "goal", "note": "nothing in the planner does this",
     "expect": {"move": [["chair", "monitor"]], "relations": [
         {"relation": "facing", "object": "chair", "reference": "desk"}]}},
]


@pytest.fixture()
def eval_file(tmp_path) -> Path:
    shutil.copy(EXAMPLES / "office.json", tmp_path / "office.json")
    path = tmp_path / "eval.jsonl"
    path.write_text("".join((x if isinstance(x, str) else json.dumps(x)) + "\n" for x in LINES))
    return path


def test_lines_load_with_defaults_for_old_lines(tmp_path, eval_file):
    items = load_instructions(eval_file)
    assert [i.line for i in items] == [2, 3, 4]
    assert [i.split for i in items] == ["seen", "seen", "held_out"]
    assert items[2].expect.move == (("chair", "monitor"),)
    assert items[1].expect.relations[0].direction == "south"
    old = tmp_path / "old.jsonl"
    old.write_text('{"scene": "office.json", "instruction": "tidy up"}\n')
    (item,) = load_instructions(old)
    assert item.split == "seen" and item.expect.move == () and item.scene_path == tmp_path / "office.json"


@pytest.mark.parametrize("line, needle", [
    ('{"scene": "office.json"}', "line 2 needs a 'scene' and an 'instruction'"),
    ('{"scene": "office.json", "instruction": "x", "split": "test"}', "line 2 has split 'test'"),
    ('{"scene": "office.json", "instruction": "x", "expect": {"move": "chair"}}', "expect.move"),
    ('{"scene": "office.json", "instruction": "x"', "line 2 is not valid JSON"),
])
def test_malformed_lines_name_the_line(tmp_path, line, needle):
    path = tmp_path / "bad.jsonl"
    path.write_text('{"scene": "office.json", "instruction": "tidy up"}\n' + line + "\n")
    with pytest.raises(HoigenError, match=needle):
        load_instructions(path)


def test_unknown_expected_names_are_refused_before_planning(tmp_path, eval_file):
    text = eval_file.read_text().replace('"reference": "shelf"', '"reference": "shelve"')
    eval_file.write_text(text)
    with pytest.raises(HoigenError, match="Line 2 expects 'shelve'"):
        evaluate_planner(eval_file)


def test_plans_are_written_and_scored_from_the_files(tmp_path, eval_file):
    out = tmp_path / "plans"
    result = evaluate_planner(eval_file, out_dir=out)
    scores = result.scores()
    assert set(scores) == {("ours", "seen"), ("baseline", "seen"), ("ours", "held_out"),
                           ("baseline", "held_out")}
    ours = scores["ours", "seen"]
    assert (ours.instructions, ours.failures, ours.scored, ours.position_errors) == (2, 0, 2, 0)
    assert (ours.facing_total, ours.facing_errors, ours.relations_total, ours.relation_misses) == (
        1, 0, 2, 0)
    # The naive baseline puts centres a gap apart: both objects end up inside their references.
    base = scores["baseline", "seen"]
    assert base.failures == 0 and base.pe_p == 100.0 and base.stay_moved == 0
    # A refused instruction counts against everything it should have done.
    held = scores["ours", "held_out"]
    assert (held.failures, held.scored, held.pe_p, held.pe_o) == (1, 1, 100.0, 100.0)
    for record in result.records:
        if record.ok:
            written = json.loads(Path(record.plan_path).read_text())
            assert written["instruction"] == record.instruction
            assert Path(record.plan_path).parent.parent.name == record.method
    assert len(list(out.glob("*/*/plan.json"))) == 4
    lines = problem_lines(result)
    assert sum("FAILED" in line for line in lines) == 2
    assert all("line 4 'paint the ceiling purple'" in line for line in lines if "FAILED" in line)
    assert len(problem_lines(result, limit=1)) == 2
    with pytest.raises(OutputExistsError, match="--force"):
        evaluate_planner(eval_file, out_dir=out)


def test_cli_prints_rows_per_split_the_paper_apart_and_every_problem(tmp_path, eval_file):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "COLUMNS": "200"}
    records = tmp_path / "records.json"
    res = subprocess.run(
        [sys.executable, "-m", "hoigen.cli", "eval", "planner", "--instructions", str(eval_file),
         "--json", str(records)],
        capture_output=True, text=True, env=env,
    )
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "offline rule-based direct-position stand-in (not GPT-4o)" in out
    assert "held_out" in out and "seen" in out and "R_miss" in out
    assert "paper (GPT-4o, 25 instructions, not measured here)" in out
    assert "baseline [held_out] office.json line 4 'paint the ceiling purple': FAILED" in out
    doc = json.loads(records.read_text())
    assert len(doc["records"]) == 6 and {r["split"] for r in doc["rows"]} == {"seen", "held_out"}
    bad = subprocess.run(
        [sys.executable, "-m", "hoigen.cli", "eval", "planner", "--instructions",
         str(tmp_path / "missing.jsonl")],
        capture_output=True, text=True, env=env,
    )
    assert bad.returncode != 0 and "does not exist" in bad.stderr and "Traceback" not in bad.stderr


def test_the_example_evaluation_file_is_split_and_labelled():
    from hoigen.metrics.layout import check_names
    from hoigen.scene import load_scene

    items = load_instructions(EXAMPLES / "instructions.jsonl")
    held_out = [i for i in items if i.split == "held_out"]
    assert len(held_out) >= 40 and len(items) - len(held_out) >= 25
    scenes = {}
    for item in items:
        scene = scenes.setdefault(item.scene_path, load_scene(item.scene_path))
        assert check_names(scene, item.expect) == [], item.line


def test_every_seen_example_plans_with_paths_and_no_position_error():
    """The whole pipeline (solver checks, ordering, A*) on the lines the goal library was written
    from, scored by the layout metric from the written plan."""
    from hoigen.metrics.layout import score_layout
    from hoigen.planner.llm import make_backend
    from hoigen.planner.pipeline import make_plan, plan_document
    from hoigen.scene import load_scene

    scenes = {}
    failed = []
    for item in load_instructions(EXAMPLES / "instructions.jsonl"):
        if item.split != "seen":
            continue
        scene = scenes.setdefault(item.scene_path, load_scene(item.scene_path))
        try:
            result = make_plan(scene, item.instruction, make_backend("offline"))
        except HoigenError as err:
            failed.append(f"line {item.line} '{item.instruction}': {err}")
            continue
        assert result.scene_map.moved() and len(result.paths) == len(result.steps)
        doc = json.loads(json.dumps(plan_document(result)))
        assert score_layout(scene, doc, item.expect).position_errors == 0, item.line
    assert failed == []
