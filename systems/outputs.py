"""A command's output folder, replaced as a whole (issue 18): results are written into a staging
folder beside ``--out`` and swapped in only when every file is complete, so the folder always holds
one run's complete set (the old one until the new one is); a lock keeps two runs on one folder from
mixing their files; files and folders get the user's umask, not 0600."""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from jointsim.components.block import ModelError


def permitted(mode: int) -> int:
    """``mode`` with the process umask applied (what open() would give a new file)."""
    mask = os.umask(0)
    os.umask(mask)
    return mode & ~mask


def check_out(out: str | Path) -> None:
    """Refuse an ``--out`` that cannot become a folder before any work is done."""
    if Path(out).exists() and not Path(out).is_dir():
        raise ModelError(f"--out {out} is a file; give a folder")


@contextlib.contextmanager
def output_folder(out: str | Path) -> Iterator[Path]:
    """Yield a staging folder; on success it becomes ``out`` (the previous ``out`` is removed only
    after), on any failure it is removed and ``out`` is left as it was."""
    out = Path(out)
    check_out(out)
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    lock_fd = os.open(parent / f".{out.name}.lock", os.O_CREAT | os.O_RDWR, permitted(0o666))
    try:
        try:
            fcntl.flock(lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ModelError(f"--out {out}: another jointsim run is writing this folder now") from None
        for stale in parent.glob(f".{out.name}.new-*"):  # left by a run that was killed
            shutil.rmtree(stale, ignore_errors=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.new-", dir=parent))
        os.chmod(stage, permitted(0o777))
        try:
            yield stage
            _swap(stage, out)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
    finally:
        os.close(lock_fd)  # releases the lock


@contextlib.contextmanager
def records_folder(out: str | Path) -> Iterator[Path]:
    """A scratch folder beside ``out`` (on its filesystem, not a RAM-backed /tmp) for a run's
    streamed records, removed on every exit but a kill."""
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix=f".{out.name}.records-", dir=parent))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _swap(stage: Path, out: Path) -> None:
    """``stage`` becomes ``out``: the old folder is moved aside, the new one renamed in (the two
    renames leave out missing for an instant, never half-written), then the old one is deleted."""
    if not out.exists():
        os.replace(stage, out)
        return
    old = out.with_name(f".{out.name}.old-{os.getpid()}")
    shutil.rmtree(old, ignore_errors=True)
    os.replace(out, old)
    try:
        os.replace(stage, out)
    except BaseException:
        os.replace(old, out)  # put the complete old set back
        raise
    shutil.rmtree(old, ignore_errors=True)
