"""Keeping pyarrow from importing pandas just to look at its inputs (~0.2-0.35 s of a process).

pyarrow's first `pa.array()` (and its first `to_numpy()`, `np.asarray` of an Arrow array, ...)
imports pandas only to check whether the values are pandas objects (apache/arrow#34994). datacur's
own code hands pyarrow plain Python, numpy and Arrow values, so a process that runs only datacur's
code makes that probe fail once, and pyarrow then skips it: a scan worker of a built-in scanner;
`datacur filter` with built-in filters; `datacur index` and `validate` when no third-party scanner
is installed (they read a few routes in their own process), `weights` when no third-party analyzer
is; `datacur report`, `export`, `merge` and `split`. Not done where third-party code runs: pyarrow
still converts pandas objects after the skip, but through its generic path (a tz-aware nanosecond
series, for one, comes out in microseconds).
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Callable, Iterable, Sequence
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:
    from importlib.abc import Loader

# The finder and loader below are plain classes, not importlib.abc subclasses: importing
# importlib.abc costs ~12 ms, a tenth of a re-index that finds nothing changed.


class _NoPandas:
    def find_spec(
        self, name: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        if name == "pandas" or name.startswith("pandas."):
            raise ImportError("pandas is not probed by pyarrow in this datacur process")
        return None


def skip_pyarrow_pandas_probe() -> None:
    """Make pyarrow's pandas probe fail once in this process, unless pandas is already imported
    (then the probe costs nothing). pyarrow still imports pandas when asked for a pandas
    conversion (`Table.from_pandas`, `to_pandas`)."""
    if "pandas" in sys.modules:
        return
    import pyarrow as pa

    finder = _NoPandas()
    sys.meta_path.insert(0, finder)
    try:
        pa.array([0])
    finally:
        sys.meta_path.remove(finder)


def skip_unless_third_party(group: str) -> None:
    """`skip_pyarrow_pandas_probe()` unless a third-party plugin of `group` (e.g. a scanner, which
    `datacur index` may run in its own process) is installed; done once pyarrow is imported, if it
    is not yet (a re-index that changes nothing never imports it: datacur.parquet_footer)."""
    from datacur.plugins import only_builtins

    if only_builtins(group):
        after_import("pyarrow", skip_pyarrow_pandas_probe)


def after_import(name: str, action: Callable[[], None]) -> None:
    """Run `action` now if the top-level module `name` is imported, else right after its import."""
    if name in sys.modules:
        action()
    else:
        sys.meta_path.insert(0, _AfterImport(name, action))


class _AfterImport:
    """Finds nothing itself: it wraps the loader of module `name`, as the other finders find it, so
    that `action` runs once the module has executed; then it steps aside."""

    def __init__(self, name: str, action: Callable[[], None]) -> None:
        self.name = name
        self.action = action

    def find_spec(
        self, name: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        if name != self.name:
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            spec.loader = cast("Loader", _ThenRun(spec.loader, self.action))
        return spec


class _ThenRun:
    """A loader that runs `loader`, then `action`."""

    def __init__(self, loader: Any, action: Callable[[], None]) -> None:
        self.loader = loader
        self.action = action

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        module: ModuleType | None = self.loader.create_module(spec)
        return module

    def exec_module(self, module: ModuleType) -> None:
        self.loader.exec_module(module)
        # the module as if imported without this wrapper (importlib.resources asks its loader)
        module.__loader__ = self.loader
        if module.__spec__ is not None:
            module.__spec__.loader = self.loader
        self.action()


def skip_if_only_datacur(code: Iterable[object]) -> None:
    """`skip_pyarrow_pandas_probe()` when every function in `code` (e.g. the `apply` of each filter
    of a chain) is datacur's own, defined in a `datacur.` module; else nothing."""
    if all(str(getattr(function, "__module__", "")).startswith("datacur.") for function in code):
        skip_pyarrow_pandas_probe()
