"""`datacur weights`: class counts and weights of a manifest's target-speed labels."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
import polars as pl

from datacur.atomic import check_output_file
from datacur.errors import DatacurError
from datacur.labels import SPEED_CLASSES, validate_classes
from datacur.manifest import (
    check_replaceable,
    lineage_step,
    read_manifest,
    read_metadata,
    require_rows,
    scan_manifest,
    with_lineage,
    write_manifest,
)
from datacur.weighting import (
    DEFAULT_ANALYZERS,
    compute_weights,
    makes_columns,
    needed_columns,
    resolve_analyzers,
    weight_columns,
    write_weights_json,
)


def _analyzers(ctx: click.Context, param: click.Parameter, specs: tuple[str, ...]) -> tuple[str, ...]:
    try:
        resolve_analyzers(specs)
    except DatacurError as error:
        raise click.BadParameter(str(error)) from None
    return specs


def _classes(ctx: click.Context, param: click.Parameter, text: str | None) -> tuple[float, ...]:
    if text is None:
        return SPEED_CLASSES
    try:
        return tuple(validate_classes([float(part) for part in text.split(",")]).tolist())
    except ValueError as error:
        raise click.BadParameter(f"{text!r}: {error}") from None


def default_output(manifest: Path) -> Path:
    """`<manifest stem>.weights.json` beside the manifest."""
    return manifest.with_name(f"{manifest.stem}.weights.json")


def render(document: dict[str, Any]) -> str:
    """The terminal summary: the class table, the class-0 split and the paper's note."""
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


@click.command("weights")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path),
    help="Weights JSON to write [default: <manifest stem>.weights.json beside the manifest].",
)
@click.option(
    "--analyzer",
    "analyzers",
    multiple=True,
    callback=_analyzers,
    metavar="NAME[:key=value,...]",
    help=f"Analyzer to run (repeatable) [default: {', '.join(DEFAULT_ANALYZERS)}].",
)
@click.option(
    "--classes",
    callback=_classes,
    metavar="C0,C1,...",
    help="Speed classes in m/s, comma-separated, strictly increasing [default: TF++'s 8 classes].",
)
@click.option(
    "--write-column",
    "column_output",
    type=click.Path(path_type=Path),
    metavar="OUT.parquet",
    help="Also write the manifest with a per-frame sample_weight column (sample-weights analyzer).",
)
def weights_command(
    manifest: Path,
    output: Path | None,
    analyzers: tuple[str, ...],
    classes: tuple[float, ...],
    column_output: Path | None,
) -> None:
    """Count speed classes of MANIFEST's valid frames and compute class weights (JSON + table)."""
    specs = analyzers or DEFAULT_ANALYZERS
    if column_output is not None and not makes_columns(specs):
        specs = (*specs, "sample-weights")
    output = output or default_output(manifest)
    check_output_file(output, "weights.json")  # before the work; the writes create missing folders
    if column_output is not None:
        check_replaceable(column_output)
    metadata = read_metadata(manifest)
    if column_output is not None:
        frame = read_manifest(manifest)
    else:
        lazy = scan_manifest(manifest)
        present = set(lazy.collect_schema().names())
        frame = lazy.select([c for c in needed_columns(specs) if c in present]).collect()
    require_rows(frame.height, "weight", manifest)
    document = {"manifest": str(manifest), **compute_weights(frame, specs, classes)}
    written = []
    if column_output is not None:
        columns = weight_columns(frame, specs, classes)
        weighted = frame.with_columns(pl.Series(name, values) for name, values in columns.items())
        parameters = {"analyzers": list(specs), "classes": list(classes)}
        step = lineage_step("weights", parameters, frame.height, weighted.height, columns=list(columns))
        write_manifest(weighted, column_output, with_lineage(metadata, step))
        written.append(f"wrote {column_output} ({weighted.height:,} rows with {', '.join(columns)})")
    write_weights_json(document, output)
    click.echo(render(document))
    click.echo(f"wrote {output}")
    for line in written:
        click.echo(line)
