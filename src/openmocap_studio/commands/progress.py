"""A progress bar on stderr for the command line (no third-party dependency)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    """``bar = ProgressBar("process"); bar(done, total)`` redraws at most ~10 times a second.

    Draws only when stderr is a terminal unless ``force``; always prints a final line
    on :meth:`finish` so logs show what ran.
    """

    def __init__(self, label: str, *, stream: TextIO | None = None, force: bool = False) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.live = force or self.stream.isatty()
        self.start = time.perf_counter()
        self._last = 0.0
        self._done = 0
        self._total = 0

    def __call__(self, done: int, total: int) -> None:
        self._done, self._total = done, total
        now = time.perf_counter()
        if not self.live or (now - self._last < 0.1 and done < total):
            return
        self._last = now
        frac = done / total if total else 1.0
        filled = int(30 * frac)
        rate = done / max(now - self.start, 1e-9)
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] {done}/{total} ({rate:.0f}/s)"
        )
        self.stream.flush()

    def finish(self, note: str = "") -> None:
        elapsed = time.perf_counter() - self.start
        if self.live:
            self.stream.write("\n")
        tail = f", {note}" if note else ""
        self.stream.write(f"{self.label}: {self._done}/{self._total} in {elapsed:.1f} s{tail}\n")
        self.stream.flush()
