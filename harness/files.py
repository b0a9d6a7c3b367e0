"""Every write of a result (a results folder's files, images, tables) goes through here, so each one is whole or not there at all:
a replaced file is written beside its target and renamed over it; an append that fails is cut
back to where it started. A failed write (a full disk, a read-only mount) raises WriteError,
one line naming the file, and leaves no temporary file behind."""
from __future__ import annotations

import errno
import json
import os
import stat
from pathlib import Path

import numpy as np

# What a full or read-only file system says: no later write can succeed, so a run stops at once
# instead of logging every remaining point as failed.
FATAL_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG})


class FileError(ValueError):
    """A file the suite reads or writes cannot be used: one line naming it and what to do."""


class WriteError(FileError):
    """A write failed; what was written before it is unchanged."""

    def __init__(self, path: Path, exc: OSError):
        self.path, self.errno, self.strerror = Path(path), exc.errno, exc.strerror or str(exc)
        hint = {errno.ENOSPC: "free some space", errno.EDQUOT: "free some space (disk quota)",
                errno.EROFS: "the file system is read-only: use another --out",
                errno.EACCES: "no permission: use another --out"}.get(exc.errno, "check the folder")
        super().__init__(f"cannot write {path}: {exc.strerror or exc} ({hint}); what was committed before is "
                         "unchanged, rerun the same command to continue")


def is_fatal_write(exc: BaseException) -> bool:
    return isinstance(exc, WriteError) or (isinstance(exc, OSError) and exc.errno in FATAL_WRITE_ERRNOS)


def remove_temporaries(folder: Path) -> list[str]:
    """Remove what a killed writer left in `folder` (a `NAME.tmp` or `.NAME.tmp` beside its target):
    only the holder of the folder's lock calls this, so no live writer owns them."""
    gone = []
    for p in Path(folder).glob("*.tmp"):
        if p.is_file():
            _remove(p)
            gone.append(p.name)
    return gone


def atomic_write(path: Path, data: str | bytes):
    """Replace `path` with `data` whole: written beside it, flushed to disk, renamed over it."""
    raw = data.encode() if isinstance(data, str) else data
    atomic_write_with(path, lambda tmp: Path(tmp).write_bytes(raw))


def not_regular(path) -> str | None:
    """What `path` is when it is there but not a regular file ('a directory', 'a FIFO', 'a
    character device'...); None for a regular file or nothing. A rename over it would replace
    what is not ours (a device node, a pipe another program reads), so writers refuse it."""
    try:
        mode = os.stat(path).st_mode
    except OSError:  # absent, or not even looked at: the write itself says why it fails
        return None
    for test, name in ((stat.S_ISREG, None), (stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return "not a regular file"


def atomic_write_with(path: Path, write):
    """Replace `path` with what `write(tmp)` writes to a file beside it (pandas' to_csv, savefig):
    flushed to disk, renamed over it; nothing left behind if it fails. Only a regular file is
    replaced (FileError otherwise, before anything is written)."""
    path = Path(path)
    kind = not_regular(path)
    if kind:
        raise FileError(f"{path}: is {kind}, not a regular file: not written over; name a file to write")
    tmp = path.with_name(path.name + ".tmp")
    try:
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        _remove(tmp)
        raise WriteError(path, exc) from None
    except BaseException:
        _remove(tmp)
        raise


def save_figure(fig, path, **savefig):
    """A matplotlib figure written whole, in the format its extension names (atomic_write_with:
    WriteError naming the file, no temporary file left). Every figure the suite writes goes
    through here, because matplotlib's PDF writer, when a write fails (a full disk), raises an
    AttributeError from its clean-up ("'Stream' object has no attribute 'pos'") with the
    OSError only as its context: the OSError is what happened, so it is what is reported."""
    path = Path(path)

    def write(tmp):
        try:
            fig.savefig(tmp, format=path.suffix[1:] or "png", **savefig)
        except OSError:
            raise
        except Exception as exc:
            cause = exc.__context__
            while cause is not None and not isinstance(cause, OSError):
                cause = cause.__context__
            if cause is None:
                raise
            raise cause from None

    atomic_write_with(path, write)


def append(path: Path, text: str | bytes):
    """Append whole lines, starting on a fresh line whatever the file ends with (a write torn by a
    kill must not glue onto the next record). A failed append is cut back to where it began.
    Unbuffered, so nothing of a failed write is left in a buffer to reach the file later. Bytes
    are written as they are (a line kept aside keeps its bytes, UTF-8 or not)."""
    path = Path(path)
    raw = text.encode() if isinstance(text, str) else bytes(text)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
    except OSError as exc:
        raise WriteError(path, exc) from None
    try:
        start = os.lseek(fd, 0, os.SEEK_END)
        if start > 0 and os.pread(fd, 1, start - 1) != b"\n":
            raw = b"\n" + raw
        data = memoryview(raw)
        try:
            while data:
                data = data[os.write(fd, data):]
            os.fsync(fd)
        except OSError as exc:
            try:  # leave nothing half written: the bytes before this append stay as they were
                os.ftruncate(fd, start)
                os.fsync(fd)
            except OSError:
                pass
            raise WriteError(path, exc) from None
    finally:
        os.close(fd)


def append_jsonl(path: Path, rec: dict):
    append(path, json.dumps(rec, default=json_default) + "\n")


def rewrite_jsonl(path: Path, recs: list[dict]):
    atomic_write(path, "".join(json.dumps(r, default=json_default) + "\n" for r in recs))


def read_jsonl(path: Path):
    """The records of a JSON-lines file (lines that are not records are skipped)."""
    path = Path(path)
    if not path.exists():
        return
    for line in read_bytes(path).decode("utf-8", "replace").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by an interrupted run
        if isinstance(rec, dict) and "point_id" in rec:
            yield rec


def read_bytes(path: Path) -> bytes:
    """A folder file's bytes, or one line saying why it cannot be read."""
    try:
        return Path(path).read_bytes()
    except IsADirectoryError:
        raise FileError(f"{path}: is a folder, not a file: move it away (it is not this tool's)") from None
    except OSError as exc:
        raise FileError(f"{path}: cannot be read ({exc.strerror})") from None


def whole_rows(path: Path, **read_csv) -> tuple:
    """A folder's CSV table read from its whole rows only: (the table, what was left out, in
    words). A last line without its newline (a cut copy, a kill) and a row with another number of
    fields than the header are not rows of the table; read as if whole, a cut number reads as a
    smaller one and a cut row as empty cells. Unreadable or not UTF-8: FileError naming the file."""
    import csv
    import io
    import pandas as pd
    path = Path(path)
    try:
        text = read_bytes(path).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileError(f"{path}: not a text file (byte {exc.start} is not UTF-8): not a CSV table") from None
    left = []
    if text and not text.endswith("\n"):
        cut = text.rfind("\n") + 1
        left.append(f"its last line, cut short ({text[cut:][:40]!r})")
        text = text[:cut]
    rows = [r for r in csv.reader(io.StringIO(text, newline="")) if r]
    if not rows:
        raise FileError(f"{path}: empty file (no header, no rows): not a CSV table")
    width = len(rows[0])
    bad = [i + 2 for i, r in enumerate(rows[1:]) if len(r) != width]
    if bad:
        left.append(f"{len(bad)} row(s) without the header's {width} fields (row {bad[0]}"
                    f"{', ...' if len(bad) > 1 else ''})")
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(r for r in rows if len(r) == width)
    buf.seek(0)
    try:
        return pd.read_csv(buf, **read_csv), left
    except pd.errors.ParserError as exc:
        raise FileError(f"{path}: not a readable CSV table ({str(exc).strip().splitlines()[0]})") from None


def json_default(v):
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return str(v)


def _remove(path: Path):
    try:
        os.unlink(path)
    except OSError:
        pass


def check_output_path(path, flag: str, folder: bool = False) -> Path:
    """Before any work: `path` (a file the command writes, or with `folder` a directory it fills)
    can be written. Tried for real (permissions alone miss read-only and pseudo file systems, and
    say yes to root): the missing directories are made, a file is created and removed in the one
    that will hold the output, and what the check made is removed again. ValueError naming the
    flag and the path, else the Path."""
    import tempfile
    p = Path(path)
    label = f"{flag} {p}"
    what = "directory" if folder else "file"
    made: list[Path] = []
    kind = None if folder else not_regular(p)
    if kind and kind != "a directory":
        raise ValueError(f"{label}: is {kind}, not a regular file: not written over; name a file to write")
    try:
        if p.exists() and folder != p.is_dir():
            raise ValueError(f"{label}: is a {'file' if folder else 'directory'}, not a {what}; "
                             f"name a {what} to write")
        holder = p.absolute() if folder else p.absolute().parent
        missing = []
        d = holder
        while not d.exists():
            missing.append(d)
            d = d.parent
        if not d.is_dir():
            raise ValueError(f"{label}: cannot be created: {d} is a file, not a directory; pick another path")
        for m in reversed(missing):
            m.mkdir()
            made.append(m)
        if p.is_file():
            open(p, "ab").close()  # opened for appending, nothing written: the file is unchanged
        else:
            try:
                fd, probe = tempfile.mkstemp(dir=holder, prefix=".write-test-")
            except OSError as exc:
                raise ValueError(f"{label}: cannot write in {holder} ({exc.strerror}); pick another path") from None
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        where = f": {exc.filename}" if exc.filename else ""
        raise ValueError(f"{label}: cannot be written ({exc.strerror}{where}); pick another path") from None
    finally:
        for m in reversed(made):
            try:
                m.rmdir()
            except OSError:
                pass
    return p
