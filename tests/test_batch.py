"""`hoigen batch`: one run folder per job, batch.json rows, resume, --force, bad job files refused
before anything is written, run-time failures recorded, and --workers 2 making the same motion."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from hoigen.errors import HoigenError

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "living_room.json"
LAMP = {"scene": "living_room.json", "instruction": "put the lamp next to the sofa", "name": "lamp"}
MAT = {"scene": "living_room.json", "instruction": "move the yoga mat in front of the sofa"}  # default name
UNPLANNABLE = {"scene": "living_room.json", "instruction": "xyzzy", "name": "nonsense"}


def _jobs_file(folder: Path, *lines: dict | str) -> Path:
    """A jobs.jsonl in `folder` beside a copy of the example living room (so that the jobs'
    relative scene paths resolve against the file's folder)."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(SCENE, folder / SCENE.name)
    path = folder / "jobs.jsonl"
    path.write_text("\n".join(line if isinstance(line, str) else json.dumps(line) for line in lines) + "\n")
    return path


def _motion_arrays(path: Path) -> dict[str, bytes]:
    """Every array of a motion.npz as bytes, but meta (it holds the stage timings)."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k].tobytes() for k in data.files if k != "meta"}


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    """The two jobs LAMP and MAT run once with one worker, without previews."""
    from hoigen.batch import run_batch

    folder = tmp_path_factory.mktemp("batch")
    jobs = _jobs_file(folder, LAMP, "", MAT)  # a blank line is no job
    seen = []
    result = run_batch(jobs, folder / "out", render=False, progress=lambda row, done, total: seen.append((done, total)))
    return jobs, result, seen


def test_two_jobs_make_two_run_folders_and_batch_json(batch):
    from hoigen.batch import default_name

    _, result, seen = batch
    mat_name = default_name(Path("living_room.json"), MAT["instruction"])
    assert re.fullmatch(r"living-room-[0-9a-f]{8}", mat_name)
    assert [(r.job, r.status) for r in result.rows] == [("lamp", "ok"), (mat_name, "ok")]
    assert seen == [(0, 2), (1, 2), (2, 2)]
    recorded = json.loads((result.out_dir / "batch.json").read_text())
    assert [(r["job"], r["status"]) for r in recorded["rows"]] == [("lamp", "ok"), (mat_name, "ok")]
    for row in recorded["rows"]:
        run = result.out_dir / row["job"]
        assert (run / "motion.npz").stat().st_size > 0 and (run / "run.json").is_file()
        assert not (run / "preview.mp4").exists()  # render=False
        # `hoigen eval motion` passes both runs (the next test has a "no").
        assert row["bounds"] == "yes" and row["failing"] == []
        assert row["error"] == "" and row["seconds"] > 0


def test_second_call_skips_finished_jobs_rechecks_a_changed_motion_and_force_redoes(batch):
    from hoigen.batch import run_batch

    jobs, first, _ = batch
    out = first.out_dir
    stamps = {r.job: (out / r.job / "motion.npz").stat().st_mtime_ns for r in first.rows}
    again = run_batch(jobs, out, render=False)
    assert [r.status for r in again.rows] == ["skipped", "skipped"]
    assert [r.bounds for r in again.rows] == [r.bounds for r in first.rows]
    assert {r.job: (out / r.job / "motion.npz").stat().st_mtime_ns for r in again.rows} == stamps
    assert [r["status"] for r in json.loads((out / "batch.json").read_text())["rows"]] == ["skipped", "skipped"]

    # A motion changed since its row was written is checked again: dragged 2 cm a frame while
    # the feet are planted, `hoigen eval motion`'s checks find the feet sliding. (One job only
    # from here on, to keep the test short.)
    from hoigen.io.motion import load_motion, save_motion

    lamp_only = _jobs_file(jobs.parent / "lamp_only", LAMP)
    motion = load_motion(out / "lamp" / "motion.npz")
    drift = np.arange(motion.num_frames)[:, None] * np.array([0.02, 0.0, 0.0])
    motion.trans, motion.joints = motion.trans + drift, motion.joints + drift[:, None]
    save_motion(out / "lamp" / "motion.npz", motion, force=True)
    (dragged,) = run_batch(lamp_only, out, render=False).rows
    assert dragged.status == "skipped"  # no stage's inputs changed
    assert "foot_slide_m_per_contact_frame" in dragged.failing
    assert dragged.bounds == f"no ({', '.join(dragged.failing)})"

    # --force redoes the job.
    redo = run_batch(lamp_only, out, render=False, force=True)
    assert [(r.job, r.status) for r in redo.rows] == [("lamp", "ok")]
    assert redo.rows[0].bounds == "yes"


@pytest.mark.parametrize("bad, says", [
    ('{"scene": "living_room.json", "instruction": ', "is not JSON"),
    ('["living_room.json", "tidy up"]', "is a list, not a JSON object"),
    ({"scene": "living_room.json"}, "has no 'instruction'"),
    ({**LAMP, "name": "lamp2", "speed": 2}, "unknown key 'speed'"),
    ({**MAT, "name": "lamp"}, "name 'lamp' is also line 1's"),
    ({**MAT, "scene": "no_such_room.json"}, "does not exist"),
    ({**MAT, "seed": -1}, "'seed' must be a whole number"),
    ({**MAT, "generator": "magic"}, "generator 'magic' is not available"),
])
def test_a_bad_line_fails_validation_naming_it_and_writes_nothing(tmp_path, bad, says):
    from hoigen.batch import run_batch

    jobs = _jobs_file(tmp_path, LAMP, "", bad)
    with pytest.raises(HoigenError, match=r"^jobs\.jsonl line 3") as err:
        run_batch(jobs, tmp_path / "out", render=False)
    assert says in str(err.value)
    assert not (tmp_path / "out").exists()


def test_the_example_jobs_file_reads_with_its_scenes_beside_it():
    from hoigen.batch import read_jobs

    jobs = read_jobs(ROOT / "examples" / "jobs.jsonl", seed=7)
    assert [(j.line, j.name, j.scene, j.seed, j.llm) for j in jobs] == [
        (1, "yoga", ROOT / "examples" / "living_room.json", 7, "offline"),
        (2, "workspace", ROOT / "examples" / "office.json", 1, "offline")]


def test_cli_bad_jobs_file_is_one_sentence_and_exit_2(tmp_path, capsys):
    from hoigen.cli import run

    assert run(["batch", str(tmp_path / "missing.jsonl"), "--out", str(tmp_path / "out")]) == 2
    assert "cannot read the jobs file" in capsys.readouterr().err
    empty = _jobs_file(tmp_path, "")
    assert run(["batch", str(empty), "--out", str(tmp_path / "out")]) == 2
    assert "holds no jobs" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_cli_records_a_failing_job_while_the_others_finish_and_exits_1(tmp_path, monkeypatch, capsys):
    import hoigen.run
    from hoigen.cli import run

    real = hoigen.run.run_pipeline

    def breaks_on_the_mat(scene, instruction, out_dir, **kwargs):
        if "yoga mat" in instruction:
            raise RuntimeError("a stage broke")
        return real(scene, instruction, out_dir, **kwargs)

    monkeypatch.setattr(hoigen.run, "run_pipeline", breaks_on_the_mat)
    jobs = _jobs_file(tmp_path, {**MAT, "name": "mat"}, UNPLANNABLE, LAMP)
    assert run(["batch", str(jobs), "--out", str(tmp_path / "out"), "--no-render"]) == 1
    printed = capsys.readouterr().out
    assert "mat failed: RuntimeError: a stage broke" in printed and "nonsense failed: The offline planner" in printed
    mat, nonsense, lamp = json.loads((tmp_path / "out" / "batch.json").read_text())["rows"]
    assert (mat["status"], nonsense["status"], lamp["status"]) == ("failed", "failed", "ok")
    assert "Traceback" in mat["traceback"] and "RuntimeError: a stage broke" in mat["traceback"]
    assert "does not understand 'xyzzy'" in nonsense["error"] and nonsense["traceback"] == ""
    assert lamp["bounds"] == "yes" and (tmp_path / "out" / "lamp" / "motion.npz").is_file()


def test_two_workers_make_the_same_motion_and_record_a_failure(batch, tmp_path):
    from hoigen.batch import run_batch

    _, one_worker, _ = batch
    jobs = _jobs_file(tmp_path, LAMP, MAT, UNPLANNABLE)
    result = run_batch(jobs, tmp_path / "out", render=False, workers=2)
    assert [r.status for r in result.rows] == ["ok", "ok", "failed"]
    assert "does not understand 'xyzzy'" in result.rows[2].error
    for row in one_worker.rows:
        parallel, serial = result.out_dir / row.job / "motion.npz", one_worker.out_dir / row.job / "motion.npz"
        assert _motion_arrays(parallel) == _motion_arrays(serial)
