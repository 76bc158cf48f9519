"""Progress on stderr (a bar, or one line rewritten in place) that stays quiet when stderr is not a
terminal or with --quiet."""

from __future__ import annotations

import sys
import time
from typing import TYPE_CHECKING, NoReturn, Self

import click

if TYPE_CHECKING:  # tqdm (~65 ms of imports) is imported when a bar is first drawn
    from tqdm import tqdm


class _Closing:
    """A context manager that calls close() on the way out."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class RouteProgress(_Closing):
    """A routes bar with frames and frames/s, fed by the library's progress(done, total, frames) calls."""

    def __init__(self, quiet: bool = False, unit: str = "route", frames: bool = True):
        self.enabled = not quiet and sys.stderr.isatty()
        self.unit = unit
        self.frames = frames  # show the frames and frames/s beside the count
        self.bar: tqdm[NoReturn] | None = None
        self.started = time.perf_counter()

    def __call__(self, done: int, total: int, frames: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit=self.unit, file=sys.stderr, dynamic_ncols=True, leave=False)
        if self.frames:
            elapsed = max(time.perf_counter() - self.started, 1e-9)
            self.bar.set_postfix_str(f"{frames:,} frames, {frames / elapsed:,.0f} frames/s", refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class StepProgress(_Closing):
    """One RouteProgress bar per step, one after another: progress(unit, done, total) closes the bar
    of the step before when the unit changes (e.g. `validate`: routes indexed, then files checked)."""

    def __init__(self, quiet: bool = False) -> None:
        self.quiet = quiet
        self.bar: RouteProgress | None = None

    def __call__(self, unit: str, done: int, total: int) -> None:
        if self.bar is None or self.bar.unit != unit:
            self.close()
            self.bar = RouteProgress(self.quiet, unit, frames=False)
        self.bar(done, total, 0)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class ProgressLine(_Closing):
    """One line on stderr, rewritten in place for each step; silent when stderr is not a terminal
    or with --quiet."""

    def __init__(self, command: str = "report", quiet: bool = False) -> None:
        self.enabled = not quiet and sys.stderr.isatty()
        self.command = command
        self.width = 0

    def __call__(self, step: str) -> None:
        if self.enabled:
            text = f"{self.command}: {step}..."
            click.echo(f"\r{text:<{self.width}}", nl=False, err=True)
            self.width = max(self.width, len(text))

    def close(self) -> None:
        if self.enabled and self.width:
            click.echo(f"\r{'':<{self.width}}\r", nl=False, err=True)
