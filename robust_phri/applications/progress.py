"""A dependency-free progress bar for the CLI (the numerical core only calls back)."""

from __future__ import annotations

import sys
import time

__all__ = ["ProgressBar"]


class ProgressBar:
    """Callable ``bar(done, total)`` drawing ``label [####    ] 45% 225/500 3.2s`` on stderr.

    Redraws in place on a terminal; elsewhere prints at most one line per 10 %.
    """

    def __init__(self, label: str, stream=None, width: int = 30) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.start = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_decile = -1
        self._open = False  # a terminal line drawn without its newline

    def __call__(self, done: int, total: int) -> None:
        frac = 1.0 if total <= 0 else min(done / total, 1.0)
        decile = int(frac * 10)
        if not self.tty and decile == self._last_decile and done < total:
            return
        self._last_decile = decile
        fill = int(round(frac * self.width))
        line = (
            f"{self.label} [{'#' * fill}{' ' * (self.width - fill)}] {frac * 100:3.0f}% "
            f"{done}/{total} {time.perf_counter() - self.start:.1f}s"
        )
        if self.tty:
            self.stream.write("\r" + line + ("\n" if done >= total else ""))
            self._open = done < total
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def abort(self) -> None:
        """End an unfinished terminal line (before a message such as "interrupted ...")."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False
