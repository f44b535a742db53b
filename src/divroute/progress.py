"""Progress reporting to stderr (tqdm), off unless asked for."""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager

from ._validate import check_bool


class Progress:
    """Step-wise progress of a long job: one bar over named steps, sub-bars for loops.

    Parameters
    ----------
    enabled : bool
        False makes every call a no-op (the library default; the CLI's ``--quiet``).

    Bars are drawn only where stderr is a terminal.  Elsewhere (a pipe, a log file) each step
    and loop writes one line when it ends, with its time, and messages are plain lines: a
    bar's redraws (carriage returns, cursor moves) would clutter the log (a QA sweep).
    """

    def __init__(self, enabled: bool = False) -> None:
        self.enabled = bool(enabled)
        self.timings: dict[str, float] = {}
        self.bars = self.enabled and _is_terminal(sys.stderr)

    @contextmanager
    def step(self, name: str):
        """Time a step; with progress on, show a spinner-style bar while it runs."""
        t0 = time.perf_counter()
        bar = None
        if self.bars:
            from tqdm.auto import tqdm

            bar = tqdm(
                total=1,
                desc=name,
                file=sys.stderr,
                leave=True,
                bar_format="{desc}: {bar} {elapsed}",
                dynamic_ncols=True,
            )
        try:
            yield self
        finally:
            spent = time.perf_counter() - t0
            self.timings[name] = self.timings.get(name, 0.0) + spent
            if bar is not None:
                bar.update(1)
                bar.close()
            elif self.enabled:
                _line(f"{name}: {_seconds(spent)}")

    @contextmanager
    def loop(self, name: str, total: int, unit: str = "it"):
        """A bar over ``total`` units; the yielded callable advances it by its argument."""
        t0 = time.perf_counter()
        bar = None
        done = [0]
        if self.bars:
            from tqdm.auto import tqdm

            bar = tqdm(
                total=total, desc=name, unit=unit, file=sys.stderr, leave=True, dynamic_ncols=True
            )

        def advance(n: int = 1) -> None:
            done[0] += n
            if bar is not None:
                bar.update(n)

        try:
            yield advance
        finally:
            spent = time.perf_counter() - t0
            self.timings[name] = self.timings.get(name, 0.0) + spent
            if bar is not None:
                bar.close()
            elif self.enabled:
                _line(f"{name}: {done[0]:,} of {total:,} {unit} in {_seconds(spent)}")

    def message(self, text: str) -> None:
        if self.bars:
            from tqdm.auto import tqdm

            tqdm.write(text, file=sys.stderr)
        elif self.enabled:
            _line(text)


def _is_terminal(stream) -> bool:
    try:
        return bool(stream is not None and stream.isatty())
    except (AttributeError, ValueError, OSError):  # replaced, or closed
        return False


def _line(text: str) -> None:
    try:
        print(text, file=sys.stderr, flush=True)
    except (AttributeError, ValueError, OSError):  # no stderr to write to
        pass


def _seconds(t: float) -> str:
    return f"{t * 1e3:.0f} ms" if t < 1 else f"{t:.1f} s"


def as_progress(progress) -> Progress:
    """A :class:`Progress` as given, or one shown when ``progress`` is True (a bool, as every
    flag of the API: ``1`` or ``"yes"`` is refused; None is off)."""
    if isinstance(progress, Progress):
        return progress
    return Progress(progress is not None and check_bool(progress, "progress"))
