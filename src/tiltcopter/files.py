"""Files in and out: named input files read only as the kind they must be, outputs written atomically.

Reading: :func:`read_text` opens a path only if it is a regular, non-empty file of the expected
suffix and size, decodes it as UTF-8, and never puts any of its content into an error message.

Writing: every output goes to a temporary file in the destination's folder and is renamed into
place (:func:`atomic_path`), so a reader sees the old file or the new one, never a part of one.
A run folder is claimed before a run (:func:`claim_run_folder`) and marked complete after it
(:func:`mark_complete`).  JSON is strict (:func:`dumps`): a non-finite number is refused.
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Sequence

from .errors import InputError, OutputError

__all__ = ["read_text", "atomic_path", "write_text", "write_json", "dumps", "json_safe", "check_output_file",
           "claim_run_folder", "release_run_folder", "mark_complete", "read_toml", "extends_chain", "CLAIM", "COMPLETE",
           "MAX_EXTENDS"]

CLAIM = ".tiltcopter-run"
"""File that claims a run folder: created exclusively before the run starts."""
COMPLETE = "complete.json"
"""Marker written last into a run folder: the run finished and every file listed is whole."""


def read_text(path: str | Path, *, what: str, max_bytes: int, suffixes: Sequence[str] = ()) -> str:
    """The UTF-8 text of ``path`` if it is a regular file ending in one of ``suffixes``, 1 to
    ``max_bytes`` bytes long; else an ``InputError`` naming the path and the reason (never its content).

    A link is followed, and its target must end in an accepted suffix too (so a ``table.csv``
    pointing at a system file is refused).  Files that report no size (``/proc``) are refused as empty.
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputError(f"{p}: no such file; give the path of a {what}") from None
    except OSError as e:
        raise InputError(f"{p}: cannot be opened ({e.strerror}); give the path of a {what}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise InputError(f"{p}: {kind}; give the path of a {what}")
    if suffixes:
        names = {p.suffix.lower(), p.resolve().suffix.lower()}
        if not names <= {s.lower() for s in suffixes}:
            raise InputError(f"{p}: a {what} must be a {' or '.join(suffixes)} file")
    if st.st_size == 0:
        raise InputError(f"{p}: empty file (0 bytes); give the path of a {what}")
    if st.st_size > max_bytes:
        raise InputError(f"{p}: {st.st_size} bytes, more than the {max_bytes} a {what} may have")
    try:
        with open(p, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise InputError(f"{p}: cannot be read ({e.strerror})") from None
    if len(data) > max_bytes:
        raise InputError(f"{p}: more than the {max_bytes} bytes a {what} may have")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"{p}: not UTF-8 text (invalid byte at offset {e.start}); a {what} is UTF-8 text") from None
    if "\x00" in text:
        raise InputError(f"{p}: holds NUL bytes, so it is binary, not a {what}")
    return text


MAX_EXTENDS = 8
"""Longest chain of ``extends`` between files."""


def read_toml(path: Path, what: str, max_bytes: int) -> dict:
    """A TOML file's table, read through :func:`read_text` (kind and size checked)."""
    import tomllib

    text = read_text(path, what=what, max_bytes=max_bytes, suffixes=(".toml",))
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{path}: not valid TOML ({e})") from None
    except RecursionError:
        raise InputError(f"{path}: nested too deeply") from None


def extends_chain(data: dict, path: Path | None, *, what: str, max_bytes: int, merge, preset=None,
                  localise=None, folder: Path | None = None, _seen: tuple = ()) -> dict:
    """``data`` (read from ``path``, or None) with its ``extends`` resolved and ``merge(base, data)``d.

    ``extends`` names a file, relative to the folder of the file that names it (read as ``what``,
    at most ``max_bytes``), or with ``preset`` a shipped name (a name without ``/`` or ``.toml``):
    ``preset(name)`` gives its table.  ``localise(base, folder)`` makes the names inside a base file
    relative to its own folder.  Without ``path`` names resolve in ``folder`` (default the working
    folder).  Cycles and chains longer than ``MAX_EXTENDS`` are refused."""
    if "extends" not in data:
        return data
    data = dict(data)
    name = data.pop("extends")
    where = str(path) if path is not None else "description"
    if not isinstance(name, str) or not name or len(name) > 4096:
        raise InputError(f"{where}: extends names a file (text), got {repr(name)[:40]}")
    if name.endswith(".toml") or "/" in name or preset is None:
        visited = _seen or ((str(path.resolve()),) if path is not None else ())
        if len(visited) > MAX_EXTENDS:
            raise InputError(f"{where}: extends chain longer than {MAX_EXTENDS} files")
        base_dir = path.parent if path is not None else (Path.cwd() if folder is None else Path(folder))
        target = Path(name) if Path(name).is_absolute() else base_dir / name
        key = str(target.resolve())
        if key in visited:
            raise InputError(f"{where}: extends {name!r} makes a cycle (a file extends itself through it)")
        base = read_toml(target, what, max_bytes)
        chain = visited + (key,)
        if localise is not None:
            base = localise(base, target.parent)
        base = extends_chain(base, target, what=what, max_bytes=max_bytes, merge=merge, preset=preset,
                             localise=localise, _seen=chain)
    else:
        base = preset(name)
    return merge(base, data)


def _mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_MODE = _mode()


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) to write to; on a clean exit it is flushed
    to disk and renamed onto ``path``, on an error removed.  The folder must exist."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    except FileNotFoundError:
        raise OutputError(f"{path}: folder {path.parent} does not exist; create it or give another path") from None
    except OSError as e:
        raise OutputError(f"{path}: cannot write in {path.parent} ({e.strerror})") from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, _MODE)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def dumps(obj: Any, **kw) -> str:
    """Strict JSON: ``NaN`` and infinities are refused (``ValueError``), as JSON has no such numbers;
    convert them first (``metrics.json_record``).  Non-ASCII text is escaped."""
    return json.dumps(obj, allow_nan=False, ensure_ascii=True, **kw)


def write_json(path: str | Path, obj: Any, indent: int | None = 2) -> Path:
    return write_text(path, dumps(obj, indent=indent) + "\n")


def check_output_file(path: str | Path, what: str = "--out") -> Path:
    """Check, before any computing, that a file can be written at ``path``: its folder exists and
    is writable, and ``path`` is not a folder.  Returns the path."""
    p = Path(path)
    folder = p.parent
    if p.name in ("", ".", ".."):
        raise OutputError(f"{what} {str(path)!r}: give a file name, not a folder")
    if p.is_dir():
        raise OutputError(f"{what} {p}: is a folder; give a file name")
    if not folder.is_dir():
        raise OutputError(f"{what} {p}: folder {folder} does not exist; create it or give another path")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {p}: folder {folder} is not writable")
    return p


def claim_run_folder(path: str | Path, *, what: str = "--out") -> tuple[Path, Path | None]:
    """Claim a run folder for this process, before the run: ``(folder, taken)``.

    The folder is created (with its parents), or used if it exists and is empty; the claim is a
    file ``CLAIM`` created exclusively, so of two runs started at once only one gets a folder.
    If ``path`` holds anything already (another run, finished or not), the run gets a folder of
    its own, ``path-2``, ``path-3``, ...; ``taken`` is then ``path``, else ``None``.
    """
    base = Path(path)
    if base.name in ("", ".", ".."):
        raise OutputError(f"{what} {str(path)!r}: give a folder name for the run (not {str(path) or 'empty'!r})")
    if base.exists() and not base.is_dir():
        raise OutputError(f"{what} {base}: is a file; give a folder for the run")
    try:
        base.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{what} {base}: cannot create its folder {base.parent} ({e.strerror})") from None
    for n in range(1, 1000):
        cand = base if n == 1 else base.with_name(f"{base.name}-{n}")
        try:
            cand.mkdir(exist_ok=True)
        except FileExistsError:        # a file of that name
            continue
        except OSError as e:
            raise OutputError(f"{what} {cand}: cannot create the run folder ({e.strerror})") from None
        if any(cand.iterdir()):
            continue
        try:
            fd = os.open(cand / CLAIM, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            continue
        except OSError as e:
            raise OutputError(f"{what} {cand}: cannot claim the run folder ({e.strerror})") from None
        with os.fdopen(fd, "w") as f:
            f.write(dumps({"pid": os.getpid(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}) + "\n")
        return cand, (None if n == 1 else base)
    raise OutputError(f"{what} {base}: {base}-2 ... {base}-999 are all taken; give another folder")


def release_run_folder(folder: str | Path) -> None:
    """Give a claimed folder back when its run wrote nothing (it failed before its first file):
    the claim and the then empty folder go, so the next run may use the name."""
    folder = Path(folder)
    try:
        if {p.name for p in folder.iterdir()} == {CLAIM}:
            (folder / CLAIM).unlink()
            folder.rmdir()
    except OSError:
        pass


def mark_complete(folder: str | Path, files: Sequence[str]) -> Path:
    """Write the completion marker listing ``files`` (names in ``folder``) with their sizes, last."""
    folder = Path(folder)
    sizes = {name: (folder / name).stat().st_size for name in files}
    return write_json(folder / COMPLETE, {"status": "complete", "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                                          "files": sizes})


def json_safe(obj: Any, _path: str = "", _nulls: dict | None = None) -> tuple[Any, dict[str, str]]:
    """``(copy, nulls)``: ``obj`` with every non-finite number replaced by ``None`` (NumPy scalars and
    arrays as plain lists), and ``nulls`` mapping each replaced place (``key.0.sub``) to the value it held."""
    import math

    import numpy as np

    nulls = {} if _nulls is None else _nulls
    if isinstance(obj, np.ndarray):
        obj = obj.tolist()
    elif isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        nulls[_path or "(value)"] = f"not a finite number ({obj})"
        return None, nulls
    if isinstance(obj, dict):
        return {k: json_safe(v, f"{_path}.{k}" if _path else str(k), nulls)[0] for k, v in obj.items()}, nulls
    if isinstance(obj, (list, tuple)):
        return [json_safe(v, f"{_path}.{i}" if _path else str(i), nulls)[0] for i, v in enumerate(obj)], nulls
    return obj, nulls


def lock_parts_folder(out: Path, parts: Path):
    """Create a resumable sweep's folder of finished chunks ``parts`` (inside run folder ``out``)
    and hold its lock, so that two sweeps never write one folder: the open lock file (closing it
    releases the lock), or an ``OutputError`` naming the folder."""
    import fcntl

    try:
        parts.mkdir(exist_ok=True)
    except OSError as e:
        raise OutputError(f"--out {out}: cannot create {parts} for the finished chunks ({e.strerror})") from None
    lock = open(parts / "lock", "a")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        raise OutputError(f"--out {out}: another sweep is writing it now (its chunks are in {parts})") from None
    return lock
