"""`--llm openai:MODEL`: any OpenAI-compatible chat server (OpenAI, vLLM, llama.cpp, Ollama).

Asks for structured output (`response_format` json_schema, strict); a server that refuses it is
asked for `json_object`, then for plain text that `parse_program` digs the JSON out of. Timeouts,
connection failures, 429 and 5xx answers are retried with exponential backoff by our own loop
(the client's retries are off so that behaviour is deterministic). One overall deadline
(`deadline_s`, `--llm-timeout`) bounds every request, retry and backoff of a plan, including a
server that sends its answer a byte at a time. The API key never appears in messages, `repr`,
`meta` or the answers passed on (hoigen.usertext.redact).
"""

from __future__ import annotations

import os
import threading
import time

from hoigen.errors import PlanError
from hoigen.planner.llm.base import DEFAULT_DEADLINE_S, PlannerRequest, build_messages
from hoigen.planner.relations import program_schema
from hoigen.usertext import add_secret, cap, plain, redact

API_KEY_ENV = "OPENAI_API_KEY"
BASE_URL_ENV = "OPENAI_BASE_URL"
LOCAL_PLACEHOLDER_KEY = "not-needed"  # local servers accept any key, but the client wants one
DEFAULT_BACKOFF_S = 1.0
# Response formats, most structured first; a server that refuses one is asked with the next.
RESPONSE_FORMATS = ("json_schema", "json_object", "text")
_FORMAT_WORDS = ("response_format", "json_schema", "json_object", "structured output", "schema")
_ERROR_BODY_CHARS = 300
_ANSWER_ECHO_CHARS = 80  # how much of an answer that is not a chat completion a message shows


class OpenAIBackend:
    """Chat-completions client for one model; `meta` records the model and the format that worked."""

    name = "openai"
    revises = True

    def __init__(
        self,
        model: str,
        base_url: str | None = None,
        timeout_s: float = 60.0,
        max_retries: int = 3,
        backoff_s: float = DEFAULT_BACKOFF_S,
        api_key: str | None = None,
        deadline_s: float = DEFAULT_DEADLINE_S,
    ):
        from openai import OpenAI

        self.model = model
        self.base_url = base_url or os.environ.get(BASE_URL_ENV) or None
        self.timeout_s = float(timeout_s)
        self.deadline_s = float(deadline_s)
        self._deadline: float | None = None  # monotonic time, set by the first request
        self.max_retries = int(max_retries)
        self.backoff_s = float(backoff_s)
        key = api_key or os.environ.get(API_KEY_ENV) or None
        if key is None:
            if self.base_url is None:
                raise PlanError(
                    f"--llm openai:{model} needs an API key; set {API_KEY_ENV} (or point "
                    "--llm-base-url at a local OpenAI-compatible server that needs none)."
                )
            key = LOCAL_PLACEHOLDER_KEY
        add_secret(api_key)  # the environment's key is redacted anyway
        self._client = OpenAI(
            api_key=key, base_url=self.base_url, timeout=self.timeout_s, max_retries=0
        )
        self._format_index = 0
        self.calls = 0

    # -- public ---------------------------------------------------------------------------------

    @property
    def response_format(self) -> str:
        """The response format the next request will use ('json_schema', 'json_object', 'text')."""
        return RESPONSE_FORMATS[self._format_index]

    @property
    def meta(self) -> dict:
        return {
            "backend": self.name,
            "model": self.model,
            "base_url": self._where(),
            "response_format": self.response_format,
        }

    def __repr__(self) -> str:
        return f"OpenAIBackend(model={self.model!r}, base_url={self._where()!r})"

    def propose(self, request: PlannerRequest, feedback: list[str]) -> str:
        messages = build_messages(request, feedback)
        self.calls += 1
        while True:
            try:
                return self._complete(messages, request.mode)
            except _FormatRefused as refused:
                if self._format_index + 1 >= len(RESPONSE_FORMATS):
                    raise PlanError(
                        f"The server at {self._where()} rejected the request for model "
                        f"'{self.model}' even without a response format: {refused.detail.rstrip('.')}."
                    ) from None
                self._format_index += 1

    # -- internals ------------------------------------------------------------------------------

    def _where(self) -> str:
        return self.base_url or "https://api.openai.com/v1"

    def _scrub(self, text: str) -> str:
        return redact(text)

    def _remaining(self) -> float:
        """Seconds left before the overall deadline (which starts with the first request)."""
        if self._deadline is None:
            self._deadline = time.monotonic() + self.deadline_s
        return self._deadline - time.monotonic()

    def _deadline_error(self, last_problem: str = "") -> PlanError:
        last = f" (on the last try it {last_problem})" if last_problem else ""
        return PlanError(
            f"The server at {self._where()} gave no answer for model '{self.model}' within the "
            f"{self.deadline_s:g} s allowed{last}; check that it is running and reachable, or allow longer with "
            "--llm-timeout SECONDS."
        )

    def _create(self, kwargs: dict, remaining_s: float):
        """One chat-completions request, abandoned when the overall deadline passes (a read
        timeout alone never fires on a server that sends a byte now and then)."""
        box: dict = {}

        def work() -> None:
            try:
                box["value"] = self._client.chat.completions.create(
                    timeout=min(self.timeout_s, remaining_s), **kwargs)
            except BaseException as err:  # noqa: BLE001 - handed to the caller's thread
                box["error"] = err

        worker = threading.Thread(target=work, name="hoigen-llm-request", daemon=True)
        worker.start()
        worker.join(remaining_s)
        if worker.is_alive():
            raise self._deadline_error()
        if "error" in box:
            raise box["error"]
        return box["value"]

    def _format_argument(self, mode: str) -> dict | None:
        fmt = self.response_format
        if fmt == "json_schema":
            name = "relation_program" if mode == "relations" else "placement_program"
            return {
                "type": "json_schema",
                "json_schema": {"name": name, "schema": program_schema(mode), "strict": True},
            }
        if fmt == "json_object":
            return {"type": "json_object"}
        return None

    def _complete(self, messages: list[dict], mode: str) -> str:
        import openai

        kwargs: dict = {"model": self.model, "messages": messages}
        response_format = self._format_argument(mode)
        if response_format is not None:
            kwargs["response_format"] = response_format
        tries = self.max_retries + 1
        last_problem = ""
        for attempt in range(tries):
            if attempt:
                pause = self.backoff_s * 2 ** (attempt - 1)
                if self._remaining() <= pause:
                    raise self._deadline_error(last_problem)
                time.sleep(pause)
            remaining = self._remaining()
            if remaining <= 0:
                raise self._deadline_error(last_problem)
            try:
                completion = self._create(kwargs, remaining)
            except openai.APITimeoutError:
                last_problem = f"timed out after {min(self.timeout_s, remaining):g} s"
                continue
            except ValueError:  # the client could not parse a JSON body (cut short, malformed)
                raise PlanError(
                    f"The server at {self._where()} answered malformed JSON instead of a chat completion; "
                    "check that --llm-base-url points at its OpenAI-compatible API (usually ending in /v1)."
                ) from None
            except openai.APIConnectionError as err:
                last_problem = _connection_problem(err)
                continue
            except (openai.RateLimitError, openai.InternalServerError) as err:
                last_problem = f"answered HTTP {err.status_code}"
                continue
            except openai.AuthenticationError:
                # Some servers echo part of the key in the body: never show it.
                raise PlanError(
                    f"The server at {self._where()} rejected the API key (HTTP 401); check "
                    f"{API_KEY_ENV}."
                ) from None
            except openai.PermissionDeniedError:
                raise PlanError(
                    f"The server at {self._where()} refused access to model '{self.model}' "
                    f"(HTTP 403); check that {API_KEY_ENV} may use it."
                ) from None
            except openai.NotFoundError:
                raise PlanError(
                    f"The server at {self._where()} answered 404 for model '{self.model}'; check the "
                    "model name and that --llm-base-url ends in /v1."
                ) from None
            except openai.APIStatusError as err:
                detail = self._scrub(_error_detail(err))
                if (
                    err.status_code in (400, 422)
                    and response_format is not None
                    and any(word in detail.lower() for word in _FORMAT_WORDS)
                ):
                    raise _FormatRefused(detail) from None
                raise PlanError(
                    f"The server at {self._where()} rejected the request for model '{self.model}' "
                    f"(HTTP {err.status_code}): {detail.rstrip('.')}."
                ) from None
            return redact(self._content(completion))
        raise PlanError(
            f"The server at {self._where()} {last_problem} on all {tries} tries for model "
            f"'{self.model}'; check that it is running and reachable, or raise the timeout."
        )


    def _content(self, completion) -> str:
        """The text of the first choice ('' when the model returned nothing); PlanError when
        the server's answer is not a chat completion at all (a web page, other JSON)."""
        choices = getattr(completion, "choices", None)
        message = choices[0].message if isinstance(choices, list) and choices else None
        content = getattr(message, "content", None)
        if choices is None or (choices and not hasattr(message, "content")) or not isinstance(content, (str, type(None))):
            text = completion if isinstance(completion, str) else repr(completion)
            what = "a web page (HTML)" if text.lstrip()[:1] == "<" else f"{cap(plain(text), _ANSWER_ECHO_CHARS)!r}"
            raise PlanError(
                f"The server at {self._where()} answered {what} instead of a chat completion; check that "
                "--llm-base-url points at its OpenAI-compatible API (usually ending in /v1)."
            )
        if content:
            return content
        refusal = getattr(message, "refusal", None)  # a model that declined says why here
        return refusal if isinstance(refusal, str) else ""


class _FormatRefused(Exception):
    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


def _error_detail(err) -> str:
    """A short description of an HTTP error from the server's body."""
    body = getattr(err, "body", None)
    message = None
    if isinstance(body, dict):
        inner = body.get("error", body)
        message = inner.get("message") if isinstance(inner, dict) else str(inner)
    if not message:
        message = getattr(err, "message", None) or str(err)
    message = " ".join(str(message).split())
    return message[:_ERROR_BODY_CHARS]


def _connection_problem(err) -> str:
    """Why a request failed below HTTP: a refused connection or an answer cut short (told by
    the HTTP library's exception names, so that any vendored copy of httpx is recognised)."""
    seen, cause = set(), err.__cause__ or err.__context__
    while cause is not None and id(cause) not in seen:
        seen.add(id(cause))
        if type(cause).__name__ in ("RemoteProtocolError", "ReadError", "IncompleteRead"):
            return "closed the connection before its answer was complete"
        if type(cause).__name__ == "DecodingError":
            return "sent an answer that could not be decoded"
        cause = cause.__cause__ or cause.__context__
    return "could not be connected to"
