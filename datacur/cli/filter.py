"""`datacur filter`: run the paper's recipe (or a --filter chain) on a manifest, print the waterfall."""

from __future__ import annotations

import math
from pathlib import Path

import click
from click.core import ParameterSource

from datacur.errors import PluginError
from datacur.filtering import (
    RECIPE_OPTIONS,
    Step,
    build_chain,
    chain_entries,
    default_filters,
    empty_output_warning,
    filter_manifest_file,
    format_waterfall,
)
from datacur.filters.base import UnknownValueError
from datacur.filters.route_policy import POLICIES
from datacur.plugins import FILTERS, load_plugin, plugin_names


class Number(click.ParamType):
    """A finite float within [minimum, maximum] (click's FloatRange lets NaN through)."""

    name = "number"

    def __init__(self, minimum: float, maximum: float = math.inf):
        self.minimum, self.maximum = minimum, maximum

    def convert(self, value, param, ctx):
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number) or not self.minimum <= number <= self.maximum:
            bounds = (
                f"between {self.minimum} and {self.maximum}"
                if self.maximum < math.inf
                else f">= {self.minimum}"
            )
            self.fail(f"{value!r} is not a finite number {bounds}", param, ctx)
        return number


def _list_filters(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    if not value or ctx.resilient_parsing:
        return
    for name in plugin_names(FILTERS):
        plugin = load_plugin(FILTERS, name)
        click.echo(f"{name}: {plugin.description}")
        for p in plugin.params:
            default = (
                (",".join(map(str, p.default)) or "none")
                if isinstance(p.default, list | tuple)
                else p.default
            )
            click.echo(f"    {p.name} ({p.kind}, default {default}): {p.help}")
    ctx.exit(0)


def _chain(ctx: click.Context, specs: tuple[str, ...], options: dict) -> list[Step]:
    """The recipe with `options`; or, with --filter, exactly the given chain (`recipe` expands to
    the recipe's filters) with the recipe options given explicitly set on the matching filters
    (a usage error if there is none, or if the spec sets the same parameter)."""
    try:
        if not specs:
            return build_chain(default_filters(**options))
        entries = chain_entries(specs)
        for option, value in options.items():
            if ctx.get_parameter_source(option) in (ParameterSource.DEFAULT, None):
                continue
            flag = "--" + option.replace("_", "-")
            name, key = RECIPE_OPTIONS[option]
            matching = [raw for entry, raw in entries if entry == name]
            if not matching:
                raise click.UsageError(
                    f"{flag} sets {name}:{key}, but the --filter chain has no {name} filter"
                )
            for raw in matching:
                if key in raw:
                    raise click.UsageError(f"{flag} and --filter {name}:{key}=... both set {key}; give one")
                raw[key] = value
        return build_chain(entries)
    except PluginError as error:
        raise click.BadParameter(str(error), param_hint="'--filter'") from None


@click.command("filter")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path),
    help="Output manifest [default: <input stem>.filtered.parquet beside the input].",
)
@click.option(
    "--keep-random",
    type=Number(0.0, 1.0),
    default=0.14,
    show_default=True,
    help="Probability of keeping a frame that is not a label change.",
)
@click.option(
    "--speed-threshold",
    type=Number(0.0),
    default=0.1,
    show_default=True,
    help="m/s: a larger change of the target speed (0 while braking) is a label change.",
)
@click.option(
    "--angle-threshold",
    type=Number(0.0),
    default=0.5,
    show_default=True,
    help="Degrees: a larger change of the angle to any checkpoint is a label change.",
)
@click.option(
    "--seed",
    type=click.IntRange(0, 2**64 - 1),
    default=0,
    show_default=True,
    help="Seed of the random retention (a hash of seed, route and frame).",
)
@click.option(
    "--skip-first",
    type=click.IntRange(min=0),
    default=10,
    show_default=True,
    help="Drop frames with an index below this (the start of each route).",
)
@click.option(
    "--route-policy",
    type=click.Choice(POLICIES),
    default="tfpp",
    show_default=True,
    help="Which routes are usable: tfpp (TF++'s rule), all, perfect, completed.",
)
@click.option(
    "--filter",
    "specs",
    multiple=True,
    metavar="NAME[:key=value,...]",
    help="A filter of a custom chain, in order (repeatable); replaces the recipe ('recipe' stands for its filters).",
)
@click.option("--keep-all", is_flag=True, help="Write every row, with kept and drop_reason.")
@click.option(
    "--list-filters",
    is_flag=True,
    is_eager=True,
    expose_value=False,
    callback=_list_filters,
    help="List the installed filters and their parameters, then exit.",
)
@click.pass_context
def filter_command(
    ctx: click.Context,
    manifest: Path,
    output: Path | None,
    seed: int,
    specs: tuple[str, ...],
    keep_all: bool,
    **options,
) -> None:
    """Filter MANIFEST: by default the paper's recipe (valid, route-policy tfpp, skip-first 10,
    label-change 0.1 m/s / 0.5 deg keeping 14% of the rest, seed 0). Prints the waterfall."""
    steps = _chain(ctx, specs, options)
    try:
        target, report = filter_manifest_file(manifest, output, steps, seed=seed, keep_all=keep_all)
    except UnknownValueError as error:  # a value the manifest lacks is a typo in the command line
        raise click.BadParameter(str(error), param_hint="'--filter'") from None
    click.echo(format_waterfall(report))
    click.echo(f"wrote {target}")
    warning = empty_output_warning(report, manifest, keep_all)
    if warning:
        click.echo(f"warning: {warning}", err=True)
