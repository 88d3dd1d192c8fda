"""Output files that are either complete or absent, written to what their path names.

A regular file (or a new one) is written to a temporary file beside it and renamed over it, so it is
never half-written. A symlink is followed and its target written the same way (the link stays). A
FIFO or a character device (``/dev/null``, ``/dev/stdout``) is written through after every file is
complete, and is never replaced; other special files (sockets, block devices) are refused.
:func:`check_writable` checks an output location before the work that fills it.
"""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _target(path: str | Path) -> tuple[Path, os.stat_result | None]:
    """What ``path`` names, symlinks followed, and its status (None: it does not exist yet)."""
    path = Path(os.path.realpath(path))
    try:
        return path, path.stat()
    except (FileNotFoundError, NotADirectoryError):
        return path, None


def _stream(path: Path, mode: int) -> bool:
    """Whether an existing ``path`` of ``mode`` is written through (a FIFO or character device);
    raises for anything else that is not a regular file."""
    if stat.S_ISREG(mode):
        return False
    if stat.S_ISDIR(mode):
        raise IsADirectoryError(f"{path} is a folder, not a file to write")
    if stat.S_ISFIFO(mode) or stat.S_ISCHR(mode):
        return True
    raise OSError(f"{path} is a socket or block device; give a regular file, a FIFO or a character device")


def _open_stream(path: Path) -> int:
    """Open a FIFO or device for writing without blocking on a FIFO that nobody reads."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
    except OSError as err:
        if err.errno == errno.ENXIO:
            raise OSError(f"{path} is a FIFO that no process is reading; start the reader first") from None
        raise
    fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
    return fd


def _failed(path: Path, err: Exception) -> OSError:
    """A write failure as one line; a full disk said as such (torch reports one as a RuntimeError
    about stream positions)."""
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError:
        free = None
    if free is not None and free < 16 * 2**20:
        return OSError(f"could not write {path}: its disk is full ({free / 2**20:.1f} MiB free)")
    lines = str(err).strip().splitlines() or [type(err).__name__]
    why = err.strerror if isinstance(err, OSError) and err.strerror else lines[-1]
    return OSError(f"could not write {path}: {why}")


def atomic_write(path: str | Path, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)``, then move the finished file to ``path`` (no half-written file)."""
    return atomic_write_all([(path, write)])[0]


def atomic_write_all(files: list[tuple[str | Path, Callable[[str], None]]]) -> list[Path]:
    """Write several files all or none: every ``write(tmp)`` first, then every FIFO or device
    written through, then every rename. Returns the paths as given.

    Raises:
        IsADirectoryError: a path names a folder.
        OSError: a path names a socket or block device, a FIFO nobody reads, or a write failed
            (one line; nothing is left behind).
    """
    done: list[tuple[str, Path, Path, bool]] = []  # (temporary, as given, target, written through)
    try:
        for given, write in files:
            target, status = _target(given)
            through = status is not None and _stream(target, status.st_mode)
            if not through:
                target.parent.mkdir(parents=True, exist_ok=True)
            folder = tempfile.gettempdir() if through else target.parent
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{target.name}.", suffix=target.suffix)
            os.close(fd)
            done.append((tmp, Path(given), target, through))
            try:
                write(tmp)
            except (RuntimeError, OSError) as err:  # a full disk (torch.save: a RuntimeError)
                raise _failed(target, err) from None
            keep = status.st_mode & 0o7777 if status is not None and not through else 0o666 & ~_umask()
            os.chmod(tmp, keep)
        for tmp, _, target, through in done:
            if through:
                fd = _open_stream(target)
                try:
                    with open(tmp, "rb") as source, os.fdopen(fd, "wb") as sink:
                        shutil.copyfileobj(source, sink)
                except OSError as err:  # /dev/full, a reader that went away
                    raise OSError(f"could not write {target}: {err.strerror or err}") from None
    except BaseException:
        for tmp, *_ in done:
            os.unlink(tmp)
        raise
    for tmp, _, target, through in done:
        if through:
            os.unlink(tmp)
        else:
            os.replace(tmp, target)
    return [given for _, given, _, _ in done]


def check_writable(path: str | Path, *, folder: bool = False) -> Path:
    """Check, before any work, that ``path`` can be written: a file (``folder=False``) or a folder
    to write files into. Missing folders on the way are fine (they are made when writing); the
    nearest existing one must accept new files. Returns ``path``.

    Raises:
        OSError: ``path`` is a folder where a file is wanted or the other way round, a socket or
            block device, or lies in a folder that does not accept new files (read-only, no
            permission); the message says which.
    """
    target, status = _target(path)
    if status is not None:
        if folder and not stat.S_ISDIR(status.st_mode):
            raise NotADirectoryError(f"{path} is a file, not a folder to write into")
        if not folder and _stream(target, status.st_mode):
            return Path(path)
    parent = target if folder and status is not None else target.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise NotADirectoryError(f"cannot write {path}: {parent} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".pda-probe.")
    except OSError as err:
        raise OSError(f"cannot write {path}: {parent} does not accept new files ({err.strerror})") from None
    os.close(fd)
    os.unlink(probe)
    return Path(path)
