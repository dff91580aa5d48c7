"""The results file of a sweep: a CSV with one row per run, appended to as runs finish.

Each row is written and flushed as soon as its run ends, so an interrupted sweep loses at most the
runs that were still running; a half-written last line (the process was killed mid-write) is cut
when the file is opened again. Columns are the union over all rows: a row with a new column
(e.g. the first successful run after failures, or controller statistics) rewrites the file once
with the wider header, atomically. Rows are identified by :data:`~crane_pin.sweep.design.RUN_ID`.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any

import pandas as pd

from crane_pin.exceptions import SweepError
from crane_pin.sweep.design import RUN_ID


def _cell(value: Any) -> str:
    return "" if value is None else repr(value) if isinstance(value, float) else str(value)


def read_results(path: str | Path) -> pd.DataFrame:
    """A results CSV as a DataFrame (empty cells are NaN; strings such as ``none`` stay)."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"{path}: no such results file")
    try:
        table = pd.read_csv(path, keep_default_na=False, na_values=[""])
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise SweepError(f"{path}: not a sweep results CSV ({exc})") from None
    if RUN_ID not in table.columns:
        raise SweepError(f"{path}: no '{RUN_ID}' column; not a crane-pin sweep results file")
    return table


class ResultsFile:
    """Append-only CSV of run rows (see the module docstring).

    Parameters
    ----------
    path : str or Path
        ``.csv`` file; created on the first row, resumed if it exists.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".csv":
            raise SweepError(f"{self.path}: results are written as CSV; use a .csv name")
        self.header: list[str] = []
        self._ids: set[str] = set()
        if self.path.exists():
            self._repair()
            with self.path.open(newline="") as fh:
                reader = csv.reader(fh)
                self.header = next(reader, [])
                if self.header and RUN_ID not in self.header:
                    raise SweepError(f"{self.path}: exists but has no '{RUN_ID}' column; not a "
                                     "crane-pin sweep results file (choose another -o)")
                if self.header:
                    i = self.header.index(RUN_ID)
                    self._ids = {row[i] for row in reader if len(row) == len(self.header)}

    def _repair(self) -> None:
        """Cut a last line left half-written by a killed process."""
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as fh:
                fh.truncate(data.rfind(b"\n") + 1)

    @property
    def completed_ids(self) -> set[str]:
        """Run ids already in the file (succeeded or failed)."""
        return set(self._ids)

    def append(self, row: dict[str, Any]) -> None:
        """Write one run's row and flush it to disk."""
        new = [k for k in row if k not in self.header]
        if new:
            self._widen(self.header + new)
        with self.path.open("a", newline="") as fh:
            csv.writer(fh).writerow([_cell(row.get(k)) for k in self.header])
            fh.flush()
            os.fsync(fh.fileno())
        self._ids.add(str(row[RUN_ID]))

    def _widen(self, header: list[str]) -> None:
        rows: list[dict[str, str]] = []
        if self.path.exists() and self.header:
            with self.path.open(newline="") as fh:
                rows = list(csv.DictReader(fh))
        partial = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        with partial.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=header, restval="")
            writer.writeheader()
            writer.writerows(rows)
        os.replace(partial, self.path)
        self.header = header

    def __len__(self) -> int:
        return len(self._ids)

    def __repr__(self) -> str:
        return f"ResultsFile({str(self.path)!r}, rows={len(self)}, columns={len(self.header)})"
