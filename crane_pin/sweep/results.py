"""The results file of a sweep, one row per run: CSV (appended to) or Parquet (typed columns).

CSV: each row is written and flushed as soon as its run ends, so an interrupted sweep loses at most
the runs that were still running. Columns are the union over all rows: a row with a new column
(e.g. the first successful run after failures, or controller statistics) rewrites the file once
with the wider header, atomically.

Parquet (``.parquet``): a Parquet file cannot be appended to, so the table is rewritten
atomically (temporary name, then rename) at most once a second and when the sweep ends; a killed
sweep loses at most the runs of its last second. Columns are typed: numbers as float64 or int64,
text as strings (a column that mixes both is stored as text).

Resume (both formats) reads the rows back and validates each: a row cut short or widened, with a
NUL byte, not UTF-8, or without a valid run id and status, is set aside into
``<file>.rejected`` with a warning, and its run is done again. A lock file ``<file>.lock``
(``flock``) keeps two sweeps from writing one results file. Rows are identified by
:data:`~crane_pin.sweep.design.RUN_ID`.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from crane_pin.exceptions import SweepError
from crane_pin.io import atomic_path, atomic_write
from crane_pin.sweep.design import RUN_ID

#: Suffixes of the two formats.
FORMATS = (".csv", ".parquet")
_ID = re.compile(r"^[\w.:-]{1,64}$")
_STATUSES = ("ok", "error")
#: Seconds between two rewrites of a Parquet results file.
PARQUET_FLUSH_S = 1.0


def _cell(value: Any) -> str:
    # one line per row: a newline inside an error message would split the record on resume
    if value is None:
        return ""
    text = repr(value) if isinstance(value, float) else str(value)
    return text.replace("\r", " ").replace("\n", " ")


def read_results(path: str | Path) -> Any:
    """A results file (CSV or Parquet) as a pandas DataFrame (empty CSV cells are NaN; strings
    such as ``none`` stay)."""
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise SweepError(f"{path}: no such results file")
    if path.suffix.lower() == ".parquet":
        try:
            table = pd.read_parquet(path)
        except Exception as exc:  # noqa: BLE001 -- pyarrow raises several types for a bad file
            raise SweepError(f"{path}: not a readable Parquet file ({type(exc).__name__}); "
                             "truncated or not written by crane-pin") from None
    else:
        try:
            table = pd.read_csv(path, keep_default_na=False, na_values=[""],
                                dtype={RUN_ID: str})  # "0123..." is an id, not a number
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise SweepError(f"{path}: not a sweep results CSV ({exc})") from None
    if RUN_ID not in table.columns:
        raise SweepError(f"{path}: no '{RUN_ID}' column; not a crane-pin sweep results file")
    return table


def _typed_table(rows: list[dict[str, Any]], header: list[str]) -> Any:
    """Rows → DataFrame with one type per column (numbers, or text where they mix)."""
    import pandas as pd

    table = pd.DataFrame(rows, columns=header)
    for name in table.columns:
        col = table[name]
        if col.dtype != object:
            continue
        values = [v for v in col if v is not None and not (isinstance(v, float) and math.isnan(v))]
        if all(isinstance(v, bool) for v in values) and values:
            table[name] = col.astype("boolean")
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            table[name] = pd.to_numeric(col)
        else:
            table[name] = col.map(lambda v: None if v is None or (isinstance(v, float)
                                                                  and math.isnan(v)) else str(v))
    return table


#: Lock files held by this process; a forked child (a run's process) closes its copies, so the
#: lock ends with the sweep that took it.
_HELD: set[Any] = set()


def _close_inherited_locks() -> None:
    for fh in list(_HELD):
        fh.close()
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_inherited_locks)


class ResultsFile:
    """Run rows in a CSV or Parquet file (see the module docstring).

    Parameters
    ----------
    path : str or Path
        ``.csv`` or ``.parquet`` file; created on the first row, resumed if it exists.
    warn : file, optional
        Where to warn about rows set aside on resume (default stderr; ``None``: silent).

    Use it as a context manager (or call :meth:`close`): it holds the lock, and a Parquet file is
    written out when it closes.
    """

    def __init__(self, path: str | Path, warn: TextIO | None = sys.stderr) -> None:
        self.path = Path(path)
        self.format = self.path.suffix.lower()
        if self.format not in FORMATS:
            raise SweepError(f"{self.path}: results are written as CSV or Parquet; use a .csv or "
                             ".parquet name")
        self.header: list[str] = []
        self._ids: set[str] = set()
        self._rows: list[dict[str, Any]] = []  # Parquet: the whole table
        self._dirty = False
        self._flushed = time.monotonic()
        self._warn = warn
        self._lock = self._take_lock()
        try:
            if self.path.exists():
                self._resume()
        except BaseException:
            self.close()
            raise

    # -- locking --------------------------------------------------------------------------------
    def _take_lock(self) -> Any:
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return None
        lock_path = self.path.with_name(self.path.name + ".lock")
        try:
            fh = lock_path.open("a")
        except OSError as exc:
            raise SweepError(f"{lock_path}: cannot create the lock file ({exc.strerror})") from None
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise SweepError(f"{self.path}: another sweep is writing this results file (it holds "
                             f"{lock_path}); wait for it or choose another -o") from None
        _HELD.add(fh)
        return fh

    # -- resume ---------------------------------------------------------------------------------
    def _resume(self) -> None:
        if self.format == ".parquet":
            table = read_results(self.path)
            self.header = list(table.columns)
            records = table.astype(object).where(table.notna(), None).to_dict("records")
            good, bad = [], []
            for row in records:
                (good if self._valid(row) else bad).append(row)
            self._rows = good
            self._ids = {str(r[RUN_ID]) for r in good}
            if bad:
                self._set_aside([repr(r) for r in bad])
                self._dirty = True
                self.flush()
            return
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        if lines and lines[-1] == b"":
            lines.pop()
        elif lines:  # a last line left half-written by a killed process
            lines[-1] = lines[-1] + b"\x00"  # mark it bad; it is set aside below
        if not lines:
            return
        try:
            header = next(csv.reader([lines[0].decode("utf-8")]))
        except (UnicodeDecodeError, csv.Error, StopIteration):
            header = []
        if RUN_ID not in header:
            raise SweepError(f"{self.path}: exists but has no '{RUN_ID}' column; not a "
                             "crane-pin sweep results file (choose another -o)")
        self.header = header
        keep, bad = [lines[0]], []
        for raw in lines[1:]:
            row = self._parse(raw)
            if row is None:
                bad.append(raw.decode("utf-8", "backslashreplace"))
            else:
                keep.append(raw)
                self._ids.add(row[RUN_ID])
        if bad:
            self._set_aside(bad)
            with atomic_write(self.path, "wb") as fh:
                fh.write(b"\n".join(keep) + b"\n")

    def _parse(self, raw: bytes) -> dict[str, str] | None:
        """A CSV line as a row, or None if it is not a valid one."""
        if b"\x00" in raw:
            return None
        try:
            fields = next(csv.reader([raw.decode("utf-8")]))
        except (UnicodeDecodeError, csv.Error, StopIteration):
            return None
        if len(fields) != len(self.header):
            return None
        row = dict(zip(self.header, fields))
        return row if self._valid(row) else None

    def _valid(self, row: dict[str, Any]) -> bool:
        rid = row.get(RUN_ID)
        if not isinstance(rid, str) or not _ID.match(rid):
            return False
        status = row.get("status")
        return status is None or status in _STATUSES

    def _set_aside(self, bad: list[str]) -> None:
        rejected = self.path.with_name(self.path.name + ".rejected")
        with rejected.open("a", encoding="utf-8") as fh:
            fh.writelines(line + "\n" for line in bad)
        if self._warn is not None:
            self._warn.write(f"warning: {self.path}: {len(bad)} damaged row(s) set aside in "
                             f"{rejected}; their runs are done again\n")
            self._warn.flush()

    # -- writing --------------------------------------------------------------------------------
    @property
    def completed_ids(self) -> set[str]:
        """Run ids already in the file (succeeded or failed)."""
        return set(self._ids)

    def append(self, row: dict[str, Any]) -> None:
        """Add one run's row (CSV: written and flushed to disk now)."""
        new = [k for k in row if k not in self.header]
        if self.format == ".parquet":
            self.header += new
            self._rows.append(dict(row))
            self._ids.add(str(row[RUN_ID]))
            self._dirty = True
            if time.monotonic() - self._flushed >= PARQUET_FLUSH_S:
                self.flush()
            return
        if new:
            self._widen(self.header + new)
        line = io.StringIO()
        csv.writer(line).writerow([_cell(row.get(k)) for k in self.header])
        try:
            with self.path.open("a", newline="", encoding="utf-8") as fh:
                fh.write(line.getvalue())
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            raise SweepError(f"{self.path}: cannot append a row ({exc.strerror})") from None
        self._ids.add(str(row[RUN_ID]))

    def flush(self) -> None:
        """Write a Parquet table out now (atomically); nothing to do for CSV."""
        if self.format != ".parquet" or not self._dirty:
            return
        table = _typed_table(self._rows, self.header)
        with atomic_path(self.path) as tmp:
            table.to_parquet(tmp, index=False)
        self._dirty = False
        self._flushed = time.monotonic()

    def _widen(self, header: list[str]) -> None:
        rows: list[dict[str, str]] = []
        if self.path.exists() and self.header:
            with self.path.open(newline="", encoding="utf-8") as fh:
                rows = list(csv.DictReader(fh))
        with atomic_write(self.path, newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=header, restval="")
            writer.writeheader()
            writer.writerows(rows)
        self.header = header

    def close(self) -> None:
        """Write out what is pending and release the lock."""
        try:
            self.flush()
        finally:
            if self._lock is not None:
                _HELD.discard(self._lock)
                self._lock.close()
                self._lock = None

    def __enter__(self) -> ResultsFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self._ids)

    def __repr__(self) -> str:
        return f"ResultsFile({str(self.path)!r}, rows={len(self)}, columns={len(self.header)})"
