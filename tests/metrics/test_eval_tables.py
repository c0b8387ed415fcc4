"""`hoigen eval interaction / navigation` plumbing: the row registry, model rows that are not
installed, the markdown / JSON / plot outputs and the command's errors on bad input."""

from __future__ import annotations

import json

import pytest

from hoigen.cli import run
from hoigen.metrics.tables import (
    INTERACTION_COLUMNS,
    PAPER_INTERACTION_ROWS,
    ModelRows,
    TableResult,
    markdown,
    write_outputs,
)


def _result() -> TableResult:
    figures = {k: {"mean": 1.5, "windows": 3} for k, *_ in INTERACTION_COLUMNS}
    figures["IV"] = {"mean": None, "windows": 0}
    return TableResult("interaction", INTERACTION_COLUMNS, PAPER_INTERACTION_ROWS, splits={"test": {
        "procedural": {"available": True, "windows": 3, "figures": figures},
        "CNet": {"available": False, "reason": "diffusion models not installed"}}},
        sequences={"test": ["seq_00001"]})


def test_model_rows_say_why_they_are_missing_and_never_give_numbers(monkeypatch):
    monkeypatch.setattr(ModelRows, "PROVIDER", "hoigen.no_such_module_for_tests")
    row = ModelRows("C+R+FNet")
    assert row.unavailable() == "diffusion models not installed"
    with pytest.raises(Exception, match="not available"):
        row.evaluate(None, {}, None, [0], 0, {})


def test_markdown_puts_the_paper_rows_above_ours_and_marks_missing_rows():
    md = markdown(_result())
    lines = [line for line in md.splitlines() if line.startswith("| ")]
    assert lines[0].startswith("| method | T_xy")
    assert [line.split(" | ")[0] for line in lines[1:5]] == [f"| paper: {n}" for n in PAPER_INTERACTION_ROWS]
    assert lines[5].startswith("| procedural | 1.50")
    assert "| — |" in lines[5]  # the undefined IV
    assert lines[6].startswith("| CNet | not available: diffusion models not installed")
    assert all(line.count("|") == lines[0].count("|") for line in lines)  # every row has every cell


def test_outputs_are_written_once_and_not_overwritten_without_force(tmp_path):
    paths = write_outputs(_result(), tmp_path)
    names = {p.name for p in paths}
    assert {"interaction.json", "interaction.md", "interaction_T_xy.png", "interaction_IV.png"} <= names
    assert (tmp_path / "interaction_CC.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads((tmp_path / "interaction.json").read_text())
    assert doc["splits"]["test"]["CNet"] == {"available": False, "reason": "diffusion models not installed"}
    assert doc["units"]["IV"] == "cm³" and doc["better"]["CC"] == "higher"
    with pytest.raises(Exception, match="already exists"):
        write_outputs(_result(), tmp_path)
    write_outputs(_result(), tmp_path, force=True)


def test_eval_interaction_rejects_an_unknown_row_and_a_folder_that_is_not_a_corpus(tmp_path, capsys):
    assert run(["eval", "interaction", "--data", str(tmp_path), "--generator", "nonsense"]) == 2
    assert "not a table row" in capsys.readouterr().err
    assert run(["eval", "interaction", "--data", str(tmp_path), "--generator", "ground-truth"]) == 2
    assert "hoigen data synth" in capsys.readouterr().err
    assert run(["eval", "navigation", "--data", str(tmp_path / "missing")]) == 2


@pytest.fixture(scope="module")
def small_corpus(tmp_path_factory):
    from hoigen.data.synth import synth_corpus

    out = tmp_path_factory.mktemp("corpus")
    synth_corpus(out, 16, seed=0)
    return out


def test_the_table_is_the_same_with_worker_processes(small_corpus):
    """The ground-truth and procedural rows of the held-out walks, made in one process and in
    two: the same figures (each sequence is measured alone, wherever it runs)."""
    from hoigen.metrics.tables import evaluate_table

    rows = ("ground-truth", "procedural")
    one = evaluate_table(small_corpus, "navigation", splits=("test", "train"), rows=rows, limit=2)
    two = evaluate_table(small_corpus, "navigation", splits=("test", "train"), rows=rows, limit=2, workers=2)
    assert one.sequences == two.sequences and sum(len(v) for v in one.sequences.values()) >= 2
    assert one.splits == two.splits
    windows = [r["windows"] for name, s in one.splits.items() if one.sequences[name] for r in s.values()]
    assert windows and min(windows) > 0
