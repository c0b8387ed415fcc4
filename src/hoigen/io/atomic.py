"""Atomic writes: write to a temporary name beside the target, then rename over it.

A crash or an error mid-write never leaves a half-written output, and an existing file is only
replaced when the caller says so (`force=True`). Temporary names carry the writer's process id
(`.NAME.hoigen-tmp-PID-XXXX.SUFFIX`), so a later write finds those of killed processes and
removes them. Text written through `write_text` has every secret redacted (hoigen.usertext).
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path

from hoigen.errors import HoigenError, OutputExistsError
from hoigen.usertext import plain, redact

TEMP_MARK = ".hoigen-tmp-"
_TEMP_RE = re.compile(r"^\..*" + re.escape(TEMP_MARK) + r"(\d+)-")


def _writable_folder(folder: Path, what: str) -> None:
    """HoigenError unless `folder` is (or can be made as) a folder we may write in."""
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise HoigenError(f"{plain(probe)} is a file, so {what} cannot be written under it; choose another path.")
    if probe.exists() and not os.access(probe, os.W_OK | os.X_OK):
        raise HoigenError(f"cannot write in folder {plain(probe)} (permission denied); choose another path for "
                          f"{what}.")


def check_writable(path: str | os.PathLike, force: bool = False,
                   suffixes: tuple[str, ...] | None = None) -> Path:
    """The output file `path` as a Path; HoigenError if it exists and `force` is False
    (OutputExistsError), is a folder, lies under a file or an unwritable folder, or does not end
    in one of `suffixes` (e.g. (".mp4",))."""
    path = Path(path)
    if path.is_dir():
        raise HoigenError(f"{plain(path)} is a folder; give the path of a file to write.")
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise HoigenError(f"{plain(path)} must end in {' or '.join(suffixes)} (the file's format); "
                          f"choose a name like {plain(path.stem or 'out', 60)}{suffixes[0]}.")
    if path.exists() and not force:
        raise OutputExistsError(f"{plain(path)} already exists; pass --force to overwrite it.")
    _writable_folder(path.parent, plain(path.name))
    return path


def check_out_dir(path: str | os.PathLike) -> Path:
    """The output folder `path` as a Path; HoigenError if it is a file or cannot be written."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise HoigenError(f"{plain(path)} is a file; --out needs a folder (a new one, or one hoigen wrote).")
    _writable_folder(path, f"the folder {plain(path)}")
    return path


def make_out_dir(path: str | os.PathLike) -> Path:
    """Create the output folder `path` (and its parents) after `check_out_dir`; HoigenError when
    the file system refuses."""
    path = check_out_dir(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise HoigenError(f"cannot write the folder {plain(path)} ({err.strerror or err}); choose another --out.") from None
    return path


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return pid != 0
    return True


def remove_stale_temps(folder: str | os.PathLike, name: str | None = None) -> list[Path]:
    """Remove the temporary files in `folder` (of target `name`, or of any target) left by
    processes that no longer run; returns what was removed."""
    folder = Path(folder)
    prefix = f".{name}{TEMP_MARK}" if name is not None else None
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if prefix is not None and not entry.name.startswith(prefix):
            continue
        m = _TEMP_RE.match(entry.name)
        if m is None or _pid_alive(int(m.group(1))) or not entry.is_file(follow_symlinks=False):
            continue
        with contextlib.suppress(OSError):
            os.unlink(entry.path)
            removed.append(Path(entry.path))
    return removed


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, force: bool = False) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success it is renamed to `path`.

    The temporary name keeps the target's suffix so that libraries which pick a format by
    extension (numpy, imageio, trimesh) write the right thing.
    """
    path = check_writable(path, force)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(path.parent, path.name)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}{TEMP_MARK}{os.getpid()}-", suffix=path.suffix,
                                   dir=path.parent)
    except OSError as err:
        raise HoigenError(f"cannot write {plain(path)} ({err.strerror or err}); choose another path.") from None
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text(path: str | os.PathLike, text: str, force: bool = False) -> Path:
    """Atomically write `text` (UTF-8, secrets redacted) to `path`."""
    with atomic_path(path, force) as tmp:
        tmp.write_text(redact(text), encoding="utf-8")
    return Path(path)


def write_bytes(path: str | os.PathLike, data: bytes, force: bool = False) -> Path:
    """Atomically write `data` to `path`."""
    with atomic_path(path, force) as tmp:
        tmp.write_bytes(data)
    return Path(path)
