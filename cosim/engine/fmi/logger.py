"""Logger routing: one C callback per FMI version for the life of the process, each message put
into the :class:`LogSink` of its run under its instance name, with a count of errors.

fmpy's native printf proxy (``fmpy.logging.addLoggerProxy``) keeps a single global pointer to the
last logger it wrapped, so a callback freed after a run would leave it dangling: hence callbacks
that live as long as the process.  pythonfmu passes finished messages (no printf arguments), so
its FMUs get the callback directly: a ``%s`` inside a pythonfmu message crashes the process when
it goes through the proxy (measured with fmpy 0.3.32).  Other FMI 2.0 FMUs go through the proxy.
FMI 3.0 messages are finished strings and have no instance name, so each 3.0 instance has its own
``instanceEnvironment`` naming it.
"""

from __future__ import annotations

import ctypes
import itertools
from collections import deque
from typing import Any

from ..errors import LogMessage
from .status import ERROR

__all__ = ["LogSink", "MAX_MESSAGES", "fmi2_callbacks", "fmi3_logger", "route3", "unroute"]

#: Log messages kept per component and run (the most recent ones).
MAX_MESSAGES = 2000

#: environment id -> (sink, instance name or None (2.0: named by the FMU), undo printf escapes)
_ROUTES: dict[int, tuple["LogSink", str | None, bool]] = {}
_IDS = itertools.count(1)


class LogSink:
    """Messages of one run, per instance name, with a count of errors.

    ``errors[name]`` counts the messages that instance logged with status
    error or fatal: an FMU that cannot return an error status from a call
    (pythonfmu 0.7.0 returns only OK or Fatal outside ``doStep``) reports it
    this way, and the checked level treats such a message as a failure of
    the call during which it was logged.  Use it as a context manager: while
    entered, messages reach it.
    """

    def __init__(self, keep: int = MAX_MESSAGES):
        self.keep = keep
        self.env = next(_IDS)
        self.messages: dict[str, deque] = {}
        self.counts: dict[str, int] = {}
        self.errors: dict[str, int] = {}
        self.total_errors = 0
        self._envs: list[int] = []

    def add(self, name: str, msg: LogMessage) -> None:
        q = self.messages.get(name)
        if q is None:
            q = self.messages[name] = deque(maxlen=self.keep)
        q.append(msg)
        self.counts[name] = self.counts.get(name, 0) + 1
        if msg.status >= ERROR:
            self.errors[name] = self.errors.get(name, 0) + 1
            self.total_errors += 1

    def of(self, name: str) -> list[LogMessage]:
        """The messages kept of instance ``name``."""
        return list(self.messages.get(name, ()))

    def forget(self, name: str) -> None:
        """Drop what instance ``name`` logged (a new instance reuses the name)."""
        self.messages.pop(name, None)
        self.counts.pop(name, None)
        self.total_errors -= self.errors.pop(name, 0)

    def env_id(self, proxied: bool) -> int:
        """The ``componentEnvironment`` of this sink's FMI 2.0 callbacks (with or without the proxy)."""
        env = 2 * self.env + (1 if proxied else 0)
        if env not in _ROUTES:
            _ROUTES[env] = (self, None, not proxied)
            self._envs.append(env)
        return env

    def __enter__(self) -> "LogSink":
        return self

    def __exit__(self, *exc) -> None:
        for env in self._envs:
            _ROUTES.pop(env, None)
        self._envs.clear()


def _text(b) -> str:
    return b.decode("utf-8", "replace") if b else ""


def _on_log2(env, instance, status, category, message) -> None:
    try:
        route = _ROUTES.get(env or 0)
        if route is None:  # not ours (fmpy's default callbacks after a proxy): behave like fmpy
            from fmpy.fmi1 import printLogMessage

            printLogMessage(env, instance or b"", status, category or b"", message or b"")
            return
        sink, _, unformatted = route
        text = _text(message)
        # FMUs escape '#' (FMI value-reference syntax) for C hosts, and '%' (printf) too; a message
        # that did not pass the printf proxy still has its '%%'
        if unformatted:
            text = text.replace("%%", "%")
        sink.add(_text(instance) or "?", LogMessage(int(status), _text(category), text.replace("##", "#")))
    except Exception:  # never raise into C
        pass


def _on_log3(env, status, category, message) -> None:
    try:
        route = _ROUTES.get(env or 0)
        if route is None:
            return
        sink, name, _ = route
        sink.add(name or "?", LogMessage(int(status), _text(category), _text(message)))
    except Exception:  # never raise into C
        pass


_LOGGER2 = None
_LOGGER3 = None


def _logger2():
    global _LOGGER2
    if _LOGGER2 is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _LOGGER2 = fmi2CallbackLoggerTYPE(_on_log2)
    return _LOGGER2


def fmi3_logger():
    """The process's ``fmi3LogMessageCallback``."""
    global _LOGGER3
    if _LOGGER3 is None:
        from fmpy.fmi3 import fmi3LogMessageCallback

        _LOGGER3 = fmi3LogMessageCallback(_on_log3)
    return _LOGGER3


def route3(sink: LogSink, name: str) -> int:
    """A new ``instanceEnvironment`` routing an FMI 3.0 instance's messages to ``sink`` as ``name``."""
    env = 2 * next(_IDS)
    _ROUTES[env] = (sink, name, False)
    sink._envs.append(env)
    return env


def unroute(env: int) -> None:
    """Stop routing ``env`` (its instance is freed)."""
    _ROUTES.pop(env, None)


_ALLOC: list[Any] = []


def fmi2_callbacks(sink: LogSink, proxy: bool, allocate: Any = None, free_memory: Any = None) -> Any:
    """A new ``fmi2CallbackFunctions`` logging into ``sink``; keep it alive as long as the instance.

    Parameters
    ----------
    proxy
        Through fmpy's printf proxy (FMUs that pass printf arguments; not pythonfmu's).
    allocate, free_memory
        ``allocateMemory`` / ``freeMemory`` callbacks (default: fmpy's ``calloc`` / ``free``).
    """
    from fmpy import calloc, free
    from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions

    if not _ALLOC:
        _ALLOC.extend((fmi2CallbackAllocateMemoryTYPE(calloc), fmi2CallbackFreeMemoryTYPE(free)))
    cb = fmi2CallbackFunctions()
    cb.logger = _logger2()
    cb.allocateMemory = allocate or _ALLOC[0]
    cb.freeMemory = free_memory or _ALLOC[1]
    cb.componentEnvironment = sink.env_id(proxy)
    if proxy:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))
    return cb
