"""Progress on stderr for the command line: a bar for sweeps, a ticking line for a long step.

Shown only where someone watches: when stderr is a terminal, or when asked (``--progress on``);
never on stdout, which carries the results (tables, JSON) for pipes.  On a terminal the line is
rewritten in place; elsewhere (a log file) it is written as whole lines, at most one a second.
Standard library only, so that the command line stays light (a progress library would be one
dependency more for forty lines).
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from typing import Iterator, TextIO

__all__ = ["Progress", "STEP_AFTER_S"]

STEP_AFTER_S = 2.0
"""A step shows its ticking line once it has run this long (s); quicker steps show nothing."""


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 60}:{s % 60:02d}" if s >= 60 else f"{s} s"


class Progress:
    """Progress lines on ``stream`` (stderr), or nothing when not ``enabled``.

    ``mode``: ``on``, ``off`` or ``auto`` (on when the stream is a terminal)."""

    def __init__(self, mode: str = "auto", stream: TextIO | None = None, width: int = 28):
        self.stream = sys.stderr if stream is None else stream
        try:
            tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            tty = False
        self.tty = tty
        self.enabled = mode == "on" or (mode == "auto" and tty)
        self.width = width
        self._lock = threading.Lock()
        self._last_line = 0.0

    def _write(self, text: str, final: bool = False) -> None:
        if not self.enabled:
            return
        with self._lock:
            now = time.monotonic()
            if self.tty:
                self.stream.write(f"\r{text}\033[K" + ("\n" if final else ""))
            elif final or now - self._last_line >= 1.0:
                self.stream.write(text + "\n")
                self._last_line = now
            else:
                return
            try:
                self.stream.flush()
            except (OSError, ValueError):
                pass

    def bar(self, total: int, label: str, unit: str = "") -> Bar:
        """A bar of ``total`` items (``update(done)``, ``close()``; a context manager)."""
        return Bar(self, total, label, unit)

    @contextlib.contextmanager
    def step(self, label: str) -> Iterator[None]:
        """While the block runs: after ``STEP_AFTER_S`` a line ``label ... 3 s`` ticking each half
        second, and ``label: done in 3.4 s`` at the end (nothing for a quicker block)."""
        if not self.enabled:
            yield
            return
        t0 = time.monotonic()
        stop = threading.Event()
        shown = []

        def tick():
            if stop.wait(STEP_AFTER_S):
                return
            while True:
                self._write(f"tiltcopter: {label} ... {_clock(time.monotonic() - t0)}")
                shown.append(True)
                if stop.wait(0.5):
                    return

        thread = threading.Thread(target=tick, daemon=True)
        thread.start()
        ok = False
        try:
            yield
            ok = True
        finally:
            stop.set()
            thread.join()
            if shown:
                took = time.monotonic() - t0
                self._write(f"tiltcopter: {label}: {'done' if ok else 'stopped'} in {took:.1f} s", final=True)


class Bar:
    """``label [#####.....] 12/121 unit  10 %  0:12, about 1:40 left``."""

    def __init__(self, progress: Progress, total: int, label: str, unit: str):
        self.p, self.total, self.label, self.unit = progress, max(int(total), 0), label, unit
        self.t0 = time.monotonic()
        self.start_done = None
        self.done = 0
        self.closed = False

    def line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        full = int(round(frac * self.p.width))
        spent = time.monotonic() - self.t0
        text = (f"tiltcopter: {self.label} [{'#' * full}{'.' * (self.p.width - full)}] {self.done}/{self.total}"
                f"{' ' + self.unit if self.unit else ''} {100 * frac:3.0f} %  {_clock(spent)}")
        flown = self.done - (self.start_done or 0)
        if 0 < flown and self.done < self.total:
            text += f", about {_clock(spent / flown * (self.total - self.done))} left"
        return text

    def update(self, done: int) -> None:
        """``done`` items finished (those already done at the first call — read back from an
        interrupted run — do not count toward the time left)."""
        if self.start_done is None:
            self.start_done = min(int(done), self.total)
            self.t0 = time.monotonic()
        self.done = min(int(done), self.total)
        self.p._write(self.line())

    def close(self) -> None:
        if not self.closed and self.start_done is not None:
            self.closed = True
            self.p._write(self.line(), final=True)

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
