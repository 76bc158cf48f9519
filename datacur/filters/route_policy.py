"""`route-policy`: which routes are usable at all. `tfpp` (default) is exactly TF++'s loader rule.

tfpp drops a route when, checked in this order (the first that holds names the drop):
1. `failed_folder`: its folder name (last part of `route`) starts with `FAILED_`;
2. `no_results`: no readable results.json.gz (`route_status` or `route_score` null; TF++ reads both);
3. `infractions`: `route_score < 100` and `num_infractions != infractions_min_speed_infractions`
   (a null count counts as unequal: the route cannot be shown to have min-speed infractions only);
4. `failed_status`: `route_status` is one of FAILED_STATUSES.
Other policies: `all` keeps every route; `perfect` keeps status `Perfect` (else `not_perfect`);
`completed` keeps `route_completion >= 100` (else `incomplete`).
"""

from __future__ import annotations

from typing import Any

import polars as pl

from datacur.errors import PluginError
from datacur.filters.base import Filter, FilterResult, Param
from datacur.manifest import require_columns

POLICIES = ("tfpp", "all", "perfect", "completed")

FAILED_STATUSES = (
    "Failed - Agent couldn't be set up",
    "Failed",
    "Failed - Simulation crashed",
    "Failed - Agent crashed",
)

_COLUMNS = {
    "tfpp": ("route", "route_status", "route_score", "num_infractions", "infractions_min_speed_infractions"),
    "all": ("route",),
    "perfect": ("route", "route_status"),
    "completed": ("route", "route_completion"),
}


def policy_reason(policy: str) -> pl.Expr:
    """Per-row expression: the rule word that drops the row's route under `policy`, null if kept."""
    none = pl.lit(None, dtype=pl.String)
    if policy == "all":
        return none
    if policy == "perfect":
        return pl.when(pl.col("route_status") == "Perfect").then(none).otherwise(pl.lit("not_perfect"))
    if policy == "completed":
        return pl.when(pl.col("route_completion") >= 100.0).then(none).otherwise(pl.lit("incomplete"))
    if policy != "tfpp":
        raise ValueError(f"unknown route policy {policy!r}")
    # The folder (last part of `route`) starts with FAILED_: the regex only where the literal occurs
    # (3x cheaper than splitting every route at its slashes; the same rows).
    route = pl.col("route")
    failed_folder = (
        pl.when(route.str.contains("FAILED_", literal=True))
        .then(route.str.contains(r"(?:^|/)FAILED_[^/]*$"))
        .otherwise(pl.lit(False))
    )
    only_min_speed = pl.col("num_infractions") == pl.col("infractions_min_speed_infractions")
    return (
        pl.when(failed_folder.fill_null(False))
        .then(pl.lit("failed_folder"))
        .when(pl.col("route_status").is_null() | pl.col("route_score").is_null())
        .then(pl.lit("no_results"))
        .when((pl.col("route_score") < 100.0) & ~only_min_speed.fill_null(False))
        .then(pl.lit("infractions"))
        .when(pl.col("route_status").is_in(FAILED_STATUSES))
        .then(pl.lit("failed_status"))
        .otherwise(none)
    )


def route_policy_reasons(frame: pl.DataFrame, policy: str = "tfpp") -> pl.DataFrame:
    """One row per route (in order of first appearance): `route`, `drop_reason` (null when kept).

    Route-level columns are the same on every row of a route; the first row of each route decides.
    """
    if policy not in POLICIES:
        raise PluginError(f"unknown route policy {policy!r}; known: {', '.join(POLICIES)}")
    require_columns(frame.columns, _COLUMNS[policy], f"route policy {policy!r}")
    return (
        frame.lazy()
        .select(pl.col("route"), policy_reason(policy).alias("drop_reason"))
        .group_by("route", maintain_order=True)
        .agg(pl.col("drop_reason").first())
        .collect()
    )


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    reason = policy_reason(params["policy"])
    return FilterResult(keep=reason.is_null(), reason=reason)


FILTER = Filter(
    name="route-policy",
    description="Drop whole routes by their results: tfpp (TF++'s rule), all, perfect or completed.",
    apply=_apply,
    params=(Param("policy", "str", "tfpp", "tfpp, all, perfect or completed", choices=POLICIES),),
    columns=lambda params: _COLUMNS[params["policy"]],
    missing_columns_hint="formats without per-route results (e.g. Bench2Drive) need --route-policy all",
)
