"""What the hostile-input cases share: the inputs they start from, the in-process CLI result and
the one check every refusal must pass (`assert_refused`)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from hoigen.usertext import MAX_MESSAGE_CHARS

SECRET = "sk-hostile-SECRET-0123456789abcdef"

SCENE = {
    "name": "small_room",
    "room": {"size": [4.0, 3.0]},
    "human": {"position": [0.8, 0.8], "yaw": 0},
    "objects": [
        {"name": "shelf", "category": "shelf", "position": [3.3, 2.7, 0.0], "yaw": 180, "static": True},
        {"name": "table", "category": "small_table", "position": [2.8, 0.6, 0.0], "yaw": 0},
        {"name": "box", "category": "small_box", "position": [1.8, 1.2, 0.0], "yaw": 0},
    ],
}
PROGRAM = {
    "reasoning": "The box goes beside the shelf.",
    "relations": [{"relation": "adjacent", "object": "box", "reference": "shelf",
                   "direction": "west", "distance": 0.3}],
    "plan": [{"object": "box", "action": "lift the box, move the box, put down the box"}],
}


@dataclass
class Result:
    code: int
    out: str
    err: str


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under `root` (hidden ones too): relative path -> (size, mtime_ns)."""
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


def assert_refused(res: Result, root: Path, before: dict, needle: str | None = None) -> str:
    """Exit code 2, one line "error: <one sentence>." on stderr naming `needle`, no traceback, no
    control codes, nothing written or changed under `root`, no secret anywhere; returns the
    message."""
    text = res.out + res.err
    assert "Traceback" not in text, text
    assert res.code == 2, f"exit {res.code}: {text}"
    lines = [ln for ln in res.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.err
    message = lines[0][len("error: "):]
    assert message.rstrip().endswith((".", "?")), message
    assert len(message) <= MAX_MESSAGE_CHARS + 40, len(message)
    assert not any(ord(c) < 32 or ord(c) == 127 for c in message), repr(message)
    if needle is not None:
        assert needle in message, message
    assert SECRET not in text
    assert snapshot(root) == before, "files were written or changed"  # so no secret was written either
    return message


def assert_no_secret(root: Path) -> None:
    for p in root.rglob("*"):
        if p.is_file():
            assert SECRET.encode() not in p.read_bytes(), p


def write_json(path: Path, data) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(data if isinstance(data, str) else json.dumps(data), encoding="utf-8")
    return path


