"""Progress of a long solve: the solver's iteration, objective and infeasibility, on a terminal or in a log.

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
        self.start = time.monotonic()
        self._last = -float("inf")
        self._open_line = False  # a terminal line is waiting for its newline

    def __call__(self, report: dict) -> None:
        now = time.monotonic()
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
