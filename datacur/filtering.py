"""Filter a manifest with a chain of filter plugins; the default chain is the paper's recipe.

Every filter sees the full input manifest (so label-change always compares a frame with saved frame
t-1, whether or not another filter drops t-1). A row is kept when every filter keeps it; a dropped
row's `drop_reason` is the first filter in chain order that drops it, and `drop_rule` that filter's
word for why. Kept rows get `keep_reason`: the word of the last filter that gives one
(`label_change` / `random`), else `passed`. See docs/filters.md.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple, overload

import numpy as np
import polars as pl
import pyarrow as pa

from datacur.errors import ManifestError, OutputError, PluginError, damaged_parquet
from datacur.filters.base import Filter, FilterResult
from datacur.manifest import (
    check_replaceable,
    lineage_step,
    no_rows,
    read_schema_and_metadata,
    require_columns,
    sink_manifest,
    with_lineage,
)
from datacur.params import Param, parse_spec
from datacur.plugins import FILTERS, load_plugin, plugin_names
from datacur.presets import PAPER, get_preset
from datacur.wording import plural

#: keep_reason of a kept row when no filter in the chain gives one.
PASSED = "passed"
#: Columns the chain writes; existing ones in the input are replaced.
OUTPUT_COLUMNS = ("kept", "keep_reason", "drop_reason", "drop_rule")
#: Always given to filters, whatever they declare.
KEY_COLUMNS = ("route", "frame")


#: The paper's recipe (the `paper` preset), in order. Each filter's parameter defaults are the paper's numbers.
RECIPE_FILTERS = tuple(name for name, _ in PAPER.chain)
#: The chain entry standing for the recipe's filters (`recipe` or `recipe:keep_random=0.2`).
RECIPE = "recipe"
#: Recipe options (the `datacur filter` options) -> the (filter, parameter) each one sets: the
#: `paper` preset's parameters.
RECIPE_OPTIONS = {option: targets[0] for option, targets in PAPER.parameters.items()}


def default_filters(**options: Any) -> list[tuple[str, dict[str, Any]]]:
    """The paper's recipe as (name, params) pairs (describe_recipe() says it with the filters'
    declared defaults). `options` (keep_random, speed_threshold, angle_threshold, skip_first,
    route_policy) set the matching filter's parameter."""
    chain: list[tuple[str, dict[str, Any]]] = [(name, {}) for name in RECIPE_FILTERS]
    params = dict(chain)
    for option, value in options.items():
        key = option.replace("-", "_")
        if key not in RECIPE_OPTIONS:
            raise PluginError(f"the recipe has no option {option!r} (options: {', '.join(RECIPE_OPTIONS)})")
        name, parameter = RECIPE_OPTIONS[key]
        params[name][parameter] = value
    return chain


Entry = str | tuple[str, Mapping[str, Any]]


def chain_entries(filters: Sequence[Entry]) -> list[tuple[str, dict[str, Any]]]:
    """Specs and (name, params) pairs as (name, raw params), with `recipe` expanded."""
    entries: list[tuple[str, dict[str, Any]]] = []
    for entry in filters:
        if isinstance(entry, str):
            name, raw = parse_spec(entry, "filter")
        elif isinstance(entry, tuple | list) and len(entry) == 2 and isinstance(entry[0], str):
            name, raw = entry[0], dict(entry[1] or {})
        else:
            raise PluginError(f"bad filter {entry!r}: give 'NAME[:key=value,...]' or a (name, params) pair")
        entries.extend(default_filters(**raw) if name == RECIPE else [(name, raw)])
    return entries


@dataclass(frozen=True)
class Step:
    """One resolved chain entry: the registered name, the plugin and its typed parameters."""

    name: str
    filter: Filter
    params: dict[str, Any]


def build_chain(filters: Sequence[Entry | Step] | None = None) -> list[Step]:
    """Resolve specs (`"label-change:keep_random=0.2"`), (name, params) pairs or Steps into Steps.

    None means the paper's recipe, and so does an entry `recipe` (with optional recipe options).
    PluginError for unknown names (with a did-you-mean) and bad parameters.
    """
    steps = []
    for entry in default_filters() if filters is None else filters:
        if isinstance(entry, Step):
            steps.append(entry)
            continue
        for name, raw in chain_entries([entry]):
            plugin = load_plugin(FILTERS, name)
            steps.append(Step(name, plugin, plugin.parse_params(raw, name)))
    return steps


class ChainOptionError(PluginError):
    """A recipe option given with a custom chain that has no filter it sets, or whose spec sets the
    same parameter. A usage error: `datacur filter` reports it with click's usage message, exit 2."""


def recipe_option_param(option: str) -> Param:
    """The declared parameter a recipe option sets (`keep_random` -> label-change's `keep_random`):
    its default, bounds and choices are the option's."""
    name, key = RECIPE_OPTIONS[option]
    return next(param for param in load_plugin(FILTERS, name).params if param.name == key)


def recipe_chain(
    specs: Sequence[Entry] = (), options: Mapping[str, Any] | None = None, preset: str | None = None
) -> list[Step] | PresetChain:
    """The steps `datacur filter` runs. Without `specs`, the paper's recipe with the recipe
    `options` (keep_random, speed_threshold, angle_threshold, skip_first, route_policy); with
    `specs`, exactly that chain (`recipe` expands to the recipe's filters), each given option set
    on the chain's matching filters; with `preset` (`NAME[:key=value,...]`), preset_chain of it
    with the options. Options are named as the command's flags in messages.

    ChainOptionError when an option matches no filter of the chain, or a spec sets the same
    parameter, or both a preset and specs are given; PluginError for unknown filters, presets,
    options and bad parameters.
    """
    options = {option.replace("-", "_"): value for option, value in (options or {}).items()}
    if preset is not None:
        if specs:
            raise ChainOptionError("--preset and --filter both give the chain; give one")
        return preset_chain(preset, **options)
    if not specs:
        return build_chain(default_filters(**options))
    entries = chain_entries(specs)
    for option, value in options.items():
        if option not in RECIPE_OPTIONS:
            raise PluginError(f"the recipe has no option {option!r} (options: {', '.join(RECIPE_OPTIONS)})")
        flag = "--" + option.replace("_", "-")
        name, key = RECIPE_OPTIONS[option]
        matching = [raw for entry, raw in entries if entry == name]
        if not matching:
            raise ChainOptionError(f"{flag} sets {name}:{key}, but the --filter chain has no {name} filter")
        for raw in matching:
            if key in raw:
                raise ChainOptionError(f"{flag} and --filter {name}:{key}=... both set {key}; give one")
            raw[key] = value
    return build_chain(entries)


@dataclass(frozen=True)
class PresetChain(Sequence[Step]):
    """The steps of a preset (a sequence of Steps, as build_chain returns), with the preset's name
    and the parameters it was given; filter_manifest_file records both in the lineage."""

    name: str
    params: dict[str, Any]
    steps: tuple[Step, ...]

    @overload
    def __getitem__(self, index: int) -> Step: ...
    @overload
    def __getitem__(self, index: slice) -> Sequence[Step]: ...
    def __getitem__(self, index: int | slice) -> Step | Sequence[Step]:
        return self.steps[index]

    def __len__(self) -> int:
        return len(self.steps)


def preset_chain(spec: str, keep_random: float | None = None, **params: Any) -> PresetChain:
    """The steps of the preset `spec` (`NAME` or `NAME:key=value,...`, datacur.presets), with its
    parameters set from the spec and `params`, and its random share from `keep_random` (0 switches
    the random part off). ChainOptionError when the preset has no random share but `keep_random`
    is given, or the spec and `params` set the same parameter; PluginError for an unknown preset
    (with a did-you-mean), unknown parameters and bad values.
    """
    name, raw = parse_spec(spec, "preset")
    preset = get_preset(name)
    values: dict[str, Any] = dict(raw)
    for key, value in params.items():
        key = key.replace("-", "_")
        if key in values:
            raise ChainOptionError(
                f"--{key.replace('_', '-')} and --preset {name}:{key}=... both set {key}; give one"
            )
        if key not in preset.parameters:
            known = ", ".join(preset.parameters)
            raise ChainOptionError(
                f"--{key.replace('_', '-')} sets no parameter of preset {name!r} (parameters: {known})"
            )
        values[key] = value
    if keep_random is not None:
        if preset.random_share is None:
            raise ChainOptionError(
                f"--keep-random sets a preset's random share, but preset {name!r} has none"
            )
        if "keep_random" in values:
            raise ChainOptionError(f"--keep-random and --preset {name}:keep_random=... both set it; give one")
        values["keep_random"] = keep_random
    steps = tuple(build_chain(preset.entries(values)))
    typed = {key: preset_value(steps, preset.parameters[key][0]) for key in values}
    return PresetChain(name, typed, steps)


def preset_value(steps: Sequence[Step], target: tuple[str, str]) -> Any:
    """The typed value of (filter, parameter) in `steps`."""
    return next(step.params[target[1]] for step in steps if step.name == target[0])


def describe_recipe() -> str:
    """The recipe in words, with its filters' declared defaults (`datacur filter --help` says it)."""
    value = {option: recipe_option_param(option).default for option in RECIPE_OPTIONS}
    return (
        f"valid, route-policy {value['route_policy']}, skip-first {value['skip_first']}, label-change "
        f"{value['speed_threshold']} m/s / {value['angle_threshold']} deg keeping {value['keep_random']:.0%} "
        "of the rest"
    )


def describe_filters() -> str:
    """The installed filters, each with its description and its parameters (kind, default, help):
    what `datacur filter --list-filters` prints."""
    lines = []
    for name in plugin_names(FILTERS):
        plugin = load_plugin(FILTERS, name)
        lines.append(f"{name}: {plugin.description}")
        lines.extend(f"    {param.describe()}" for param in plugin.params)
    return "\n".join(lines)


@dataclass
class StepReport:
    """Waterfall line of one filter: rows reaching it, rows it dropped first, and why."""

    name: str
    params: dict[str, Any]
    rows_in: int
    dropped: int
    reasons: dict[str, int] = field(default_factory=dict)

    @property
    def rows_out(self) -> int:
        return self.rows_in - self.dropped

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "params": self.params,
            "rows_in": self.rows_in,
            "dropped": self.dropped,
            "rows_out": self.rows_out,
            "reasons": self.reasons,
        }


@dataclass
class FilterReport:
    """What a chain did. `baseline_rows`: rows every non-subsampling filter keeps (the frames a
    trainer would use without label-change / stride); `epoch_factor = baseline_rows / rows_out`."""

    steps: list[StepReport]
    rows_in: int
    rows_out: int
    baseline_rows: int
    keep_reasons: dict[str, int]
    seed: int
    #: what the filters said about the input ("label-change: 3,100 of ... have no frame t-1 ..."),
    #: each prefixed with its filter's name; the decisions stand
    warnings: tuple[str, ...] = ()
    #: how the chain was run, not what it decided (left out of ==): the input manifest's path when
    #: run on a file (filter_manifest_file), and whether every input row was written
    source: str | None = field(default=None, compare=False)
    keep_all: bool = field(default=False, compare=False)

    @property
    def kept_label_change(self) -> int:
        return self.keep_reasons.get("label_change", 0)

    @property
    def kept_random(self) -> int:
        return self.keep_reasons.get("random", 0)

    @property
    def fraction(self) -> float | None:
        """rows_out / rows_in (None for an empty input)."""
        return self.rows_out / self.rows_in if self.rows_in else None

    @property
    def baseline_fraction(self) -> float | None:
        return self.rows_out / self.baseline_rows if self.baseline_rows else None

    @property
    def epoch_factor(self) -> float | None:
        """Train this many times the epochs to keep the gradient updates of the unsubsampled set."""
        return self.baseline_rows / self.rows_out if self.rows_out else None

    def to_dict(self) -> dict[str, Any]:
        return {
            "steps": [step.to_dict() for step in self.steps],
            "rows_in": self.rows_in,
            "rows_out": self.rows_out,
            "kept_label_change": self.kept_label_change,
            "kept_random": self.kept_random,
            "keep_reasons": self.keep_reasons,
            "fraction": self.fraction,
            "baseline_rows": self.baseline_rows,
            "baseline_fraction": self.baseline_fraction,
            "epoch_factor": self.epoch_factor,
            "seed": self.seed,
            "warnings": list(self.warnings),
        }


def _preset_sets(preset: str, filter_name: str) -> bool:
    """Whether a parameter of `preset` sets one of filter `filter_name`'s parameters."""
    targets = get_preset(preset).parameters.values()
    return any(name == filter_name for target in targets for name, _ in target)


def filter_manifest(
    frame: pl.DataFrame,
    filters: Sequence[Entry | Step] | None = None,
    seed: int = 0,
    keep_all: bool = False,
) -> tuple[pl.DataFrame, FilterReport]:
    """Run the chain (None = the paper's recipe) on `frame`; returns (manifest, report).

    The result has the input columns plus `keep_reason`; with `keep_all`, every input row plus
    `kept`, `drop_reason` and `drop_rule`. ManifestError if a filter lacks columns (checked first).
    """
    if isinstance(frame, pl.LazyFrame):
        frame = frame.collect()
    steps = build_chain(filters)
    for step in steps:
        purpose, hint = f"filter {step.name!r}", step.filter.missing_columns_hint
        if isinstance(filters, PresetChain) and not _preset_sets(filters.name, step.name):
            # the filter's hint names options of its own (--route-policy), which this preset does not take
            purpose = f"preset {filters.name!r} (its filter {step.name!r})"
            hint = (
                f"the preset cannot run on this manifest (`datacur presets {filters.name}` lists its steps)"
            )
        require_columns(frame.columns, step.filter.required_columns(step.params), purpose, hint)
    frame = frame.drop([c for c in OUTPUT_COLUMNS if c in frame.columns])
    view = frame.select(view_columns(steps, frame.columns))
    results = [_apply(step, view, seed) for step in steps]
    decisions = _evaluate(frame, results, steps)
    warnings = tuple(
        f"{step.name}: {result.warning}"
        for step, result in zip(steps, results, strict=True)
        if result.warning
    )
    report = replace(_report(decisions, steps, seed), warnings=warnings, keep_all=keep_all)
    columns = decisions.select("kept", "keep_reason", "drop_reason", "drop_rule")
    result = pl.concat([frame, columns], how="horizontal")
    if not keep_all:
        result = result.filter(pl.col("kept")).drop("kept", "drop_reason", "drop_rule")
    return result, report


def _apply(step: Step, view: pl.DataFrame, seed: int) -> FilterResult:
    try:
        return step.filter.apply(view, step.params, seed)
    except pl.exceptions.ColumnNotFoundError as error:
        raise PluginError(
            f"filter {step.name!r} read a column it does not declare in `columns` ({error}); "
            f"filters are given only the columns they declare, plus {', '.join(KEY_COLUMNS)}"
        ) from None


def view_columns(steps: Sequence[Step], available: Sequence[str]) -> list[str]:
    """The columns the filters are given: those they declare, plus `route` and `frame` (so a
    filter that declares none still sees every row). The same in memory and from a file, where
    only these are read."""
    wanted = {column for step in steps for column in step.filter.required_columns(step.params)}
    wanted.update(KEY_COLUMNS)
    return [column for column in available if column in wanted] or list(available)


def _evaluate(frame: pl.DataFrame, results: list[FilterResult], steps: list[Step]) -> pl.DataFrame:
    """One row per input row: each filter's keep / reason / keep_reason (k_i, r_i, w_i), and the
    combined kept, keep_reason, drop_reason, drop_rule and `_step` (index of the first dropping filter)."""
    exprs = [_result_exprs(i, result, frame.height) for i, result in enumerate(results)]
    names = [expr.meta.output_name() for step_exprs in exprs for expr in step_exprs]
    try:  # one query: polars computes the filters' columns side by side and shared parts once
        # (3x faster than a query per filter); with_columns broadcasts a scalar result (pl.lit(True))
        query = frame.lazy().with_columns([e for step_exprs in exprs for e in step_exprs]).select(names)
        evaluated = query.collect() if names else pl.DataFrame({"_rows": range(frame.height)})
    except pl.exceptions.PolarsError:
        for step_exprs, step in zip(exprs, steps, strict=True):  # which filter's expressions fail
            try:
                frame.with_columns(step_exprs)
            except pl.exceptions.PolarsError as error:
                raise PluginError(f"filter {step.name!r} failed: {error}") from error
        raise
    n = len(results)
    kept = pl.all_horizontal([pl.col(f"k{i}") for i in range(n)]) if n else pl.lit(True)
    first_drop = pl.lit(None, dtype=pl.Int32)
    reason = pl.lit(None, dtype=pl.String)
    rule = pl.lit(None, dtype=pl.String)
    for i in reversed(range(n)):
        dropped = ~pl.col(f"k{i}")
        first_drop = pl.when(dropped).then(pl.lit(i, dtype=pl.Int32)).otherwise(first_drop)
        reason = pl.when(dropped).then(pl.lit(steps[i].name)).otherwise(reason)
        rule = pl.when(dropped).then(pl.col(f"r{i}")).otherwise(rule)
    words = [pl.col(f"w{i}") for i in reversed(range(n)) if f"w{i}" in evaluated.columns]
    keep_reason = pl.when(kept).then(pl.coalesce([*words, pl.lit(PASSED)]))
    return evaluated.with_columns(
        kept.alias("kept"),
        keep_reason.alias("keep_reason"),
        reason.alias("drop_reason"),
        rule.alias("drop_rule"),
        first_drop.alias("_step"),
    )


def _result_exprs(i: int, result: FilterResult, height: int) -> list[pl.Expr]:
    """The columns k{i} (keep), r{i} (reason) and, if given, w{i} (keep_reason) of filter i's result."""
    exprs = [
        _column(result.keep, height).cast(pl.Boolean).fill_null(False).alias(f"k{i}"),
        _column(result.reason, height).cast(pl.String).alias(f"r{i}"),
    ]
    if result.keep_reason is not None:
        exprs.append(_column(result.keep_reason, height).cast(pl.String).alias(f"w{i}"))
    return exprs


def _column(value: Any, height: int) -> pl.Expr:
    if isinstance(value, pl.Expr):
        return value
    if isinstance(value, str):
        return pl.lit(value, dtype=pl.String)
    series = value if isinstance(value, pl.Series) else pl.Series(np.asarray(value))
    if len(series) != height:
        raise PluginError(f"a filter returned {len(series)} values for {height} rows")
    return pl.lit(series)


def _report(decisions: pl.DataFrame, steps: list[Step], seed: int) -> FilterReport:
    """Waterfall counts from the per-row decisions."""
    # most rows first, equal counts by name: the waterfall prints the same lines in the same order
    # on every run (group_by's order is arbitrary)
    counts = decisions.group_by("_step", "drop_rule").len().drop_nulls("_step")
    counts = counts.sort(["len", "drop_rule"], descending=[True, False], nulls_last=True)
    rows_in = decisions.height
    step_reports = []
    for i, step in enumerate(steps):
        reasons = {rule or "": count for _, rule, count in counts.filter(pl.col("_step") == i).rows()}
        dropped = sum(reasons.values())
        step_reports.append(StepReport(step.name, step.params, rows_in, dropped, reasons))
        rows_in -= dropped
    baseline = [pl.col(f"k{i}") for i, step in enumerate(steps) if not step.filter.subsampling]
    baseline_rows = decisions.select(pl.all_horizontal(baseline).sum() if baseline else pl.len()).item()
    kept = decisions.filter(pl.col("kept"))
    by_reason = kept.group_by("keep_reason").len()
    by_reason = by_reason.sort(["len", "keep_reason"], descending=[True, False], nulls_last=True)
    keep_reasons = dict(by_reason.rows())
    return FilterReport(step_reports, decisions.height, kept.height, int(baseline_rows), keep_reasons, seed)


# --- files ----------------------------------------------------------------------------------------


def default_output(path: str | os.PathLike[str]) -> Path:
    """`<input stem>.filtered.parquet` beside the input."""
    path = Path(path)
    return path.with_name(f"{path.stem}.filtered.parquet")


def filter_manifest_file(
    path: str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    filters: Sequence[Entry | Step] | None = None,
    seed: int = 0,
    keep_all: bool = False,
) -> FilterRun:
    """Filter the manifest at `path` into `output` (default: default_output(path)), atomically,
    with a `filter` lineage step appended to the input's metadata. Nothing is written on error;
    OutputError when `output` is the input itself and not `keep_all` (the other rows would be lost).
    Returns a FilterRun: (path written, report); `.format()` is what `datacur filter` prints.

    Only the columns the filters read are loaded to decide; the output is then one streaming
    polars query (the input's other columns scanned, beside those and the decisions row for row,
    written by sink_manifest), so memory holds those columns and the decisions, not the whole
    manifest (1M rows: 0.7 GB peak instead of 3.2 GB; docs/performance.md).
    """
    steps = build_chain(filters)
    target = Path(output) if output is not None else default_output(path)
    check_replaceable(target)  # before the work; the write creates missing folders
    path = Path(path)
    if not keep_all and target.exists() and path.exists() and os.path.samefile(target, path):
        raise OutputError(
            f"{target} is the input manifest: writing the kept rows over it would lose the others; "
            "choose another output (or --keep-all, which keeps every row)"
        )
    read_from = _file_identity(path)  # the manifest is read twice: to decide, then for the output
    source, metadata = read_schema_and_metadata(path)
    names = source.names
    rows_of = f"{path}: the manifest's rows"  # what a decoding error (damaged_parquet) names
    try:
        # one chunk per column instead of one per row group: the label-change rule reads the
        # checkpoints as one Arrow array (which joined the chunks into a copy anyway), and a frame
        # whose columns are chunked differently (these and the decisions) is rechunked on every select
        frame = pl.read_parquet(path, columns=view_columns(steps, names)).rechunk()
    except pl.exceptions.ComputeError as error:
        raise damaged_parquet(rows_of, error) from None
    # the resolved steps, or the preset itself (its Steps, with the name its column check names)
    chain = filters if isinstance(filters, PresetChain) else steps
    decided, report = filter_manifest(frame, chain, seed=seed, keep_all=True)
    report = replace(report, source=str(path), keep_all=keep_all)
    del frame
    written = OUTPUT_COLUMNS if keep_all else ("keep_reason",)
    inputs = [name for name in names if name not in OUTPUT_COLUMNS]
    carried = [name for name in inputs if name in decided.columns]  # read and decoded once
    decisions = decided.select(*carried, *(written if keep_all else ("kept", *written)))
    del decided
    schema = pa.schema(
        # sink_manifest gives every field the contract's plain type; no cast here (a cast of even
        # an empty table imports pyarrow.compute, ~60 ms)
        [source.field(name) for name in inputs] + list(decisions.head(0).select(written).to_arrow().schema)
    )
    parameters = {
        "input": str(path),
        "filters": [{"name": step.name, "params": step.params} for step in steps],
        "seed": seed,
        "keep_all": keep_all,
    }
    if isinstance(filters, PresetChain):
        parameters["preset"] = {"name": filters.name, "params": filters.params}
    summary = {k: v for k, v in report.to_dict().items() if k not in ("rows_in", "rows_out")}
    rows_out = report.rows_in if keep_all else report.rows_out
    step = lineage_step("filter", parameters, report.rows_in, rows_out, kept=report.rows_out, **summary)
    # every row with its decisions (keep_all), or the kept rows, in the input's order: the rows
    # beside their decisions, row for row (1M rows: 0.93x the time of a join on a row index)
    rest = [name for name in inputs if name not in carried]
    scanned = [pl.scan_parquet(path).select(rest)] if rest else []
    query = pl.concat([*scanned, decisions.lazy()], how="horizontal")
    if not keep_all:
        query = query.filter(pl.col("kept")).drop("kept")

    def unchanged_input() -> None:  # a manifest replaced meanwhile would pair rows with others' decisions
        if _file_identity(path) != read_from:
            raise ManifestError(
                f"{path} changed while it was being filtered (rewritten by another process?); "
                f"nothing was written to {target}: run the filter again"
            )

    try:
        sink_manifest(query, target, schema, with_lineage(metadata, step), before_replace=unchanged_input)
    except pl.exceptions.PolarsError as error:
        unchanged_input()  # one of another length fails the query itself (a ShapeError)
        if not isinstance(error, pl.exceptions.ComputeError):
            raise
        raise damaged_parquet(rows_of, error) from None  # a write error is an OutputError by now
    return FilterRun(target, report)


def _file_identity(path: Path) -> tuple[int, int, int, int] | None:
    """(device, inode, size, modification time in ns) of the file, None if it is gone: a datacur
    manifest is replaced by a rename (a new inode), and any rewrite in place changes the time."""
    try:
        stat = os.stat(path)
    except OSError:
        return None
    return stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns


class FilterRun(NamedTuple):
    """What `filter_manifest_file` did: the manifest written and the chain's report. A named tuple,
    so `target, report = filter_manifest_file(...)` reads as it always has."""

    path: Path
    report: FilterReport

    def format(self) -> str:
        """The waterfall and the file written, as `datacur filter` prints them."""
        return f"{format_waterfall(self.report)}\nwrote {self.path}"

    @property
    def warning(self) -> str | None:
        """empty_output_warning of the run: the output has no rows (still written), else None."""
        return empty_output_warning(self.report, self.report.source or self.path, self.report.keep_all)

    @property
    def warnings(self) -> list[str]:
        """Everything `datacur filter` warns about, one line each: the filters' warnings about the
        input (report.warnings), then the empty-output warning."""
        return [*self.report.warnings, *([self.warning] if self.warning else [])]


def empty_output_warning(
    report: FilterReport, source: str | os.PathLike[str], keep_all: bool = False
) -> str | None:
    """What `datacur filter` warns about (the output is still written, exit 0), else None: the input
    manifest has no rows (the no-rows wording `weights` and `report` refuse with), or the chain kept
    none of its rows. A filter step in a pipeline should not fail on an empty shard; the next step
    that needs frames (`weights`, `report`) refuses."""
    if report.rows_in == 0:
        return f"{no_rows(source)}; wrote an empty manifest"
    if report.rows_out == 0:
        written = (
            f"all {plural(report.rows_in, 'row')} with kept = false" if keep_all else "an empty manifest"
        )
        return f"{source}: the filters kept none of the manifest's {plural(report.rows_in, 'row')}; wrote {written}"
    return None


def format_waterfall(report: FilterReport) -> str:
    """The waterfall as text: rows in, dropped by each filter (and why), kept by reason, the final
    fraction and the epoch factor."""

    def pct(part: int, whole: int) -> str:
        return f"{100 * part / whole:5.1f}%" if whole else "     -"

    names = {"label_change": "kept by label change", "random": "kept at random"}
    kept = [(names.get(reason, f"kept: {reason}"), count) for reason, count in report.keep_reasons.items()]
    width = max([len(f"  - {step.name}") for step in report.steps] + [len(f"  {k}") for k, _ in kept] + [12])
    lines = [f"{'rows in':<{width}} {report.rows_in:>11,}"]
    for step in report.steps:
        why = ", ".join(f"{rule} {count:,}" for rule, count in step.reasons.items())
        line = f"{'  - ' + step.name:<{width}} {step.dropped:>11,} {pct(step.dropped, report.rows_in)}"
        lines.append(line + (f"  ({why})" if why else ""))
    out = "rows kept" if report.keep_all else "rows out"  # --keep-all writes every row, kept marked
    written = f" (all {report.rows_in:,} written, kept marked)" if report.keep_all else ""
    lines.append(
        f"{out:<{width}} {report.rows_out:>11,} {pct(report.rows_out, report.rows_in)} of rows in{written}"
    )
    for label, count in kept:
        lines.append(f"{'  ' + label:<{width}} {count:>11,} {pct(count, report.rows_out)} of {out}")
    if report.epoch_factor is not None:
        lines.append(
            f"{'epoch factor':<{width}} {report.epoch_factor:>10.2f}x  ({report.rows_out:,} of the "
            f"{report.baseline_rows:,} frames kept by the filters other than subsampling: train "
            f"{report.epoch_factor:.2f}x the epochs for the same number of gradient updates)"
        )
    return "\n".join(lines)
