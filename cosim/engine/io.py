"""Files the engine writes: atomically, and one writer per output directory.

- :func:`atomic_path` / :func:`write_text`: write to a temporary file in the
  same directory, flush it to disk, then :func:`os.replace` it into place: a
  reader sees the old file or the new one, never half of one.
- :class:`DirectoryLock`: an exclusive, non-blocking ``flock`` on
  ``<dir>/.cosim.lock``; a second writer is refused with a message naming the
  holder.  The kernel releases it when the holder dies, so a stale lock
  never blocks.
- :func:`check_writable`: before a run, that a directory can take the files
  it will get (an unwritable directory, a file where the directory should be,
  a directory where an output file should be, a path too long).
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from pathlib import Path
from typing import Iterator, Sequence, Union

__all__ = ["atomic_path", "write_text", "write_bytes", "DirectoryLock", "DirectoryBusy", "check_writable",
           "OutputDirError"]


def _umask() -> int:
    old = os.umask(0o022)
    os.umask(old)
    return old


#: Mode of the files written (mkstemp creates 0600; writers expect the umask's).
FILE_MODE = 0o666 & ~_umask()


class OutputDirError(OSError):
    """An output directory or file cannot be written; the message names it and the fix."""


class DirectoryBusy(OutputDirError):
    """Another process holds the output directory's lock."""


@contextlib.contextmanager
def atomic_path(path: Union[str, Path]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    On an exception (or KeyboardInterrupt) the temporary file is removed and
    ``path`` is left as it was.
    """
    path = Path(path)
    # hidden, and with the same suffix, so that writers that infer the format
    # from the extension (matplotlib's savefig) write the right one
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.tmp-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    os.chmod(tmp, FILE_MODE)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:  # name the file the caller asked for, not the temporary one
        if exc.filename in (None, str(tmp)):
            exc.filename = str(path)
        raise
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_bytes(path: Union[str, Path], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


def write_text(path: Union[str, Path], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


class DirectoryLock:
    """``with DirectoryLock(out):`` hold ``out/.cosim.lock`` exclusively (see the module docstring)."""

    NAME = ".cosim.lock"
    #: Locks this process holds: resolved directory -> [fd, depth] (the lock is reentrant).
    _HELD: dict[str, list] = {}

    def __init__(self, directory: Union[str, Path], what: str = "a run"):
        self.directory = Path(directory)
        self.what = what
        self._key: str | None = None

    def acquire(self) -> "DirectoryLock":
        import fcntl

        key = str(self.directory.resolve())
        held = self._HELD.get(key)
        if held is not None:
            held[1] += 1
            self._key = key
            return self
        path = self.directory / self.NAME
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = ""
            with contextlib.suppress(OSError, ValueError):
                holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                raise DirectoryBusy(f"{self.directory}: another process is writing there"
                                    f"{' (' + holder + ')' if holder else ''}; wait for it to finish or "
                                    f"choose another output directory") from None
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}: {self.what}".encode(), 0)
        self._HELD[key] = [fd, 1]
        self._key = key
        return self

    def release(self) -> None:
        key, self._key = self._key, None
        held = self._HELD.get(key) if key else None
        if held is None:
            return
        held[1] -= 1
        if held[1] == 0:
            import fcntl

            del self._HELD[key]
            with contextlib.suppress(OSError):
                fcntl.flock(held[0], fcntl.LOCK_UN)
            os.close(held[0])

    def __enter__(self) -> "DirectoryLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def check_writable(directory: Union[str, Path], files: Sequence[str] = ()) -> Path:
    """Create ``directory`` if needed and prove it takes files; return it.

    Raises
    ------
    OutputDirError
        Naming the path and what to do, for: a file where the directory should
        be, no write permission, a path too long, an output name taken by a
        directory.
    """
    d = Path(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputDirError(f"{d}: exists and is not a directory; choose another output directory") from None
    except OSError as exc:
        raise OutputDirError(f"{d}: cannot create the output directory ({exc.strerror or exc}); "
                             f"choose another one") from None
    if not d.is_dir():
        raise OutputDirError(f"{d}: exists and is not a directory; choose another output directory")
    for name in files:
        p = d / name
        if p.is_dir():
            raise OutputDirError(f"{p}: is a directory, but the run writes a file of that name; remove it or "
                                 f"choose another output directory")
        try:
            with atomic_path(p.with_name(p.name + ".probe")) as tmp:
                tmp.write_bytes(b"")
            (p.with_name(p.name + ".probe")).unlink()
        except OSError as exc:
            raise OutputDirError(f"{p}: cannot be written ({exc.strerror or exc}); choose another output "
                                 f"directory") from None
    return d
