"""plan.json is read through one typed model: a good plan loads with its poses, goals and paths;
a bad one is refused with one sentence naming the field."""

import json

import numpy as np
import pytest

from hoigen.errors import PlanError
from hoigen.io.plan import Plan, load_plan, plan_problems

PLAN = {
    "instruction": "move the box", "scene": "room", "relations": [{"relation": "on", "object": "box",
                                                                   "reference": "table"}],
    "scene_map": [{"object": "box", "position": [1.0, 2.0, 0.75], "yaw": 90.0}],
    "steps": [
        {"object": "box", "action": "lift the box, move the box, put down the box",
         "start": {"position": [3.0, 1.0, 0.0], "yaw": 0.0}, "goal": {"position": [1.0, 2.0, 0.75], "yaw": 90.0},
         "approach_path": [[0.5, 0.5], [2.5, 1.0]], "carry_path": [[3.0, 1.0], [2.0, 1.5], [1.0, 2.0]]},
        {"object": "box", "action": "lift the box, move the box, put down the box",
         "start": {"position": [1.0, 2.0, 0.75], "yaw": 90.0}, "goal": {"position": [4.0, 2.0, 0.0], "yaw": -90.0}},
    ],
    "llm": {"backend": "offline", "model": None, "attempts": 1, "mode": "relations"},
    "notes": ["moved the box twice"], "seed": 0, "version": 1,
}


def write(tmp_path, doc) -> "Path":  # noqa: F821
    (tmp_path / "plan.json").write_text(json.dumps(doc))
    return tmp_path


def test_a_plan_loads_with_typed_poses_goals_and_paths(tmp_path):
    plan = load_plan(write(tmp_path, PLAN))
    assert isinstance(plan, Plan) and plan.instruction == "move the box"
    step = plan.steps[0]
    np.testing.assert_array_equal(step.goal.t, [1.0, 2.0, 0.75])
    assert step.goal.yaw_rad == pytest.approx(np.pi / 2)
    assert step.path("approach").shape == (2, 2) and plan.steps[1].path("carry") is None
    # the last step that moves an object gives its goal
    assert plan.goals()["box"].position == (4.0, 2.0, 0.0)
    assert [k for k, _ in plan.paths()] == ["approach", "carry"]
    assert plan.llm.backend == "offline" and plan.notes == ["moved the box twice"]
    assert plan.model_extra["seed"] == 0  # keys beyond DESIGN §3 are kept


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["steps"][0]["goal"].update(position=[1.0, 2.0]), "steps[0].goal.position"),
    (lambda d: d["steps"][0]["goal"].update(yaw="north"), "steps[0].goal.yaw"),
    (lambda d: d["steps"][1]["start"].pop("yaw"), "steps[1].start.yaw"),
    (lambda d: d["steps"][0].update(approach_path=[[0.5, 0.5]]), "steps[0].approach_path"),
    (lambda d: d["steps"][0].update(carry_path=[[0.5, "a"], [1, 2]]), "steps[0].carry_path"),
    (lambda d: d["steps"][0].update(object=""), "steps[0].object"),
    (lambda d: d.pop("llm"), "llm"),
    (lambda d: d.update(steps={"object": "box"}), "steps"),
])
def test_a_bad_plan_is_refused_naming_the_field(tmp_path, edit, field):
    doc = json.loads(json.dumps(PLAN))
    edit(doc)
    with pytest.raises(PlanError) as err:
        load_plan(write(tmp_path, doc))
    msg = str(err.value)
    assert field in msg and "re-run `hoigen plan`" in msg and "\n" not in msg
    assert any(field in p for p in plan_problems(doc))


def test_non_finite_numbers_are_refused(tmp_path):
    text = json.dumps(PLAN).replace("0.75], \"yaw\": 90.0}, \"approach_path\"", "NaN], \"yaw\": 90.0}, \"approach_path\"")
    (tmp_path / "plan.json").write_text(text)
    with pytest.raises(PlanError, match=r"steps\[0\]\.goal\.position"):
        load_plan(tmp_path)


def test_missing_and_unreadable_plans(tmp_path):
    with pytest.raises(PlanError, match="not found; run `hoigen plan"):
        load_plan(tmp_path)
    (tmp_path / "plan.json").write_text("{not json")
    with pytest.raises(PlanError, match="could not be read"):
        load_plan(tmp_path)
    (tmp_path / "plan.json").write_text("[1, 2]")
    with pytest.raises(PlanError, match="not a JSON object"):
        load_plan(tmp_path)
    assert plan_problems(PLAN) == []
