"""Campaign progress: a one-line bar on a terminal, plain lines otherwise."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress", "format_seconds"]


def format_seconds(seconds: float) -> str:
    """``"1h02m"``, ``"3m07s"`` or ``"12s"``."""
    s = int(round(max(0.0, seconds)))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


class Progress:
    """Reports runs done, failures and the time left.

    Args:
        total: Runs to make in this invocation.
        stream: Where to write (default ``sys.stderr``).
        tty: Draw a bar that redraws in place; default: whether ``stream`` is a terminal.
        min_interval: Least time between two plain lines, s (a bar redraws on every update).
    """

    def __init__(
        self,
        total: int,
        *,
        stream: TextIO | None = None,
        tty: bool | None = None,
        min_interval: float = 2.0,
    ) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.min_interval = min_interval
        self.done = 0
        self.failed = 0
        self.diverged = 0
        self._t0 = time.monotonic()
        self._last = -float("inf")

    def update(self, ok: int = 0, failed: int = 0, diverged: int = 0) -> None:
        """Count finished runs and redraw."""
        self.done += ok + failed + diverged
        self.failed += failed
        self.diverged += diverged
        now = time.monotonic()
        if self.tty or now - self._last >= self.min_interval or self.done >= self.total:
            self._last = now
            self._draw(now)

    def eta(self, now: float | None = None) -> float | None:
        """Seconds left at the rate so far (``None`` before the first run)."""
        elapsed = (time.monotonic() if now is None else now) - self._t0
        if self.done == 0:
            return None
        return elapsed / self.done * (self.total - self.done)

    def _draw(self, now: float) -> None:
        eta = self.eta(now)
        left = "?" if eta is None else format_seconds(eta)
        text = (
            f"{self.done}/{self.total} runs, {self.failed} failed, {self.diverged} diverged, "
            f"{format_seconds(now - self._t0)} elapsed, ETA {left}"
        )
        if self.tty:
            width = 24
            filled = int(width * self.done / self.total) if self.total else width
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r[{bar}] {text}\x1b[K")
        else:
            self.stream.write(f"campaign: {text}\n")
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line."""
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
