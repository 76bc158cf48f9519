"""The options `datacur index` takes for sharding and SLURM: `--shard I/N|slurm`, and `--slurm` with
`--partition`, `--time` and `--shards` (docs/slurm.md)."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import click

from datacur.cli.options import options, parsed

F = TypeVar("F", bound=Callable[..., Any])


def _shard(value: str | None) -> Any:
    if value is None:
        return None
    from datacur.sharding import parse_shard

    return parse_shard(value)


def _time(value: str | None) -> int | None:
    if value is None:
        return None
    from datacur.slurm import parse_time  # submitit itself is imported only by --slurm

    return parse_time(value)


def shard_options() -> Callable[[F], F]:
    return options(
        click.option(
            "--shard",
            callback=parsed(_shard),
            metavar="I/N|slurm",
            help="Index only shard I of N (0-based; by a hash of each route's path), or take I and N "
            "from the SLURM job array (SLURM_ARRAY_TASK_ID, _COUNT, _MIN). Join shards with datacur merge.",
        ),
        click.option(
            "--slurm", is_flag=True, help="Submit the index as a SLURM job array (submitit), wait, merge."
        ),
        click.option("--partition", help="With --slurm: the partition to submit to."),
        click.option(
            "--time",
            "time_limit",
            callback=parsed(_time),
            metavar="MINUTES|[D-]HH:MM[:SS]",
            help="With --slurm: time limit of each array task [default: 60 minutes].",
        ),
        click.option(
            "--shards", type=click.IntRange(min=1), help="With --slurm: number of array tasks [default: 8]."
        ),
    )


def index_verb(
    shard: Any, slurm: bool, partition: str | None, time_limit: int | None, shards: int | None
) -> Callable[..., Any]:
    """`index_dataset` of the --shard, or with --slurm `index_on_slurm` with its settings; a usage
    error for --shard with --slurm, or a --slurm option without --slurm."""
    from datacur.indexing import index_dataset

    if slurm and shard is not None:
        raise click.UsageError("--shard and --slurm exclude each other: --slurm makes the shards itself")
    extra = [
        flag
        for flag, value in [("--partition", partition), ("--time", time_limit), ("--shards", shards)]
        if value
    ]
    if extra and not slurm:
        raise click.UsageError(f"{', '.join(extra)}: only with --slurm")
    if not slurm:
        return functools.partial(index_dataset, shard=shard)
    from datacur.slurm import index_on_slurm

    return functools.partial(
        index_on_slurm, partition=partition, time_minutes=time_limit or 60, shards=shards or 8
    )
