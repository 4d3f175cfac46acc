"""Recording, a unit of its own beside the stepping algorithm (as FMPy's
``Recorder`` and libcosim's observers): a preallocated numpy structured array.

Columns: ``time`` [s], then one per recorded ``"component.variable"``
(float64 Real, int32 Integer/Enumeration, bool Boolean), a row every
``output_interval``.  A recorded input shows the value the FMU holds: at
``t0`` the one set after initialization, later the one last set (applied over
the step that ended there).  The row is filled by byte copies from the
buffers of the FMI get calls (coalesced into runs); Booleans go through an
int32 stage and are converted once, at the end.

Before anything is allocated the memory is estimated; beyond the limit the
run is refused with the recording interval, or the number of columns, that
would fit.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

import numpy as np

from ..errors import LogMessage, SystemDescriptionError
from ..io import atomic_path

__all__ = ["Recording", "Result", "RECORD_DTYPE"]

RECORD_DTYPE = {"R": np.float64, "I": np.int32, "B": np.bool_}


def _gib(n: float) -> str:
    return f"{n / 1024 ** 3:.3g} GiB" if n >= 1024 ** 3 else f"{n / 1024 ** 2:.3g} MiB"


class Recording:
    """The recorded columns of a run and where each comes from.

    Parameters
    ----------
    record
        ``[(component, model variable)]`` in column order.
    units
        The planned components (their get buffers are the sources).
    n_rows
        Rows to allocate: ``n_steps // output_steps + 1``.
    kinds
        FMI type -> kind letter table of the plan.
    max_bytes
        Refuse a recording larger than this.
    system
        For the messages.
    """

    def __init__(self, record, units, n_rows: int, kinds, max_bytes: int, system):
        by_name = {u.name: u for u in units}
        fields = [("time", np.float64)]
        sources = []  # per column: (buffer, pos, kind)
        for comp, v in record:
            kind = kinds[v.type][0]
            u = by_name[comp]
            buf = u.conn[kind] if kind in u.conn and v.name in u.conn[kind].pos else u.rec[kind]
            fields.append((f"{comp}.{v.name}", RECORD_DTYPE[kind]))
            sources.append((buf, buf.pos[v.name], kind))
        self.dtype = np.dtype(fields)
        self.bool_cols = [name for name, dt in fields if dt is np.bool_]
        row_bytes = self.dtype.itemsize + 4 * len(self.bool_cols)
        need = n_rows * row_bytes
        if need > max_bytes:
            rows_fit = max(1, max_bytes // row_bytes)
            interval = system.step * math.ceil(system.n_steps / max(1, rows_fit - 1))
            raise SystemDescriptionError([
                f"{system.location}: [recording] {n_rows:,} rows x {len(fields)} columns would take "
                f"{_gib(need)}, more than the limit of {_gib(max_bytes)}; set recording.interval to "
                f"{interval:.6g} s or more, or record fewer variables (at most "
                f"{max(0, (max_bytes // n_rows - 8) // 8)} Real columns at this interval), or raise the limit "
                f"(COSIM_MAX_RECORD_BYTES or max_record_bytes=)"])
        self.n_rows = n_rows
        self.data = np.zeros(n_rows, dtype=self.dtype)
        self.raw = self.data.view(np.uint8).reshape(n_rows, self.dtype.itemsize)
        self.bstage = np.zeros((n_rows, len(self.bool_cols)), dtype=np.int32)
        runs = []  # [kind, buffer, src pos, dst offset (bytes or stage col), count]
        bcol = 0
        for (name, _), (buf, pos, kind) in zip(fields[1:], sources):
            if kind == "B":
                dst = bcol
                bcol += 1
            else:
                dst = self.dtype.fields[name][1]
            last = runs[-1] if runs else None
            if last and last[0] == kind and last[1] is buf and last[2] + last[4] == pos and \
                    last[3] + last[4] * (1 if kind == "B" else buf.itemsize) == dst:
                last[4] += 1
            else:
                runs.append([kind, buf, pos, dst, 1])
        self.row_copies = []   # (slice into raw row, uint8 source view)
        self.bool_copies = []  # (slice into bool stage row, int32 source view)
        for kind, buf, pos, dst, cnt in runs:
            if kind == "B":
                self.bool_copies.append((slice(dst, dst + cnt), buf.view[pos:pos + cnt]))
            else:
                nb = cnt * buf.itemsize
                self.row_copies.append((slice(dst, dst + nb), buf.bytes[pos * buf.itemsize:pos * buf.itemsize + nb]))

    def share(self) -> None:
        """Move the rows into anonymous shared memory, so that a forked child's rows are the parent's
        (:mod:`.supervise`); call before the loop is generated and before the fork."""
        import mmap

        nb = self.n_rows * self.dtype.itemsize
        ns = self.bstage.nbytes
        self._shm = mmap.mmap(-1, max(1, nb + ns))
        self.data = np.frombuffer(self._shm, dtype=self.dtype, count=self.n_rows)
        self.raw = self.data.view(np.uint8).reshape(self.n_rows, self.dtype.itemsize)
        if ns:
            self.bstage = np.frombuffer(self._shm, dtype=np.int32, count=self.bstage.size,
                                        offset=nb).reshape(self.bstage.shape)

    def rows(self, rows: int, t0: float, h: float, m: int) -> np.ndarray:
        """The first ``rows`` rows, with the time column and the Booleans filled in."""
        data = self.data[:rows]
        if rows < self.n_rows or not data.flags.writeable or getattr(self, "_shm", None) is not None:
            data = data.copy()
        data["time"] = t0 + (np.arange(rows, dtype=np.int64) * m) * h
        for j, name in enumerate(self.bool_cols):
            data[name] = self.bstage[:rows, j] != 0
        return data


@dataclass
class Result:
    """The outcome of :func:`cosim.engine.master.run`.

    Attributes
    ----------
    system
        The system that ran.
    data
        Structured array, shape (rows,): ``time`` [s] then ``"component.variable"``.
    wall_time
        Wall-clock time of the run [s] (loading, initialization, loop, teardown).
    steps
        Macro-steps completed.
    messages
        FMU log messages per component.
    warnings
        Non-fatal findings (unconnected inputs, broken algebraic loops, ...).
    timings
        Wall time [s] of ``setup``, ``loop`` and ``teardown``.
    order
        The stepping order used.
    interrupted
        None for a run that went to its stop time or failed; else the reason
        it was stopped early on request (e.g. ``"SIGTERM"``), with
        ``steps`` the macro-steps done.
    in_call
        For a run interrupted while an FMU was inside a call that did not
        return (supervised runs only): ``{"component", "call", "time"}``.
    """

    system: Any = field(repr=False)
    data: np.ndarray = field(repr=False)
    wall_time: float
    steps: int
    messages: dict[str, list[LogMessage]] = field(default_factory=dict, repr=False)
    warnings: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    order: list[str] = field(default_factory=list)
    interrupted: str | None = None
    in_call: dict[str, Any] | None = None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.steps * self.system.step / self.wall_time if self.wall_time > 0 else math.inf

    @property
    def time(self) -> np.ndarray:
        return self.data["time"]

    @property
    def time_reached(self) -> float:
        """Simulation time at the end of the last completed macro-step [s]."""
        return float(self.system.start_time) + self.steps * float(self.system.step)

    def column(self, name: str) -> np.ndarray:
        """The column ``"component.variable"`` (or ``"time"``)."""
        try:
            return self.data[name]
        except (KeyError, ValueError):
            import difflib

            close = difflib.get_close_matches(name, self.data.dtype.names, n=3)
            hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
            raise KeyError(f"no column {name!r} in the result{hint}") from None

    def write_csv(self, path: Union[str, Path]) -> Path:
        """Write the result with :func:`fmpy.util.write_csv` (readable by ``read_csv``).

        Written to a temporary file beside ``path`` and renamed into place, so
        a reader never sees a half-written file.  Boolean columns are written
        as 0/1 (``read_csv`` parses every column as a number).
        """
        from fmpy.util import write_csv

        data = self.data
        if any(data.dtype[n] == np.bool_ for n in data.dtype.names):
            dt = np.dtype([(n, np.int8 if data.dtype[n] == np.bool_ else data.dtype[n]) for n in data.dtype.names])
            data = data.astype(dt)
        path = Path(path)
        with atomic_path(path) as tmp:
            write_csv(str(tmp), data)
        return path
