"""Class weights of a manifest's target-speed labels (TF++'s balancing and variants).

`compute_weights` builds the weights.json document: hard counts with TF++'s +1 per class, the
balanced weights `N / (K * n_c)`, the two-hot histogram, the split of class 0 into braking and
waiting frames, and the output of each analyzer plugin. Only valid frames count (and only kept ones
when the manifest has a `kept` column, as a `--keep-all` filter output does).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from datacur.analyzers.base import Analyzer
from datacur.atomic import atomic_path, check_replaceable_file, write_bytes_atomically
from datacur.class_weights import LabelTable, balanced_weights
from datacur.errors import DatacurError, ManifestError, PluginError
from datacur.labels import (
    SPEED_CLASSES,
    BoolArray,
    FloatArray,
    any_label_problem,
    label_problems,
    speed_class_index,
    two_hot_parts,
    validate_classes,
)
from datacur.manifest import (
    check_replaceable,
    lineage_step,
    read_manifest,
    read_metadata,
    require_columns,
    require_rows,
    scan_manifest,
    with_lineage,
    write_manifest,
)
from datacur.params import parse_spec
from datacur.plugins import ANALYZERS, load_plugin
from datacur.wording import plural

#: Analyzers run when none are named.
DEFAULT_ANALYZERS = (
    "class-frequency",
    "two-hot-histogram",
    "soft-class-frequency",
    "inverse-sqrt",
    "effective-number",
)

#: Columns every weighting reads.
LABEL_COLUMNS = ("valid", "target_speed", "brake")

#: Flags that tell why the expert brakes; any of them set means "braking for a hazard".
HAZARD_COLUMNS = ("vehicle_hazard", "light_hazard", "walker_hazard", "stop_sign_hazard")

#: Columns the class-0 breakdown reads when present.
BREAKDOWN_COLUMNS = ("kept", "speed", *HAZARD_COLUMNS)

#: Below or at this ego speed (m/s) a braking frame counts as standing (waiting), above as moving.
STANDING_SPEED = 0.1

NOTE = (
    "The paper (Zimmerlin et al., Hidden Biases of End-to-End Driving Datasets) found that TF++ "
    "drives better without these frequency weights (85 vs 82 driving score): class 0 mixes many "
    "redundant waiting frames with few crucial braking frames, so its low weight also down-weights "
    "the frames where the car must start braking. See class_zero for this manifest's split."
)


# --- labels of a manifest -----------------------------------------------------------------------


def _classes(classes: Sequence[float]) -> FloatArray:
    try:
        return validate_classes(classes)
    except ValueError as error:
        raise DatacurError(f"bad speed classes: {error}") from None


def _true(frame: pl.DataFrame, column: str) -> BoolArray:
    values: BoolArray = frame.get_column(column).cast(pl.Boolean).fill_null(False).to_numpy()
    return values


def label_table(
    frame: pl.DataFrame, classes: Sequence[float] = SPEED_CLASSES
) -> tuple[LabelTable, dict[str, Any]]:
    """The labels of `frame` and a summary of which rows count and why others do not.

    ManifestError when the label columns are missing, or nothing is left to count.
    """
    array = _classes(classes)
    require_columns(frame.columns, LABEL_COLUMNS, "weighting")
    require_rows(frame.height, "weight")
    valid = _true(frame, "valid")
    kept = _true(frame, "kept") if "kept" in frame.columns else np.ones(frame.height, dtype=bool)
    eligible = valid & kept
    if not eligible.any():
        what = "valid, kept" if "kept" in frame.columns else "valid"
        raise ManifestError(f"the manifest has no {what} frames; there is nothing to weight")
    target_speed, brake = frame.get_column("target_speed"), frame.get_column("brake")
    if target_speed.filter(pl.Series(eligible)).null_count() == int(eligible.sum()):
        raise ManifestError(
            "the manifest has no target speed labels (target_speed is null on every valid frame)"
        )
    problems = label_problems(target_speed, brake)
    invalid = any_label_problem(problems)
    counted = eligible & ~invalid
    if not counted.any():
        raise ManifestError("no valid frame has a usable speed label (brake and a target speed >= 0)")
    class_index = np.where(counted, speed_class_index(target_speed, brake, array), -1)
    lower, upper, lower_mass, upper_mass, _ = two_hot_parts(target_speed, brake, array)
    lower_mass, upper_mass = np.where(counted, lower_mass, 0.0), np.where(counted, upper_mass, 0.0)
    size = array.size
    labels = LabelTable(
        frame=frame,
        counted=counted,
        classes=array,
        class_index=class_index,
        lower=lower,
        upper=upper,
        lower_mass=lower_mass,
        upper_mass=upper_mass,
        hard_counts=np.bincount(class_index[counted], minlength=size).astype(np.int64) + 1,
        soft_counts=(
            np.bincount(lower, lower_mass, minlength=size) + np.bincount(upper, upper_mass, minlength=size)
        ).astype(np.float64),  # numpy's stub types every bincount as intp; with weights it is float64
    )
    summary = {
        "rows": frame.height,
        "counted": "valid frames with kept = true" if "kept" in frame.columns else "valid frames",
        "excluded": {
            "invalid_frames": int((~valid).sum()),
            "not_kept": int((valid & ~kept).sum()),
            "invalid_labels": int((eligible & invalid).sum()),
        },
        "invalid_labels": {reason: int((eligible & mask).sum()) for reason, mask in problems.items()},
    }
    return labels, summary


def class_zero_breakdown(labels: LabelTable, standing_speed: float = STANDING_SPEED) -> dict[str, Any]:
    """Split class 0 (braking frames) by hazard flag and by ego motion: the paper's argument.

    A class-0 frame is *moving* when `speed > standing_speed` and *standing* (waiting) when
    `speed <= standing_speed`; it is *for a hazard* when any of HAZARD_COLUMNS is true.
    Cells: braking_for_hazard (moving, flag), waiting_for_hazard (standing, flag),
    braking_without_hazard, waiting_without_hazard; speed_unknown when speed is null or absent.
    """
    frame = labels.frame
    zero = labels.counted & (labels.class_index == 0)
    total = int(zero.sum())
    flags = [column for column in HAZARD_COLUMNS if column in frame.columns]
    hazard = np.zeros(frame.height, dtype=bool)
    for column in flags:
        hazard |= _true(frame, column)
    if "speed" in frame.columns:
        speed = frame.get_column("speed").cast(pl.Float64).fill_null(np.nan).to_numpy()
        moving, standing = zero & (speed > standing_speed), zero & (speed <= standing_speed)
    else:
        moving = standing = np.zeros(frame.height, dtype=bool)
    cells = {
        "braking_for_hazard": moving & hazard,
        "waiting_for_hazard": standing & hazard,
        "braking_without_hazard": moving & ~hazard,
        "waiting_without_hazard": standing & ~hazard,
    }
    counts = {name: int(mask.sum()) for name, mask in cells.items()}
    return {
        "frames": total,
        "share_of_frames": total / labels.frames,
        "standing_speed": standing_speed,
        "hazard_columns": flags,
        "hazard": int((zero & hazard).sum()) if flags else None,
        "no_hazard": int((zero & ~hazard).sum()) if flags else None,
        "by_flag": {column: int((zero & _true(frame, column)).sum()) for column in flags},
        "moving": int(moving.sum()),
        "standing": int(standing.sum()),
        "speed_unknown": total - int(moving.sum()) - int(standing.sum()),
        **counts,
        "shares": {name: (count / total if total else 0.0) for name, count in counts.items()},
    }


# --- analyzers ----------------------------------------------------------------------------------

#: (name, analyzer, typed parameters) of one `--analyzer` spec.
Resolved = tuple[str, Analyzer, dict[str, Any]]


def resolve_analyzers(
    analyzers: Sequence[str], parameters: Mapping[str, Mapping[str, Any]] | None = None
) -> list[Resolved]:
    """(name, analyzer, parameters) for each spec `NAME[:key=value,...]`; PluginError if unknown or bad.

    `parameters` maps an analyzer name to extra (typed or text) parameter values.
    """
    resolved: list[Resolved] = []
    seen: set[str] = set()
    for spec in analyzers:
        name, raw = parse_spec(spec, "analyzer")
        if name in seen:
            raise PluginError(f"analyzer {name!r} is named twice; give its parameters once")
        seen.add(name)
        analyzer = load_plugin(ANALYZERS, name)
        resolved.append((name, analyzer, analyzer.parse_params({**(parameters or {}).get(name, {}), **raw})))
    return resolved


def check_analyzers(specs: Sequence[str]) -> tuple[str, ...]:
    """`specs` once checked (PluginError if an analyzer is unknown or a parameter bad), or
    DEFAULT_ANALYZERS when there are none: what `weights --analyzer` accepts."""
    resolve_analyzers(specs)
    return tuple(specs) or DEFAULT_ANALYZERS


def needed_columns(analyzers: Sequence[str] = DEFAULT_ANALYZERS) -> list[str]:
    """Columns to read from a manifest for `compute_weights` (some may be absent from a given one)."""
    columns = [*LABEL_COLUMNS, *BREAKDOWN_COLUMNS]
    for _, analyzer, _ in resolve_analyzers(analyzers):
        columns += [column for column in analyzer.required_columns if column not in columns]
    return columns


def json_ready(value: Any) -> Any:
    """numpy scalars and arrays as plain Python, for JSON."""
    if isinstance(value, dict):
        return {str(key): json_ready(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(item) for item in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def compute_weights(
    frame: pl.DataFrame,
    analyzers: Sequence[str] = DEFAULT_ANALYZERS,
    classes: Sequence[float] = SPEED_CLASSES,
    *,
    parameters: Mapping[str, Mapping[str, Any]] | None = None,
    standing_speed: float = STANDING_SPEED,
) -> dict[str, Any]:
    """The weights.json document of a manifest frame (see docs/weights.md for every key).

    `analyzers` are specs `NAME[:key=value,...]` of plugins in the `datacur.analyzers` group;
    `parameters` optionally maps an analyzer name to parameter values.
    """
    resolved = resolve_analyzers(analyzers, parameters)
    labels, summary = label_table(frame, classes)
    per_class = np.bincount(labels.class_index[labels.counted], minlength=labels.n_classes)
    document = {
        "classes": labels.classes,
        "counts": labels.hard_counts,
        "weights": balanced_weights(labels.hard_counts),
        "two_hot_histogram": labels.soft_counts,
        "frames": labels.frames,
        "frames_per_class": per_class,
        "shares": per_class / labels.frames,
        **summary,
        "class_zero": class_zero_breakdown(labels, standing_speed),
        "analyzers": {
            name: {"parameters": params, **analyzer.analyze(labels, **params)}
            for name, analyzer, params in resolved
        },
        "note": NOTE,
    }
    ready: dict[str, Any] = json_ready(document)
    return ready


def makes_columns(analyzers: Sequence[str]) -> bool:
    """Whether any of `analyzers` makes per-row columns (declares `columns`)."""
    return any(analyzer.columns is not None for _, analyzer, _ in resolve_analyzers(analyzers))


def weight_columns(
    frame: pl.DataFrame,
    analyzers: Sequence[str] = ("sample-weights",),
    classes: Sequence[float] = SPEED_CLASSES,
    *,
    parameters: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, FloatArray]:
    """Per-row columns (one value per row of `frame`) of the analyzers that make any, e.g. `sample_weight`.

    When none of `analyzers` makes columns, `sample-weights` with its defaults (or `parameters`) is used.
    """
    resolved = [item for item in resolve_analyzers(analyzers, parameters) if item[1].columns is not None]
    if not resolved:
        resolved = resolve_analyzers(["sample-weights"], parameters)
    labels, _ = label_table(frame, classes)
    columns: dict[str, FloatArray] = {}
    for _, analyzer, params in resolved:
        if analyzer.columns is not None:
            columns.update(analyzer.columns(labels, **params))
    return columns


def with_weight_columns(
    frame: pl.DataFrame,
    analyzers: Sequence[str] = ("sample-weights",),
    classes: Sequence[float] = SPEED_CLASSES,
    *,
    parameters: Mapping[str, Mapping[str, Any]] | None = None,
) -> pl.DataFrame:
    """`frame` with the columns of `weight_columns` added (replacing columns of the same name)."""
    return _with_columns(frame, weight_columns(frame, analyzers, classes, parameters=parameters))


def _with_columns(frame: pl.DataFrame, columns: Mapping[str, FloatArray]) -> pl.DataFrame:
    return frame.with_columns(pl.Series(name, values) for name, values in columns.items())


#: The keys every weights.json has; a file of them is one `datacur weights` may replace.
WEIGHTS_KEYS = frozenset({"manifest", "classes", "analyzers"})
_LARGEST_WEIGHTS_JSON = 64 << 20


def is_weights_json(path: Path) -> bool:
    """Whether `path` is a weights.json `datacur weights` wrote (a JSON object with its keys)."""
    try:
        if path.stat().st_size > _LARGEST_WEIGHTS_JSON:
            return False
        document = json.loads(path.read_bytes())
    except (OSError, ValueError):
        return False
    return isinstance(document, dict) and document.keys() >= WEIGHTS_KEYS


def weights_json(document: Mapping[str, Any]) -> bytes:
    """The weights document as the JSON text weights.json holds."""
    return (json.dumps(json_ready(dict(document)), indent=2, allow_nan=False) + "\n").encode("utf-8")


def write_weights_json(document: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write the weights document as JSON atomically (a temp file beside `path`, then os.replace)."""
    path = Path(path)
    write_bytes_atomically(weights_json(document), path)
    return path


# --- text ---------------------------------------------------------------------------------------


def format_weights(document: Mapping[str, Any]) -> str:
    """The weights document as text: the class table, the class-0 split and the paper's note."""
    extra = [
        (name, out["weights"])
        for name, out in document["analyzers"].items()
        if name != "class-frequency" and "weights" in out
    ]
    header = f"{'class':>5} {'m/s':>7} {'km/h':>6} {'count':>10} {'share':>7} {'weight':>7}"
    header += "".join(f" {name:>{max(len(name), 7)}}" for name, _ in extra)
    lines = [header]
    for index, speed in enumerate(document["classes"]):
        row = f"{index:>5} {speed:>7.2f} {speed * 3.6:>6.1f} {document['frames_per_class'][index]:>10,}"
        row += f" {document['shares'][index]:>7.1%} {document['weights'][index]:>7.2f}"
        row += "".join(f" {weights[index]:>{max(len(name), 7)}.2f}" for name, weights in extra)
        lines.append(row)
    excluded = document["excluded"]
    lines.append(
        f"{document['frames']:,} frames counted ({document['counted']}) of {document['rows']:,} rows; "
        f"weight = N / (K * n_c) with one extra frame per class (weights.json 'counts')"
    )
    if excluded["invalid_labels"]:
        reasons = ", ".join(
            f"{n:,} {reason.replace('_', ' ')}" for reason, n in document["invalid_labels"].items() if n
        )
        lines.append(
            f"warning: {excluded['invalid_labels']:,} valid frames have an invalid speed label ({reasons})"
        )
    zero = document["class_zero"]
    lines.append(
        f"class 0 (brake): {zero['frames']:,} frames, {zero['share_of_frames']:.1%} of counted frames"
    )
    if zero["hazard_columns"]:
        labels = {
            "braking_for_hazard": f"braking for a hazard (moving > {zero['standing_speed']:g} m/s, hazard flag)",
            "waiting_for_hazard": "waiting at a hazard (standing, hazard flag)",
            "braking_without_hazard": "braking, no hazard flag (moving)",
            "waiting_without_hazard": "waiting, no hazard flag (standing)",
        }
        for key, label in labels.items():
            lines.append(f"  {label:<58} {zero[key]:>10,} {zero['shares'][key]:>7.1%}")
        if zero["speed_unknown"]:
            lines.append(f"  {'speed unknown':<58} {zero['speed_unknown']:>10,}")
    else:
        lines.append("  (no hazard flag columns in the manifest: cannot split braking from waiting)")
    lines.append(f"note: {document['note']}")
    return "\n".join(lines)


# --- the `weights` verb ---------------------------------------------------------------------------


def default_output(manifest: str | os.PathLike[str]) -> Path:
    """`<manifest stem>.weights.json` beside the manifest."""
    path = Path(manifest)
    return path.with_name(f"{path.stem}.weights.json")


@dataclass
class WeightsResult:
    """What `weigh_manifest_file` did: the weights.json document and the files it wrote."""

    document: dict[str, Any]
    output: Path
    column_output: Path | None = None
    columns: list[str] = field(default_factory=list)
    column_rows: int = 0

    def format(self) -> str:
        """The terminal summary: the class table, the class-0 split, the note and the files written."""
        lines = [format_weights(self.document), f"wrote {self.output}"]
        if self.column_output is not None:
            lines.append(
                f"wrote {self.column_output} ({plural(self.column_rows, 'row')} with {', '.join(self.columns)})"
            )
        return "\n".join(lines)


def weigh_manifest_file(
    manifest: str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    analyzers: Sequence[str] = DEFAULT_ANALYZERS,
    classes: Sequence[float] = SPEED_CLASSES,
    column_output: str | os.PathLike[str] | None = None,
) -> WeightsResult:
    """Weigh the manifest at `manifest`: write weights.json to `output` (default: `default_output`)
    and, with `column_output`, the manifest with the analyzers' per-row columns (`sample-weights`
    is added when none makes columns) and a `weights` lineage step. Outputs are checked before the
    work; nothing is written on error. Without `column_output` only the columns the analyzers read
    are loaded.
    """
    specs = list(analyzers)
    if column_output is not None and not makes_columns(specs):
        specs.append("sample-weights")
    target = Path(output) if output is not None else default_output(manifest)
    # before the work; the writes create missing folders
    check_replaceable_file(target, "weights.json", is_weights_json, "a datacur weights file")
    if column_output is not None:
        check_replaceable(Path(column_output))
    metadata = read_metadata(manifest)
    if column_output is not None:
        frame = read_manifest(manifest)
    else:
        lazy = scan_manifest(manifest)
        present = set(lazy.collect_schema().names())
        frame = lazy.select([c for c in needed_columns(specs) if c in present]).collect()
    require_rows(frame.height, "weight", manifest)
    document = {"manifest": str(manifest), **compute_weights(frame, specs, classes)}
    result = WeightsResult(document, target)
    if column_output is None:
        write_weights_json(document, target)
        return result
    # the JSON's temporary file first: a folder it cannot be written to fails before the Parquet
    # file is written, so an error leaves neither output
    with atomic_path(target) as json_tmp:
        added = weight_columns(frame, specs, classes)  # what with_weight_columns adds, named for the lineage
        weighted = _with_columns(frame, added)
        parameters = {"analyzers": specs, "classes": list(classes)}
        step = lineage_step("weights", parameters, frame.height, weighted.height, columns=list(added))
        write_manifest(weighted, column_output, with_lineage(metadata, step))
        result.column_output, result.columns, result.column_rows = (
            Path(column_output),
            list(added),
            weighted.height,
        )
        json_tmp.write_bytes(weights_json(document))
    return result
