"""The OpenAI-compatible backend against a real HTTP server on loopback speaking
/v1/chat/completions: structured output, re-asking, timeouts, format fallback, key hygiene."""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from hoigen.errors import PlanError
from hoigen.planner.llm import PlannerRequest, ask, make_backend
from hoigen.planner.llm.openai_backend import OpenAIBackend
from hoigen.planner.relations import validate_program
from hoigen.scene import parse_scene

SECRET = "sk-test-DO-NOT-LEAK-1234567890abcdef"
MODEL = "test-model"

SCENE = {
    "name": "office",
    "room": {"size": [6.0, 5.0]},
    "human": {"position": [0.8, 0.8], "yaw": 90},
    "objects": [
        {"name": "tv", "category": "tv", "position": [3.0, 4.8, 0.0], "yaw": 180, "static": True},
        {"name": "desk", "category": "desk", "position": [1.5, 2.0, 0.0], "yaw": 0},
        {"name": "monitor", "category": "monitor", "position": [4.5, 1.0, 0.0], "yaw": 30},
        {"name": "chair", "category": "wood_chair", "position": [4.0, 3.0, 0.0], "yaw": 0},
    ],
}


def program(obj="monitor"):
    return {
        "reasoning": "The monitor goes on the desk.",
        "relations": [
            {
                "relation": "on",
                "object": obj,
                "reference": "desk",
                "direction": None,
                "distance": None,
            }
        ],
        "plan": [{"object": obj, "action": f"lift the {obj}, move the {obj}, put down the {obj}"}],
    }


def completion(content: str) -> dict:
    return {
        "id": "chatcmpl-1",
        "object": "chat.completion",
        "created": 0,
        "model": MODEL,
        "choices": [
            {
                "index": 0,
                "finish_reason": "stop",
                "message": {"role": "assistant", "content": content},
            }
        ],
        "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2},
    }


class FakeServer:
    """A scripted chat-completions server: each request takes the next (status, body, delay_s);
    the last entry repeats. Every request body and header set is recorded."""

    def __init__(self, script):
        self.script = list(script)
        self.requests: list[dict] = []
        self.headers: list[dict] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # keep test output clean
                pass

            def do_POST(self):
                length = int(self.headers.get("Content-Length", 0))
                body = json.loads(self.rfile.read(length) or b"{}")
                server.requests.append({"path": self.path, "body": body})
                server.headers.append({k.lower(): v for k, v in self.headers.items()})
                status, payload, delay = server.script[
                    min(len(server.requests), len(server.script)) - 1
                ]
                if delay:
                    time.sleep(delay)
                data = json.dumps(payload).encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout test)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def serve(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", SECRET)
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    for var in ("HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY", "http_proxy", "https_proxy", "all_proxy"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    servers = []

    def start(*script):
        server = FakeServer(script)
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.close()


@pytest.fixture(scope="module")
def request_():
    return PlannerRequest(
        scene=parse_scene(json.loads(json.dumps(SCENE))),
        instruction="put the monitor on the desk",
        mode="relations",
    )


def backend_for(server, **kwargs) -> OpenAIBackend:
    kwargs.setdefault("timeout_s", 5.0)
    kwargs.setdefault("max_retries", 2)
    return OpenAIBackend(MODEL, base_url=server.base_url, backoff_s=0.01, **kwargs)


def structural(req):
    return lambda prog: validate_program(prog, req.scene)


def test_valid_answer_with_structured_output(serve, request_):
    server = serve((200, completion(json.dumps(program())), 0))
    backend = backend_for(server)
    prog, attempts = ask(backend, request_, structural(request_))
    assert attempts == 1 and prog.relations[0].object == "monitor"
    sent = server.requests[0]
    assert sent["path"] == "/v1/chat/completions"
    assert sent["body"]["model"] == MODEL
    fmt = sent["body"]["response_format"]
    assert fmt["type"] == "json_schema" and fmt["json_schema"]["strict"] is True
    assert fmt["json_schema"]["schema"]["additionalProperties"] is False
    messages = sent["body"]["messages"]
    assert messages[0]["role"] == "system" and "adjacent" in messages[0]["content"]
    assert (
        "monitor" in messages[1]["content"]
        and "put the monitor on the desk" in messages[1]["content"]
    )
    assert backend.model == MODEL and backend.meta["model"] == MODEL


def test_invalid_then_valid_is_reasked_with_the_errors(serve, request_):
    server = serve(
        (200, completion(json.dumps(program("moniter"))), 0),
        (200, completion(json.dumps(program())), 0),
    )
    prog, attempts = ask(backend_for(server), request_, structural(request_))
    assert attempts == 2
    assert prog.relations[0].object == "monitor"
    second = server.requests[1]["body"]["messages"]
    assert len(second) == 3 and second[-1]["role"] == "user"
    assert (
        "'moniter'" in second[-1]["content"] and "did you mean 'monitor'" in second[-1]["content"]
    )


def test_always_invalid_raises_after_three_attempts(serve, request_):
    server = serve((200, completion("I cannot help with that."), 0))
    with pytest.raises(PlanError) as err:
        ask(backend_for(server), request_, structural(request_))
    assert len(server.requests) == 3
    assert "after 3 attempts" in str(err.value) and "not valid JSON" in str(err.value)


def test_timeout_is_retried_then_reported(serve, request_):
    server = serve((200, completion(json.dumps(program())), 3.0))
    backend = backend_for(server, timeout_s=0.3, max_retries=2)
    start = time.monotonic()
    with pytest.raises(PlanError) as err:
        backend.propose(request_, [])
    elapsed = time.monotonic() - start
    assert len(server.requests) == 3  # one try and two retries
    assert "timed out" in str(err.value) and "3 tries" in str(err.value)
    assert elapsed < 10.0


def test_server_error_is_retried(serve, request_):
    server = serve(
        (503, {"error": {"message": "overloaded"}}, 0), (200, completion(json.dumps(program())), 0)
    )
    text = backend_for(server).propose(request_, [])
    assert json.loads(text)["relations"][0]["object"] == "monitor"
    assert len(server.requests) == 2


def test_refused_json_schema_falls_back_to_json_object(serve, request_):
    refusal = {
        "error": {
            "message": "response_format of type 'json_schema' is not supported",
            "type": "invalid_request_error",
        }
    }
    server = serve((400, refusal, 0), (200, completion(json.dumps(program())), 0))
    backend = backend_for(server)
    prog, attempts = ask(backend, request_, structural(request_))
    assert attempts == 1
    assert server.requests[0]["body"]["response_format"]["type"] == "json_schema"
    assert server.requests[1]["body"]["response_format"] == {"type": "json_object"}
    assert backend.response_format == "json_object"


def test_refused_json_object_falls_back_to_plain_text(serve, request_):
    refusal = {"error": {"message": "Unsupported parameter: response_format"}}
    fenced = "Here you go:\n```json\n" + json.dumps(program()) + "\n```"
    server = serve((400, refusal, 0), (400, refusal, 0), (200, completion(fenced), 0))
    prog, _ = ask(backend_for(server), request_, structural(request_))
    assert prog.relations[0].reference == "desk"
    assert "response_format" not in server.requests[2]["body"]


def test_api_key_never_leaks(serve, request_):
    echo = {
        "error": {
            "message": f"Incorrect API key provided: {SECRET}",
            "type": "invalid_request_error",
        }
    }
    server = serve((401, echo, 0))
    backend = backend_for(server)
    assert server.requests == []
    with pytest.raises(PlanError) as err:
        backend.propose(request_, [])
    assert (
        server.headers[0]["authorization"] == f"Bearer {SECRET}"
    )  # it was sent, only to the server
    assert "OPENAI_API_KEY" in str(err.value)
    for text in (str(err.value), repr(err.value), repr(backend), json.dumps(backend.meta)):
        assert SECRET not in text and SECRET[-12:] not in text

    bad_request = {"error": {"message": f"model not allowed for key {SECRET}"}}
    server = serve((400, bad_request, 0))
    with pytest.raises(PlanError) as err:
        backend_for(server).propose(request_, [])
    assert SECRET not in str(err.value) and "HTTP 400" in str(err.value)


def test_missing_key_without_base_url(monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    with pytest.raises(PlanError, match="OPENAI_API_KEY"):
        make_backend("openai:gpt-4o")


def test_local_server_needs_no_key(serve, monkeypatch, request_):
    monkeypatch.delenv("OPENAI_API_KEY")
    server = serve((200, completion(json.dumps(program())), 0))
    backend = make_backend(f"openai:{MODEL}", base_url=server.base_url)
    assert backend.name == "openai" and backend.model == MODEL
    assert json.loads(backend.propose(request_, []))["plan"][0]["object"] == "monitor"


def test_unknown_backend_spec():
    with pytest.raises(PlanError, match="offline"):
        make_backend("claude:opus")
    with pytest.raises(PlanError, match="model name"):
        make_backend("openai:")
