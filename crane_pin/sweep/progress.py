"""A one-line text progress bar for sweeps, on stderr (no dependency).

On a terminal the line is redrawn in place; in a log (not a TTY) a line is printed at each tenth
of the runs, so CI output stays short.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


class Progress:
    """``sweep [######------] 12/40  failed 1  3.2 runs/s  ETA 9 s``.

    Parameters
    ----------
    total : int
        Runs to do.
    stream : file, optional
        Where to draw (default ``sys.stderr``); ``None`` disables the bar.
    """

    def __init__(self, total: int, stream: TextIO | None = sys.stderr, width: int = 30) -> None:
        self.total, self.stream, self.width = total, stream, width
        self.done = self.failed = 0
        self.start = time.perf_counter()
        self._tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self._last_decile = -1

    def update(self, ok: bool) -> None:
        """Count one finished run (``ok=False`` for a failed one) and redraw."""
        self.done += 1
        self.failed += not ok
        if self.stream is None:
            return
        decile = 10 * self.done // max(self.total, 1)
        if self._tty:
            self.stream.write("\r" + self.line())
        elif decile != self._last_decile:
            self.stream.write(self.line() + "\n")
        self._last_decile = decile
        self.stream.flush()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        filled = int(self.width * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (self.width - filled)
        digits = int(math.log10(max(self.total, 1))) + 1
        return (f"sweep [{bar}] {self.done:{digits}d}/{self.total}  failed {self.failed}  "
                f"{rate:.2f} runs/s  ETA {eta}")

    def close(self) -> None:
        if self.stream is not None and self._tty:
            self.stream.write("\n")
            self.stream.flush()

    def __repr__(self) -> str:
        return f"Progress({self.done}/{self.total}, failed={self.failed})"
