"""`--llm replay:FILE`: answers read from a file instead of an LLM, for tests and reproducible runs.

FILE holds one JSON program (given at every attempt), a JSON list of programs (given in order,
one per attempt, the last one repeated), or a raw LLM answer (JSON inside prose or fences).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from hoigen.errors import PlanError
from hoigen.io import jsontext
from hoigen.planner.llm.base import PlannerRequest
from hoigen.usertext import plain


class ReplayBackend:
    """Replays stored answers; `model` is None, `path` the file."""

    name = "replay"
    model: str | None = None

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.is_file():
            raise PlanError(
                f"Replay file {plain(self.path)} does not exist; give a JSON relation program, e.g. "
                "--llm replay:program.json."
            )
        try:
            text = self.path.read_text(encoding="utf-8-sig")
        except UnicodeDecodeError:
            raise PlanError(f"Replay file {plain(self.path)} is not UTF-8 text; give a JSON relation program "
                            "saved as UTF-8.") from None
        except OSError as err:
            raise PlanError(f"Replay file {plain(self.path)} cannot be read ({err.strerror or err}).") from None
        try:
            data = jsontext.loads(text)
        except json.JSONDecodeError:
            data = text  # a raw answer; parse_program finds the JSON inside it
        if isinstance(data, list):
            if not data:
                raise PlanError(f"Replay file {plain(self.path)} holds an empty list; put programs in it.")
            self.answers = [a if isinstance(a, str) else json.dumps(a) for a in data]
        else:
            self.answers = [data if isinstance(data, str) else json.dumps(data)]
        self.calls = 0
        # Only a list of answers can answer a re-ask differently.
        self.revises = len(self.answers) > 1

    def propose(self, request: PlannerRequest, feedback: list[str]) -> str:
        answer = self.answers[min(self.calls, len(self.answers) - 1)]
        self.calls += 1
        return answer

    def __repr__(self) -> str:
        return f"ReplayBackend(path={str(self.path)!r}, answers={len(self.answers)})"
