"""`hoigen grasp` as a user runs it: files written, energies printed, one-sentence errors with
nothing written, no overwrite without --force."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from hoigen.cli import main


@pytest.fixture
def hoigen(capsys, monkeypatch):
    """Run `hoigen grasp ARGS` in this process (as the console script does); returns
    (exit code, stdout, stderr)."""
    monkeypatch.setenv("COLUMNS", "200")

    def run(*args: str):
        monkeypatch.setattr(sys, "argv", ["hoigen", "grasp", *args])
        code = 0
        try:
            main()
        except SystemExit as exc:
            code = exc.code or 0
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


def test_grasp_writes_json_and_picture_and_prints_energies(tmp_path, hoigen):
    out = tmp_path / "g"
    code, stdout, stderr = hoigen("--object", "box", "--size", "0.12", "0.3", "0.3", "--one-hand", "--out",
                                  str(out), "--iterations", "40", "--candidates", "4")
    assert code == 0, stderr
    for term in ("E_dis", "E_pen", "E_spen", "E_prior", "E_wrist", "E_fc"):
        assert term in stdout
    doc = json.loads((out / "grasp.json").read_text())
    assert doc["provider"] == "optimized" and doc["style"] == "one_hand"
    assert doc["category"] == "box" and doc["size"] == [0.12, 0.3, 0.3]
    (hand,) = doc["hands"]
    assert hand["side"] == "right" and len(hand["pose"]) == 45 and len(hand["contacts"]) == 4
    R = np.array(hand["wrist_R"])
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-5)
    assert ("warning" in stdout) == (not doc["passed"])  # never a silent failure
    assert (out / "grasp.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # A second run without --force refuses and leaves the files as they were.
    before = (out / "grasp.json").read_bytes()
    code, _, stderr = hoigen("--object", "box", "--size", "0.12", "0.3", "0.3", "--out", str(out), "--iterations", "1")
    assert code == 2 and "--force" in stderr
    assert (out / "grasp.json").read_bytes() == before


def test_bad_input_is_one_sentence_and_writes_nothing(tmp_path, hoigen):
    out = tmp_path / "g"
    cases = [
        (("--object", "floorlamp"), "did you mean 'floor_lamp'"),
        (("--object", "large_box", "--size", "0.5", "0", "0.4"), "three positive numbers"),
        (("--object", "large_box", "--wrist-pose", "right:0,0,1"), "right:x,y,z,rx,ry,rz"),
        (("--object", "large_box", "--two-hands", "--one-hand"), "contradict"),
        (("--object", str(tmp_path / "missing.obj")), "not found"),
    ]
    for args, message in cases:
        code, stdout, stderr = hoigen(*args, "--out", str(out), "--iterations", "1")
        assert code == 2, (args, stdout, stderr)
        assert message in " ".join(stderr.split()), (args, stderr)
    assert not out.exists()
