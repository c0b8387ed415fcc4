"""What every planner backend shares: the request, the backend protocol, prompt building, the
backend factory, and `ask` — parse, validate, re-ask with the errors (DESIGN §5).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import TYPE_CHECKING, Literal, Protocol, runtime_checkable

from hoigen.errors import PlanError
from hoigen.planner.relations import (
    PlacementProgram,
    RelationProgram,
    parse_program,
    validate_any,
)
from hoigen.usertext import cap

if TYPE_CHECKING:
    from hoigen.scene import Scene

Mode = Literal["relations", "placements"]
MAX_ATTEMPTS = 3
DEFAULT_DEADLINE_S = 120.0  # all requests, retries and re-asks of one plan, seconds (--llm-timeout)
MAX_SHOWN_PROBLEMS = 5  # a rejected answer's problems listed in the final error; the rest counted
Program = RelationProgram | PlacementProgram


@dataclass(frozen=True)
class PlannerRequest:
    """One planning question: a scene, the instruction, and which answer format is wanted.

    mode: 'relations' (our planner: spatial relations) or 'placements' (the direct-position
    baseline of the paper's §6.1).
    """

    scene: Scene
    instruction: str
    mode: Mode = "relations"

    def __post_init__(self) -> None:
        if self.mode not in ("relations", "placements"):
            raise ValueError(f"mode must be 'relations' or 'placements', not {self.mode!r}")


@runtime_checkable
class LLMBackend(Protocol):
    """A source of planner answers. `propose` returns the raw JSON text of one program.

    feedback: the validation errors of the previous attempt (empty on the first attempt).
    `revises`: whether a re-ask with feedback can give a different answer (an LLM can; the
    offline planner and a single replayed answer cannot, so `ask` asks them once).
    `meta` is what goes into plan.json's "llm" record; it never holds secrets.
    """

    name: str
    model: str | None
    revises: bool

    def propose(self, request: PlannerRequest, feedback: list[str]) -> str: ...


# --- prompts ------------------------------------------------------------------------------------


@cache
def load_prompt(name: str) -> str:
    """The text of prompts/<name>.txt (str.format template; literal braces are doubled)."""
    return resources.files("hoigen.planner").joinpath("prompts", f"{name}.txt").read_text("utf-8")


def format_errors(errors: Sequence[str]) -> str:
    """Errors as a numbered list, one per line."""
    return "\n".join(f"{i + 1}. {e}" for i, e in enumerate(errors))


def build_messages(request: PlannerRequest, feedback: Sequence[str] = ()) -> list[dict[str, str]]:
    """Chat messages for `request`: system prompt, user prompt (scene + instruction), and, after a
    rejected attempt, a user message listing the errors to fix."""
    from hoigen.planner.describe import describe_scene

    mode = request.mode
    messages = [
        {"role": "system", "content": load_prompt(f"{mode}_system").format()},
        {
            "role": "user",
            "content": load_prompt(f"{mode}_user").format(
                scene=describe_scene(request.scene), instruction=request.instruction.strip()
            ),
        },
    ]
    if feedback:
        messages.append(
            {
                "role": "user",
                "content": load_prompt("feedback").format(errors=format_errors(feedback)),
            }
        )
    return messages


# --- backends -----------------------------------------------------------------------------------

BACKEND_SPECS = "'offline', 'openai:MODEL' or 'replay:FILE'"


def make_backend(
    spec: str,
    base_url: str | None = None,
    timeout_s: float = 60.0,
    max_retries: int = 3,
    deadline_s: float = DEFAULT_DEADLINE_S,
) -> LLMBackend:
    """The backend named by `spec`: 'offline', 'openai:MODEL' or 'replay:FILE'. deadline_s: how
    long an LLM server may take over the whole plan (every request and retry), seconds."""
    spec = (spec or "").strip()
    kind, _, arg = spec.partition(":")
    kind = kind.strip().lower()
    arg = arg.strip()
    if kind == "offline" and not arg:
        from hoigen.planner.llm.offline import OfflineBackend

        return OfflineBackend()
    if kind == "openai":
        if not arg:
            raise PlanError(
                "--llm openai needs a model name, e.g. --llm openai:gpt-4o (or the model name your "
                "local server serves)."
            )
        from hoigen.planner.llm.openai_backend import OpenAIBackend

        return OpenAIBackend(arg, base_url=base_url, timeout_s=min(timeout_s, deadline_s),
                             max_retries=max_retries, deadline_s=deadline_s)
    if kind == "replay":
        if not arg:
            raise PlanError("--llm replay needs a file, e.g. --llm replay:program.json.")
        from hoigen.planner.llm.replay import ReplayBackend

        return ReplayBackend(arg)
    raise PlanError(f"Unknown planner backend {cap(spec, 60)!r}; use {BACKEND_SPECS}.")


def backend_meta(backend: LLMBackend, attempts: int) -> dict:
    """plan.json's "llm" record: backend name, model and number of attempts (no secrets)."""
    return {"backend": backend.name, "model": backend.model, "attempts": attempts}


def attempt_limit(backend: LLMBackend, max_attempts: int = MAX_ATTEMPTS) -> int:
    """How many times `ask` asks `backend`: once when it cannot revise its answer."""
    return max_attempts if getattr(backend, "revises", True) else 1


def ask(
    backend: LLMBackend,
    request: PlannerRequest,
    validate: Callable[[Program], list[str]] | None = None,
    max_attempts: int = MAX_ATTEMPTS,
) -> tuple[Program, int]:
    """Ask `backend` until its answer parses and `validate` finds no errors.

    A rejected answer is re-asked with its errors as feedback, at most `max_attempts` times in
    all (once for a backend that cannot revise, see `attempt_limit`); then PlanError lists the
    last answer's errors. `validate` defaults to the structural checks (validate_program /
    validate_placements). Returns (program, attempts used).
    """
    if validate is None:

        def validate(program: Program) -> list[str]:
            return validate_any(program, request.scene)

    limit = attempt_limit(backend, max_attempts)
    feedback: list[str] = []
    for attempt in range(1, limit + 1):
        text = backend.propose(request, list(feedback))
        try:
            program = parse_program(text, request.mode)
        except PlanError as err:
            feedback = [str(err)]
            continue
        feedback = list(validate(program))
        if not feedback:
            return program, attempt
    label = backend.name if backend.model is None else f"{backend.name}:{backend.model}"
    problems = " ".join(f"({i + 1}) {cap(e)}" for i, e in enumerate(feedback[:MAX_SHOWN_PROBLEMS]))
    if len(feedback) > MAX_SHOWN_PROBLEMS:
        problems += f" (and {len(feedback) - MAX_SHOWN_PROBLEMS} more)."
    instruction = cap(request.instruction.strip())
    if limit < max_attempts:
        raise PlanError(
            f"The {label} planner's answer for '{instruction}' is not usable, and it cannot revise "
            f"an answer from feedback, so it was asked once; the answer's problems: {problems}"
        )
    raise PlanError(
        f"The {label} planner gave no usable program for '{instruction}' after {limit} "
        f"attempt{'s' if limit != 1 else ''}; the last answer's problems: {problems}"
    )
