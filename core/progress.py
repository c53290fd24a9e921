"""Progress of long work on stderr: a study's cases (:class:`Progress`) and a solve's iterations
(:class:`SolveProgress`), as one line rewritten on a terminal, or lines every few seconds in a log.

``Planner.solve(progress=SolveProgress())`` (as ``sephyr solve`` does) prints
nothing for a solve shorter than ``after`` seconds; after that, on a terminal
one line rewritten in place, otherwise (a log file, a CI job) a line every
``every`` seconds, so a solve of minutes is never silent.
"""

from __future__ import annotations

import sys
import time


class SolveProgress:
    def __init__(self, stream=None, *, after: float = 2.0, every: float = 10.0):
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.after, self.every = after, every
        self.start: float | None = None  # the solve's first iteration: the build before it does not count
        self._last = -float("inf")
        self._open_line = False  # a terminal line is waiting for its newline

    def __call__(self, report: dict) -> None:
        now = time.monotonic()
        if self.start is None:
            self.start = now
        if now - self.start < self.after or now - self._last < (0.25 if self.tty else self.every):
            return
        self._last = now
        line = (
            f"sephyr: iteration {report['iteration']}, objective {report['objective']:.6g}, "
            f"infeasibility {report['infeasibility']:.2e}, {now - self.start:.0f} s"
        )
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
            self._open_line = True
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the terminal's progress line, so the summary starts on a line of its own."""
        if self._open_line:
            self.stream.write("\n")
            self.stream.flush()
            self._open_line = False


class Progress:
    """A one-line progress report with rate and ETA on stderr (a line every ``every`` seconds, when not a terminal)."""

    def __init__(self, total: int, done: int = 0, stream=None, enabled: bool = True, every: float = 10.0):
        self.total, self.done, self.start = total, done, time.perf_counter()
        self.first = done
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.every = every
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = 0.0
        self._last_decile = -1

    def update(self, n: int = 1) -> None:
        self.done += n
        if not self.enabled:
            return
        now = time.perf_counter()
        decile = int(10 * self.done / max(self.total, 1))
        if self.tty and now - self._last < 0.25 and self.done < self.total:
            return
        if not self.tty and decile == self._last_decile and now - self._last < self.every and self.done < self.total:
            return  # a log file: a line a tenth of the way, and at least one every `every` seconds
        self._last, self._last_decile = now, decile
        rate = (self.done - self.first) / max(now - self.start, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        eta = f"{int(left // 60)}m{int(left % 60):02d}s" if left != float("inf") else "?"
        line = (
            f"[{self.done:>{len(str(self.total))}}/{self.total}] {100 * self.done / max(self.total, 1):5.1f}%  "
            f"{rate:6.2f} cases/s  ETA {eta}"
        )
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        if self.tty and self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()
