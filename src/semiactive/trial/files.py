"""Whole-or-nothing writes of a trial folder's files: JSON replaced atomically, one line
appended or none, the summary written somewhere whatever the disk, and the space a trial sets
aside at its start for its end (:func:`reserve_space`)."""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def _write_all(write: Callable[[memoryview], int], data: bytes) -> None:
    """Call ``write`` (an unbuffered write: returns the bytes it took) until ``data`` is out.
    An OSError carries ``written``: the bytes that reached the file before it."""
    view = memoryview(data)
    done = 0
    try:
        while done < len(data):
            n = write(view[done:])
            if not n:  # a write that accepts nothing would loop forever
                raise OSError(errno.EIO, "write accepted 0 bytes")
            done += n
    except OSError as e:
        e.written = done
        raise



#: the space set aside in a trial folder for its last rows and its summary [bytes]
RESERVE_BYTES = 256 * 1024
RESERVE_NAME = ".reserve"


def reserve_space(folder: str | Path, size: int = RESERVE_BYTES) -> Path:
    """Set ``size`` bytes aside in ``folder`` (a file of that many bytes, written, not sparse)
    for the end of a trial on a disk that fills up; returns its path. OSError (and no file
    left) when even that does not fit: the trial must not start."""
    p = Path(folder) / RESERVE_NAME
    try:
        _write_file(p, b"\0" * size)
    except OSError:
        with contextlib.suppress(OSError):
            p.unlink()
        raise
    return p


def release_reserve(reserve: str | Path | None) -> bool:
    """Delete the reserve file (its space is free again); True if there was one."""
    if reserve is None:
        return False
    try:
        Path(reserve).unlink()
    except OSError:
        return False
    return True


def _write_file(path: Path, payload: bytes) -> None:
    """Write ``payload`` to a new file ``path`` and ``fsync`` it (OSError on failure)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        _write_all(lambda b: os.write(fd, b), payload)
        os.fsync(fd)
    finally:
        os.close(fd)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Replace ``path`` by ``text`` atomically: a temporary file in the same folder, fsync,
    rename. On any failure (disk full, ...) the earlier file, if any, is untouched, the
    temporary file is removed and the error is raised."""
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        _write_file(tmp, text.encode())
        os.replace(tmp, p)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as indented JSON with :func:`write_text_atomic`; inf/nan become null.
    Unserialisable data raises before any file is touched."""
    write_text_atomic(path, json.dumps(_clean(data), indent=2, allow_nan=False) + "\n")


def append_line(path: str | Path, line: str, opener: Callable[[Path], Any] | None = None
                ) -> None:
    """Append one whole ``line`` (ending in a newline) to ``path`` and fsync, or leave the
    file as it was: a failed or short write is cut back and the OSError raised (for a stop
    row added after the recorder is closed, e.g. by a watchdog)."""
    if not line.endswith("\n"):
        raise ValueError("append_line: the line must end with a newline")
    p = Path(path)
    f = (opener or (lambda q: open(q, "ab", buffering=0)))(p)  # noqa: SIM115
    try:
        size = f.seek(0, os.SEEK_END)
        try:
            _write_all(f.write, line.encode())
            os.fsync(f.fileno())
        except OSError:
            f.truncate(size)
            raise
    finally:
        f.close()


def summary_fallbacks(path: Path) -> list[Path]:
    """Where a summary goes when its folder takes nothing more: beside the folder
    (``<folder>.summary.json``), then the temporary directory."""
    folder = path.parent
    return [folder.parent / f"{folder.name}.summary.json",
            Path(tempfile.gettempdir()) / f"semiactive-{folder.name}.summary.json"]


def write_summary(path: str | Path, summary: dict) -> str | None:
    """Write ``summary.json`` with :func:`write_json`; if that fails (disk full), into the
    first of :func:`summary_fallbacks` that takes it. Returns None when it is in the folder,
    else the one line for stderr that says where it went (or that it went nowhere) and why the
    trial ended."""
    path = Path(path)
    try:
        write_json(path, summary)
    except OSError as e:
        reason = summary.get("stop_reason", "unknown") if isinstance(summary, dict) else "?"
        first = f"{path}: not written ({e.strerror or e})"
        for alt in summary_fallbacks(path):
            try:
                write_json(alt, summary)
            except OSError:
                continue
            return f"{first}; written to {alt} instead; the trial ended: {reason}"
        return f"{first}, nor beside it; the trial ended: {reason}"
    return None


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v
