"""Pieces the commands share: the `-o/--output` option, a finite-number type, and click options
made from a plugin's declared parameters (their defaults, bounds and choices)."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

import click
from click.core import ParameterSource

from datacur.errors import DatacurError
from datacur.params import Param

F = TypeVar("F", bound=Callable[..., Any])


class Number(click.ParamType[float, Any]):
    """A finite float within [minimum, maximum] (click's FloatRange lets NaN through)."""

    name = "number"

    def __init__(self, minimum: float = -math.inf, maximum: float = math.inf):
        self.minimum, self.maximum = minimum, maximum

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> float:
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number) or not self.minimum <= number <= self.maximum:
            if self.maximum < math.inf:
                bounds = f" between {self.minimum} and {self.maximum}"
            else:
                bounds = f" >= {self.minimum}" if self.minimum > -math.inf else ""
            self.fail(f"{value!r} is not a finite number{bounds}", param, ctx)
        return number


def param_type(param: Param) -> click.ParamType[Any, Any]:
    """The click type accepting what `param` accepts: its choices, or its kind within its bounds."""
    if param.choices is not None:
        return click.Choice(param.choices)
    if param.kind == "float":
        low = -math.inf if param.minimum is None else param.minimum
        return Number(low, math.inf if param.maximum is None else param.maximum)
    if param.kind == "int":
        bounds = [None if bound is None else int(bound) for bound in (param.minimum, param.maximum)]
        return click.IntRange(min=bounds[0], max=bounds[1])
    return click.BOOL if param.kind == "bool" else click.STRING


def param_option(name: str, param: Param, help: str) -> Callable[[F], F]:
    """The option `--<name>` (`_` as `-`) with `param`'s type and default (shown in --help)."""
    flag = "--" + name.replace("_", "-")
    return click.option(flag, type=param_type(param), default=param.default, show_default=True, help=help)


def output_option(help: str) -> Callable[[F], F]:
    """`-o/--output PATH`, the output of every command that writes one file."""
    return click.option("-o", "--output", type=click.Path(path_type=Path), help=help)


def quiet_option(help: str = "No summary.") -> Callable[[F], F]:
    """`-q/--quiet`, of every command that writes its result to a file and prints a summary of it
    (warnings and errors still go to stderr)."""
    return click.option("-q", "--quiet", is_flag=True, help=help)


def echo_summary(text: str, quiet: bool, warnings: Sequence[str | None] = ()) -> None:
    """Print a command's summary, unless --quiet; then each warning (not None) on stderr, always."""
    if not quiet:
        click.echo(text)
    for warning in warnings:
        if warning is not None:
            click.echo(f"warning: {warning}", err=True)


def options(*decorators: Callable[[F], F]) -> Callable[[F], F]:
    """Apply click option decorators in the order listed (the order --help shows them in)."""

    def apply(command: F) -> F:
        for decorator in reversed(decorators):
            command = decorator(command)
        return command

    return apply


def given(values: dict[str, Any]) -> dict[str, Any]:
    """The `values` whose options the user gave (on the command line or from the environment)."""
    ctx = click.get_current_context()
    return {
        k: v for k, v in values.items() if ctx.get_parameter_source(k) not in (ParameterSource.DEFAULT, None)
    }


def list_option(flag: str, render: Callable[[], str], help: str) -> Callable[[F], F]:
    """An eager `flag` that prints `render()` and exits 0 (e.g. --list-filters)."""

    def callback(ctx: click.Context, param: click.Parameter, value: bool) -> None:
        if value and not ctx.resilient_parsing:
            click.echo(render())
            ctx.exit(0)

    return click.option(flag, is_flag=True, is_eager=True, expose_value=False, callback=callback, help=help)


@contextlib.contextmanager
def usage_errors(hint: str | None, *errors: type[Exception]) -> Iterator[None]:
    """Library `errors` raised inside as click usage errors (exit 2): an invalid value of the option
    `hint`, or with no hint a plain usage error."""
    try:
        yield
    except errors as error:
        if hint is None:
            raise click.UsageError(str(error)) from None
        raise click.BadParameter(str(error), param_hint=hint) from None


class PluginChoice(click.ParamType[str, Any]):
    """An installed plugin name of `group` (or one of `also`, e.g. `auto`); an unknown name is a
    usage error with a did-you-mean."""

    def __init__(self, group: str, name: str, also: tuple[str, ...] = ()):
        self.group, self.name, self.also = group, name, also

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> str:
        from datacur.plugins import plugin_names, unknown_plugin_message

        if value in self.also or value in plugin_names(self.group):
            return str(value)
        self.fail(unknown_plugin_message(self.group, value), param, ctx)


class ScannerSpec(PluginChoice):
    """`NAME[:key=value,...]`: an installed scanner (or `auto`) and its parameters."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> str:
        name, colon, rest = str(value).partition(":")
        return super().convert(name.strip(), param, ctx) + colon + rest


def format_option(help: str, parameters: bool = False) -> Callable[[F], F]:
    """`--format` (into `fmt`): `auto` or an installed scanner (the entry-point group
    `datacur.scanners`), with `:key=value,...` parameters when `parameters`."""
    kind = ScannerSpec if parameters else PluginChoice
    return click.option(
        "--format",
        "fmt",
        type=kind("datacur.scanners", "format", also=("auto",)),
        default="auto",
        show_default=True,
        metavar="NAME[:key=value,...]" if parameters else None,
        help=help,
    )


def parsed(parse: Callable[[Any], Any]) -> Callable[[click.Context, click.Parameter, Any], Any]:
    """A click callback: the option's value through the library's `parse`, whose errors
    (DatacurError, ValueError) are invalid values of the option (exit 2)."""

    def callback(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        try:
            return parse(value)
        except (DatacurError, ValueError) as error:
            raise click.BadParameter(str(error)) from None

    return callback
