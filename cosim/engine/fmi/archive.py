"""Opening FMU archives safely: the file checks, the archive limits, zip-slip, extraction into a
private temporary folder removed at exit, and the resource location handed to ``instantiate``.

The limits are checked on the central directory before a byte is written, and the extraction
writes no more than each member declares (:class:`zipfile.ZipExtFile` stops at the declared size),
so a member that lies about its size cannot write more either.
"""

from __future__ import annotations

import atexit
import os
import re
import shutil
import stat
import tempfile
import zipfile
from pathlib import Path, PurePosixPath
from typing import Union

__all__ = ["FmuUnreadable", "MAX_FMU_BYTES", "MAX_FMU_MEMBERS", "MAX_FMU_RATIO", "RATIO_MIN_BYTES", "limits",
           "check_file", "check_members", "extract", "extracted_fmu", "cleanup_extracted", "hard_exit",
           "resource_uri", "resource_path", "SAFE_TMP", "is_c_identifier"]

#: Largest total uncompressed size of an FMU [bytes] (our choice: 1 GiB; ``COSIM_MAX_FMU_BYTES``).
MAX_FMU_BYTES = 1 << 30
#: Largest number of members of an FMU archive (our choice: 20,000; ``COSIM_MAX_FMU_MEMBERS``).
MAX_FMU_MEMBERS = 20_000
#: Largest compression ratio of one member (our choice: 200; ``COSIM_MAX_FMU_RATIO``); text
#: compresses 5-20 times, a run of zeros about 1,000 times.
MAX_FMU_RATIO = 200.0
#: Members smaller than this [bytes] are exempt from the ratio (a small, repetitive XML file may
#: compress well and harms no one).
RATIO_MIN_BYTES = 1 << 20
#: Fallback root for extraction when the temporary directory's path contains '%'.
SAFE_TMP = "/tmp" if os.name != "nt" else None

_C_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class FmuUnreadable(ValueError):
    """A file that cannot be used as an FMU; the message (one line) names the file and the fix."""


def is_c_identifier(name: object) -> bool:
    """True if ``name`` is a C identifier (what a ``modelIdentifier`` must be, FMI 2.0.4 §2.2.1)."""
    return isinstance(name, str) and _C_IDENTIFIER.match(name) is not None


def _env_number(name: str, default: float, kind: type) -> float:
    raw = os.environ.get(name)
    if raw is None or raw.strip() == "":
        return default
    try:
        value = kind(raw)
    except ValueError:
        raise FmuUnreadable(f"{name}={raw!r} is not a number; unset it or give a positive {kind.__name__}") from None
    if not value > 0:
        raise FmuUnreadable(f"{name}={raw!r} must be positive; unset it or give a positive {kind.__name__}")
    return value


def limits() -> tuple[int, int, float]:
    """``(bytes, members, ratio)``: the archive limits, environment overrides applied."""
    return (int(_env_number("COSIM_MAX_FMU_BYTES", MAX_FMU_BYTES, int)),
            int(_env_number("COSIM_MAX_FMU_MEMBERS", MAX_FMU_MEMBERS, int)),
            float(_env_number("COSIM_MAX_FMU_RATIO", MAX_FMU_RATIO, float)))


def check_file(path: Union[str, Path]) -> Path:
    """``path`` if it is a non-empty regular file that is a zip archive; else :class:`FmuUnreadable`.

    ``stat`` comes first, so a FIFO or a device is refused without being opened (opening a FIFO
    blocks until a writer appears).
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise FmuUnreadable(f"{p}: no such file; give the path of an .fmu archive") from None
    except OSError as exc:
        raise FmuUnreadable(f"{p}: cannot be read ({exc.strerror}); give the path of a readable .fmu archive") \
            from None
    if stat.S_ISDIR(st.st_mode):
        raise FmuUnreadable(f"{p}: is a directory, not an FMU (an .fmu is a zip archive); give the archive itself")
    if not stat.S_ISREG(st.st_mode):
        raise FmuUnreadable(f"{p}: is not a regular file (a FIFO, device or socket), so not an FMU; "
                            f"give the path of an .fmu archive")
    if st.st_size == 0:
        raise FmuUnreadable(f"{p}: is empty (0 bytes), not an FMU; rebuild or download it again")
    try:
        ok = zipfile.is_zipfile(p)
    except OSError as exc:
        raise FmuUnreadable(f"{p}: cannot be read ({exc}); give the path of a readable .fmu archive") from None
    if not ok:
        raise FmuUnreadable(f"{p}: not an FMU: not a zip archive (FMI 2.0.4 §2.3)")
    return p


def _unsafe_name(name: str) -> bool:
    if name.startswith(("/", "\\")) or re.match(r"[A-Za-z]:", name):
        return True
    return ".." in PurePosixPath(name.replace("\\", "/")).parts


def check_members(p: Path, zf: zipfile.ZipFile) -> list[zipfile.ZipInfo]:
    """The members of ``zf``, checked against :func:`limits` and zip-slip; else :class:`FmuUnreadable`."""
    max_bytes, max_members, max_ratio = limits()
    infos = zf.infolist()
    if len(infos) > max_members:
        raise FmuUnreadable(f"{p}: {len(infos)} members, more than the limit of {max_members} "
                            f"(COSIM_MAX_FMU_MEMBERS raises it)")
    total = 0
    for zi in infos:
        if _unsafe_name(zi.filename):
            raise FmuUnreadable(f"{p}: member {zi.filename!r} points outside the archive's folder "
                                f"(absolute path or '..'); refused")
        total += zi.file_size
        if total > max_bytes:
            raise FmuUnreadable(f"{p}: member {zi.filename!r} ({zi.file_size} bytes uncompressed) takes the "
                                f"archive past the limit of {max_bytes} bytes (COSIM_MAX_FMU_BYTES raises it)")
        if zi.file_size >= RATIO_MIN_BYTES and zi.file_size > max_ratio * max(zi.compress_size, 1):
            raise FmuUnreadable(f"{p}: member {zi.filename!r} ({zi.file_size} bytes uncompressed from "
                                f"{zi.compress_size}) has a compression ratio above {max_ratio:g} "
                                f"(COSIM_MAX_FMU_RATIO raises it)")
    return infos


def extract(path: Union[str, Path], dest: Union[str, Path]) -> Path:
    """Extract the FMU ``path`` into the existing folder ``dest``, after :func:`check_file` and
    :func:`check_members`; ``dest``."""
    p = check_file(path)
    d = Path(dest)
    try:
        with zipfile.ZipFile(p) as zf:
            infos = check_members(p, zf)
            for zi in infos:
                target = d / zi.filename
                if zi.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with zf.open(zi) as src, open(target, "wb") as out:
                    shutil.copyfileobj(src, out, 1 << 20)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, EOFError) as exc:
        raise FmuUnreadable(f"{p}: cannot extract the archive ({exc}); rebuild or download it again") from None
    return d


# --------------------------------------------------------------------------- per-process extraction

_EXTRACTED: dict[tuple[str, int, int, int], str] = {}
_CLEANUP_PIDS: set[int] = set()


def cleanup_extracted() -> None:
    """Remove the directories this process extracted (not a parent's)."""
    pid = os.getpid()
    for key, d in list(_EXTRACTED.items()):
        if key[3] == pid:
            shutil.rmtree(d, ignore_errors=True)
            _EXTRACTED.pop(key, None)


def hard_exit(status: int) -> None:
    """End the process with ``status`` once everything is flushed, skipping the
    interpreter's finalizers.

    pythonfmu 0.7.0's library destructor (``finalizePythonInterpreter``) reads
    memory freed earlier (valgrind: an invalid read of a block from
    ``createInstance``), which aborts some processes at exit ("corrupted
    double-linked list").  So a process that has loaded FMUs flushes its
    streams, removes its extraction directories, runs the ``atexit``
    handlers, and leaves with :func:`os._exit`, before the library
    destructors run.  Every file the process wrote is already closed (the
    engine writes atomically).
    """
    import logging
    import sys

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    cleanup_extracted()
    try:
        atexit._run_exitfuncs()
    except Exception:
        pass
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    os._exit(int(status) if isinstance(status, int) else 1)


def _register_cleanup() -> None:
    pid = os.getpid()
    if pid in _CLEANUP_PIDS:
        return
    _CLEANUP_PIDS.add(pid)
    atexit.register(cleanup_extracted)
    try:  # also at the end of multiprocessing workers, which may skip atexit (fork)
        from multiprocessing import util

        util.Finalize(None, cleanup_extracted, exitpriority=1)
    except Exception:  # pragma: no cover - multiprocessing always importable on CPython
        pass


def _extraction_root() -> str | None:
    tmp = tempfile.gettempdir()
    if "%" in tmp and SAFE_TMP is not None:
        return SAFE_TMP
    return None  # tempfile's default


def extracted_fmu(path: Union[str, Path]) -> str:
    """Directory of the extracted FMU, extracted once per process (:func:`extract`).

    Cached by resolved path, modification time and size; removed at exit
    (:func:`cleanup_extracted`).
    """
    p = check_file(Path(path).resolve())
    st = p.stat()
    key = (str(p), st.st_mtime_ns, st.st_size, os.getpid())
    d = _EXTRACTED.get(key)
    if d is None or not os.path.isdir(d):
        _register_cleanup()
        d = tempfile.mkdtemp(prefix=f"cosim-{p.stem}-", dir=_extraction_root())
        try:
            extract(p, d)
        except BaseException:
            shutil.rmtree(d, ignore_errors=True)
            raise
        _EXTRACTED[key] = d
    return d


# --------------------------------------------------------------------------- resource location

def resource_uri(unzip_dir: Union[str, Path], generation_tool: str | None) -> str:
    """FMI 2.0 ``fmuResourceLocation`` of an FMU extracted to ``unzip_dir``.

    The rule is RFC 3986 (:meth:`pathlib.Path.as_uri`) for every FMU, except
    those generated by PythonFMU: pythonfmu 0.7.0 decodes only ``%20`` in the
    URI, and a percent-encoded non-ASCII character makes its
    ``fmi2Instantiate`` crash, so they get ``file://`` + the raw UTF-8 path
    with spaces as ``%20``.  The extraction folder never contains ``%``, which
    pythonfmu could mis-decode (:data:`SAFE_TMP`).
    """
    res = Path(unzip_dir, "resources").resolve()
    if (generation_tool or "").startswith("PythonFMU"):
        return "file://" + res.as_posix().replace(" ", "%20")
    return res.as_uri()


def resource_path(unzip_dir: Union[str, Path]) -> str:
    """FMI 3.0 ``resourcePath``: the absolute native path of ``resources`` with a trailing separator."""
    return str(Path(unzip_dir, "resources").resolve()) + os.sep
