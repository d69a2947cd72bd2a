"""Writing artefacts safely: a file is either the old one or the complete new one, never half."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from .. import __version__

#: The bimode_edu package's folder (the wheel's, or a source checkout's).
PACKAGE = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path``, on any
    error removed. A reader sees the old file or the complete new one, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def file_lock(path: str | os.PathLike, waiting: Callable[[], None] | None = None) -> Iterator[None]:
    """Hold an exclusive lock on ``path`` (created if absent) for the block, so that two
    processes doing the same cached work take turns and the second finds the first's results.
    ``waiting()`` is called once if another process holds the lock, before waiting for it.

    The lock is the ``filelock`` package's: ``flock`` on Linux and macOS, ``msvcrt.locking`` on
    Windows, so that no platform runs the block unlocked."""
    from filelock import FileLock, Timeout

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(path)
    try:
        lock.acquire(timeout=0)
    except Timeout:
        if waiting is not None:
            waiting()
        lock.acquire()
    try:
        yield
    finally:
        lock.release()


def atomic_write(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    A failed write (a full disk, a read-only folder) raises ``OSError`` naming ``path``, and
    leaves neither a temporary file nor a changed ``path`` behind."""
    try:
        with atomic_path(path) as tmp:
            tmp.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)
    except DiskFullError:
        raise
    except OSError as err:
        if err.errno == errno.ENOSPC:
            raise DiskFullError.writing(path, len(data)) from err
        if err.errno is None:
            raise
        raise OSError(err.errno, err.strerror, str(path)) from err
    return Path(path)


class DiskFullError(OSError):
    """The disk filled up while writing a file (``filename``); nothing of it was left behind."""

    @classmethod
    def writing(cls, path: str | os.PathLike, size: int) -> DiskFullError:
        free = _free_bytes(Path(path).parent)
        where = f" ({free / 1e6:.1f} MB free there)" if free is not None else ""
        return cls(
            errno.ENOSPC,
            f"the disk is full: {size / 1e6:.1f} MB could not be written"
            f"{where}; nothing of the file was kept",
            str(path),
        )


class OutputLocationError(ValueError):
    """An output folder that cannot be used: not a folder, not writable, or too little space."""


def _free_bytes(path: Path) -> int | None:
    try:
        return shutil.disk_usage(path).free
    except OSError:
        return None


def check_output_dir(path: str | os.PathLike, what: str = "--out", need_bytes: int = 0) -> Path:
    """Check, before any work, that ``path`` is (or can become) a writable folder with about
    ``need_bytes`` free; raise :class:`OutputLocationError` naming ``what`` and ``path`` otherwise.

    Nothing is created: a missing folder is checked through its nearest existing parent, by
    creating and removing a probe file there (the only test that read-only mounts, permissions
    and ACLs all answer truthfully)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputLocationError(
            f"{what} {path}: exists and is not a folder; expected a folder "
            "(existing or to be created)"
        )
    base = path
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise OutputLocationError(
            f"{what} {path}: {base} is a file, so the folder cannot be created"
        )
    try:
        fd, probe = tempfile.mkstemp(dir=base, prefix=".bimode-edu-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        reason = err.strerror or str(err)
        verb = "written" if base == path else f"created (in {base})"
        raise OutputLocationError(f"{what} {path}: cannot be {verb}: {reason}") from err
    free = _free_bytes(base)
    if need_bytes and free is not None and free < need_bytes:
        raise OutputLocationError(
            f"{what} {path}: {free / 1e6:.1f} MB free, about {need_bytes / 1e6:.1f} MB needed"
        )
    return path


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes (read in 1 MiB blocks)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_figure(fig, path: str | os.PathLike, dpi: int = 110) -> Path:
    """Save a matplotlib figure atomically (PNG, SVG or PDF by the suffix)."""
    from io import BytesIO

    buffer = BytesIO()
    fig.savefig(buffer, format=Path(path).suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    return atomic_write(path, buffer.getvalue())


def write_json(path: str | os.PathLike, obj: Any, strict: bool = False) -> Path:
    """Pretty JSON, atomically. ``strict``: NaN and infinities become ``null``, so that the file
    is standard JSON (for browsers and other languages) rather than Python's extension."""
    if strict:
        obj = json.loads(json.dumps(obj, default=_jsonable), parse_constant=lambda _: None)
    return atomic_write(
        path,
        json.dumps(obj, indent=2, sort_keys=False, default=_jsonable, allow_nan=not strict) + "\n",
    )


def plain(obj: Any) -> Any:
    """``obj`` as plain JSON types: arrays and tensors as nested lists, numpy scalars as numbers,
    paths as text, mappings (keys as text) and sequences recursively; anything else as it is.
    The one normaliser of everything written as JSON or hashed into a key."""
    if hasattr(obj, "tolist") and hasattr(obj, "shape"):  # numpy arrays and scalars, tensors
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, Mapping):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    return obj


def _jsonable(obj: Any) -> Any:
    """``json.dumps``'s ``default``: :func:`plain`, or a TypeError naming what cannot be."""
    out = plain(obj)
    if out is obj:
        raise TypeError(f"{type(obj).__name__} is not JSON serialisable")
    return out


def provenance() -> dict[str, str | None]:
    """Package version and the git commit of the code that runs: of the checkout the package
    runs from (an editable install); else the commit its wheel was built from
    (``bimode_edu/_commit.txt``, written by ``hatch_build.py``); else that of the current
    folder's checkout."""
    package = PACKAGE
    commit = _git_commit(package)
    if commit is None:
        built = package / "_commit.txt"
        if built.is_file():
            commit = built.read_text().split()[0] or None
    if commit is None:
        commit = _git_commit(Path.cwd())
    return {"bimode_edu": __version__, "git_commit": commit}


def _git_commit(where: Path) -> str | None:
    """``git rev-parse HEAD`` in ``where``, or None (no git, or not a checkout)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None
