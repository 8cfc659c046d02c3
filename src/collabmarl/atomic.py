"""Writing files so that a reader sees each one whole, and a full disk stops the write cleanly.

Three kinds of write, each safe on a full disk (and against a writer killed part way):

- a whole file (JSON, YAML, a csv cut back on resume) goes to a temporary sibling, renamed
  over the old one (:func:`atomic_write_bytes`): a reader sees the old version or the new one;
- a line appended to a log (a csv row, a JSON line) goes out in one ``write`` on a file opened
  ``O_APPEND``, and is cut back off if the write falls short (:func:`append_line`); readers
  take only the lines that end in a newline (:func:`whole_lines`);
- a set of files (a report) is written into a temporary folder first, then renamed into place
  (:func:`move_into`): renames need no space, so a full disk stops the build before any old
  file is touched.

A write that fails for lack of space raises :class:`DiskFull`, which names the file, what was
being written and the folder's free space (:func:`disk_full`).

A writer killed between creating its temporary sibling and renaming it (SIGKILL, a crash of the
machine) leaves that sibling behind; the next writer of the file, holding the lock its writers
take, removes it (:func:`remove_dead_temporaries`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from collabmarl.errors import CollabError

__all__ = [
    "LOW_SPACE_BYTES",
    "DiskFull",
    "append_line",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "disk_full",
    "find_disk_full",
    "move_into",
    "remove_dead_temporaries",
    "whole_lines",
]

LOW_SPACE_BYTES = 1 << 20
"""Free space under which a writer's unspecific error (torch.save's stream error) is taken for a
full disk."""

_FULL = (errno.ENOSPC, errno.EDQUOT)
_TEMPORARY = re.compile(r"\.(?P<name>.+)\.[a-z0-9_]{8}")
"""A temporary sibling of :func:`atomic_write_bytes`: ``.NAME.`` and :func:`tempfile.mkstemp`'s
eight characters (lower-case letters, digits, underscore)."""


class DiskFull(CollabError):
    """A write stopped by a full disk. The file it wrote is as it was before (old version, whole,
    or absent) and no partial file is left; rerunning once space is freed goes on."""


def disk_full(
    path: str | Path, what: str, err: BaseException, *, atomic: bool = True
) -> DiskFull | None:
    """The error to raise when writing ``what`` to ``path`` failed because its disk is full
    (``ENOSPC`` or ``EDQUOT``, or a C++ writer's stream error with under
    :data:`LOW_SPACE_BYTES` free), naming the file, its folder's free space and what was being
    written; None for any other failure. ``atomic``: the write was one of ours, whole or not at
    all (False: another library's, which may have left its file partial).

    >>> disk_full("/x/y.json", "a JSON file", OSError(errno.EACCES, "denied")) is None
    True
    >>> str(disk_full("/x/y.json", "a JSON file", OSError(errno.ENOSPC, "No space")))[:60]
    'the disk is full: writing a JSON file to /x/y.json failed (O'
    """
    free = _free_bytes(Path(path).parent)
    full = isinstance(err, OSError) and err.errno in _FULL
    # torch.save reports a full disk as RuntimeError ("iostream error", "failed writing file").
    low = free is not None and free < LOW_SPACE_BYTES
    if not full and not (isinstance(err, RuntimeError) and low):
        return None
    return DiskFull(
        _message(f"writing {what} to {path}", Path(path).parent, err, free, atomic=atomic)
    )


def find_disk_full(err: BaseException, folder: str | Path, what: str = "a file") -> DiskFull | None:
    """The :class:`DiskFull` behind ``err``: ``err`` itself or one in its chain (``__cause__``,
    ``__context__``: a full disk often breaks the error handling that follows it too), or one
    made from an ``ENOSPC``/``EDQUOT`` OSError of a writer that is not ours (writing ``what``,
    named by its file when it names one, else by ``folder``), or from a RuntimeError while
    ``folder`` has under :data:`LOW_SPACE_BYTES` free (a C++ writer's stream error); None when
    the disk was not full.

    >>> find_disk_full(ValueError("x"), "/tmp") is None
    True
    >>> str(find_disk_full(OSError(errno.ENOSPC, "No space left"), "/tmp/run"))[:52]
    'the disk is full: writing a file under /tmp/run fail'
    """
    seen: list[BaseException] = []
    for each in _chain(err):
        if isinstance(each, DiskFull):
            return each
        seen.append(each)
    for each in seen:
        if isinstance(each, OSError) and each.errno in _FULL:
            if each.filename:
                return disk_full(each.filename, what, each, atomic=False)
            where = Path(folder)
            doing = f"writing {what} under {where}"
            return DiskFull(_message(doing, where, each, _free_bytes(where), atomic=False))
    free = _free_bytes(Path(folder))
    if free is not None and free < LOW_SPACE_BYTES:  # a C++ writer's stream error
        for each in seen:
            if isinstance(each, RuntimeError):
                doing = f"writing {what} under {folder}"
                return DiskFull(_message(doing, Path(folder), each, free, atomic=False))
    return None


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _umask()
"""The process's umask, read once at import (reading it means setting it)."""


def atomic_write_bytes(path: str | Path, data: bytes, what: str) -> None:
    """Write ``data`` to ``path`` through a temporary sibling and :func:`os.replace`, so that a
    reader sees the old file or the new one, whole. ``what`` names the file in an error. The
    data reach the disk before the rename (``fsync``), so a crash of the machine cannot leave an
    empty file under the name, and the file gets the mode a plain ``open`` would give it
    (``0o666`` less the umask; a temporary file is made owner-only), so that others sharing the
    folder can read it.

    Raises:
        DiskFull: when the disk is full (:func:`disk_full`); the old file is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as err:
        raise disk_full(path, what, err) or err from None
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_UMASK)
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        raise disk_full(path, what, err) or err from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def remove_dead_temporaries(
    folder: str | Path,
    *,
    only: tuple[str, ...] | None = None,
    skip: tuple[str, ...] = (),
    suffixes: tuple[str, ...] = (),
    recursive: bool = False,
) -> list[Path]:
    """Remove, in ``folder`` (and below it, with ``recursive``), the temporary siblings that
    writers killed part way through :func:`atomic_write_bytes` left (``.NAME.XXXXXXXX``): those
    of the files named in ``only`` (None: of any file) but not in ``skip``, and the hidden
    files whose names end in one of ``suffixes`` (another writer's temporary, such as a
    checkpoint's ``.partial``). Returns what it removed.

    Only the one writer of those files may call it, holding the lock that every writer of them
    takes (a sweep's driver lock, a run's lock): a live writer's temporary file would vanish
    under it.

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     for name in (".status.json.k2_9xq0a", ".status.json.keep", "status.json"):
    ...         _ = (Path(d) / name).write_text("{}")
    ...     [p.name for p in remove_dead_temporaries(d, only=("status.json",))]
    ...     sorted(p.name for p in Path(d).iterdir())
    ['.status.json.k2_9xq0a']
    ['.status.json.keep', 'status.json']
    """
    removed = []
    found = Path(folder).rglob(".*") if recursive else Path(folder).glob(".*")
    for path in sorted(found):
        match = _TEMPORARY.fullmatch(path.name)
        name = None if match is None else match["name"]
        dead = name is not None and name not in skip and (only is None or name in only)
        if (dead or path.name.endswith(suffixes)) and path.is_file():
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


def atomic_write_text(path: str | Path, text: str, what: str) -> None:
    """:func:`atomic_write_bytes` of UTF-8 ``text``."""
    atomic_write_bytes(path, text.encode("utf-8"), what)


def atomic_write_json(path: str | Path, data: Any, what: str = "a JSON file", **dump: Any) -> None:
    """:func:`atomic_write_bytes` of ``data`` as JSON (``indent=1`` unless ``dump`` says
    otherwise; ``dump`` goes to :func:`json.dumps`). A value that does not serialise raises
    before anything is written."""
    atomic_write_text(path, json.dumps(data, **{"indent": 1, **dump}), what)


def append_line(path: str | Path, line: str, what: str, *, fsync: bool = False) -> None:
    """Append ``line`` (which ends in a newline) to ``path`` as one whole line; ``fsync``
    flushes it to the disk before returning.

    The line goes out in a single ``write`` on a file opened with ``O_APPEND``. A write that
    falls short (a full disk) is cut back off, so the file ends where it ended before; a writer
    killed part way (even by SIGKILL) leaves at most a torn last line with no newline, which
    :func:`whole_lines` leaves out, and which the next append cuts off first so that it never
    glues onto the next line.

    Raises:
        DiskFull: when the disk is full; the file is as it was before the call.
    """
    if not line.endswith("\n"):
        raise ValueError(f"append_line: {line[-40:]!r} does not end in a newline")
    data = line.encode("utf-8")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
    except OSError as err:
        raise disk_full(path, what, err) or err from None
    size = 0
    try:
        size = os.fstat(fd).st_size
        if size and os.pread(fd, 1, size - 1) != b"\n":
            size = os.pread(fd, size, 0).rfind(b"\n") + 1
            os.ftruncate(fd, size)
        written = os.write(fd, data)
        if written != len(data):
            raise OSError(errno.ENOSPC, f"wrote {written} of {len(data)} bytes", str(path))
        if fsync:
            os.fsync(fd)
    except OSError as err:
        with contextlib.suppress(OSError):
            os.ftruncate(fd, size)  # a shorter file needs no space
        raise disk_full(path, what, err) or err from None
    finally:
        os.close(fd)


def whole_lines(text: str) -> list[str]:
    """The lines of ``text`` that end in a newline: the piece after the last newline is empty,
    or a line whose write was cut short, and is left out.

    >>> whole_lines("0,1.5\\n1,2.5\\n2,3.")
    ['0,1.5', '1,2.5']
    """
    return text.split("\n")[:-1]


def move_into(built: str | Path, out: str | Path) -> list[Path]:
    """Move every file under the folder ``built`` to the same place under ``out`` (replacing
    what is there), then remove ``built``; returns the moved files' new paths.

    ``built`` must be on the same filesystem as ``out`` (inside it, or a sibling): each move is
    a rename, which needs no space, so a set of files written whole into ``built`` replaces the
    old set even on a full disk.
    """
    built, out = Path(built), Path(out)
    moved = []
    for source in _files(built):
        target = out / source.relative_to(built)
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(source, target)
        moved.append(target)
    shutil.rmtree(built)
    return moved


def _files(folder: Path) -> Iterator[Path]:
    for root, _, names in sorted(os.walk(folder)):
        for name in sorted(names):
            yield Path(root) / name


def _chain(err: BaseException) -> Iterator[BaseException]:
    seen: set[int] = set()
    todo: list[BaseException] = [err]
    while todo:
        each = todo.pop(0)
        if id(each) in seen:
            continue
        seen.add(id(each))
        yield each
        todo += [e for e in (each.__cause__, each.__context__) if e is not None]


def _free_bytes(folder: Path) -> int | None:
    try:
        return shutil.disk_usage(folder).free
    except OSError:
        return None


def _message(
    doing: str, folder: Path, err: BaseException, free: int | None, *, atomic: bool
) -> str:
    """The error of a full disk; ``atomic`` says whether the failed write was one of ours
    (whole or not at all) or another library's, which may have left its file partial."""
    text = str(err).strip()
    why = text.splitlines()[0] if text else repr(err)
    left = "an unknown number of bytes" if free is None else f"{free:,} bytes"
    kept = (
        "The write was atomic (a temporary file renamed into place, or one whole line "
        "appended), so the file holds its old version, whole, and nothing half-written was left."
        if atomic
        else "That write was not one of collab-marl's own, so its file may be partial; the "
        "checkpoints and records that a rerun reads are written whole."
    )
    return (
        f"the disk is full: {doing} failed ({type(err).__name__}: {why}); {folder} has {left} "
        f"free. {kept} Free some space, then rerun the same command."
    )
