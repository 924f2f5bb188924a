"""A plain-text progress bar on stderr, e.g. ``[#####-----]  52% 4160/8001 steps``.

Updated in place with a carriage return; meant for a terminal (the command line shows it only
when stderr is a TTY, or when forced). No dependency.
"""

from __future__ import annotations

import sys
from typing import Optional, TextIO


class ProgressBar:
    """Callable as ``progress(done, total)`` (the master's progress hook)."""

    def __init__(self, label: str = "", stream: Optional[TextIO] = None, width: int = 30) -> None:
        self.label = f"{label} " if label else ""
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self._shown = False

    def __call__(self, done: int, total: int) -> None:
        frac = done / total if total > 0 else 1.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r{self.label}[{bar}] {frac * 100:3.0f}% {done}/{total} steps")
        self.stream.flush()
        self._shown = True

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
            self.stream.write("\r" + " " * (len(self.label) + self.width + 30) + "\r")
            self.stream.flush()
            self._shown = False
