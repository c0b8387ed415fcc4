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
