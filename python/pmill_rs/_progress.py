"""Progress on stderr, one place for every long job: a bar of revolutions done / total with
steps per second and ETA (:class:`Progress`: runs, sweeps, comparisons), a status line
redrawn in place (:class:`StatusLine`: calibration evaluations), and timestamped log
lines (:class:`Log`: the diagnosis's phases). Each draws only when enabled, and
``enabled=None`` means "only when the stream is a terminal"."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _on_terminal(enabled: bool | None, stream: TextIO) -> bool:
    if enabled is None:
        isatty = getattr(stream, "isatty", None)
        return bool(isatty and isatty())
    return bool(enabled)


class StatusLine:
    """One line redrawn in place, at most 5 times a second (``force`` draws at once);
    ``close()`` ends it."""

    def __init__(self, enabled: bool | None, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = _on_terminal(enabled, self.stream)
        self.last = 0.0
        self.drawn = False

    def due(self, force: bool = False) -> bool:
        """Whether a redraw is wanted now (and, if so, the clock restarts)."""
        now = time.perf_counter()
        if not self.enabled or (not force and now - self.last < 0.2):
            return False
        self.last = now
        return True

    def show(self, text: str, *, force: bool = False) -> None:
        if self.due(force):
            self.draw(text)

    def draw(self, text: str) -> None:
        self.stream.write(f"\r{text}   ")
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        """End the line (if one was drawn)."""
        if self.enabled and self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False


class Progress(StatusLine):
    """Draws ``[####......]  12.3/510.0 rev  3.1e+06 steps/s  ETA 0:01:23`` on one line."""

    def __init__(
        self, enabled: bool | None, total_steps: int, steps_per_rev: float, stream: TextIO | None = None
    ) -> None:
        super().__init__(enabled, stream)
        self.total = max(total_steps, 1)
        self.per_rev = steps_per_rev
        self.t0 = time.perf_counter()
        self.shown = -1

    def update(self, steps: int, *, force: bool = False) -> None:
        """Show that ``steps`` of the total are done."""
        if steps == self.shown or not self.due(force):
            return
        self.shown = steps
        elapsed = max(time.perf_counter() - self.t0, 1e-9)
        rate = steps / elapsed
        frac = min(steps / self.total, 1.0)
        width = 24
        filled = int(round(frac * width))
        bar = "#" * filled + "." * (width - filled)
        if rate > 0 and steps < self.total:
            eta_s = int((self.total - steps) / rate)
            eta = f"ETA {eta_s // 3600}:{eta_s // 60 % 60:02d}:{eta_s % 60:02d}"
        else:
            eta = "done" if steps >= self.total else "ETA ?"
        self.draw(
            f"pmill [{bar}] {steps / self.per_rev:7.1f}/{self.total / self.per_rev:.1f} rev  {rate:8.2e} "
            f"steps/s  {eta}"
        )


class Log:
    """Timestamped lines, ``{name} [  12 s] message``, seconds since creation."""

    def __init__(self, enabled: bool | None, name: str, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = _on_terminal(enabled, self.stream)
        self.name = name
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        if self.enabled:
            self.stream.write(f"{self.name} [{time.perf_counter() - self.t0:5.0f} s] {msg}\n")
            self.stream.flush()
