"""A plain-text progress bar on stderr, e.g. ``[#####-----]  52% 4160/8001 steps``, or with
another unit and a note, ``[#####-----]  52% 104/200 runs, 3 failed, ETA 1:23``.

Updated in place with a carriage return; meant for a terminal (the command line shows it only
when stderr is a TTY, or when forced). No dependency.
"""

from __future__ import annotations

import sys
from typing import Optional, TextIO


class ProgressBar:
    """Callable as ``progress(done, total)`` (the master's progress hook)."""

    def __init__(self, label: str = "", stream: Optional[TextIO] = None, width: int = 30,
                 unit: str = "steps") -> None:
        self.label = f"{label} " if label else ""
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.unit = unit
        self._shown = False
        self._length = 0

    def __call__(self, done: int, total: int, note: str = "") -> None:
        frac = done / total if total > 0 else 1.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        text = f"{self.label}[{bar}] {frac * 100:3.0f}% {done}/{total} {self.unit}" + (f", {note}" if note else "")
        pad = " " * max(0, self._length - len(text))       # a shorter line erases the longer one
        self.stream.write(f"\r{text}{pad}")
        self.stream.flush()
        self._shown = True
        self._length = len(text)

    def close(self) -> None:
        """End the line (only if something was drawn)."""
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False

    def clear(self) -> None:
        """Erase the bar (only if something was drawn): a run that ends with a one-line message
        leaves that line alone on the terminal."""
        if self._shown:
            self.stream.write("\r" + " " * max(self._length, len(self.label) + self.width + 30) + "\r")
            self.stream.flush()
            self._shown = False
