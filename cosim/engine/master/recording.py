"""Recording, a unit of its own beside the stepping algorithm (as FMPy's
``Recorder`` and libcosim's observers): a preallocated numpy structured array.

Columns: ``time`` [s], then one per recorded ``"component.variable"``
(float64 Real, int32 Integer/Enumeration, bool Boolean; FMI 3.0 types in their
own width; an FMI 3.0 array as ``"component.variable[i]"``, row-major), a row every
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


def kind_dtype(kind: str):
    """The column dtype of an FMI 3.0 kind (``3Float32`` -> float32, ``3Boolean`` -> bool)."""
    from .plan import kind_dtype as dtype

    return dtype(kind)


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

    def __init__(self, record, units, n_rows: int, plan, max_bytes: int, system):
        by_name = {u.name: u for u in units}
        fields = [("time", np.float64)]
        sources = []  # per column: (buffer, pos, kind)
        for comp, v in record:
            kind = plan.kind(comp, v)
            u = by_name[comp]
            buf = u.conn[kind] if kind in u.conn and v.name in u.conn[kind].pos else u.rec[kind]
            dt = RECORD_DTYPE.get(kind) or kind_dtype(kind)
            size = buf.sizes[buf.names.index(v.name)]
            if getattr(v, "dimensions", None):  # an FMI 3.0 array: one column per scalar, row-major
                for i in range(size):
                    fields.append((f"{comp}.{v.name}[{i}]", dt))
                    sources.append((buf, buf.pos[v.name] + i, kind))
            else:
                fields.append((f"{comp}.{v.name}", dt))
                sources.append((buf, buf.pos[v.name], kind))
        self.dtype = np.dtype(fields)
        # FMI 2.0 Booleans are C ints: staged as int32, converted once at the end (3.0's are one byte)
        self.bool_cols = [name for (name, _), (_, _, kind) in zip(fields[1:], sources) if kind == "B"]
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


def _column_texts(col: np.ndarray) -> list[str]:
    """The CSV text of each value of one column: ``str`` of its Python scalar (``tolist()`` gives
    Python floats and ints, whose ``str`` is numpy's ``str`` of the scalar, the shortest text that
    reads back to the same value); Booleans as 0/1, as int8.

    A column that holds its value over many rows (a parameter, a held or slowly sampled output)
    is formatted once per run of equal values (equal bit patterns, so 0.0 and -0.0 or two NaNs
    are never merged) and the texts repeated: formatting a float is most of the writer's time.
    """
    if col.dtype == np.bool_:
        col = col.astype(np.int8)
    n = len(col)
    if n > 1 and col.dtype.kind in "fiu" and col.dtype.itemsize in (1, 2, 4, 8):
        bits = col.view(f"u{col.dtype.itemsize}")
        starts = np.flatnonzero(bits[1:] != bits[:-1]) + 1
        if 4 * len(starts) < n:  # few runs: format their first values only
            starts = np.concatenate(([0], starts))
            texts = np.array(list(map(str, col[starts].tolist())), dtype=object)
            return np.repeat(texts, np.diff(np.append(starts, n))).tolist()
    return list(map(str, col.tolist()))


#: Floats whose text pyarrow's cast to string gives exactly as Python's ``repr``: finite, not
#: integer-valued (``repr`` adds ".0"), 1e-4 <= |x| < 1e9 (outside, the two choose exponent notation
#: differently).  Measured equal on 5.3 million values of every magnitude in the range (random bit
#: patterns, powers, rounded decimals and their neighbours); every column is checked again on a sample.
_ARROW_RANGE = (1e-4, 1e9)
#: Every this many rows (and the last) a column's pyarrow texts are compared with ``repr``.
_CHECK_EVERY = 61


def _arrow_column(col: np.ndarray):
    """The CSV texts of one column (as :func:`_column_texts`) as a pyarrow string array: pyarrow
    formats the values in C (a third of the time of ``repr``); the values it would write otherwise
    than Python are formatted by :func:`_column_texts`.  None if a sampled value disagrees (a pyarrow
    that formats differently), for the caller to fall back to Python."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if col.dtype == np.bool_:
        col = col.astype(np.int8)
    if col.dtype.kind == "f":
        col = col.astype(np.float64)  # Python's text of a float32 is that of the float64 it widens to
    texts = pa.array(col).cast(pa.string())
    if col.dtype.kind == "f":
        a = np.abs(col)
        with np.errstate(invalid="ignore"):
            python = ~((a >= _ARROW_RANGE[0]) & (a < _ARROW_RANGE[1]) & (col != np.floor(col)))
        if python.any():
            texts = pc.replace_with_mask(texts, pa.array(python), pa.array(_column_texts(col[python]), pa.string()))
    n = len(col)
    sample = np.append(np.arange(0, n, _CHECK_EVERY), n - 1)
    if texts.take(pa.array(sample)).to_pylist() != list(map(str, col[sample].tolist())):
        return None
    return texts


def _write_rows(f, data: np.ndarray) -> None:
    """The rows of ``data`` as CSV text into the text file ``f`` (after its header): each column's
    texts by :func:`_arrow_column` joined by pyarrow's CSV writer (no quoting: the texts are
    numbers), or, without pyarrow, joined in Python."""
    names = data.dtype.names
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:
        pa = None
    cols = [_arrow_column(data[n]) for n in names] if pa is not None else [None]
    if any(c is None for c in cols):
        cols = [_column_texts(data[n]) for n in names]
        f.write("\n".join(map(",".join, zip(*cols))))
        f.write("\n")
        return
    f.flush()
    table = pa.table(cols, names=[f"c{i}" for i in range(len(cols))])
    pacsv.write_csv(table, f.buffer, pacsv.WriteOptions(include_header=False, quoting_style="none"))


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
    final
        One row, the recorded outputs after the last completed step, when that
        step falls between two recorded rows (else None); see :meth:`with_final`.
    ended
        None, or ``{"component", "time"}``: that component ended the simulation itself (FMI 3.0
        ``terminateSimulation``, FMI 2.0 ``fmi2Terminated`` after a discarded step) at its last
        successful ``time`` [s]; an orderly end, the result complete up to :attr:`time_reached`.
    iterations
        ``gauss-seidel-iterative``: per algebraic loop, its members, the macro-steps iterated, the
        iterations in all, their mean and the most in one macro-step.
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
    ended: dict | None = None
    iterations: dict = field(default_factory=dict)
    final: np.ndarray | None = field(default=None, repr=False)
    in_call: dict[str, Any] | None = None

    def with_final(self) -> np.ndarray:
        """``data`` and, if the last completed step is past the last recorded row, one
        more row: the recorded outputs read after that step (``final``).  Verdicts,
        peaks and first exits read this, so they do not depend on the recording interval."""
        if self.final is None or (len(self.data) and float(self.data["time"][-1]) >= float(self.final["time"][0])):
            return self.data
        return np.concatenate([self.data, self.final.astype(self.data.dtype)])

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
        """Write the result in the text of :func:`fmpy.util.write_csv` (readable by ``read_csv``).

        The same bytes as fmpy's writer (a quoted header, then each value as
        ``str`` of its scalar: the shortest text that reads back to the same
        float64), written column-wise: fmpy's writer indexes the array cell by
        cell, about 1 us a value, which for the paper's 20,001 rows took longer
        than the figures; ``repr`` of each value still took 0.9 s of them, so
        pyarrow formats the values whose text it gives as Python does
        (:func:`_arrow_column`).  Written to a temporary file beside ``path`` and
        renamed into place, so a reader never sees a half-written file.
        Boolean columns are written as 0/1 (``read_csv`` parses every column as
        a number).
        """
        data = self.data
        names = data.dtype.names
        path = Path(path)
        with atomic_path(path) as tmp:
            with open(tmp, "w") as f:
                f.write(",".join(f'"{n}"' for n in names) + "\n")
                if len(data):
                    _write_rows(f, data)
        return path
