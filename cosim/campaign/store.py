"""Where a campaign's rows live: part files, Parquet, the CSV export, the manifest.

- ``rows/run-NNNNNN.parquet``: one Parquet file per finished run, written
  to a temporary name, fsynced and renamed, so a crash (even SIGKILL)
  leaves either the whole row or nothing.  These files are the truth:
  ``--resume`` runs exactly the indices that have none.
- ``campaign.parquet``: every row in run order, with the columns' types and
  units in the schema (field metadata ``unit``, schema metadata
  ``cosim.units``, ``cosim.manifest``); rewritten atomically at the end and
  after an interruption.
- ``campaign.csv``: the same table as CSV (an export; also appended and
  fsynced as each row finishes, so it can be watched; a truncated last
  line is dropped when it is rebuilt from the part files).
- ``manifest.json``: the spec as run, the FMUs' SHA-256, the package
  versions and the seed; ``--resume`` refuses a folder whose manifest does
  not match, naming each difference.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

__all__ = ["ColumnSpec", "Store", "manifest_differences", "read_parquet_rows", "MANIFEST",
           "CampaignStateError"]

MANIFEST = "manifest.json"
#: Files a campaign writes into its folder (``--overwrite`` removes these, nothing else).
OUTPUT_FILES = ("campaign.csv", "campaign.parquet", "summary.json", "campaign.md", "map.png", "peaks.png",
                "sensitivity.png", MANIFEST)


class CampaignStateError(RuntimeError):
    """An output folder that cannot be used as asked (not empty, or a manifest mismatch)."""


class ColumnSpec:
    """Column names, Arrow types and units of a campaign table."""

    def __init__(self, columns: Sequence[tuple[str, str, str]]):
        self.columns = list(columns)  # (name, arrow type name, unit)
        self.names = [c for c, _, _ in self.columns]
        self.units = {c: u for c, _, u in self.columns}

    def schema(self, metadata: Mapping[str, str] | None = None):
        import pyarrow as pa

        types = {"int64": pa.int64(), "float64": pa.float64(), "string": pa.string(), "bool": pa.bool_()}
        fields = [pa.field(n, types[t], metadata={"unit": u} if u else None) for n, t, u in self.columns]
        meta = {"cosim.units": json.dumps(self.units), "cosim.types": json.dumps({n: t for n, t, _ in self.columns})}
        meta.update(metadata or {})
        return pa.schema(fields, metadata=meta)

    def coerce(self, row: Mapping[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for n, t, _ in self.columns:
            v = row.get(n)
            if v is None:
                out[n] = None
            elif t == "int64":
                out[n] = int(v)
            elif t == "float64":
                out[n] = float(v)
            elif t == "bool":
                out[n] = bool(v)
            else:
                out[n] = str(v)
        return out


def _atomic_write_table(table, path: Path) -> None:
    import pyarrow.parquet as pq

    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _fmt_csv(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return v


def read_parquet_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a ``campaign.parquet`` (or a part file) as dicts, in run order."""
    import pyarrow.parquet as pq

    return sorted(pq.read_table(path).to_pylist(), key=lambda r: r["run"])


class Store:
    """The rows of one campaign folder (see the module docstring)."""

    def __init__(self, out: Path, columns: ColumnSpec, manifest: Mapping[str, Any]):
        self.out = Path(out)
        self.columns = columns
        self.manifest = dict(manifest)
        self.parts = self.out / "rows"
        self.parts.mkdir(parents=True, exist_ok=True)
        self._csv = None

    def _part(self, run: int) -> Path:
        return self.parts / f"run-{int(run):06d}.parquet"

    def done(self) -> dict[int, dict[str, Any]]:
        """The finished rows by run index; unreadable part files are removed (rerun)."""
        import pyarrow.parquet as pq

        rows: dict[int, dict[str, Any]] = {}
        for p in sorted(self.parts.glob("run-*.parquet")):
            try:
                r = pq.read_table(p).to_pylist()[0]
                rows[int(r["run"])] = r
            except Exception:  # a torn file (cannot happen with the rename, but never trust a disk)
                p.unlink()
        for p in self.parts.glob("*.tmp"):
            p.unlink()
        return rows

    def open_csv(self, rows: Mapping[int, Mapping[str, Any]]) -> None:
        """Rewrite campaign.csv from ``rows`` and keep it open for appending."""
        path = self.out / "campaign.csv"
        self._csv = open(path, "w", newline="", encoding="utf-8")
        self._w = csv.DictWriter(self._csv, fieldnames=self.columns.names, extrasaction="ignore")
        self._w.writeheader()
        for i in sorted(rows):
            self._w.writerow({k: _fmt_csv(rows[i].get(k)) for k in self.columns.names})
        self._csv.flush()
        os.fsync(self._csv.fileno())

    def add(self, row: Mapping[str, Any]) -> dict[str, Any]:
        """Write one finished row (part file first, then the CSV line); the coerced row."""
        import pyarrow as pa

        r = self.columns.coerce(row)
        _atomic_write_table(pa.Table.from_pylist([r], schema=self.columns.schema()), self._part(r["run"]))
        if self._csv is not None:
            self._w.writerow({k: _fmt_csv(r.get(k)) for k in self.columns.names})
            self._csv.flush()
            os.fsync(self._csv.fileno())
        return r

    def finish(self, rows: Mapping[int, Mapping[str, Any]]) -> list[Path]:
        """campaign.parquet and campaign.csv (run order) from ``rows``; the files."""
        import pyarrow as pa

        if self._csv is not None:
            self._csv.close()
            self._csv = None
        ordered = [self.columns.coerce(rows[i]) for i in sorted(rows)]
        schema = self.columns.schema({"cosim.manifest": json.dumps(self.manifest, default=str)})
        _atomic_write_table(pa.Table.from_pylist(ordered, schema=schema), self.out / "campaign.parquet")
        tmp = self.out / "campaign.csv.tmp"
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=self.columns.names, extrasaction="ignore")
            w.writeheader()
            for r in ordered:
                w.writerow({k: _fmt_csv(r.get(k)) for k in self.columns.names})
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.out / "campaign.csv")
        return [self.out / "campaign.parquet", self.out / "campaign.csv"]

    @staticmethod
    def clear(out: Path, manifest: Mapping[str, Any]) -> None:
        """Remove what the campaign of ``manifest`` wrote into ``out`` (for ``--overwrite``):
        its output files, its part files ``rows/run-NNNNNN.parquet`` and its FMU copies
        in ``fmus/`` (the models the manifest names); nothing else, and a folder
        only once it is empty."""
        for name in OUTPUT_FILES:
            p = out / name
            if p.is_file() or p.is_symlink():
                p.unlink()
        rows = out / "rows"
        if rows.is_dir() and not rows.is_symlink():
            for p in rows.iterdir():
                if re.fullmatch(r"run-\d{6}\.parquet(\.tmp)?", p.name) and (p.is_file() or p.is_symlink()):
                    p.unlink()
        fmus = out / "fmus"
        if fmus.is_dir() and not fmus.is_symlink():
            for model in manifest.get("fmu_sha256") or {}:
                for name in (f"{model}.fmu", f"{model}.fmu.tmp", f"{model}_OspModelDescription.xml"):
                    p = fmus / name
                    if "/" not in str(model) and (p.is_file() or p.is_symlink()):
                        p.unlink()
        for d in (rows, fmus):
            with contextlib.suppress(OSError):  # kept if it holds anything else
                d.rmdir()


def manifest_differences(old: Mapping[str, Any], new: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Each difference between two manifests, as ``"key: was X, now Y"``."""
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k, "<absent>"), new.get(k, "<absent>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += manifest_differences(a, b, f"{prefix}{k}.")
        elif json.dumps(a, sort_keys=True, default=str) != json.dumps(b, sort_keys=True, default=str):
            out.append(f"{prefix}{k}: was {json.dumps(a, default=str)}, now {json.dumps(b, default=str)}")
    return out
