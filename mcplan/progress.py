"""Progress bars for long stages: drawn on a terminal, silent under CI or when output is redirected."""

from __future__ import annotations

import os
import sys
import time


def _enabled(stream) -> bool:
    return not os.environ.get("CI") and not os.environ.get("MCPLAN_NO_PROGRESS") and stream.isatty()


class Progress:
    """``with Progress("postures", total=9) as bar: ... bar.advance()`` — one line redrawn in place."""

    def __init__(self, label: str, total: int, stream=None, width: int = 28):
        self.label, self.total, self.width = label, max(int(total), 1), width
        self.stream = stream or sys.stderr
        self.enabled = _enabled(self.stream)
        self.done = 0
        self._start = time.perf_counter()
        self._last_draw = 0.0

    def advance(self, n: int = 1, note: str = "") -> None:
        self.done = min(self.done + n, self.total)
        now = time.perf_counter()
        if self.enabled and (now - self._last_draw > 0.1 or self.done == self.total):
            self._last_draw = now
            filled = int(self.width * self.done / self.total)
            bar = "#" * filled + "-" * (self.width - filled)
            self.stream.write(f"\r{self.label:<12} [{bar}] {self.done}/{self.total} "
                              f"{now - self._start:6.1f} s {note[:30]:<30}")
            self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
        return False


def track(iterable, label: str, total: int | None = None):
    """Iterate with a progress bar."""
    items = list(iterable) if total is None else iterable
    with Progress(label, total if total is not None else len(items)) as bar:
        for item in items:
            yield item
            bar.advance()
