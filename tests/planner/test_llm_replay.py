"""`--llm replay:FILE`: one program, a list replayed across attempts, raw answers, missing files."""

from __future__ import annotations

import json

import pytest

from hoigen.errors import PlanError
from hoigen.planner.llm import PlannerRequest, ask, make_backend
from hoigen.planner.llm.replay import ReplayBackend
from hoigen.planner.relations import RelationProgram, validate_program
from hoigen.scene import parse_scene

SCENE = {
    "name": "office",
    "room": {"size": [6.0, 5.0]},
    "human": {"position": [0.8, 0.8], "yaw": 90},
    "objects": [
        {"name": "desk", "category": "desk", "position": [1.5, 2.0, 0.0], "yaw": 0},
        {"name": "monitor", "category": "monitor", "position": [4.5, 1.0, 0.0], "yaw": 30},
        {"name": "chair", "category": "wood_chair", "position": [4.0, 3.0, 0.0], "yaw": 0},
    ],
}


def program(obj="monitor"):
    return {
        "reasoning": "",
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


@pytest.fixture(scope="module")
def request_():
    return PlannerRequest(parse_scene(json.loads(json.dumps(SCENE))), "put the monitor on the desk")


def validator(req):
    return lambda prog: validate_program(prog, req.scene)


def test_single_program(tmp_path, request_):
    path = tmp_path / "program.json"
    path.write_text(json.dumps(program()))
    backend = make_backend(f"replay:{path}")
    assert backend.name == "replay" and backend.model is None
    prog, attempts = ask(backend, request_, validator(request_))
    assert isinstance(prog, RelationProgram) and attempts == 1
    assert prog.relations[0].object == "monitor"


def test_list_is_replayed_in_order_across_attempts(tmp_path, request_):
    path = tmp_path / "answers.json"
    path.write_text(json.dumps([program("moniter"), program()]))
    backend = ReplayBackend(path)
    prog, attempts = ask(backend, request_, validator(request_))
    assert attempts == 2 and prog.relations[0].object == "monitor"


def test_all_invalid_reports_the_last_errors(tmp_path, request_):
    path = tmp_path / "answers.json"
    path.write_text(json.dumps([program("moniter"), program("lampp")]))
    with pytest.raises(PlanError) as err:
        ask(ReplayBackend(path), request_, validator(request_))
    msg = str(err.value)
    assert "replay planner" in msg and "after 3 attempts" in msg and "'lampp'" in msg


def test_a_single_answer_is_not_asked_again(tmp_path, request_):
    path = tmp_path / "program.json"
    path.write_text(json.dumps(program("lampp")))
    backend = ReplayBackend(path)
    with pytest.raises(PlanError) as err:
        ask(backend, request_, validator(request_))
    msg = str(err.value)
    assert backend.calls == 1 and "asked once" in msg and "attempts" not in msg and "'lampp'" in msg


def test_raw_answer_with_fences(tmp_path, request_):
    path = tmp_path / "answer.txt"
    path.write_text("Here is my plan:\n```json\n" + json.dumps(program()) + "\n```\n")
    prog, _ = ask(ReplayBackend(path), request_, validator(request_))
    assert prog.plan[0].object == "monitor"


def test_missing_file(tmp_path):
    with pytest.raises(PlanError, match="does not exist"):
        make_backend(f"replay:{tmp_path / 'nope.json'}")
