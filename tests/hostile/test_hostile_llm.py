"""A misbehaving OpenAI-compatible server behind `hoigen plan --llm openai:MODEL`: every bad
answer is one sentence naming the server, the overall deadline holds against silence and slow
drips, and the API key never reaches the console or a written file."""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest
from hostile import PROGRAM, SECRET, assert_no_secret, assert_refused

DEADLINE_S = 2.0  # --llm-timeout of the cases that hang


def _completion(content) -> dict:
    return {"id": "c1", "object": "chat.completion", "created": 0, "model": "m",
            "choices": [{"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": content}}]}


class Server:
    """Answers every POST with `reply(handler)`; counts requests."""

    def __init__(self, reply):
        self.requests = 0
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_POST(self):
                self.rfile.read(int(self.headers.get("Content-Length", 0)))
                outer.requests += 1
                try:
                    reply(self)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


def send(handler, status: int, body: bytes, content_type="application/json", length: int | None = None):
    handler.send_response(status)
    handler.send_header("Content-Type", content_type)
    handler.send_header("Content-Length", str(len(body) if length is None else length))
    handler.end_headers()
    handler.wfile.write(body)
    handler.wfile.flush()


def json_reply(status, payload):
    return lambda h: send(h, status, json.dumps(payload).encode())


def _silent(handler):
    time.sleep(DEADLINE_S * 3)


def _drip(handler):
    body = json.dumps(_completion(json.dumps(PROGRAM))).encode()
    handler.send_response(200)
    handler.send_header("Content-Type", "application/json")
    handler.send_header("Content-Length", str(len(body)))
    handler.end_headers()
    for i in range(len(body)):
        handler.wfile.write(body[i:i + 1])
        handler.wfile.flush()
        time.sleep(0.5)
        if i > 20:  # long enough past the deadline; then stop
            return


def send_gzip_garbage(handler):
    handler.send_response(200)
    handler.send_header("Content-Type", "application/json")
    handler.send_header("Content-Encoding", "gzip")
    body = b"\x1f\x8b\x08 not gzip at all"
    handler.send_header("Content-Length", str(len(body)))
    handler.end_headers()
    handler.wfile.write(body)


def _truncated(handler):
    send(handler, 200, b'{"id": "c1", "choi', length=500)
    handler.close_connection = True


# (id, reply, needle, extra options)
BAD_SERVERS = [
    ("html_page", lambda h: send(h, 200, b"<html><body>502 Bad Gateway</body></html>", "text/html"), "web page", []),
    ("plain_text_body", lambda h: send(h, 200, b"hello there", "text/plain"), "hello there", []),
    ("json_list", json_reply(200, [1, 2, 3]), "instead of a chat completion", []),
    ("wrong_schema", json_reply(200, {"choices": [{"message": 5}]}), "instead of a chat completion", []),
    ("content_number", json_reply(200, _completion(12)), "instead of a chat completion", []),
    ("answer_not_json", json_reply(200, _completion("I would move the box.")), "not valid JSON", []),
    ("answer_empty", json_reply(200, _completion("")), "empty", []),
    ("answer_wrong_fields", json_reply(200, _completion(json.dumps({"moves": []}))), "wrong fields", []),
    ("answer_unknown_object", json_reply(200, _completion(json.dumps(
        {**PROGRAM, "relations": [{**PROGRAM["relations"][0], "object": "unicorn"}]}))), "unicorn", []),
    ("key_as_object_name", json_reply(200, _completion(json.dumps(
        {**PROGRAM, "relations": [{**PROGRAM["relations"][0], "object": SECRET}]}))), "***", []),
    ("unauthorized_echoing_key", json_reply(401, {"error": {"message": f"bad key {SECRET}"}}), "API key", []),
    ("forbidden", json_reply(403, {"error": {"message": "no"}}), "403", []),
    ("not_found", json_reply(404, {"error": {"message": "no such model"}}), "404", []),
    ("bad_request_echoing_key", json_reply(400, {"error": {"message": f"nope {SECRET}"}}), "HTTP 400", []),
    ("server_error_forever", json_reply(500, {"error": {"message": "down"}}), "HTTP 500", ["--llm-timeout", "2.5"]),
    ("truncated_body", _truncated, "before its answer was complete", ["--llm-timeout", "2.5"]),
    ("never_answers", _silent, "gave no answer", ["--llm-timeout", str(DEADLINE_S)]),
    ("slow_drip", _drip, "gave no answer", ["--llm-timeout", str(DEADLINE_S)]),
    ("malformed_json", lambda h: send(h, 200, b'{"choices": ['), "malformed JSON", []),
    ("gzip_garbage", lambda h: send_gzip_garbage(h), "could not be decoded", ["--llm-timeout", "2.5"]),
    ("rate_limited_forever", json_reply(429, {"error": {"message": f"slow down {SECRET}"}}), "HTTP 429",
     ["--llm-timeout", "2.5"]),
]


@pytest.fixture
def server():
    made = []

    def start(reply):
        made.append(Server(reply))
        return made[-1]

    yield start
    for s in made:
        s.close()


@pytest.mark.parametrize("label, reply, needle, extra", BAD_SERVERS, ids=[c[0] for c in BAD_SERVERS])
def test_misbehaving_server_is_one_sentence(cli, case, server, label, reply, needle, extra):
    srv = server(reply)
    before = case.before()
    t0 = time.monotonic()
    res = cli("plan", "--scene", case.scene, "--instruction", "put the box by the shelf", "--llm", "openai:m",
              "--llm-base-url", srv.url, "--out", case.root / "out", *extra)
    elapsed = time.monotonic() - t0
    message = assert_refused(res, case.root, before, needle)
    assert "127.0.0.1" in message or needle in ("***", "unicorn", "not valid JSON", "empty", "wrong fields")
    if extra:  # the deadline holds: well under the 60 s x 4 tries of a read timeout alone
        assert elapsed < DEADLINE_S + 5.0, elapsed


def test_key_echoed_in_reasoning_is_redacted_everywhere(cli, case, server):
    answer = {**PROGRAM, "reasoning": f"Using key {SECRET} I decided the box goes west."}
    srv = server(json_reply(200, _completion(json.dumps(answer))))
    res = cli("plan", "--scene", case.scene, "--instruction", "put the box by the shelf", "--llm", "openai:m",
              "--llm-base-url", srv.url, "--out", case.root / "out")
    assert res.code == 0, res.err
    assert SECRET not in res.out + res.err
    doc = json.loads((case.root / "out" / "plan.json").read_text())
    assert doc["reasoning"] == "Using key *** I decided the box goes west."
    assert_no_secret(case.root / "out")


def test_key_in_the_instruction_is_redacted_in_the_plan(cli, case):
    res = cli("plan", "--scene", case.scene, "--instruction", f"put the box by the shelf {SECRET}",
              "--llm", f"replay:{case.program}", "--out", case.root / "out")
    assert res.code == 0, res.err
    assert SECRET not in res.out + res.err
    assert json.loads((case.root / "out" / "plan.json").read_text())["instruction"].endswith("shelf ***")
    assert_no_secret(case.root / "out")


@pytest.mark.parametrize("value", ["0", "-3", "nan", "soon"])
def test_bad_llm_timeout(cli, case, value):
    before = case.before()
    res = cli("plan", "--scene", case.scene, "--instruction", "x", "--llm", f"replay:{case.program}",
              "--out", case.root / "out", "--llm-timeout", value)
    assert_refused(res, case.root, before, "--llm-timeout")


def test_unreachable_server(cli, case):
    srv = Server(lambda h: None)
    url = srv.url
    srv.close()  # nothing listens there now
    before = case.before()
    res = cli("plan", "--scene", case.scene, "--instruction", "x", "--llm", "openai:m", "--llm-base-url", url,
              "--out", case.root / "out", "--llm-timeout", "3")
    assert_refused(res, case.root, before, "127.0.0.1")
