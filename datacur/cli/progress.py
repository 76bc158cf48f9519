"""Progress bars on stderr that stay quiet when stderr is not a terminal or with --quiet."""

from __future__ import annotations

import sys
import time

from tqdm import tqdm


class RouteProgress:
    """A routes bar with frames and frames/s, fed by the library's progress(done, total, frames) calls."""

    def __init__(self, quiet: bool = False, unit: str = "route"):
        self.enabled = not quiet and sys.stderr.isatty()
        self.unit = unit
        self.bar: tqdm | None = None
        self.started = time.perf_counter()

    def __call__(self, done: int, total: int, frames: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            self.bar = tqdm(total=total, unit=self.unit, file=sys.stderr, dynamic_ncols=True, leave=False)
        elapsed = max(time.perf_counter() - self.started, 1e-9)
        self.bar.set_postfix_str(f"{frames:,} frames, {frames / elapsed:,.0f} frames/s", refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
