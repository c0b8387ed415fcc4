"""The `hoigen` command as a user runs it: exit codes, one-sentence errors, files written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def hoigen(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "hoigen.cli", *args], capture_output=True, text=True, cwd=cwd,
        env={"COLUMNS": "200", "PATH": "/usr/bin:/bin", "HF_HUB_OFFLINE": "1"},
    )


def test_scene_check_lists_objects():
    res = hoigen("scene", "check", str(EXAMPLES / "office.json"))
    assert res.returncode == 0, res.stderr
    scene = json.loads((EXAMPLES / "office.json").read_text())
    for obj in scene["objects"]:
        assert obj["name"] in res.stdout
    assert "valid scene" in res.stdout


def test_scene_show_writes_png_and_refuses_overwrite(tmp_path):
    out = tmp_path / "office.png"
    res = hoigen("scene", "show", str(EXAMPLES / "office.json"), "-o", str(out))
    assert res.returncode == 0, res.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    res = hoigen("scene", "show", str(EXAMPLES / "office.json"), "-o", str(out))
    assert res.returncode == 2
    assert "--force" in res.stderr
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize(
    "text, needle",
    [
        ("{not json", "JSON"),
        (json.dumps({"name": "x", "room": {"size": [3, 3]}, "human": {"position": [1, 1], "yaw": 0},
                     "objects": [{"name": "a", "category": "sofa", "position": [5, 5, 0]}]}), "'a'"),
    ],
)
def test_bad_scene_is_one_clear_error(tmp_path, text, needle):
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    res = hoigen("scene", "check", str(bad))
    assert res.returncode == 2
    assert needle in res.stderr
    assert "Traceback" not in res.stderr
    assert res.stderr.strip().startswith("error:")


def test_catalog_lists_every_category():
    from hoigen.scene import CATEGORIES

    res = hoigen("catalog")
    assert res.returncode == 0, res.stderr
    for name in CATEGORIES:
        assert name in res.stdout
