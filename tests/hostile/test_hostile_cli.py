"""Hostile command lines: usage errors of every command, bad options that `hoigen run` must refuse
before its first stage, other runs in --out, and leftovers of killed runs."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
from hostile import SCENE, assert_refused, snapshot, write_json

USAGE = [
    (["nope"], "No such command 'nope'"),
    (["scene", "nope"], "No such command 'nope'"),
    (["data", "wat"], "No such command 'wat'"),
    (["eval", "nothing"], "No such command 'nothing'"),
    (["plan"], "Missing option '--scene'"),
    (["plan", "--scene", "S"], "Missing option '--instruction'"),
    (["plan", "--scene", "S", "--instruction", "x"], "Missing option '--out'"),
    (["plan", "--scene", "S", "--instruction", "x", "--out", "O", "--seed", "abc"], "--seed"),
    (["plan", "--scene", "S", "--instruction", "x", "--out", "O", "--seed", "-1"], "--seed"),
    (["plan", "--scene", "S", "--instruction", "x", "--out", "O", "--seed", "1e3"], "--seed"),
    (["plan", "--scene", "S", "--instruction", "x", "--out", "O", "--llm-timeout", "soon"], "--llm-timeout"),
    (["plan", "--scene", "S", "--instruction", "x", "--out", "O", "--bogus"], "--bogus"),
    (["run"], "Missing option '--scene'"),
    (["run", "--scene", "S", "--instruction", "x", "--out", "O", "--fps", "fast"], "--fps"),
    (["run", "--scene", "S", "--instruction", "x", "--out", "O", "--seed", "99999999999999999999"], "--seed"),
    (["synthesize"], "Missing argument"),
    (["synthesize", "P", "--seed", "x"], "--seed"),
    (["export", "P"], "Missing option"),
    (["render", "P"], "Missing option"),
    (["render", "P", "-o", "O/x.mp4", "--fps", "1.5"], "--fps"),
    (["view"], "Missing argument"),
    (["view", "P", "--port", "http"], "--port"),
    (["view", "P", "--port", "70000"], "--port"),
    (["view", "P", "--port", "-1"], "--port"),
    (["grasp"], "Missing option"),
    (["grasp", "--object", "small_box", "--out", "O", "--size", "1", "2"], "--size"),
    (["grasp", "--object", "small_box", "--out", "O", "--iterations", "0"], "--iterations"),
    (["grasp", "--object", "small_box", "--out", "O", "--candidates", "lots"], "--candidates"),
    (["data", "synth"], "Missing option '--out'"),
    (["data", "synth", "--out", "O", "--sequences", "ten"], "--sequences"),
    (["data", "stats"], "Missing argument"),
    (["data", "stats", "P", "--sample", "some"], "--sample"),
    (["data", "features"], "Missing argument"),
    (["eval", "motion"], "Missing argument"),
    (["eval", "planner"], "Missing option"),
    (["eval", "planner", "--instructions", "S", "--limit", "-2"], "--limit"),
    (["scene", "check"], "Missing argument"),
    (["scene", "show", "S"], "Missing option"),
    (["catalog", "extra"], "unexpected extra argument"),
]


@pytest.mark.parametrize("args, needle", USAGE, ids=["_".join(a)[:40] for a, _ in USAGE])
def test_usage_error_is_one_sentence(cli, case, args, needle):
    args = [{"S": str(case.scene), "O": str(case.root / "out"), "P": str(case.plan)}.get(a, a)
            .replace("O/", str(case.root) + "/") for a in args]
    before = case.before()
    message = assert_refused(cli(*args), case.root, before, needle)
    assert "--help" in message


def test_help_still_works(cli):
    res = cli("--help")
    assert res.code == 0 and "plan" in res.out and "Traceback" not in res.err


# --- hoigen run: bad options are refused before any stage ---------------------------------------

EARLY = [
    (["--fps", "0"], "--fps"),
    (["--fps", "31"], "--fps"),
    (["--size", "65x37"], "even"),
    (["--size", "big"], "640x360"),
    (["--size", "40000x40000"], "4096"),
    (["--generator", "nope"], "generator 'nope'"),
    (["--llm", "nope"], "Unknown planner backend"),
    (["--llm", "openai:"], "model name"),
    (["--llm", "replay:/no/such/file.json"], "does not exist"),
    (["--llm-timeout", "0"], "--llm-timeout"),
    (["--instruction", "   "], "instruction is empty"),
    (["--scene", "/no/such/scene.json"], "does not exist"),
]


@pytest.mark.parametrize("args, needle", EARLY, ids=["_".join(a)[:30] for a, _ in EARLY])
def test_run_refuses_bad_options_before_any_stage(cli, case, args, needle):
    options = {"--scene": str(case.scene), "--instruction": "put the box by the shelf", "--out": str(case.root / "run"),
                "--llm": f"replay:{case.program}"}
    options.update(dict(zip(args[::2], args[1::2])))
    before = case.before()
    res = cli("run", *[x for kv in options.items() for x in kv])
    assert_refused(res, case.root, before, needle)
    assert not (case.root / "run").exists()


@pytest.mark.parametrize("where, needle", [("file", "is a file"), ("under_file", "is a file"),
                                           ("proc", "cannot write")])
def test_run_out_that_cannot_be_a_folder(cli, case, where, needle):
    out = {"file": case.scene, "under_file": case.scene / "run", "proc": "/proc/hoigen-run"}[where]
    before = case.before()
    res = cli("run", "--scene", case.scene, "--instruction", "x", "--out", out, "--llm", f"replay:{case.program}",
              "--no-render")
    assert_refused(res, case.root, before, needle)


@pytest.fixture(scope="session")
def made_run(made):
    """A finished `hoigen run --no-render` of the made scene and program."""
    from hoigen.run import run_pipeline

    out = made["root"] / "run"
    run_pipeline(made["scene"], "put the box next to the shelf", out, llm=f"replay:{made['program']}", render=False)
    return out


def _run_args(made, run, instruction="put the box next to the shelf", scene=None):
    """The command line of `made_run` (same scene and program files), into `run`."""
    return ("run", "--scene", scene or made["scene"], "--instruction", instruction, "--out", run,
            "--llm", f"replay:{made['program']}", "--no-render")


def test_run_out_holding_another_instruction_needs_force(cli, case, made, made_run):
    run = case.root / "run"
    shutil.copytree(made_run, run)
    before = case.before()
    assert_refused(cli(*_run_args(made, run, "put the box somewhere else")), case.root, before, "another instruction")


def test_run_out_holding_another_scene_needs_force(cli, case, made, made_run):
    run = case.root / "run"
    shutil.copytree(made_run, run)
    other = write_json(case.root / "other.json", {**SCENE, "human": {"position": [0.8, 1.6], "yaw": 0}})
    before = case.before()
    assert_refused(cli(*_run_args(made, run, scene=other)), case.root, before, "another scene")


def test_run_out_holding_other_files_needs_force(cli, case, made):
    run = case.root / "mine"
    run.mkdir()
    (run / "notes.txt").write_text("my notes")
    before = case.before()
    assert_refused(cli(*_run_args(made, run)), case.root, before, "not a hoigen run")


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_rerun_removes_what_a_killed_run_left_and_keeps_the_run(cli, case, made, made_run):
    run = case.root / "run"
    shutil.copytree(made_run, run)
    dead = _dead_pid()
    stale = [run / f".preview.mp4.hoigen-tmp-{dead}-abc123.mp4", run / f".motion.npz.hoigen-tmp-{dead}-x.npz"]
    live = run / f".motion.glb.hoigen-tmp-{os.getpid()}-y.glb"  # a writer that still runs
    for p in stale + [live]:
        p.write_bytes(b"half")
    before = {k: v for k, v in snapshot(run).items() if "hoigen-tmp" not in k}
    res = cli(*_run_args(made, run))
    assert res.code == 0, res.err
    assert "plan skipped" in res.out and "synthesize skipped" in res.out  # inputs unchanged
    assert not any(p.exists() for p in stale) and live.exists()
    after = {k: v for k, v in snapshot(run).items() if "hoigen-tmp" not in k}
    assert {k: v for k, v in after.items() if k != "run.json"} == {k: v for k, v in before.items() if k != "run.json"}
    assert json.loads((run / "run.json").read_text())["inputs"]["instruction"] == "put the box next to the shelf"


# --- grasp, eval planner, view --------------------------------------------------------------------

GRASP = [
    (["--object", "spaceship"], "spaceship"),
    (["--object", "large_box", "--size", "-1", "1", "1"], "--size"),
    (["--object", "large_box", "--size", "0", "1", "1"], "--size"),
    (["--object", "box"], "--size"),
    (["--object", "missing.obj"], "missing.obj"),
    (["--object", "large_box", "--wrist-pose", "right:1,2"], "--wrist-pose"),
    (["--object", "large_box", "--wrist-pose", "elbow:0,0,0,0,0,0"], "--wrist-pose"),
    (["--object", "large_box", "--two-hands", "--one-hand"], "contradict"),
    (["--object", "large_box", "--device", "cuda:7"], "GPU"),
]


@pytest.mark.parametrize("args, needle", GRASP, ids=["_".join(a)[:40] for a, _ in GRASP])
def test_bad_grasp_options(cli, case, args, needle):
    before = case.before()
    assert_refused(cli("grasp", *args, "--out", case.root / "g"), case.root, before, needle)


def test_grasp_out_that_is_a_file(cli, case):
    before = case.before()
    assert_refused(cli("grasp", "--object", "large_box", "--out", case.scene), case.root, before, "is a file")


@pytest.mark.parametrize("content, needle", [("{not json\n", "line 1"), ('[1, 2]\n', "line 1"),
                                             ('{"scene": "nowhere.json", "instruction": "x"}\n', "nowhere.json")],
                         ids=["not_json", "not_object", "missing_scene"])
def test_bad_planner_evaluation_file(cli, case, content, needle):
    path = case.root / "eval.jsonl"
    path.write_text(content)
    before = case.before()
    assert_refused(cli("eval", "planner", "--instructions", path), case.root, before, needle)


def test_view_of_nothing(cli, case):
    before = case.before()
    assert_refused(cli("view", case.root / "nothing"), case.root, before, "not found")


def test_a_run_killed_before_its_manifest_is_not_mistaken_for_user_files(cli, case):
    # Killed while drawing plan.png, the first run left only its temporary file.
    run = case.root / "run"
    run.mkdir()
    stale = run / f".plan.png.hoigen-tmp-{_dead_pid()}-tjspk7xj.png"
    stale.write_bytes(b"half a png")
    bad = write_json(case.root / "bad_program.json", {"reasoning": "", "relations": "none", "plan": []})
    res = cli("run", "--scene", case.scene, "--instruction", "x", "--out", run, "--llm", f"replay:{bad}",
              "--no-render")
    assert res.code == 2 and "Traceback" not in res.err
    assert "not a hoigen run" not in res.err and "relations" in res.err  # it got as far as planning
    assert not stale.exists() and list(run.iterdir()) == []
