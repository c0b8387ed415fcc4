"""Planner evaluation: PE_p / PE_o of ours against the direct-position baseline."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from rich.console import Console

from hoigen.errors import HoigenError
from hoigen.planner.evaluate import eval_table, evaluate_planner, load_instructions

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_instruction_file_has_enough_everyday_instructions():
    items = load_instructions(EXAMPLES / "instructions.jsonl")
    assert len(items) >= 25
    assert {p.name for p, _ in items} == {"office.json", "living_room.json", "dining_room.json"}
    assert all(p.is_file() for p, _ in items)


def test_malformed_instruction_lines_name_the_line(tmp_path):
    path = tmp_path / "bad.jsonl"
    path.write_text('{"scene": "office.json", "instruction": "tidy up"}\n{"scene": "office.json"}\n')
    with pytest.raises(HoigenError, match="line 2"):
        load_instructions(path)


def test_ours_has_no_geometric_errors_and_the_baseline_has_some(tmp_path):
    for name in ("office.json", "living_room.json"):
        shutil.copy(EXAMPLES / name, tmp_path / name)
    lines = [
        {"scene": "office.json", "instruction": "put the moving box next to the shelf"},
        {"scene": "office.json", "instruction": "move the chair to the south of the desk and face it to the desk"},
        {"scene": "living_room.json", "instruction": "put the lamp next to the sofa"},
        {"scene": "living_room.json", "instruction": "put the side table in front of the sofa"},
    ]
    path = tmp_path / "few.jsonl"
    path.write_text("".join(json.dumps(line) + "\n" for line in lines))
    result = evaluate_planner(path)
    ours, base = result.scores["ours"], result.scores["baseline"]
    assert ours.failures == 0 and ours.objects >= 4
    assert ours.pe_p == 0.0 and ours.pe_o == 0.0
    assert ours.facing_objects >= 1
    assert base.objects >= 1 and base.pe_p > ours.pe_p
    console = Console(record=True, width=160)
    console.print(eval_table(result))
    text = console.export_text()
    assert "PE_p" in text and "baseline" in text


def test_every_example_instruction_plans_with_paths():
    """The whole pipeline (solver checks, ordering, A*) on every line of the examples file."""
    from hoigen.planner.llm import make_backend
    from hoigen.planner.pipeline import make_plan
    from hoigen.planner.solver import layout_errors
    from hoigen.scene import load_scene

    scenes = {}
    failed = []
    for scene_path, instruction in load_instructions(EXAMPLES / "instructions.jsonl"):
        scene = scenes.setdefault(scene_path, load_scene(scene_path))
        try:
            result = make_plan(scene, instruction, make_backend("offline"))
        except HoigenError as err:
            failed.append(f"{scene_path.name} '{instruction}': {err}")
            continue
        moved = result.scene_map.moved()
        assert moved and len(result.paths) == len(result.steps)
        assert layout_errors(scene, result.scene_map.poses, result.relations, objects=moved) == []
    assert failed == []
