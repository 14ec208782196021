"""Progress of long work (Monte Carlo batches, reproductions, calibrations, optimisations).

Every long-running function of trackjax and optimize/ takes ``progress``: a callable
``progress(message)`` (``print`` by default) that receives one line per stage. Loops that
know how much work remains also call :func:`tick` (``tick(progress, done, total, label)``),
which drives a bar with an ETA when ``progress`` is a :class:`Progress` and does nothing
for a plain callable, so ``print`` keeps its line-per-stage output.

:class:`Progress` is what the ``trackjax`` command passes: messages go through
``tqdm.write`` (above the bar) and the bar shows done/total, rate and ETA for the loop
that ticks last; ``quiet=True`` (the ``--quiet`` option) silences both. Output goes to
stderr, so a redirected stdout keeps only results.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

__all__ = ["Progress", "tick"]


class Progress:
    """A progress reporter: ``Progress(quiet=False)(message)`` prints a stage line,
    ``.update(done, total, label)`` moves a tqdm bar (one bar per ``label``; a new label
    closes the previous bar). Use as a context manager, or call :meth:`close`."""

    def __init__(self, quiet: bool = False, stream=None):
        self.quiet = bool(quiet)
        self.stream = sys.stderr if stream is None else stream
        self._bar: Any = None
        self._label: str | None = None

    def __call__(self, message: str) -> None:
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.write(str(message), file=self.stream)
        else:
            print(message, file=self.stream, flush=True)

    def update(self, done: int, total: int, label: str = "") -> None:
        """Set the bar of ``label`` to ``done`` of ``total`` (a bar at total closes)."""
        if self.quiet:
            return
        from tqdm import tqdm

        if self._bar is None or label != self._label or self._bar.total != total:
            self.close()
            self._bar = tqdm(total=int(total), desc=label or None, file=self.stream,
                             dynamic_ncols=True, leave=False)
            self._label = label
        self._bar.n = int(done)
        self._bar.refresh()
        if done >= total:
            self.close()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
            self._label = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def tick(progress: Callable[[str], Any] | None, done: int, total: int, label: str = "") -> None:
    """Report ``done`` of ``total`` units of the loop ``label`` to ``progress`` when it is a
    :class:`Progress` (a bar with ETA); a plain callable (``print``) or None ignores it."""
    if isinstance(progress, Progress):
        progress.update(done, total, label)
