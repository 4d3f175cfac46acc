"""One process pool for the studies: priorities, crash retry, clean ends.

Used by the study runner (:mod:`cosim.studies.runner`) and :mod:`cosim.verify`.  Every worker is a
``spawn`` process that runs one task at a time and stays alive for the next
(so each keeps its own FMU extraction, :func:`cosim.engine.master.extracted_fmu`).

- **Priorities.**  Ready tasks wait in a heap; the lowest ``priority``
  starts first (ties: submission order).  Tasks may be submitted while
  results are being consumed (a study's chained probes).
- **Crash retry.**  A worker carries exactly one task, so a worker that dies
  (a segfault or abort inside an FMU, ``os._exit``) is blamed on that task
  alone.  The task is rerun in a fresh worker up to ``retries`` times; after
  that its result is a :class:`Crash`, and the pool goes on.
- **An exception** raised by a task comes back as a :class:`Failure` (type,
  message, traceback); the worker survives.
- **Clean ends.**  Workers ignore SIGINT (the parent decides), die with
  their parent (``prctl(PR_SET_PDEATHSIG, SIGTERM)`` on Linux, plus a thread
  that watches the parent's pid everywhere), remove their temporary folder
  (``TMPDIR`` points into the pool's own folder, so FMU extractions land
  there) and end with ``os._exit`` once their last result is sent: pythonfmu
  0.7.0's interpreter finalizer reads freed memory at a normal exit
  (docs/facts.md §6, "corrupted double-linked list").
  :meth:`Pool.close` stops idle workers, terminates busy ones (``kill=True``)
  and removes the pool's folder.
"""

from __future__ import annotations

import heapq
import itertools
import multiprocessing
import multiprocessing.connection
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable, Iterator

__all__ = ["Crash", "Failure", "Pool", "set_parent_death_signal"]

#: Seconds a worker may take to stop before it is killed (our choice).
STOP_TIMEOUT = 5.0
#: Seconds between two looks at the parent's pid in a worker (our choice).
WATCH_INTERVAL = 0.5


@dataclass(frozen=True)
class Crash:
    """A task whose worker process died ``attempts`` times running it.

    Attributes
    ----------
    attempts
        Worker deaths while running the task.
    exitcode
        The last dead worker's exit code (negative: killed by that signal).
    """

    attempts: int
    exitcode: int | None

    def __str__(self) -> str:
        how = (f"killed by signal {-self.exitcode}" if self.exitcode is not None and self.exitcode < 0
               else f"exit code {self.exitcode}")
        return f"the worker process died {self.attempts} time(s) running this task (last: {how})"


@dataclass(frozen=True)
class Failure:
    """A task that raised: the exception's type, message and traceback."""

    type: str
    message: str
    traceback: str

    def __str__(self) -> str:
        return f"{self.type}: {self.message}"


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """Ask Linux to send ``sig`` to this process when its parent dies.

    Returns False where ``prctl`` is not available (not Linux).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except Exception:  # pragma: no cover - exotic libc
        return False


def _worker_main(conn, parent_pid: int, tmpdir: str, initializer, initargs) -> None:
    """Body of a worker process (never returns: ends with ``os._exit``)."""
    def cleanup() -> None:
        shutil.rmtree(tmpdir, ignore_errors=True)
        try:
            os.rmdir(os.path.dirname(tmpdir))  # the pool's folder, if this was the last worker in it
        except OSError:
            pass

    def bye(code: int) -> None:
        cleanup()
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda *_: bye(143))
    set_parent_death_signal(signal.SIGTERM)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        bye(1)

    def watch() -> None:
        while True:
            time.sleep(WATCH_INTERVAL)
            if os.getppid() != parent_pid:
                bye(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
    os.makedirs(tmpdir, exist_ok=True)
    os.environ["TMPDIR"] = tmpdir
    tempfile.tempdir = tmpdir
    try:
        if initializer is not None:
            initializer(*initargs)
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break
            if msg is None:
                break
            tid, fn, args = msg
            try:
                out = ("ok", tid, fn(*args))
            except BaseException as exc:  # a task's failure is a result, not the worker's end
                out = ("exc", tid, type(exc).__name__, str(exc), traceback.format_exc())
            try:
                conn.send(out)
            except Exception as exc:  # e.g. an unpicklable result
                conn.send(("exc", tid, type(exc).__name__, f"cannot send the result back: {exc}",
                           traceback.format_exc()))
    finally:
        try:
            conn.close()
        finally:
            bye(0)


class _Worker:
    def __init__(self, proc, conn, tmpdir: str):
        self.proc = proc
        self.conn = conn
        self.tmpdir = tmpdir
        self.task: _Task | None = None


@dataclass
class _Task:
    priority: float
    seq: int
    key: Any
    fn: Callable
    args: tuple
    attempts: int = 0

    def __lt__(self, other: "_Task") -> bool:
        return (self.priority, self.seq) < (other.priority, other.seq)


class Pool:
    """At most ``workers`` tasks in flight, by priority, with crash retry.

    Parameters
    ----------
    workers
        Worker processes (>= 1).
    initializer, initargs
        Called once in each worker before its first task.
    retries
        Reruns of a task whose worker died (default 1: a second death is a
        :class:`Crash`).

    Use::

        with Pool(2) as pool:
            pool.submit("a", fn, (1,), priority=0)
            for key, value in pool.results():   # as they finish
                ...                             # value may be a Crash or a Failure

    Leaving the ``with`` block by an exception (KeyboardInterrupt, SIGTERM
    turned into an exception) terminates the busy workers.
    """

    def __init__(self, workers: int, *, initializer: Callable | None = None, initargs: tuple = (),
                 retries: int = 1):
        if workers < 1:
            raise ValueError(f"pool: workers = {workers} must be >= 1")
        self.workers = int(workers)
        self.retries = int(retries)
        self.initializer, self.initargs = initializer, tuple(initargs)
        self._ctx = multiprocessing.get_context("spawn")
        self._heap: list[_Task] = []
        self._seq = itertools.count()
        self._pool: list[_Worker] = []
        self._made = itertools.count()
        self._root = tempfile.mkdtemp(prefix="cosim_pool_")
        self._closed = False
        self.crashes = 0

    # ----------------------------------------------------------------- submission

    def submit(self, key: Any, fn: Callable, args: tuple = (), priority: float = 0.0) -> None:
        """Queue ``fn(*args)`` (a picklable, importable function) under ``key``."""
        if self._closed:
            raise RuntimeError("pool: submit after close")
        heapq.heappush(self._heap, _Task(float(priority), next(self._seq), key, fn, tuple(args)))

    @property
    def pending(self) -> int:
        """Tasks not yet started."""
        return len(self._heap)

    @property
    def running(self) -> int:
        """Tasks in flight."""
        return sum(1 for w in self._pool if w.task is not None)

    def cancel_pending(self) -> list[Any]:
        """Drop the tasks not yet started; their keys."""
        keys = [t.key for t in sorted(self._heap)]
        self._heap.clear()
        return keys

    # ----------------------------------------------------------------- workers

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe(duplex=True)
        tmpdir = os.path.join(self._root, f"w{next(self._made)}")
        os.makedirs(tmpdir, exist_ok=True)
        proc = self._ctx.Process(target=_worker_main, name="cosim-pool-worker", daemon=True,
                                 args=(child, os.getpid(), tmpdir, self.initializer, self.initargs))
        proc.start()
        child.close()
        w = _Worker(proc, parent, tmpdir)
        self._pool.append(w)
        return w

    def _dispatch(self) -> None:
        while self._heap:
            idle = next((w for w in self._pool if w.task is None), None)
            if idle is None:
                if len(self._pool) >= self.workers:
                    return
                idle = self._spawn()
            task = heapq.heappop(self._heap)
            idle.task = task
            try:
                idle.conn.send((task.seq, task.fn, task.args))
            except (OSError, EOFError):  # died while idle: its death is handled by results()
                pass

    def _bury(self, w: _Worker) -> None:
        try:
            w.conn.close()
        except OSError:
            pass
        w.proc.join(STOP_TIMEOUT)
        shutil.rmtree(w.tmpdir, ignore_errors=True)
        self._pool.remove(w)

    # ----------------------------------------------------------------- results

    def results(self, timeout: float | None = None) -> Iterator[tuple[Any, Any]]:
        """``(key, value)`` of each task as it finishes, until none is left.

        ``value`` is the task's return value, a :class:`Failure` (it raised)
        or a :class:`Crash` (its worker died more than ``retries`` times).
        ``timeout`` [s]: give up waiting after that long without any result
        (raises TimeoutError); None waits for ever.
        """
        while True:
            self._dispatch()
            busy = [w for w in self._pool if w.task is not None]
            if not busy:
                return
            ready = multiprocessing.connection.wait([w.conn for w in busy] + [w.proc.sentinel for w in busy],
                                                    timeout)
            if not ready:
                raise TimeoutError(f"pool: no result for {timeout} s ({len(busy)} task(s) in flight)")
            for w in busy:
                msg = None
                if w.conn in ready or w.proc.sentinel in ready:
                    try:
                        if w.conn.poll():
                            msg = w.conn.recv()
                    except (EOFError, OSError):
                        msg = None
                    if msg is None and not (w.proc.sentinel in ready or not w.proc.is_alive()):
                        continue
                else:
                    continue
                task = w.task
                if msg is not None:
                    w.task = None
                    if msg[0] == "ok":
                        yield task.key, msg[2]
                    else:
                        yield task.key, Failure(msg[2], msg[3], msg[4])
                    continue
                # the worker died with the task
                w.task = None
                self._bury(w)
                self.crashes += 1
                task.attempts += 1
                if task.attempts <= self.retries:
                    heapq.heappush(self._heap, task)
                else:
                    yield task.key, Crash(task.attempts, w.proc.exitcode)

    # ----------------------------------------------------------------- end

    def close(self, kill: bool = False) -> None:
        """Stop every worker and remove the pool's temporary folder.

        Idle workers are asked to stop; busy ones (all, with ``kill``) get
        SIGTERM; any still alive after :data:`STOP_TIMEOUT` s get SIGKILL.
        """
        if self._closed:
            return
        self._closed = True
        self._heap.clear()
        for w in self._pool:
            try:
                if w.task is None and not kill:
                    w.conn.send(None)
                else:
                    w.proc.terminate()
            except (OSError, EOFError, ValueError):
                pass
        deadline = time.monotonic() + STOP_TIMEOUT
        for w in list(self._pool):
            w.proc.join(max(0.0, deadline - time.monotonic()))
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(1.0)
            try:
                w.conn.close()
            except OSError:
                pass
        self._pool.clear()
        shutil.rmtree(self._root, ignore_errors=True)

    def __enter__(self) -> "Pool":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(kill=exc_type is not None)
