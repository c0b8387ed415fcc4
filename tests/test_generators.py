"""The seams of synthesis: generators behind one interface and registry, the step loop outside
any generator, grasp providers the interaction asks, and errors that say whose fault it is."""

import json

import numpy as np
import pytest

from hoigen.body.skeleton import default_body
from hoigen.clip import Clip
from hoigen.errors import HoigenError, NoGraspError, PlanError, SynthesisError
from hoigen.geometry.rotations import rot_z
from hoigen.grasp import GRASP_PROVIDERS, make_grasp_provider
from hoigen.io.plan import parse_plan
from hoigen.scene import parse_scene
from hoigen.synthesis import GENERATORS, generate, make_generator, synthesize

SCENE = {
    "name": "seams", "room": {"size": [5.0, 4.0]}, "human": {"position": [0.7, 0.7], "yaw": 0},
    "objects": [
        {"name": "box", "category": "small_box", "position": [1.5, 2.9, 0.0], "yaw": 0},
        {"name": "bin", "category": "plastic_box", "position": [4.0, 1.0, 0.0], "yaw": 0},
        {"name": "table", "category": "small_table", "position": [3.6, 2.8, 0.0], "yaw": 0},
    ],
}


def step(obj, start, goal, yaw=0.0, **paths):
    return {"object": obj, "action": f"lift the {obj}, move the {obj}, put down the {obj}",
            "start": {"position": start, "yaw": 0.0}, "goal": {"position": goal, "yaw": yaw}, **paths}


PLAN = {
    "instruction": "move the box twice and the bin", "scene": "seams", "relations": [], "scene_map": [],
    "steps": [step("box", [1.5, 2.9, 0.0], [2.5, 1.5, 0.0], 90.0), step("bin", [4.0, 1.0, 0.0], [4.0, 2.0, 0.0]),
              step("box", [2.5, 1.5, 0.0], [1.0, 2.0, 0.0], 180.0)],
    "llm": {"backend": "replay", "model": None, "attempts": 1},
}


def standing(body, xy, n):
    from hoigen.procedural.posture import standing_state

    s = standing_state(body, np.asarray(xy, float), 0.0)
    rep = lambda a: np.repeat(a, n, axis=0)  # noqa: E731
    return Clip(rep(s.trans), rep(s.root_orient), rep(s.pose_body), rep(s.pose_hand), rep(s.contacts))


class Slide:
    """A test generator with known frame counts: it stands still for the navigation (6 frames)
    and slides the object from its pose now to the goal over the interaction (11 frames),
    both hands on it from frame 2 to frame 8."""

    name = "slide"

    def __init__(self, scene, body, seed=0):
        self.scene, self.body, self.seen_starts = scene, body, []

    def start(self):
        return standing(self.body, self.scene.human.position, 1)

    def approach(self, state, task):
        return "grip"

    def navigate(self, state, task, approach):
        assert approach == "grip"
        return standing(self.body, state.trans[-1, :2], 6)

    def interact(self, state, task, approach):
        self.seen_starts.append((task.object, task.start_t.copy()))
        clip = standing(self.body, state.trans[-1, :2], 11)
        w = np.linspace(0.0, 1.0, 11)[:, None]
        clip.objects[task.object] = (task.start_t + w * (task.goal_t - task.start_t),
                                     np.asarray(rot_z(task.start_yaw + w[:, 0] * (task.goal_yaw - task.start_yaw))))

        class Result:
            pass

        r = Result()
        r.clip, r.contact, r.grasp_style = clip, {"left": (2, 9), "right": (2, 9)}, "two_hand"
        return r

    def meta(self):
        return {"test": True}


@pytest.fixture
def scene():
    return parse_scene(json.loads(json.dumps(SCENE)))


@pytest.fixture
def slide(monkeypatch):
    made = []

    def factory(scene, body, seed=0):
        made.append(Slide(scene, body, seed))
        return made[-1]

    monkeypatch.setitem(GENERATORS, "slide", factory)
    return made


def test_the_step_loop_tiles_segments_and_carries_object_poses(scene, slide):
    motion, timings = generate(parse_plan(PLAN), scene, default_body(), generator="slide")
    gen = slide[0]
    # 1 start frame + 3 steps x (5 + 10) new frames
    assert motion.num_frames == 1 + 3 * 15 and len(timings["steps_s"]) == 3
    frames = [s["frames"] for s in motion.segments]
    assert frames == [[0, 6], [6, 16], [16, 21], [21, 31], [31, 36], [36, 46]]
    inter = motion.segments[1]
    # contact from the interaction's frame 2 (motion frame 5 + 2) to 9 (exclusive)
    assert inter["contact_phases"]["left"] == {"pre_contact": [6, 7], "contact": [7, 14], "post_contact": [14, 16]}
    assert inter["grasp"] == "two_hand" and inter["action"].startswith("lift the box")
    # the third step starts where the first left the box, not where the scene had it
    assert [n for n, _ in gen.seen_starts] == ["box", "bin", "box"]
    np.testing.assert_allclose(gen.seen_starts[2][1], [2.5, 1.5, 0.0])
    box, bin_, table = (motion.object_names.index(n) for n in ("box", "bin", "table"))
    np.testing.assert_allclose(motion.object_trans[box, 16:31], np.broadcast_to([2.5, 1.5, 0.0], (15, 3)), atol=1e-6)
    np.testing.assert_allclose(motion.object_trans[box, -1], [1.0, 2.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(motion.object_trans[table], np.broadcast_to([3.6, 2.8, 0.0], (46, 3)), atol=1e-6)
    assert motion.meta["test"] is True


def test_unknown_generator_names_the_available_ones(scene):
    with pytest.raises(HoigenError, match="choose one of procedural"):
        make_generator("diffusion-that-is-not-there", scene, default_body())


def test_plan_problems_are_plan_errors_and_generator_bugs_are_not(scene, slide, monkeypatch):
    bad = json.loads(json.dumps(PLAN))
    bad["steps"][0]["object"] = "sofa"
    with pytest.raises(PlanError, match="'sofa', which is not in the scene"):
        generate(parse_plan(bad), scene, default_body(), generator="slide")

    def broken(self, state, task, approach):
        raise ValueError("an index went wrong")

    monkeypatch.setattr(Slide, "interact", broken)
    with pytest.raises(ValueError, match="an index went wrong") as err:
        generate(parse_plan(PLAN), scene, default_body(), generator="slide")
    assert not isinstance(err.value, HoigenError)


ONE_STEP = dict(PLAN, steps=[step("box", [1.5, 2.9, 0.0], [2.5, 1.5, 0.0], 90.0)])


def test_the_interaction_asks_the_grasp_provider(scene, monkeypatch):
    from hoigen.procedural.generator import ProceduralGenerator

    calls = []

    class Counting:
        name = "counting"

        def grasp(self, body, request):
            calls.append(request.toward_local_xy.copy())
            return make_grasp_provider("rule").grasp(body, request)

    monkeypatch.setitem(GRASP_PROVIDERS, "counting", Counting)
    monkeypatch.setitem(GENERATORS, "procedural-counting",
                        lambda scene, body, seed=0: ProceduralGenerator(scene, body, seed, grasp_provider="counting"))
    motion, _ = generate(parse_plan(ONE_STEP), scene, default_body(), generator="procedural-counting")
    assert calls and motion.meta["grasp_provider"] == "counting"
    assert motion.segments[1]["grasp"] == "two_hand"


def test_an_object_no_hand_can_hold_is_a_synthesis_error(scene, monkeypatch):
    from hoigen.procedural.generator import ProceduralGenerator

    class Never:
        name = "never"

        def grasp(self, body, request):
            raise NoGraspError("no face can be held")

    monkeypatch.setitem(GRASP_PROVIDERS, "never", Never)
    monkeypatch.setitem(GENERATORS, "procedural-never",
                        lambda scene, body, seed=0: ProceduralGenerator(scene, body, seed, grasp_provider="never"))
    with pytest.raises(SynthesisError, match="plan step 0: the box cannot be picked up") as err:
        generate(parse_plan(ONE_STEP), scene, default_body(), generator="procedural-never")
    assert not isinstance(err.value, PlanError)
    with pytest.raises(HoigenError, match="grasp provider 'nope' is not available; choose one of rule"):
        make_grasp_provider("nope")


def test_synthesize_does_not_fall_back_to_the_default_body_when_smplx_is_asked_for(tmp_path, monkeypatch):
    (tmp_path / "scene.json").write_text(json.dumps(SCENE))
    (tmp_path / "plan.json").write_text(json.dumps(ONE_STEP))
    monkeypatch.setenv("HOIGEN_SMPLX_DIR", str(tmp_path / "no_models_here"))
    with pytest.raises(HoigenError, match="HOIGEN_SMPLX_DIR"):
        synthesize(tmp_path)
    assert not (tmp_path / "motion.npz").exists()
