"""A command's output folder, replaced as a whole: results are written into a staging folder and
swapped in only when every file is complete, so the folder always holds one run's complete set (the
old one until the new one is). Only a folder that jointsim wrote is ever replaced (it carries the
``MARKER`` file); any other non-empty folder is refused before the work starts. The folder's lock is
taken before the work too, so a second command on it is refused at once, not after its run. A
symlink is followed (its target is written); on a mount point, which cannot be renamed, the files
are replaced inside it. Files and folders get the user's umask."""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from jointsim.components.block import ModelError

MARKER = ".jointsim-output"  # in every folder jointsim writes: the proof that it may be replaced
_MARKER_TEXT = "written by jointsim; the whole folder is replaced by the next jointsim command into it\n"
_held: dict[Path, int] = {}  # folders this process has locked (reserve() is re-entrant), with the lock fd


def permitted(mode: int) -> int:
    """``mode`` with the process umask applied (what open() would give a new file)."""
    mask = os.umask(0)
    os.umask(mask)
    return mode & ~mask


def target(out: str | Path) -> Path:
    """The folder ``--out`` names: a symlink's target (followed, so the link stays and its target
    gets the results), otherwise the path as given."""
    out = Path(out)
    return Path(os.path.realpath(out)) if out.is_symlink() else out


def check_out(out: str | Path) -> None:
    """Refuse an ``--out`` that jointsim may not write, before any work is done: a file, or a
    non-empty folder that an earlier jointsim command did not write (its files are the user's)."""
    out = target(out)
    if out.exists() and not out.is_dir():
        raise ModelError(f"--out {out} is a file; give a folder")
    if out.is_dir() and not (out / MARKER).exists():
        theirs = sorted(p.name for p in out.iterdir())
        if theirs:
            shown = ", ".join(theirs[:3]) + (f" and {len(theirs) - 3} more" if len(theirs) > 3 else "")
            raise ModelError(f"--out {out} holds files jointsim did not write ({shown}); jointsim replaces its "
                             "output folder whole, so give a new or empty folder")


def _lock_path(out: Path) -> Path:
    parent = out.parent if str(out.parent) else Path(".")
    return parent / f".{out.name}.lock"


@contextlib.contextmanager
def reserve(out: str | Path) -> Iterator[Path]:
    """Hold ``out``'s lock for the block (taken before a command's work, so a second command on the
    same folder is refused at once); re-entrant within this process. Yields the folder to write."""
    out = target(out)
    check_out(out)
    key = out.absolute()
    if key in _held:
        yield out
        return
    lock = _lock_path(out)
    lock.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(lock, os.O_CREAT | os.O_RDWR, permitted(0o666))
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ModelError(f"--out {out}: another jointsim run is writing this folder now") from None
        _held[key] = fd
        try:
            yield out
        finally:
            del _held[key]
    finally:
        os.close(fd)  # releases the lock


@contextlib.contextmanager
def output_folder(out: str | Path) -> Iterator[Path]:
    """Yield a staging folder; on success it becomes ``out`` (the previous ``out`` is removed only
    after), on any failure it is removed and ``out`` is left as it was."""
    with reserve(out) as out:
        parent = out.parent if str(out.parent) else Path(".")
        parent.mkdir(parents=True, exist_ok=True)
        for stale in parent.glob(f".{out.name}.new-*"):  # left by a run that was killed
            shutil.rmtree(stale, ignore_errors=True)
        inside = out.is_dir() and os.path.ismount(out)  # a mount point: stage inside it, move files
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.new-", dir=out if inside else parent))
        os.chmod(stage, permitted(0o777))
        try:
            (stage / MARKER).write_text(_MARKER_TEXT)
            yield stage
            (_swap_inside if inside else _swap)(stage, out)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise


def save_partial(out: str | Path, write: Callable[[Path], object]) -> Path:
    """A failed run's partial result, ``write(path)``, as ``out``/result.partial.npz: beside the
    previous complete output when ``out`` holds one (that set is kept), else as a new folder."""
    with reserve(out) as folder:
        if folder.is_dir() and (folder / MARKER).exists():
            path = folder / "result.partial.npz"
            write(path)  # the writers are atomic: a temporary file renamed into place
            return path
        with output_folder(folder) as stage:
            write(stage / "result.partial.npz")
        return folder / "result.partial.npz"


@contextlib.contextmanager
def records_folder(out: str | Path) -> Iterator[Path]:
    """A scratch folder beside ``out`` (on its filesystem, not a RAM-backed /tmp) for a run's
    streamed records, removed on every exit; those of killed runs (their process gone) are removed
    by the next run beside them."""
    out = target(out)
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    for stale in parent.glob(f".{out.name}.records-*"):
        if not _alive(stale.name.rsplit("-", 2)[-2]):
            shutil.rmtree(stale, ignore_errors=True)
    folder = Path(tempfile.mkdtemp(prefix=f".{out.name}.records-{os.getpid()}-", dir=parent))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _alive(pid: str) -> bool:
    """Whether the process that made a scratch folder still runs (a name without a pid: assume so)."""
    if not pid.isdigit():
        return True
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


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


def _swap_inside(stage: Path, out: Path) -> None:
    """On a mount point (which cannot be renamed): the previous output's entries are removed and the
    new ones moved in, each by a rename within the mount; the marker goes last, once all is there."""
    for old in out.iterdir():
        if old != stage and old.name != MARKER:
            shutil.rmtree(old) if old.is_dir() and not old.is_symlink() else old.unlink()
    for new in stage.iterdir():
        if new.name != MARKER:
            os.replace(new, out / new.name)
    os.replace(stage / MARKER, out / MARKER)
    stage.rmdir()
