"""`datacur filter`: run the paper's recipe (or a --filter chain) on a manifest, print the waterfall."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from datacur import filtering, pandas_probe
from datacur.cli import options as opts
from datacur.errors import PluginError
from datacur.filters.base import UnknownValueError

HELP = {
    "command": f"Filter MANIFEST: by default the paper's recipe ({filtering.describe_recipe()}, seed 0). Prints the waterfall.",
    "output": "Output manifest [default: <input stem>.filtered.parquet beside the input].",
    "keep_random": "Probability of keeping a frame that is not a label change.",
    "speed_threshold": "m/s: a larger change of the target speed (0 while braking) is a label change.",
    "angle_threshold": "Degrees: a larger change of the angle to any checkpoint is a label change.",
    "seed": "Seed of the random retention (a hash of seed, route and frame).",
    "skip_first": "Drop frames with an index below this (the start of each route).",
    "route_policy": "Which routes are usable: tfpp (TF++'s rule), all, perfect, completed.",
    "filter": "A filter of a custom chain, in order (repeatable); replaces the recipe ('recipe' stands for its filters).",
    "preset": "A named chain instead of the recipe: paper, tfpp-loader, drivelm-keyframes (see datacur presets).",
    "list_filters": "List the installed filters and their parameters, then exit.",
}
#: The recipe options: type, default and bounds from the filter parameter each sets (RECIPE_OPTIONS).
RECIPE = {
    o: opts.param_option(o, filtering.recipe_option_param(o), HELP[o]) for o in filtering.RECIPE_OPTIONS
}


@click.command("filter", help=HELP["command"])
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@opts.options(
    opts.output_option(HELP["output"]),
    *(RECIPE[option] for option in ("keep_random", "speed_threshold", "angle_threshold")),
    click.option(
        "--seed", type=click.IntRange(0, 2**64 - 1), default=0, show_default=True, help=HELP["seed"]
    ),
    *(RECIPE[option] for option in ("skip_first", "route_policy")),
    click.option("--filter", "specs", multiple=True, metavar="NAME[:key=value,...]", help=HELP["filter"]),
    click.option("--preset", metavar="NAME[:key=value,...]", help=HELP["preset"]),
    click.option("--keep-all", is_flag=True, help="Write every row, with kept and drop_reason."),
    opts.list_option("--list-filters", filtering.describe_filters, HELP["list_filters"]),
    opts.quiet_option("No waterfall (warnings still go to stderr)."),
)
def filter_command(
    manifest: Path, output: Path | None, seed: int, specs: tuple[str, ...], **recipe: Any
) -> None:
    keep_all, preset, quiet = recipe.pop("keep_all"), recipe.pop("preset"), recipe.pop("quiet")
    hint = "'--preset'" if preset else "'--filter'"
    with opts.usage_errors(hint, PluginError), opts.usage_errors(None, filtering.ChainOptionError):
        steps = filtering.recipe_chain(specs, opts.given(recipe), preset)
    pandas_probe.skip_if_only_datacur(step.filter.apply for step in steps)  # built-ins: ~0.2 s less
    with opts.usage_errors("'--filter'", UnknownValueError):  # a value the manifest lacks: a typo
        run = filtering.filter_manifest_file(manifest, output, steps, seed=seed, keep_all=keep_all)
    opts.echo_summary(run.format(), quiet, run.warnings)
