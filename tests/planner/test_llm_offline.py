"""The offline planner on the example scenes: goals and explicit placements give valid programs,
nonsense is refused with a pointer to --llm, object names do not matter, and the 'placements'
mode answers like the naive direct-position baseline."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hoigen.errors import PlanError
from hoigen.planner.llm import PlannerRequest, ask, make_backend
from hoigen.planner.llm.offline import naive_placements, parse_clauses, plan_offline
from hoigen.planner.relations import PlacementProgram, validate_placements, validate_program
from hoigen.scene import CATEGORIES, load_scene, parse_scene

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def scenes():
    return {
        name: load_scene(EXAMPLES / f"{name}.json")
        for name in ("office", "living_room", "dining_room")
    }


def _movers(program):
    return {r.object for r in program.relations}


@pytest.mark.parametrize(
    "scene_name, instruction",
    [
        ("office", "set up a workspace"),
        ("living_room", "I want to do yoga in front of the TV"),
        ("dining_room", "set the table for dinner"),
    ],
)
def test_goals_give_valid_programs(scenes, scene_name, instruction):
    scene = scenes[scene_name]
    program = plan_offline(scene, instruction)
    assert validate_program(program, scene) == []
    static = {o.name for o in scene.objects if o.static}
    assert _movers(program) and not (_movers(program) & static)
    assert [item.object for item in program.plan] and {i.object for i in program.plan} == _movers(
        program
    )
    for item in program.plan:
        assert item.action.startswith("lift the ") and "put down the" in item.action


def test_yoga_lays_the_mat_in_front_of_the_tv(scenes):
    program = plan_offline(scenes["living_room"], "I want to do yoga in front of the TV")
    described = {r.describe() for r in program.relations}
    assert "facing(yoga_mat, tv)" in described
    assert any(d.startswith("adjacent(yoga_mat, tv, front") for d in described)


@pytest.mark.parametrize(
    "scene_name, instruction, expected",
    [
        ("office", "put the moving box next to the door", {"adjacent(moving_box, door"}),
        (
            "living_room",
            "place the yoga mat 1 m in front of the tv and face it to the tv",
            {"adjacent(yoga_mat, tv, front, 1)", "facing(yoga_mat, tv)"},
        ),
        (
            "dining_room",
            "put the plate box on the sideboard, then move the trash can 50 cm north of "
            "the sideboard",
            {"on(plate_box, sideboard)", "adjacent(trash_can, sideboard, north, 0.5)"},
        ),
    ],
)
def test_explicit_placements(scenes, scene_name, instruction, expected):
    scene = scenes[scene_name]
    program = plan_offline(scene, instruction)
    assert validate_program(program, scene) == []
    described = {r.describe() for r in program.relations}
    for want in expected:
        assert any(d.startswith(want) for d in described), (want, described)


def test_clause_grammar():
    clauses, rest = parse_clauses(
        "Please put the lamp and the chair next to the sofa, then turn the tv toward the sofa"
    )
    assert [(c.relation, c.obj, c.ref) for c in clauses] == [
        ("adjacent", "lamp", "sofa"),
        ("adjacent", "chair", "sofa"),
        ("facing", "tv", "sofa"),
    ]
    assert rest == []
    (c,), _ = parse_clauses("move the chair 2 feet to the north of the table")
    assert c.direction == "north" and c.distance == pytest.approx(0.6096)


def test_static_object_is_refused(scenes):
    with pytest.raises(PlanError, match="'door' is static"):
        plan_offline(scenes["office"], "turn the door toward the desk")


def test_nonsense_is_refused_with_a_pointer_to_an_llm(scenes):
    with pytest.raises(PlanError) as err:
        plan_offline(scenes["office"], "paint the ceiling purple")
    msg = str(err.value)
    assert "does not understand" in msg and "--llm openai:MODEL" in msg and "workspace" in msg


def test_offline_refusal_says_it_was_asked_once(scenes):
    """The offline planner cannot use feedback, so it is asked once and the error says so."""
    from hoigen.planner.pipeline import make_plan

    # A valid program that the solver rejects: the moving box does not fit on the file box.
    with pytest.raises(PlanError) as err:
        make_plan(scenes["office"], "put the moving box on the file box", make_backend("offline"))
    msg = str(err.value)
    assert "asked once" in msg and "cannot revise" in msg and "3 attempts" not in msg


def test_renamed_objects(scenes):
    data = json.loads((EXAMPLES / "office.json").read_text())
    for obj in data["objects"]:
        if obj["name"] == "desk":
            obj["name"] = "workbench_7"
    scene = parse_scene(data)
    program = plan_offline(scene, "set up a workspace")
    assert validate_program(program, scene) == []
    assert any(r.reference == "workbench_7" for r in program.relations)
    program = plan_offline(scene, "put the moving box next to the workbench")
    assert program.relations[0].reference == "workbench_7"


def test_placements_mode_is_the_naive_baseline(scenes):
    scene = scenes["dining_room"]
    backend = make_backend("offline")
    prog, attempts = ask(backend, PlannerRequest(scene, "set the table for dinner", "placements"))
    assert isinstance(prog, PlacementProgram) and attempts == 1
    assert validate_placements(prog, scene) == []
    for placement in prog.placements:
        assert placement.yaw % 90.0 == 0.0
    relations = plan_offline(scene, "set the table for dinner")
    naive = {p.object: p for p in naive_placements(relations, scene).placements}
    # "on": the support's default catalog height; "adjacent": centre offset = the gap.
    assert naive["plate_box"].position[2] == pytest.approx(CATEGORIES["shelf"].support_top.height_m)
    table = scene.object("table")
    rel = next(
        r for r in relations.relations if r.object == "armchair" and r.relation == "adjacent"
    )
    offset = abs(naive["armchair"].position[0] - table.position[0]) + abs(
        naive["armchair"].position[1] - table.position[1]
    )
    assert offset == pytest.approx(rel.distance)


def test_offline_backend_through_ask(scenes):
    backend = make_backend("offline")
    assert backend.name == "offline" and backend.model is None
    prog, attempts = ask(
        backend, PlannerRequest(scenes["office"], "put the moving box next to the door")
    )
    assert attempts == 1 and prog.plan[0].object == "moving_box"


# --- what people write without thinking (issue 8's list, our own examples) -------------------------


def relations_of(scene, instruction):
    program = plan_offline(scene, instruction)
    assert validate_program(program, scene) == []
    return program, {r.describe() for r in program.relations}


@pytest.mark.parametrize("verb", ["push", "slide", "move", "bring", "drag", "shove", "carry"])
def test_everyday_verbs(scenes, verb):
    _, described = relations_of(scenes["office"], f"{verb} the moving box next to the door")
    assert any(d.startswith("adjacent(moving_box, door") for d in described), described


def test_a_particle_glued_to_the_noun(scenes):
    for text in ("push the big box over to the shelf", "bring the big box back over by the shelf"):
        _, described = relations_of(scenes["office"], text)
        assert any(d.startswith("adjacent(moving_box, shelf") for d in described), described


def test_closer_to_keeps_the_side_and_shrinks_the_gap(scenes):
    from hoigen.planner.goals import ProgramBuilder, SceneIndex
    from hoigen.planner.solver import scene_bodies, solve_scene_map

    scene = scenes["office"]
    side_now, gap_now = ProgramBuilder(SceneIndex(scene)).side_of("chair", "desk")
    program, _ = relations_of(scene, "slide the chair closer to the desk")
    (rel,) = program.relations
    assert (rel.relation, rel.reference, rel.direction, rel.distance) == (
        "adjacent", "desk", side_now, 0.1)
    smap = solve_scene_map(scene, program)
    bodies = scene_bodies(scene)
    chair, desk = (bodies[n].footprint_at(smap.poses[n].xy, smap.poses[n].yaw_rad)
                   for n in ("chair", "desk"))
    assert chair.distance(desk) < gap_now and chair.distance(desk) == pytest.approx(0.1, abs=0.02)


def test_against_the_wall_and_into_the_corner(scenes):
    from hoigen.planner.solver import scene_bodies, solve_scene_map

    scene = scenes["office"]
    box = scene_bodies(scene)["moving_box"]
    # The moving box (4.2, 3.0) is nearest to the east wall; the north-east corner is the shelf's,
    # so the nearest free corner is the south-east one.
    for text, walls, bounds in (
        ("push the moving box against the wall", {"east"}, {2: 5.95}),
        ("push the moving box against the north wall", {"north"}, {3: 4.95}),
        ("drag the moving box into the corner", {"south", "east"}, {1: 0.05, 2: 5.95}),
    ):
        program, _ = relations_of(scene, text)
        assert {r.direction for r in program.relations if r.relation == "against"} == walls
        pose = solve_scene_map(scene, program).poses["moving_box"]
        got = box.footprint_at(pose.xy, pose.yaw_rad).bounds
        for k, value in bounds.items():
            assert got[k] == pytest.approx(value, abs=1e-3), (text, got)


@pytest.mark.parametrize("text, expected", [
    ("take the file box and put it on the desk", ["on(file_box, desk)"]),
    ("pick up the monitor and put it on the desk", ["on(monitor, desk)"]),
    ("grab the moving box and bring it next to the door", ["adjacent(moving_box, door"]),
])
def test_take_x_and_put_it(scenes, text, expected):
    program, described = relations_of(scenes["office"], text)
    assert len(program.relations) == len(expected)
    for want in expected:
        assert any(d.startswith(want) for d in described), described


@pytest.mark.parametrize("scene_name, text, movers", [
    ("office", "move the boxes next to the door", {"file_box", "moving_box"}),
    ("living_room", "put both boxes next to the sofa", {"box", "storage_bin"}),
    ("dining_room", "push all the chairs closer to the table",
     {"chair_south_1", "chair_south_2", "chair_north", "armchair"}),
    ("dining_room", "move both chairs next to the sideboard",  # the two nearest it
     {"chair_south_2", "chair_north"}),
])
def test_plurals_and_quantifiers(scenes, scene_name, text, movers):
    program, _ = relations_of(scenes[scene_name], text)
    assert {r.object for r in program.relations} == movers


def test_a_taken_side_is_replaced_by_a_free_one_with_a_note(tmp_path):
    from hoigen.planner.pipeline import plan_scene

    scene = {
        "name": "blocked", "room": {"size": [6.0, 6.0]}, "human": {"position": [0.5, 0.5]},
        "objects": [
            {"name": "desk", "category": "desk", "position": [3.0, 3.0, 0.0], "yaw": 0},
            {"name": "bench", "category": "crate", "size": [1.6, 0.4, 0.5],
             "position": [3.0, 3.7, 0.0], "static": True},  # along the desk's whole front (north)
            {"name": "chair", "category": "wood_chair", "position": [1.0, 1.5, 0.0]},
        ],
    }
    path = tmp_path / "blocked.json"
    path.write_text(json.dumps(scene))
    program, described = relations_of(load_scene(path), "put the chair in front of the desk")
    # The chair stands south-west of the desk: of the two sides beside the front, left (west)
    # is the nearer.
    assert described == {"adjacent(chair, desk, left, 0.2)"}
    assert program.notes == ["The front side of 'desk' is taken, so 'chair' goes to its left side."]
    doc = json.loads(plan_scene(path, "put the chair in front of the desk", out_dir=tmp_path / "p")
                     .read_text())
    assert program.notes[0] in doc["notes"]
    # A free side is used as asked, without a note.
    program, described = relations_of(load_scene(path), "put the chair behind the desk")
    assert described == {"adjacent(chair, desk, behind, 0.2)"} and program.notes == []


def test_a_box_standing_on_a_mat_comes_off_it_before_the_mat_moves():
    """The bedroom's big box stands on the floor over the yoga mat (the mat is 6 mm thick): moving
    the mat first would drag it out from under the box (the carried mat went 20 cm into it).
    The box is put aside first; a mat with nothing on it (the living room's) moves alone."""
    bedroom = load_scene(EXAMPLES / "bedroom.json")
    program = plan_offline(bedroom, "put the yoga mat next to the bed")
    assert [p.object for p in program.plan] == ["big_box", "yoga_mat"]
    assert "'big_box' comes off 'yoga_mat' first." in program.reasoning
    living = load_scene(EXAMPLES / "living_room.json")
    alone = plan_offline(living, "put the yoga mat next to the sofa")
    assert [p.object for p in alone.plan] == ["yoga_mat"]
