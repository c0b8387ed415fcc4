"""Atomic writes: all or nothing, and no overwrite without force."""

from __future__ import annotations

import pytest

from hoigen.errors import OutputExistsError
from hoigen.io.atomic import atomic_path, write_text


def test_failed_write_leaves_nothing(tmp_path):
    target = tmp_path / "out.json"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash mid-write")
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_existing_file_needs_force(tmp_path):
    target = tmp_path / "out.txt"
    write_text(target, "first")
    with pytest.raises(OutputExistsError, match="--force"):
        write_text(target, "second")
    assert target.read_text() == "first"
    write_text(target, "second", force=True)
    assert target.read_text() == "second"


def test_temp_name_keeps_suffix(tmp_path):
    with atomic_path(tmp_path / "m.npz") as tmp:
        assert tmp.suffix == ".npz"
        tmp.write_bytes(b"x")


def test_outputs_get_the_usual_file_mode(tmp_path):
    import os

    path = write_text(tmp_path / "plan.json", "{}")
    mask = os.umask(0)
    os.umask(mask)
    assert (path.stat().st_mode & 0o777) == (0o666 & ~mask)


def _dead_pid() -> int:
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_temporaries_of_killed_writers_are_removed_by_the_next_write(tmp_path):
    import os

    dead = _dead_pid()
    stale = tmp_path / f".out.json.hoigen-tmp-{dead}-abc.json"
    other_target = tmp_path / f".other.json.hoigen-tmp-{dead}-abc.json"
    live = tmp_path / f".out.json.hoigen-tmp-{os.getpid()}-def.json"
    for p in (stale, other_target, live):
        p.write_text("half")
    write_text(tmp_path / "out.json", "{}")
    assert not stale.exists()  # the same target's leftover from a dead process
    assert other_target.exists() and live.exists()  # another target's, and a writer still running
    from hoigen.io.atomic import remove_stale_temps

    assert remove_stale_temps(tmp_path) == [other_target]


def test_a_folder_or_a_wrong_suffix_is_not_an_output(tmp_path):
    from hoigen.errors import HoigenError
    from hoigen.io.atomic import check_writable

    with pytest.raises(HoigenError, match="is a folder"):
        check_writable(tmp_path, force=True)
    with pytest.raises(HoigenError, match=r"must end in \.mp4"):
        check_writable(tmp_path / "x.png", suffixes=(".mp4",))
    (tmp_path / "f").write_text("")
    with pytest.raises(HoigenError, match="is a file"):
        check_writable(tmp_path / "f" / "x.mp4")


def test_written_text_has_secrets_redacted(tmp_path, monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-atomic-secret-42424242")
    path = write_text(tmp_path / "plan.json", '{"reasoning": "sk-atomic-secret-42424242"}')
    assert path.read_text() == '{"reasoning": "***"}'
