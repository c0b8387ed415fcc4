"""`hoigen batch --ray`: jobs as tasks on a local Ray cluster that the test starts (`ray start
--head`, two CPUs), giving the run folders and batch.json rows of the local path, a failed job
recorded beside a finished one, resume, and one-sentence errors for a missing ray or a bad address."""

from __future__ import annotations

import contextlib
import io
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from hoigen.errors import HoigenError

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "living_room.json"
LAMP = {"scene": "living_room.json", "instruction": "put the lamp next to the sofa", "name": "lamp"}
UNPLANNABLE = {"scene": "living_room.json", "instruction": "xyzzy", "name": "nonsense"}
HEAD_START_TIMEOUT_S = 90


def _jobs_file(folder: Path, *lines: dict) -> Path:
    """A jobs.jsonl in `folder` beside a copy of the example living room."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(SCENE, folder / SCENE.name)
    path = folder / "jobs.jsonl"
    path.write_text("".join(json.dumps(line) + "\n" for line in lines))
    return path


def _motion_arrays(path: Path) -> dict[str, bytes]:
    """Every array of a motion.npz as bytes, but meta (it holds the stage timings)."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k].tobytes() for k in data.files if k != "meta"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def head_process():
    """(process, log file, port) of a Ray head with 2 CPUs, `ray start --head --block` started for
    this module (it boots while the local reference runs) and stopped by SIGTERM to that process,
    which stops the processes it started. Ray 2.61 turns token authentication on for every
    cluster and `ray start` needs the token made beforehand: a fresh one, in a file that
    RAY_AUTH_TOKEN_PATH names for the head and for this process while the module runs."""
    temp_dir = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths must fit 107 bytes
    log_path = Path(temp_dir) / "head.log"
    token = Path(temp_dir) / "auth_token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    port = _free_port()
    command = [str(Path(sys.executable).parent / "ray"), "start", "--head", "--block", f"--port={port}",
               "--num-cpus=2", "--include-dashboard=false", f"--temp-dir={temp_dir}",
               f"--ray-client-server-port={_free_port()}", "--disable-usage-stats"]
    env = pytest.MonkeyPatch()
    env.setenv("RAY_AUTH_TOKEN_PATH", str(token))
    with open(log_path, "w") as log:
        proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        yield proc, log_path, port
    finally:
        env.undo()
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the session this fixture started, nothing else
            proc.wait()
        shutil.rmtree(temp_dir, ignore_errors=True)


@pytest.fixture(scope="module")
def head(head_process):
    """HOST:PORT of the head of head_process, once it has started."""
    proc, log_path, port = head_process
    deadline = time.monotonic() + HEAD_START_TIMEOUT_S
    while "Ray runtime started" not in log_path.read_text():
        assert proc.poll() is None, f"ray start exited: {log_path.read_text()[-2000:]}"
        assert time.monotonic() < deadline, f"ray start took over {HEAD_START_TIMEOUT_S} s"
        time.sleep(0.2)
    return f"127.0.0.1:{port}"


@pytest.fixture(scope="module")
def local(head_process, tmp_path_factory):
    """LAMP run by the local path (this process), the reference of the Ray run."""
    from hoigen.batch import run_batch

    folder = tmp_path_factory.mktemp("local")
    return run_batch(_jobs_file(folder, LAMP), folder / "out", render=False)


@pytest.fixture(scope="module")
def on_ray(head, tmp_path_factory):
    """`hoigen batch jobs.jsonl --out OUT --no-render --ray HEAD` of LAMP and UNPLANNABLE, in this
    process: (jobs file, out folder, exit code, what it printed)."""
    from hoigen.cli import run

    folder = tmp_path_factory.mktemp("ray")
    jobs = _jobs_file(folder, LAMP, UNPLANNABLE)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = run(["batch", str(jobs), "--out", str(folder / "out"), "--no-render", "--ray", head])
    return jobs, folder / "out", code, printed.getvalue()


def test_ray_tasks_make_the_local_runs_and_record_the_failure(local, on_ray):
    import ray

    jobs, out, code, printed = on_ray
    assert code == 1, printed  # one job failed
    assert not ray.is_initialized()  # the command disconnected from the cluster it connected to
    assert "ran on Ray cluster at " in printed and ": 2 CPUs on 1 node" in printed
    assert "nonsense failed: The offline planner does not understand 'xyzzy'" in " ".join(printed.split())
    recorded = json.loads((out / "batch.json").read_text())
    reference = json.loads((local.out_dir / "batch.json").read_text())
    assert set(recorded) == set(reference) and recorded["render"] is False
    lamp, nonsense = recorded["rows"]
    (lamp_here,) = reference["rows"]
    assert set(lamp) == set(nonsense) == set(lamp_here)  # rows identical in form
    assert (lamp["job"], lamp["status"], nonsense["job"], nonsense["status"]) == ("lamp", "ok", "nonsense", "failed")
    for key in ("bounds", "failing", "error", "traceback", "scene", "instruction", "key", "outputs"):
        expected = lamp_here[key] if key not in ("scene",) else str(jobs.parent / "living_room.json")
        assert lamp[key] == expected, key
    assert "does not understand 'xyzzy'" in nonsense["error"] and nonsense["traceback"] == ""
    assert sorted(p.name for p in (out / "lamp").iterdir()) == sorted(p.name for p in (local.out_dir / "lamp").iterdir())
    assert _motion_arrays(out / "lamp" / "motion.npz") == _motion_arrays(local.out_dir / "lamp" / "motion.npz")


def test_resume_through_ray_auto_skips_finished_jobs_and_retries_the_failed(on_ray, head, monkeypatch):
    from hoigen.batch import run_batch

    jobs, out, _, _ = on_ray
    stamp = (out / "lamp" / "motion.npz").stat().st_mtime_ns
    monkeypatch.setenv("RAY_ADDRESS", head)  # what `auto` connects to
    seen = []
    again = run_batch(jobs, out, ray="auto", workers=1, render=False,
                      progress=lambda row, done, total: seen.append((row and row.job, done, total)))
    assert [(r.job, r.status) for r in again.rows] == [("lamp", "skipped"), ("nonsense", "failed")]
    assert seen == [(None, 0, 2), ("lamp", 1, 2), ("nonsense", 2, 2)]
    assert again.ran_on.endswith(": 2 CPUs on 1 node, at most 1 task at once")
    assert (out / "lamp" / "motion.npz").stat().st_mtime_ns == stamp
    assert [r["status"] for r in json.loads((out / "batch.json").read_text())["rows"]] == ["skipped", "failed"]

    # The local path trusts the rows the Ray tasks wrote: the lamp is not run again.
    lamp_only = _jobs_file(jobs.parent / "lamp_only", LAMP)
    assert [r.status for r in run_batch(lamp_only, out, render=False).rows] == ["skipped"]


def test_a_process_already_connected_keeps_its_connection(on_ray, head):
    import ray

    from hoigen.batch import run_batch

    jobs, out, _, _ = on_ray
    lamp_only = _jobs_file(jobs.parent / "lamp_only_connected", LAMP)
    ray.init(address=head, log_to_driver=False)
    try:
        (row,) = run_batch(lamp_only, out, ray="auto", render=False).rows
        assert row.status == "skipped" and ray.is_initialized()
        with pytest.raises(HoigenError, match=r"already connected to the Ray cluster at .*; pass --ray auto"):
            run_batch(lamp_only, out, ray="127.0.0.1:1", render=False)
    finally:
        ray.shutdown()


def test_a_node_that_cannot_see_the_batch_folder_or_runs_another_hoigen_fails_the_job(tmp_path):
    from hoigen import __version__
    from hoigen.batch import JobRow, RunOptions, read_jobs
    from hoigen.batch_ray import _arrived, _node_job

    (job,) = read_jobs(_jobs_file(tmp_path, LAMP))
    row, host = _node_job(job, tmp_path / "elsewhere", RunOptions(render=False), __version__)
    assert row.status == "failed" and host == socket.gethostname()
    assert "does not see the batch folder" in row.error and "file system every node shares" in row.error
    row, _ = _node_job(job, tmp_path, RunOptions(render=False), "0.0.0")
    assert row.status == "failed" and f"runs hoigen {__version__}, the driver 0.0.0" in row.error
    # A task that reports a run folder the driver does not find wrote onto another file system.
    reported = JobRow("lamp", "ok", 1.0, "yes", motion_sha256="0" * 64, outputs=["motion.npz"])
    row = _arrived(job, reported, "node-7", tmp_path)
    assert row.status == "failed" and "Ray node node-7 wrote its run folder" in row.error


def test_without_ray_one_sentence_names_the_extra_and_nothing_is_written(tmp_path, monkeypatch, capsys):
    from hoigen.cli import run

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError, as without the package
    jobs = _jobs_file(tmp_path, LAMP)
    assert run(["batch", str(jobs), "--out", str(tmp_path / "out"), "--ray", "auto"]) == 2
    assert "run pip install 'hoigen[ray]'" in " ".join(capsys.readouterr().err.split())
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address, says", [
    ("127.0.0.1:{free}", "no Ray cluster answers at 127.0.0.1:"),
    ("nonsense", "'nonsense' is not a Ray address"),
    ("10.0.0.5:99999", "is not a Ray address"),
])
def test_a_bad_address_is_one_sentence_and_nothing_is_written(tmp_path, capsys, address, says):
    from hoigen.cli import run

    jobs = _jobs_file(tmp_path, LAMP)
    address = address.format(free=_free_port())
    assert run(["batch", str(jobs), "--out", str(tmp_path / "out"), "--ray", address]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert err.startswith("error: ") and says in err
    assert not (tmp_path / "out").exists()
