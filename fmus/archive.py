"""Safe handling of untrusted FMU/SSP archives: check every member before extracting any."""

from __future__ import annotations

import shutil
import stat
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

MAX_MEMBER_BYTES = 512 * 1024**2
MAX_TOTAL_BYTES = 1024**3
MAX_MEMBERS = 10_000
MAX_RATIO = 200  # uncompressed / compressed of a member over 1 MiB: binaries and data reach ~10, bombs ~1000


class ArchiveError(ValueError):
    """An FMU or SSP archive is missing, corrupt or unsafe to extract."""


def check_archive(path: str | Path, kind: str = "FMU") -> list[zipfile.ZipInfo]:
    """The members of a zip archive after checking it is complete and safe: no absolute paths,
    no '..', no links, no oversize or bomb-like members (all from the headers, before anything is
    decompressed), then the CRC of every member. Raises ArchiveError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ArchiveError(f"{kind} file not found: {path}")
    try:
        with zipfile.ZipFile(path) as zf:
            members = zf.infolist()
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ArchiveError(f"{kind} {path}: not a readable zip archive (truncated or corrupt?): {exc}") from None
    _check_headers(path, kind, members)
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ArchiveError(f"{kind} {path}: not a readable zip archive (truncated or corrupt?): {exc}") from None
    if bad is not None:
        raise ArchiveError(f"{kind} {path}: member {bad} is corrupt (CRC mismatch)")
    return members


def _check_headers(path: Path, kind: str, members: list[zipfile.ZipInfo]) -> None:
    """What the central directory tells without decompressing: count, paths, links, sizes, ratios."""
    if len(members) > MAX_MEMBERS:
        raise ArchiveError(f"{kind} {path}: {len(members)} members, more than {MAX_MEMBERS}")
    total = 0
    for m in members:
        name = m.filename
        parts = PurePosixPath(name.replace("\\", "/")).parts
        if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":") or ".." in parts:
            raise ArchiveError(f"{kind} {path}: unsafe member path '{name}' (absolute or '..')")
        if stat.S_ISLNK(m.external_attr >> 16):
            raise ArchiveError(f"{kind} {path}: member '{name}' is a symbolic link")
        if m.file_size > MAX_MEMBER_BYTES:
            raise ArchiveError(f"{kind} {path}: member '{name}' is {m.file_size} bytes, "
                               f"over the {MAX_MEMBER_BYTES} byte limit")
        if m.file_size > 1024**2 and m.file_size > MAX_RATIO * max(m.compress_size, 1):
            raise ArchiveError(f"{kind} {path}: member '{name}' expands {m.file_size // max(m.compress_size, 1)}x "
                               f"({m.file_size} bytes from {m.compress_size}): refused as a zip bomb")
        total += m.file_size
    if total > MAX_TOTAL_BYTES:
        raise ArchiveError(f"{kind} {path}: {total} bytes uncompressed, over {MAX_TOTAL_BYTES}")


def extract_private(path: str | Path, kind: str = "FMU") -> Path:
    """Check, then extract into a new private temporary folder (mode 0700); caller removes it."""
    check_archive(path, kind)
    dest = Path(tempfile.mkdtemp(prefix="jointsim_fmu_"))
    try:
        with zipfile.ZipFile(path) as zf:
            for m in zf.infolist():
                target = (dest / m.filename).resolve()
                if dest.resolve() not in target.parents and target != dest.resolve():
                    raise ArchiveError(f"{kind} {path}: member '{m.filename}' leaves the folder")
                zf.extract(m, dest)
    except BaseException:
        shutil.rmtree(dest, ignore_errors=True)
        raise
    return dest
