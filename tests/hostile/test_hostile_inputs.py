"""Hostile inputs for every command, generated from a few good ones: each must be refused with
exit code 2 and one sentence naming the problem, no traceback, nothing written, no secret."""

from __future__ import annotations

import copy
import json
import zipfile

import numpy as np
import pytest
from hostile import PROGRAM, SCENE, assert_refused, write_json

# --- scene files ---------------------------------------------------------------------------------


def _scene(**changes):
    s = copy.deepcopy(SCENE)
    for path, value in changes.items():
        keys = path.split("__")
        target = s
        for k in keys[:-1]:
            target = target[int(k)] if k.isdigit() else target[k]
        last = keys[-1]
        if value is _DROP:
            del target[int(last) if last.isdigit() else last]
        else:
            target[int(last) if last.isdigit() else last] = value
    return s


_DROP = object()

# (id, file text or data, what the message must name)
BAD_SCENES = [
    ("not_json", "{not json", "JSON"),
    ("empty_file", "", "JSON"),
    ("truncated", json.dumps(SCENE)[:40], "JSON"),
    ("list", [1, 2, 3], "JSON object"),
    ("string", '"scene"', "JSON object"),
    ("null", "null", "JSON object"),
    ("deep_nesting", "[" * 100000 + "]" * 100000, "nested too deeply"),
    ("deep_nesting_in_object", '{"name": ' + "[" * 50000 + "]" * 50000 + "}", "nested too deeply"),
    ("huge_integer", '{"name": "x", "room": {"size": [' + "9" * 5000 + ', 3]}}', "too many digits"),
    ("nan_token", json.dumps(SCENE).replace("4.0", "NaN", 1), "size"),
    ("infinity_token", json.dumps(SCENE).replace("4.0", "Infinity", 1), "size"),
    ("room_missing", _scene(room=_DROP), "room"),
    ("room_list", _scene(room=[4, 3]), "room"),
    ("room_size_negative", _scene(room__size=[-4.0, 3.0]), "[x, y]"),
    ("room_size_zero", _scene(room__size=[0, 3.0]), "[x, y]"),
    ("room_size_text", _scene(room__size=["4", "3"]), "size"),
    ("room_size_three", _scene(room__size=[4, 3, 2]), "size"),
    ("room_size_bool", _scene(room__size=[True, 3]), "size"),
    ("room_2km", _scene(room__size=[2000.0, 3.0]), "at most 50 m"),
    ("room_1e300", _scene(room__size=[1e300, 1e300]), "at most 50 m"),
    ("room_polygon_two_points", _scene(room={"polygon": [[0, 0], [1, 1]]}), "polygon"),
    ("room_polygon_bowtie", _scene(room={"polygon": [[0, 0], [4, 3], [4, 0], [0, 3]]}), "polygon"),
    ("room_polygon_huge", _scene(room={"polygon": [[0, 0], [900, 0], [900, 900], [0, 900]]}), "at most 50 m"),
    ("room_both", _scene(room={"size": [4, 3], "polygon": [[0, 0], [4, 0], [4, 3]]}), "exactly one"),
    ("human_missing", _scene(human=_DROP), "human"),
    ("human_outside", _scene(human__position=[9.0, 9.0]), "human"),
    ("human_in_object", _scene(human__position=[1.8, 1.2]), "human"),
    ("human_position_text", _scene(human__position=["a", "b"]), "position"),
    ("human_yaw_text", _scene(human__yaw="north"), "yaw"),
    ("objects_not_list", _scene(objects={"box": 1}), "objects"),
    ("object_not_object", _scene(objects__0=5), "objects[0]"),
    ("object_name_empty", _scene(objects__2__name=""), "name"),
    ("object_name_number", _scene(objects__2__name=7), "name"),
    ("object_duplicate_names", _scene(objects__1__name="box"), "box"),
    ("object_unknown_category", _scene(objects__2__category="spaceship"), "spaceship"),
    ("object_category_typo", _scene(objects__2__category="smal_box"), "small_box"),
    ("object_position_two", _scene(objects__2__position=[1.0, 1.0]), "position"),
    ("object_position_text", _scene(objects__2__position=["1.8", "1.2", "0"]), "position"),
    ("object_position_null", _scene(objects__2__position=None), "position"),
    ("object_outside_room", _scene(objects__2__position=[9.0, 1.2, 0.0]), "box"),
    ("object_far_away", _scene(objects__2__position=[1e300, 1.2, 0.0]), "box"),
    ("object_below_floor", _scene(objects__2__position=[1.8, 1.2, -0.5]), "box"),
    ("object_floating", _scene(objects__2__position=[1.8, 1.2, 1.5]), "box"),
    ("object_overlap", _scene(objects__2__position=[2.8, 0.6, 0.0]), "box"),
    ("object_size_negative", _scene(objects__2__size=[-0.3, 0.3, 0.3]), "size"),
    ("object_size_zero", _scene(objects__2__size=[0.3, 0.0, 0.3]), "size"),
    ("object_size_text", _scene(objects__2__size="big"), "size"),
    ("object_yaw_text", _scene(objects__2__yaw="east"), "yaw"),
    ("object_static_text", _scene(objects__2__static="yes"), "static"),
    ("object_unknown_field", _scene(objects__2__colour="red"), "colour"),
    ("object_mass_negative", _scene(objects__2__mass_kg=-3), "mass_kg"),
    ("object_front_vertical", _scene(objects__2__front=[0, 0, 1]), "front"),
    ("object_mesh_missing", _scene(objects__2__mesh="nope.obj"), "nope.obj"),
    ("object_mesh_not_mesh", _scene(objects__2__mesh="scene.json"), "mesh"),
    ("markup_in_bad_name", _scene(objects__1__name="box", objects__2__name="box"), "box"),
    ("long_category", _scene(objects__2__category="a" * 5000), "characters left out"),
    ("long_name_in_bad_entry", _scene(objects__2__name="n" * 5000, objects__2__size="big"), "size"),
]


def _write_scene(path, data):
    if isinstance(data, str):
        path.write_text(data, encoding="utf-8")
    else:
        write_json(path, data)


@pytest.mark.parametrize("command", ["check", "show"])
@pytest.mark.parametrize("label, data, needle", BAD_SCENES, ids=[c[0] for c in BAD_SCENES])
def test_bad_scene_is_refused(cli, case, command, label, data, needle):
    bad = case.root / "bad_scene.json"
    _write_scene(bad, data)
    before = case.before()
    args = ["scene", "check", bad] if command == "check" else ["scene", "show", bad, "-o", case.root / "s.png"]
    assert_refused(cli(*args), case.root, before, needle)


@pytest.mark.parametrize("encoding", ["binary", "latin-1", "utf-16"])
def test_scene_that_is_not_utf8_text(cli, case, encoding):
    bad = case.root / "bad.json"
    if encoding == "binary":
        bad.write_bytes(bytes(range(256)) * 4)
    else:
        bad.write_bytes(json.dumps({**SCENE, "name": "café"}, ensure_ascii=False).encode(encoding))
    before = case.before()
    assert_refused(cli("scene", "check", bad), case.root, before, "UTF-8")


def test_bad_scene_refused_by_plan_and_run_before_writing(cli, case):
    bad = write_json(case.root / "bad.json", _scene(room__size=[-1, 3]))
    before = case.before()
    for cmd in ("plan", "run"):
        res = cli(cmd, "--scene", bad, "--instruction", "tidy up", "--out", case.root / f"out_{cmd}")
        assert_refused(res, case.root, before, "[x, y]")


def test_scene_path_with_markup_is_shown_literally(cli, case):
    bad = case.root / "[b]odd[red]\\[i].json"
    bad.write_text("{oops")
    before = case.before()
    message = assert_refused(cli("scene", "check", bad), case.root, before, "JSON")
    assert "[b]odd[red]\\[i].json" in message


def test_names_with_markup_and_escape_codes_are_printed_inert(cli, case):
    scene = _scene(name="room[/b]\x1b[2J", objects__2__name="bo[/]x\x1b]0;pwned\x07")
    path = write_json(case.root / "odd.json", scene)
    res = cli("scene", "check", path)
    assert res.code == 0, res.err
    assert "\x1b" not in res.out and "\x07" not in res.out
    assert "bo[/]x" in res.out and "room[/b]" in res.out


# --- relation programs (--llm replay:FILE) ---------------------------------------------------------


def _program(**changes):
    p = copy.deepcopy(PROGRAM)
    for key, value in changes.items():
        if key == "relation":
            p["relations"][0].update(value)
        else:
            p[key] = value
    return p


BAD_PROGRAMS = [
    ("not_json", "this is not json at all", "not valid JSON"),
    ("empty", "", "empty"),
    ("list_of_nothing", [], "empty list"),
    ("number", "42", "not an object"),
    ("deep_nesting", "{" + '"a":{' * 30000 + "}" * 30001, "JSON"),
    ("huge_integer", '{"reasoning": "", "relations": [], "plan": [], "x": ' + "1" * 6000 + "}", "JSON"),
    ("relations_missing", {"reasoning": "r", "plan": PROGRAM["plan"]}, "relations"),
    ("relations_string", _program(relations="on the shelf"), "relations"),
    ("unknown_relation", _program(relation={"relation": "under"}), "under"),
    ("unknown_object", _program(relation={"object": "unicorn"}), "unicorn"),
    ("unknown_reference", _program(relation={"reference": "moon"}), "moon"),
    ("static_object_moved", _program(relation={"object": "shelf", "reference": "table"}), "shelf"),
    ("self_reference", _program(relation={"reference": "box"}), "box"),
    ("bad_direction", _program(relation={"direction": "up"}), "up"),
    ("negative_distance", _program(relation={"distance": -1.0}), "distance"),
    ("text_distance", _program(relation={"distance": "close"}), "distance"),
    ("huge_distance", _program(relation={"distance": 1e300}), "box"),
    ("gap_larger_than_room", _program(relation={"distance": 3.5}), "box"),
    ("plan_unknown_object", _program(plan=[{"object": "ghost", "action": "lift the ghost"}]), "ghost"),
    ("plan_not_list", _program(plan="move the box"), "plan"),
    ("extra_field", {**PROGRAM, "secret_sauce": 1}, "secret_sauce"),
    ("cycle", _program(relations=[
        {"relation": "on", "object": "box", "reference": "table"},
        {"relation": "on", "object": "table", "reference": "box"}]), "cycle"),
    ("many_relations", _program(relations=[
        {"relation": "adjacent", "object": "box", "reference": "unicorn", "direction": "west", "distance": 0.1}
    ] * 20000), "more"),
    ("key_as_object_name", _program(relation={"object": "sk-hostile-SECRET-0123456789abcdef"}), "***"),
]


@pytest.mark.parametrize("label, data, needle", BAD_PROGRAMS, ids=[c[0] for c in BAD_PROGRAMS])
def test_bad_program_is_refused(cli, case, label, data, needle):
    bad = case.root / "bad_program.json"
    if isinstance(data, str):
        bad.write_text(data, encoding="utf-8")
    else:
        write_json(bad, data)
    before = case.before()
    out = case.root / "out"
    res = cli("plan", "--scene", case.scene, "--instruction", "put the box by the shelf", "--llm",
              f"replay:{bad}", "--out", out)
    assert_refused(res, case.root, before, needle)


def test_program_file_that_cannot_be_read(cli, case):
    before = case.before()
    res = cli("plan", "--scene", case.scene, "--instruction", "x", "--llm", "replay:/proc/self/mem",
              "--out", case.root / "o")
    assert_refused(res, case.root, before, "cannot be read")


@pytest.mark.parametrize("content", [bytes(range(256)), "caf\xe9 {}".encode("latin-1")], ids=["binary", "latin1"])
def test_program_file_that_is_not_utf8(cli, case, content):
    bad = case.root / "bad_program.json"
    bad.write_bytes(content)
    before = case.before()
    res = cli("plan", "--scene", case.scene, "--instruction", "x", "--llm", f"replay:{bad}", "--out", case.root / "o")
    assert_refused(res, case.root, before, "UTF-8")


# --- plan folders (synthesize) ----------------------------------------------------------------------


def _edit_plan(case, edit):
    path = case.plan / "plan.json"
    doc = json.loads(path.read_text())
    result = edit(doc)
    path.write_text(result if isinstance(result, str) else json.dumps(doc))


def _goal(position):
    def edit(doc):
        doc["steps"][0]["goal"]["position"] = position
        doc["scene_map"][0]["position"] = position
    return edit


def _path_point(kind, index, point):
    def edit(doc):
        doc["steps"][0][f"{kind}_path"][index] = point
    return edit


def _field(key, value):
    def edit(doc):
        doc[key] = value
    return edit


def _step_field(key, value):
    def edit(doc):
        doc["steps"][0][key] = value
    return edit


BAD_PLANS = [
    ("not_json", lambda d: "{plan", "could not be read"),
    ("list", lambda d: "[]", "not a JSON object"),
    ("deep_nesting", lambda d: "[" * 100000 + "]" * 100000, "nested too deeply"),
    ("steps_missing", lambda d: d.pop("steps"), "steps"),
    ("steps_string", _field("steps", "walk"), "steps"),
    ("goal_missing", lambda d: d["steps"][0].pop("goal"), "goal"),
    ("goal_text", _step_field("goal", {"position": ["1", "2", "0"], "yaw": 0}), "goal"),
    ("goal_nan", lambda d: json.dumps(d).replace(json.dumps(d["steps"][0]["goal"]["position"]), "[NaN, 1.0, 0.0]"),
     "finite number"),
    ("goal_outside_room", _goal([9.0, 1.0, 0.0]), "outside the room"),
    ("goal_1e300", _goal([1e300, 1.0, 0.0]), "outside the room"),
    ("goal_negative_far", _goal([-50.0, -50.0, 0.0]), "outside the room"),
    ("goal_inside_table", _goal([2.8, 0.6, 0.0]), "penetrates 'table'"),
    ("goal_inside_shelf", _goal([3.3, 2.7, 0.0]), "penetrates 'shelf'"),
    ("goal_floating", _goal([1.5, 1.5, 1.2]), "neither on the floor"),
    ("goal_below_floor", _goal([1.5, 1.5, -0.4]), "neither on the floor"),
    ("approach_leaves_room", _path_point("approach", 0, [-3.0, 1.0]), "outside the room"),
    ("approach_along_the_wall", _path_point("approach", 1, [0.0, 1.0]), "from a wall"),
    ("carry_leaves_room", _path_point("carry", -1, [2.0, 7.5]), "outside the room"),
    ("path_text", _step_field("carry_path", [["a", "b"], [1, 1]]), "carry_path"),
    ("path_one_point", _step_field("carry_path", [[1, 1]]), "carry_path"),
    ("static_object_moved", _step_field("object", "shelf"), "static"),
    ("unknown_object", _step_field("object", "unicorn"), "unicorn"),
    ("start_elsewhere", _step_field("start", {"position": [0.5, 2.5, 0.0], "yaw": 0.0}), "starts"),
    ("llm_missing", lambda d: d.pop("llm"), "llm"),
    ("instruction_number", _field("instruction", 5), "instruction"),
]


@pytest.mark.parametrize("label, edit, needle", BAD_PLANS, ids=[c[0] for c in BAD_PLANS])
def test_bad_plan_is_not_synthesized(cli, case, label, edit, needle):
    _edit_plan(case, edit)
    before = case.before()
    assert_refused(cli("synthesize", case.plan), case.root, before, needle)


SCENE_CHANGES = [
    ("table_moved", lambda s: s["objects"][1].update(position=[1.0, 2.2, 0.0])),
    ("obstacle_added", lambda s: s["objects"].append(
        {"name": "crate", "category": "large_box", "position": [2.0, 2.2, 0.0], "yaw": 0})),
    ("room_smaller", lambda s: s["room"].update(size=[3.8, 3.0])),
    ("box_resized", lambda s: s["objects"][2].update(size=[0.5, 0.5, 0.5])),
]


@pytest.mark.parametrize("label, change", SCENE_CHANGES, ids=[c[0] for c in SCENE_CHANGES])
def test_plan_of_a_changed_scene_is_not_synthesized(cli, case, label, change):
    scene_path = case.plan / "scene.json"
    scene = json.loads(scene_path.read_text())
    change(scene)
    scene_path.write_text(json.dumps(scene))
    before = case.before()
    assert_refused(cli("synthesize", case.plan), case.root, before, "has changed since the plan")


def test_path_across_a_wall_is_not_synthesized(cli, case):
    # An L-shaped room: a straight carry from one arm to the other cuts the corner's wall.
    scene = {"name": "ell", "room": {"polygon": [[0, 0], [4, 0], [4, 1.5], [1.5, 1.5], [1.5, 4], [0, 4]]},
             "human": {"position": [0.7, 0.7], "yaw": 0},
             "objects": [{"name": "box", "category": "small_box", "position": [3.5, 0.7, 0.0], "yaw": 0}]}
    folder = case.root / "ell"
    write_json(folder / "scene.json", scene)
    pose = {"position": [3.5, 0.7, 0.0], "yaw": 0.0}
    goal = {"position": [0.7, 3.5, 0.0], "yaw": 0.0}
    doc = {"instruction": "x", "scene": "ell", "relations": [], "scene_map": [{"object": "box", **goal}],
           "steps": [{"object": "box", "action": "lift the box", "start": pose, "goal": goal,
                      "approach_path": [[0.7, 0.7], [3.0, 0.7]], "carry_path": [[3.5, 0.7], [0.7, 3.5]]}],
           "llm": {"backend": "replay", "model": None, "attempts": 1}}
    write_json(folder / "plan.json", doc)
    before = case.before()
    assert_refused(cli("synthesize", folder), case.root, before, "crosses a wall")


@pytest.mark.parametrize("args, needle", [
    (["--generator", "magic"], "magic"),
    (["--generator", "[/b]"], "[/b]"),
    (["--seed", "-1"], "--seed"),
    (["--seed", "abc"], "--seed"),
    (["--seed", str(2**80)], "--seed"),
    (["-o", "PLAN/plan.json", "--force"], "must end in .npz"),
    (["-o", "PLAN"], "is a folder"),
    (["--scene", "PLAN/nope.json"], "nope.json"),
], ids=["generator", "generator_markup", "seed_negative", "seed_text", "seed_huge", "out_suffix", "out_folder",
        "scene_missing"])
def test_bad_synthesize_options(cli, case, args, needle):
    args = [a.replace("PLAN", str(case.plan)) for a in args]
    before = case.before()
    assert_refused(cli("synthesize", case.plan, *args), case.root, before, needle)


def test_missing_plan_folder(cli, case):
    before = case.before()
    assert_refused(cli("synthesize", case.root / "nothing_here"), case.root, before, "plan.json")


def test_existing_motion_needs_force(cli, case):
    out = case.plan / "motion.npz"
    out.write_bytes(b"mine")
    before = case.before()
    assert_refused(cli("synthesize", case.plan), case.root, before, "--force")


# --- motion files (export, render, eval motion) ----------------------------------------------------


def _rewrite_npz(path, change):
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _meta(update):
    def change(arrays):
        meta = json.loads(str(arrays["meta"][()]))
        update(meta)
        arrays["meta"] = np.array(json.dumps(meta))
    return change


def _proportion(key, value):
    return _meta(lambda m: m["body"]["proportions"].__setitem__(key, value))


def _corrupt_member(path):
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("pose_body.npy")
    start = info.header_offset + 30 + len(info.filename) + 200
    raw[start:start + 64] = bytes(64)
    path.write_bytes(bytes(raw))


BAD_MOTIONS = [
    ("not_a_zip", lambda p: p.write_bytes(b"hello"), "not a readable"),
    ("empty_file", lambda p: p.write_bytes(b""), "not a readable"),
    ("truncated", lambda p: p.write_bytes(p.read_bytes()[:300]), "motion"),
    ("corrupt_member", _corrupt_member, "cannot be read"),
    ("missing_key", lambda p: _rewrite_npz(p, lambda a: a.pop("joints")), "joints"),
    ("wrong_shape", lambda p: _rewrite_npz(p, lambda a: a.__setitem__("trans", a["trans"][:, :2])), "trans"),
    ("nan_values", lambda p: _rewrite_npz(p, lambda a: a["pose_body"].__setitem__((0, 0), np.nan)), "pose_body"),
    ("text_values", lambda p: _rewrite_npz(p, lambda a: a.__setitem__("trans", a["trans"].astype(str))), "trans"),
    ("fps_text", lambda p: _rewrite_npz(p, lambda a: a.__setitem__("fps", np.array("thirty"))), "fps"),
    ("meta_not_json", lambda p: _rewrite_npz(p, lambda a: a.__setitem__("meta", np.array("{meta"))), "meta"),
    ("segments_not_list", lambda p: _rewrite_npz(p, lambda a: a.__setitem__("segments", np.array('"x"'))),
     "segments"),
    ("height_negative", lambda p: _rewrite_npz(p, _proportion("height_m", -1.7)), "height_m"),
    ("height_huge", lambda p: _rewrite_npz(p, _proportion("height_m", 1e300)), "height_m"),
    ("height_text", lambda p: _rewrite_npz(p, _proportion("height_m", "tall")), "height_m"),
    ("hand_scale_zero", lambda p: _rewrite_npz(p, _proportion("hand_scale", 0)), "hand_scale"),
    ("leg_ratio_list", lambda p: _rewrite_npz(p, _proportion("leg_ratio", [0.5])), "leg_ratio"),
    ("proportions_list", lambda p: _rewrite_npz(p, _meta(lambda m: m["body"].__setitem__("proportions", [1]))),
     "proportions"),
    ("other_body", lambda p: _rewrite_npz(p, _proportion("height_m", 1.95)), "forward kinematics"),
]


@pytest.mark.parametrize("command", ["export", "render", "eval"])
@pytest.mark.parametrize("label, damage, needle", BAD_MOTIONS, ids=[c[0] for c in BAD_MOTIONS])
def test_bad_motion_is_refused(cli, case, command, label, damage, needle):
    damage(case.motion / "motion.npz")
    before = case.before()
    args = {"export": ["export", case.motion, "-o", case.root / "m.glb"],
            "render": ["render", case.motion, "-o", case.root / "m.mp4"],
            "eval": ["eval", "motion", case.motion]}[command]
    assert_refused(cli(*args), case.root, before, needle)


@pytest.mark.parametrize("args, needle", [
    (["-o", "OUT/m.png"], ".mp4"),
    (["-o", "OUT/m.txt"], ".mp4"),
    (["-o", "OUT"], "is a folder"),
    (["-o", "OUT", "--force"], "is a folder"),
    (["-o", "OUT/scene.json/m.mp4"], "is a file"),
    (["-o", "/proc/hoigen-nowhere/m.mp4"], "cannot write"),
    (["-o", "OUT/m.mp4", "--size", "40000x40000"], "4096"),
    (["-o", "OUT/m.mp4", "--size", "65x37"], "even"),
    (["-o", "OUT/m.mp4", "--size", "big"], "640x360"),
    (["-o", "OUT/m.mp4", "--size", "0x0"], "even"),
    (["-o", "OUT/m.mp4", "--size", "-64x64"], "640x360"),
    (["-o", "OUT/m.mp4", "--fps", "0"], "--fps"),
    (["-o", "OUT/m.mp4", "--fps", "31"], "--fps"),
    (["-o", "OUT/m.mp4", "--fps", "ten"], "--fps"),
    (["-o", "OUT/m.mp4", "--tracked"], "tracked.npz"),
], ids=["png", "txt", "folder", "folder_force", "under_file", "unwritable", "size_huge", "size_odd", "size_text",
        "size_zero", "size_negative", "fps_zero", "fps_high", "fps_text", "no_tracked"])
def test_bad_render_options(cli, case, args, needle):
    args = [a.replace("OUT", str(case.root)) for a in args]
    before = case.before()
    assert_refused(cli("render", case.motion, *args), case.root, before, needle)


@pytest.mark.parametrize("args, needle", [
    (["-o", "OUT/m.obj"], ".glb"),
    (["-o", "OUT"], "is a folder"),
    (["-o", "OUT/scene.json", "--force"], ".glb"),
    (["-o", "OUT/program.json/x.glb"], "is a file"),
], ids=["suffix", "folder", "existing_json", "under_file"])
def test_bad_export_options(cli, case, args, needle):
    args = [a.replace("OUT", str(case.root)) for a in args]
    before = case.before()
    assert_refused(cli("export", case.motion, *args), case.root, before, needle)


def test_existing_outputs_need_force(cli, case):
    for cmd, name in (("export", "m.glb"), ("render", "m.mp4")):
        (case.root / name).write_bytes(b"mine")
        before = case.before()
        assert_refused(cli(cmd, case.motion, "-o", case.root / name), case.root, before, "--force")


# --- corpora (data synth, data stats) ----------------------------------------------------------------


BAD_INDEXES = [
    ("list", [1, 2], "not a JSON object"),
    ("no_sequences", {"seed": 0}, "sequences"),
    ("sequences_text", {"seed": 0, "sequences": "all"}, "sequences"),
    ("entry_number", {"seed": 0, "sequences": [3]}, "sequences[0]"),
    ("entry_without_kind", {"seed": 0, "sequences": [{"id": "a", "file": "a.npz", "duration_s": 1}]}, "kind"),
    ("entry_text_duration", {"seed": 0, "sequences": [
        {"id": "a", "file": "a.npz", "kind": "locomotion", "duration_s": "long"}]}, "duration_s"),
    ("entry_escapes_folder", {"seed": 0, "sequences": [
        {"id": "a", "file": "../../etc/passwd", "kind": "locomotion", "duration_s": 1}]}, "inside the corpus"),
    ("not_json", "{index", "could not be read"),
    ("deep", "[" * 100000 + "]" * 100000, "could not be read"),
]


@pytest.mark.parametrize("label, data, needle", BAD_INDEXES, ids=[c[0] for c in BAD_INDEXES])
def test_bad_corpus_index(cli, case, label, data, needle):
    corpus = case.root / "corpus"
    path = corpus / "index.json"
    if isinstance(data, str):
        corpus.mkdir()
        path.write_text(data)
    else:
        write_json(path, data)
    before = case.before()
    assert_refused(cli("data", "stats", corpus), case.root, before, needle)


@pytest.mark.parametrize("args, needle", [
    (["--out", "OUT/scene.json"], "is a file"),
    (["--out", "OUT/scene.json/corpus"], "is a file"),
    (["--out", "OUT/c", "--sequences", "0"], "--sequences"),
    (["--out", "OUT/c", "--seed", "-5"], "--seed"),
    (["--out", "OUT/c", "--workers", "many"], "--workers"),
], ids=["out_file", "out_under_file", "zero_sequences", "seed_negative", "workers_text"])
def test_bad_data_synth_options(cli, case, args, needle):
    args = [a.replace("OUT", str(case.root)) for a in args]
    before = case.before()
    assert_refused(cli("data", "synth", *args), case.root, before, needle)


def test_missing_corpus(cli, case):
    before = case.before()
    assert_refused(cli("data", "stats", case.root / "none"), case.root, before, "index.json")
