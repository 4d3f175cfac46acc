"""Campaign runs: one run (worker side), the table's columns, the campaign
(parent side: manifest, resume, signals, pool or Dask), and replay.

Run i is the base system with the overrides of its draw (:func:`.targets.sample`);
it is co-simulated by :func:`cosim.engine.master.run` in a worker of the shared
pool (:mod:`cosim.studies.pool`) or on a Dask cluster (:mod:`.dask_backend`), and reduced
to one row (:func:`cosim.analysis.metrics.funnel_row`, through the study runner
:mod:`cosim.studies.runner`).  Rows stream into :class:`.store.Store` as they
finish, in whatever order.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import signal
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..analysis.exits import CHANNELS
from ..analysis.metrics import funnel_row
from ..analysis.records import versions
from ..engine.io import write_text
from ..engine.signals import Interrupted, raise_on_signals
from ..studies.runner import Case, Outcome, execute, one_line, run_cases
from .spec import MAX_ERROR_CHARS, CampaignSpec, CampaignSpecError, _default_out
from .store import MANIFEST, CampaignStateError, ColumnSpec, Store, manifest_differences
from .targets import _param, _roles, _variables, base_system, check_spec, plausibility, run_overrides, sample

log = logging.getLogger("cosim.campaign")

__all__ = ["CampaignResult", "CampaignInterrupted", "run_campaign", "replay", "METRIC_COLUMNS", "TIMING_COLUMNS",
           "columns_of"]

#: Columns that measure the machine, not the run: excluded when two tables are compared.
TIMING_COLUMNS = ("wall_s", "setup_s", "pid")

#: (name, Arrow type, unit) of the figures of merit of a row.
METRIC_SPEC: tuple[tuple[str, str, str], ...] = (
    ("class", "string", ""), ("outcome", "string", ""),
    *((f"peak_{c}", "float64", "1") for c in CHANNELS),
    ("peak_max", "float64", "1"), ("margin", "float64", "1"), ("worst_channel", "string", ""),
    ("violations", "int64", ""), ("first_exit_t", "float64", "s"), ("first_exit_channels", "string", ""),
    ("first_exit_source", "string", ""), ("ss_from", "float64", "s"), ("e_d_min", "float64", "m"),
    ("e_d_max", "float64", "m"), ("e_d_final", "float64", "m"), ("max_abs_p", "float64", "rad/s"),
    ("max_abs_u", "float64", "m/s"), ("max_abs_v", "float64", "m/s"), ("max_abs_w", "float64", "m/s"),
    ("t_end", "float64", "s"), ("steps", "int64", ""), ("wall_s", "float64", "s"), ("setup_s", "float64", "s"),
    ("pid", "int64", ""), ("error", "string", ""))
METRIC_COLUMNS = [n for n, _, _ in METRIC_SPEC]


class CampaignInterrupted(Interrupted):
    """SIGINT or SIGTERM during a campaign; every finished row was kept (``kept`` of ``total``)."""

    def __init__(self, signum: int, kept: int = 0, total: int = 0):
        super().__init__(signum)
        self.kept, self.total = kept, total


@dataclass
class CampaignResult:
    """Rows (in run order), the summary and the files written."""

    spec: CampaignSpec
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    out_dir: Path
    files: list[Path]


# --------------------------------------------------------------------------- one run (worker side)


def _short(text: str) -> str:
    return one_line(text, MAX_ERROR_CHARS)


def _record_patterns(ctrl: str, plant: str) -> tuple[str, ...]:
    """What :func:`_metrics` reads, and nothing else (a campaign keeps no trajectory)."""
    return (f"{ctrl}.xi_peak.*", f"{ctrl}.funnel.*", f"{ctrl}.xi.*", f"{ctrl}.err.e_d",
            *(f"{plant}.nu.{s}" for s in ("u", "v", "w", "p")))


def _case(task: Mapping[str, Any]) -> Case:
    """Run ``task`` as a :class:`cosim.studies.runner.Case`: the base system with the run's
    overrides, recorded every ``record_interval`` (every step and every variable for replay)."""
    full = bool(task.get("full"))
    return Case(task["run"], system=task["system"], overrides=task["overrides"],
                record=("*",) if full else _record_patterns(task["controller"], task["plant"]),
                record_interval=0.0 if full else task["record_interval"], priority=task["run"],
                extra={k: task[k] for k in ("controller", "plant", "record_interval", "steady_from", "full",
                                            "_test_exit") if k in task})


def _prepare(task: Mapping[str, Any]):
    """The run's system as recorded, and the steps per campaign sample."""
    system = _case(task).load()
    return system, max(1, int(round(task["record_interval"] / system.step)))


def _worker(task: dict[str, Any]) -> dict[str, Any]:
    """Run one perturbed system; never raises (a failure is a row)."""
    return _run_case(_case(task))


def _run_case(case: Case) -> dict[str, Any]:
    """One campaign row of ``case`` (worker side; never raises).

    With ``extra["full"]`` (replay) every step and every variable is
    recorded, the figures come from every ``record_interval``-th row (the
    campaign's samples, so they are bitwise the campaign's), and the
    ``Result`` is returned as ``row["_result"]``.
    """
    from ..engine.errors import CosimError

    t0 = time.perf_counter()
    x = case.extra
    if x.get("_test_exit") is not None:  # test hook: a worker that dies (tests/test_campaign.py)
        os._exit(int(x["_test_exit"]))
    row: dict[str, Any] = {"run": case.id, "pid": os.getpid()}
    ctrl, plant = x["controller"], x["plant"]
    r = execute(case, controller=ctrl)
    try:
        if r.outcome is Outcome.INVALID:
            row.update(outcome=r.outcome.campaign_word, error=_short(str(r.error)))
        elif r.system is None or (r.result is None and not isinstance(r.error, CosimError)):
            raise r.error  # the study's own failure: its text and traceback below
        else:
            cp = dict(r.system.component(ctrl).parameters)
            data = r.data       # with the outputs after the last step (Result.with_final)
            if x.get("full") and r.result is not None:  # the campaign's rows, and its row after the last step
                full = r.result.data
                m = max(1, int(round(x["record_interval"] / r.system.step)))
                data = full[::m]
                if (len(full) - 1) % m:
                    data = np.concatenate([data, full[-1:]])
            row.update(funnel_row(data, ctrl, plant, r.system.step, x["steady_from"], cp, r.error))
            row["steps"] = r.steps
            row["setup_s"] = (r.result.timings or {}).get("setup") if r.result is not None else None
            row["outcome"] = r.outcome.campaign_word
            if r.error is not None:
                row["error"] = _short(str(r.error))
            if x.get("full"):
                row["_result"] = r.result
    except Exception as exc:  # a bug: keep the text, lose nothing else
        tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        row.update(outcome=Outcome.ERROR.campaign_word, error=_short(f"{type(exc).__name__}: {exc}\n{tb}"))
    row["wall_s"] = time.perf_counter() - t0
    return row


def _failed_row(case: Case, outcome: Outcome, message: str) -> dict[str, Any]:
    row = {"run": case.id, "outcome": outcome.campaign_word, "error": _short(message)}
    if outcome is Outcome.CRASHED:
        row["wall_s"] = None
    return row


def _crashed_row(run: int, why: Any) -> dict[str, Any]:
    return _failed_row(Case(run), Outcome.CRASHED, str(why))


def _execute(tasks: list[dict[str, Any]], workers: int, on_row: Callable[[dict[str, Any]], None]) -> None:
    """Run the tasks on the shared pool (:func:`cosim.studies.runner.run_cases`), at most
    ``workers`` in flight, by run index; a worker that dies is retried once, and a second
    death is a ``crashed`` row.  Leaving by an exception (an interruption) terminates
    the workers."""
    run_cases([_case(t) for t in tasks], _run_case, workers, _failed_row, on_row=on_row)


# --------------------------------------------------------------------------- columns


def _param_columns(spec: CampaignSpec) -> list[str]:
    cols: list[str] = []
    for p in spec.parameters:
        if p.is_scale:
            cols.append(f"scale:{p.name}")
        elif p.is_offset:
            cols.append(f"offset:{p.name}")
        cols += [tg for tg in p.targets if tg not in cols]
    return cols


def columns_of(spec: CampaignSpec, system) -> ColumnSpec:
    """The table's columns: run, the draws, (Munk ratios), (redraw counts), the figures."""
    from .spec import VIRTUAL

    cols: list[tuple[str, str, str]] = [("run", "int64", "")]
    for p in spec.parameters:
        if p.is_scale:
            cols.append((f"scale:{p.name}", "float64", "1"))
        elif p.is_offset:
            cols.append((f"offset:{p.name}", "float64", _unit(system, p.targets[0], VIRTUAL)))
        for tg in p.targets:
            if any(c[0] == tg for c in cols):
                continue
            if p.kind == "integers":
                t = "int64"
            elif p.kind == "choice":
                vals = p.values or ()
                t = ("bool" if all(isinstance(v, bool) for v in vals) else
                     "int64" if all(isinstance(v, int) and not isinstance(v, bool) for v in vals) else
                     "string" if any(isinstance(v, str) for v in vals) else "float64")
            else:
                t = "float64"
            cols.append((tg, t, _unit(system, tg, VIRTUAL)))
    if "munk" in spec.report:
        cols += [("m_u/m_v", "float64", "1"), ("m_u/m_w", "float64", "1"), ("munk_ratio", "float64", "1")]
    cols += [(f"redraws_{r}", "int64", "") for r in spec.require]
    cols += list(METRIC_SPEC)
    return ColumnSpec(cols)


def _unit(system, target: str, virtual: Mapping[str, str]) -> str:
    if target in virtual:
        return virtual[target]
    if target in ("system.step", "system.stop_time"):
        return "s"
    comp, _, var = target.partition(".")
    try:
        v = _variables(system, comp).get(var)
        return (v.unit or getattr(v.declaredType, "unit", None) or "") if v is not None else ""
    except Exception:
        return ""


# --------------------------------------------------------------------------- the campaign (parent side)


def _fmu_snapshot(system, dest: Path) -> dict[str, str]:
    """Copy the system's bare-named FMUs to ``dest`` (one consistent set for the
    whole campaign, whatever is rebuilt meanwhile; also what replay and Dask
    workers use); their SHA-256 build stamps by model."""
    from ..build import stamp_of

    dest.mkdir(parents=True, exist_ok=True)
    stamps = {}
    for c in system.components:
        if not c.is_bare:
            continue
        src = system.resolve_fmu(c)
        st = stamp_of(src) or {}
        have = stamp_of(dest / src.name) if (dest / src.name).exists() else None
        if have is None or have.get("sha256") != st.get("sha256"):
            tmp = dest / (src.name + ".tmp")
            shutil.copy2(src, tmp)
            os.replace(tmp, dest / src.name)
        ports = src.with_name(f"{src.stem}_OspModelDescription.xml")   # its typed ports (cosim.engine.ospis)
        if ports.is_file():
            shutil.copy2(ports, dest / ports.name)
        stamps[c.fmu] = st.get("sha256", "unknown")
    return stamps


def _current_stamps(system) -> dict[str, str]:
    from ..build import stamp_of

    return {c.fmu: (stamp_of(system.resolve_fmu(c)) or {}).get("sha256", "unknown")
            for c in system.components if c.is_bare}


def _manifest(spec: CampaignSpec, stamps: Mapping[str, str]) -> dict[str, Any]:
    d = spec.as_dict()
    d.pop("workers", None)  # how many workers ran it does not change a row
    d.pop("source", None)
    return {"format": 1, "spec": d, "seed": spec.seed, "runs": spec.n_runs, "fmu_sha256": dict(stamps),
            "versions": versions()}


def _plan(spec: CampaignSpec, fmu_dir):
    from ..build import ensure_built
    from ..engine.system import validate

    if fmu_dir is None:
        fmu_dir = ensure_built()
    system = base_system(spec, fmu_dir=fmu_dir)
    problems = validate(system)
    if problems:
        raise CampaignSpecError([f"{spec.source}: base system: {p}" for p in problems])
    problems = check_spec(spec, system)
    if spec.n_runs < 1:
        problems.append(f"{spec.source}: the campaign has no run")
    if problems:
        raise CampaignSpecError(problems)
    roles = _roles(system)
    if "PpcController" not in roles or "AuvPlant" not in roles:
        raise CampaignSpecError([f"{spec.source}: the scenario needs a PpcController and an AuvPlant component"])
    return system, roles


def _tasks(spec: CampaignSpec, system, base, roles, indices: Sequence[int]):
    """Prefilled row info and worker tasks for the runs ``indices``."""
    from ..engine.system import apply_overrides

    plant = roles["AuvPlant"]
    infos, tasks, prefilled = {}, [], []
    for r in sample(spec, system, indices):
        i = r["run"]
        info: dict[str, Any] = {"run": i}
        for p in spec.parameters:
            if p.is_scale:
                info[f"scale:{p.name}"] = r["draws"][p.name]
            elif p.is_offset:
                info[f"offset:{p.name}"] = r["draws"][p.name]
        info.update(r["values"])
        info.update({f"redraws_{k}": v for k, v in r["redraws"].items()})
        over = run_overrides(system, r["values"])
        try:
            sysi = apply_overrides(base, over)
            info["class"] = plausibility(sysi)
            if "munk" in spec.report:
                pp = sysi.component(plant).parameters
                mu = float(pp.get("m_u", _param(sysi, plant, "m_u")))
                info["m_u/m_v"] = mu / float(pp.get("m_v", _param(sysi, plant, "m_v")))
                info["m_u/m_w"] = mu / float(pp.get("m_w", _param(sysi, plant, "m_w")))
                info["munk_ratio"] = max(info["m_u/m_v"], info["m_u/m_w"])
        except Exception as exc:  # should not happen after check_spec; record, do not lose the campaign
            prefilled.append({**info, "outcome": "invalid", "error": _short(str(exc))})
            continue
        infos[i] = info
        tasks.append({"run": i, "system": base, "overrides": over, "controller": roles["PpcController"],
                      "plant": plant, "record_interval": spec.record_interval, "steady_from": spec.steady_from})
    return infos, tasks, prefilled


def _is_empty(out: Path) -> bool:
    from ..engine.io import DirectoryLock

    return not out.exists() or not any(p.name != DirectoryLock.NAME for p in out.iterdir())


def run_campaign(spec: CampaignSpec, out_dir: str | Path | None = None, *, fmu_dir: str | Path | None = None,
                 progress: Callable[[dict[str, Any], int, int], None] | None = None, resume: bool = False,
                 overwrite: bool = False, dask: str | None = None) -> CampaignResult:
    """Run a campaign; write the rows, campaign.parquet, campaign.csv, manifest.json,
    summary.json, campaign.md and figures.

    Parameters
    ----------
    spec
        The campaign (:func:`load_spec`, :func:`parse_spec`).
    out_dir
        Output directory; default ``<home>/campaigns/<name>``.  It must be
        empty or absent, unless ``resume`` or ``overwrite``.
    fmu_dir
        Where the scenario's bare FMU names resolve (default: the project's,
        built if missing or outdated).  The FMUs are copied to ``out/fmus``
        at the start, so a rebuild during the campaign does not mix versions.
    progress
        Called as ``progress(row, done, total)`` after each run.
    resume
        Continue an interrupted campaign in ``out_dir``: refuse if its
        manifest differs (naming each difference), run exactly the missing
        run indices.
    overwrite
        Remove a previous campaign's files in ``out_dir`` first.
    dask
        ``None`` (the process pool), ``"local"`` (a ``LocalCluster`` of
        ``spec.workers`` processes) or a scheduler address.

    Raises
    ------
    CampaignSpecError
        Before any run, for every problem of the spec.
    CampaignStateError
        If ``out_dir`` holds something and neither flag allows it, or the
        manifest does not match.
    CampaignInterrupted
        On SIGINT or SIGTERM, after every finished row and the reports were written.
    """
    from ..engine.io import DirectoryLock, check_writable

    if dask is not None:
        from .dask_backend import address_problem

        if address_problem(dask):
            raise CampaignSpecError([address_problem(dask)])
    system, roles = _plan(spec, fmu_dir)
    out = Path(out_dir) if out_dir is not None else _default_out() / spec.name
    new_manifest = _manifest(spec, _current_stamps(system))
    connection = None
    if dask is not None:  # reached before the folder is touched: a failed connection leaves it as it was
        from .dask_backend import connect

        try:
            connection = connect(dask, spec.workers)
        except ConnectionError as exc:
            raise CampaignStateError(str(exc)) from None
    try:
        check_writable(out)
        with DirectoryLock(out, f"cosim campaign {spec.name}"):
            return _run_locked(spec, out, system, roles, new_manifest, progress, resume, overwrite, dask,
                               connection)
    finally:
        if connection is not None and connection[0].status != "closed":
            connection[0].close()
            if connection[1] is not None:
                connection[1].close()


def _read_manifest(out: Path) -> dict[str, Any]:
    """The campaign manifest in ``out``; CampaignStateError naming it if it is damaged."""
    path = out / MANIFEST
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CampaignStateError(f"{path}: unreadable campaign manifest ({exc}); restore it, or start the "
                                 f"campaign in another --out") from None
    if not isinstance(doc, dict) or "spec" not in doc:
        raise CampaignStateError(f"{path}: not a campaign manifest (no 'spec'); restore it, or use another --out")
    return doc


def _run_locked(spec, out, system, roles, new_manifest, progress, resume, overwrite, dask, connection):
    """:func:`run_campaign` once ``out`` is locked."""
    from .report import write_reports

    if not _is_empty(out):
        if resume:
            if not (out / MANIFEST).exists():
                raise CampaignStateError(f"{out}: --resume: no {MANIFEST} (not a campaign folder, or one "
                                         f"written before manifests); use --overwrite to start again")
            old = _read_manifest(out)
            diff = manifest_differences(old, new_manifest)
            if diff:
                raise CampaignStateError(f"{out}: --resume refused: the campaign differs from the one in "
                                         f"{MANIFEST}:\n  " + "\n  ".join(diff)
                                         + "\n  (run it again with the same spec, FMUs and packages, or use "
                                           "--overwrite / another --out)")
        elif overwrite:
            if not (out / MANIFEST).exists():
                raise CampaignStateError(f"{out}: --overwrite: no {MANIFEST}, so the folder holds no campaign "
                                         f"and nothing in it is removed; choose another --out")
            Store.clear(out, _read_manifest(out))
        else:
            raise CampaignStateError(f"{out} is not empty (a previous campaign?); use --resume to continue it, "
                                     f"--overwrite to replace it, or another --out")
    out.mkdir(parents=True, exist_ok=True)
    columns = columns_of(spec, system)
    stamps = _fmu_snapshot(system, out / "fmus")
    write_text(out / MANIFEST, json.dumps(new_manifest, indent=1, default=str))
    base = system.replace(fmu_dir=out / "fmus")
    store = Store(out, columns, new_manifest)
    rows: dict[int, dict[str, Any]] = store.done() if resume else {}
    missing = [i for i in range(spec.n_runs) if i not in rows]
    load0 = os.getloadavg()
    wall0 = time.perf_counter()
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    infos, tasks, prefilled = _tasks(spec, system, base, roles, missing)
    store.open_csv(rows)
    total = spec.n_runs
    interrupted: CampaignInterrupted | None = None

    def on_row(res: dict[str, Any]) -> None:
        row = store.add({**infos.get(res["run"], {}), **res})
        rows[row["run"]] = row
        if progress is not None:
            progress(row, len(rows), total)

    try:
        with raise_on_signals():
            for row in prefilled:
                on_row(row)
            if dask is None:
                _execute(tasks, spec.workers, on_row)
            else:
                from .dask_backend import execute_on_dask

                execute_on_dask(tasks, dask, spec.workers, on_row, out / "fmus", connection)
    except Interrupted as exc:
        interrupted = CampaignInterrupted(exc.signum)
    except KeyboardInterrupt:
        interrupted = CampaignInterrupted(signal.SIGINT)
    if interrupted is not None:  # a signal between a part file's rename and its bookkeeping loses nothing
        rows.update({i: r for i, r in store.done().items() if i not in rows})
    files = store.finish(rows)
    wall = time.perf_counter() - wall0
    ordered = [rows[i] for i in sorted(rows)]
    extra = dict(started=started, load_average_start=list(load0), load_average_end=list(os.getloadavg()),
                 fmu_sha256=stamps, columns=columns.names, resumed=bool(resume), backend=dask or "process-pool",
                 units=columns.units)
    files += write_reports(spec, ordered, out, wall, system, extra)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    if interrupted is not None:
        interrupted.kept, interrupted.total = len(rows), total
        raise interrupted
    return CampaignResult(spec, ordered, summary, out, sorted(set(files)))


# --------------------------------------------------------------------------- replay


@dataclass
class ReplayResult:
    """A run re-simulated alone: its row, the campaign's row and whether they agree."""

    run: int
    row: dict[str, Any]
    campaign_row: dict[str, Any] | None
    differences: list[str]
    out_dir: Path
    files: list[Path]


def replay(spec: CampaignSpec, out_dir: str | Path, run: int, fmu_dir: str | Path | None = None) -> ReplayResult:
    """Re-simulate run ``run`` of the campaign in ``out_dir`` alone, with its full
    recording (every step, every variable) and figures, into ``out_dir/replay-<run>/``.

    The figures of merit are computed from the campaign's samples of the full
    recording, so they are bitwise those of the campaign's row; ``differences``
    lists any column (timings excluded) that is not.
    """
    out = Path(out_dir)
    if (out / "fmus").is_dir():
        fmu_dir = out / "fmus"
    system, roles = _plan(spec, fmu_dir)
    if not 0 <= run < spec.n_runs:
        raise CampaignSpecError([f"--replay {run}: the campaign has runs 0..{spec.n_runs - 1}"])
    infos, tasks, prefilled = _tasks(spec, system, system, roles, [run])
    if not tasks:
        raise CampaignSpecError([f"--replay {run}: the run is invalid ({prefilled[0].get('error')})"])
    task = dict(tasks[0], full=True)
    res = _worker(task)
    result = res.pop("_result", None)
    row = columns_of(spec, system).coerce({**infos[run], **res})
    camp = None
    if (out / "rows" / f"run-{run:06d}.parquet").exists():
        from .store import read_parquet_rows

        camp = read_parquet_rows(out / "rows" / f"run-{run:06d}.parquet")[0]
    diffs = []
    if camp is not None:
        for k, v in row.items():
            if k in TIMING_COLUMNS:
                continue
            a = camp.get(k)
            if not (a == v or (isinstance(a, float) and isinstance(v, float) and math.isnan(a) and math.isnan(v))):
                diffs.append(f"{k}: campaign {a!r}, replay {v!r}")
    rdir = out / f"replay-{run}"
    rdir.mkdir(parents=True, exist_ok=True)
    files = []
    if result is not None:
        from ..outputs import write_outputs

        sysr, _ = _prepare(task)
        result.write_csv(rdir / "results.csv")
        files.append(rdir / "results.csv")
        try:
            write_outputs(result, sysr, rdir, res.get("error"))
            files += [p for p in (rdir / "summary.json", rdir / "trajectory.png", rdir / "errors.png") if p.exists()]
        except Exception as exc:  # figures must not cost the replay's verdict
            log.warning("replay figures not written: %s", exc)
    (rdir / "row.json").write_text(json.dumps({"replay": row, "campaign": camp, "differences": diffs}, indent=1,
                                              default=str), encoding="utf-8")
    files.append(rdir / "row.json")
    return ReplayResult(run, row, camp, diffs, rdir, files)
