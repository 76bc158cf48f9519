"""MetricsResult: the tables `datacur metrics` computes, and their terminal and JSON renderings."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import orjson
import polars as pl

from datacur.metrics.scoring import FORMULAS, base_penalties
from datacur.schema import INFRACTION_KINDS
from datacur.wording import plural

#: Columns of the per-route table left out of the JSON (the raw messages).
_MESSAGE_COLUMNS = ("min_speed_messages", "outside_lanes_messages", "min_speed_used")


@dataclass(frozen=True)
class MetricsResult:
    """Per-route metrics, the per-group table (None with by="route") and the all-routes summary."""

    formula: str
    penalty_scale: float
    by: str
    routes: pl.DataFrame
    groups: pl.DataFrame | None
    summary: pl.DataFrame
    sources: tuple[dict[str, Any], ...]
    notes: tuple[str, ...]

    @property
    def mismatches(self) -> int:
        """Routes whose recomputed IS or DS differs from the recorded score."""
        return int(
            self.routes.select((pl.col("is_mismatch") | pl.col("ds_mismatch")).fill_null(False).sum()).item()
        )

    def to_dict(self) -> dict[str, Any]:
        routes = self.routes.drop(_MESSAGE_COLUMNS)
        return {
            "formula": self.formula,
            "formula_description": FORMULAS[self.formula],
            "penalty_scale": self.penalty_scale,
            "penalties": base_penalties(self.formula, self.penalty_scale),
            "by": self.by,
            "inputs": list(self.sources),
            "routes": routes.to_dicts(),
            "groups": None if self.groups is None else self.groups.to_dicts(),
            "summary": self.summary.to_dicts()[0],
            "mismatches": self.mismatches,
            "notes": list(self.notes),
        }

    def to_json(self) -> str:
        return orjson.dumps(self.to_dict(), option=orjson.OPT_INDENT_2).decode()

    def format(self) -> str:
        inputs = "; ".join(
            f"{s['input']}: {s['kind']}, {plural(s['records'], 'record')}" for s in self.sources
        )
        lines = [
            f"{plural(self.routes.height, 'route')} ({inputs})",
            f"formula {self.formula} ({FORMULAS[self.formula]}), penalty scale {self.penalty_scale:g}",
        ]
        if self.groups is None:
            lines += _route_table(self.routes)
        else:
            lines += _group_table(self.groups, self.by)
        lines += _summary_lines(self.summary.to_dicts()[0], self.formula)
        lines.append(
            f"score check: {self.mismatches} of {plural(self.routes.height, 'route')} "
            f"{'differs' if self.mismatches == 1 else 'differ'} from their recorded "
            "IS or DS (recomputed from the infractions)"
        )
        lines += _mismatch_lines(self.routes)
        lines += [f"note: {note}" for note in self.notes]
        return "\n".join(lines)


def _cell(value: object, spec: str, width: int) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return f"{'-':>{width}}"
    return f"{value:>{width}{spec}}"


def _check(row: dict[str, Any]) -> str:
    flags = [name for name, key in (("IS", "is_mismatch"), ("DS", "ds_mismatch")) if row[key]]
    return " ".join(f"{flag}!" for flag in flags) or ("ok" if row["is_mismatch"] is not None else "-")


def _route_table(routes: pl.DataFrame) -> list[str]:
    width = max([5, *(len(r) for r in routes["route"].fill_null("-"))])
    status_width = max([6, *(len(s) for s in routes["status"].fill_null("-"))])
    lines = [
        f"{'route':<{width}} {'status':<{status_width}} {'RC':>6} {'IS':>6} {'IS rec':>6} {'DS':>6} "
        f"{'DS rec':>6} {'km':>7} {'I':>6} {'DS^':>6} {'x_max':>6} check"
    ]
    for row in routes.iter_rows(named=True):
        lines.append(
            f"{row['route'] or '-':<{width}} {row['status'] or '-':<{status_width}} "
            f"{_cell(row['rc'], '.1f', 6)} {_cell(row['is'], '.3f', 6)} {_cell(row['is_recorded'], '.3f', 6)} "
            f"{_cell(row['ds'], '.1f', 6)} {_cell(row['ds_recorded'], '.1f', 6)} {_cell(row['km'], '.3f', 7)} "
            f"{_cell(row['coefficient'], '.3f', 6)} {_cell(row['ds_norm'], '.1f', 6)} "
            f"{_cell(row['x_max'], '.3f', 6)} {_check(row)}"
        )
    return lines


def _group_table(groups: pl.DataFrame, by: str) -> list[str]:
    width = max([len(by), *(len(g) for g in groups[by].fill_null("-"))])
    lines = [
        f"{by:<{width}} {'routes':>6} {'RC':>6} {'IS':>6} {'DS':>6} {'DS rec':>6} {'km':>8} "
        f"{'I':>6} {'DS^':>6} {'x_max':>6} {'mismatched':>10}"
    ]
    for row in groups.iter_rows(named=True):
        lines.append(
            f"{row[by] or '-':<{width}} {row['routes']:>6} {_cell(row['rc_mean'], '.1f', 6)} "
            f"{_cell(row['is_mean'], '.3f', 6)} {_cell(row['ds_mean'], '.1f', 6)} "
            f"{_cell(row['ds_recorded_mean'], '.1f', 6)} {_cell(row['km_total'], '.3f', 8)} "
            f"{_cell(row['coefficient_pooled'], '.3f', 6)} {_cell(row['ds_norm_pooled'], '.1f', 6)} "
            f"{_cell(row['x_max'], '.3f', 6)} {row['mismatched_routes'] or 0:>10}"
        )
    lines.append(
        "(RC, IS, DS: means over routes; km: total driven; I, DS^, x_max: pooled over the km; "
        "mismatched: routes whose IS or DS differs from the recorded one)"
    )
    return lines


def _number(value: object, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def _summary_lines(summary: dict[str, Any], formula: str) -> list[str]:
    lines = [
        f"mean over {plural(summary['routes'], 'route')}: RC {_number(summary['rc_mean'], '.2f')}, "
        f"IS {_number(summary['is_mean'], '.3f')} (recorded {_number(summary['is_recorded_mean'], '.3f')}), "
        f"DS {_number(summary['ds_mean'], '.2f')} (recorded {_number(summary['ds_recorded_mean'], '.2f')}), "
        f"I {_number(summary['coefficient_mean'], '.3f')}, DS^ {_number(summary['ds_norm_mean'], '.2f')}"
    ]
    rates = [
        f"{kind} {summary[f'per_km_{kind}']:.3f}"
        for kind in INFRACTION_KINDS
        if summary[f"per_km_{kind}"] is not None and summary[f"n_{kind}"]
    ]
    lines.append(
        f"pooled over {_number(summary['km_total'], '.3f')} km driven of "
        f"{_number(summary['route_length_km_total'], '.3f')} km ({plural(summary['routes_measured'], 'route')} "
        f"with a length): RC {_number(summary['rc_pooled'], '.2f')}, "
        f"I {_number(summary['coefficient_pooled'], '.4f')}, DS^ {_number(summary['ds_norm_pooled'], '.2f')}"
    )
    lines.append(f"infractions per km: {', '.join(rates) if rates else 'none'}")
    length, coefficient = summary["route_length_km_mean"], summary["coefficient_pooled"]
    if summary["x_max"] is not None:
        threshold = math.exp(-1 / length)
        pays = "yes" if summary["stop_pays"] else "no"
        rule = f"stopping early pays when I < e^(-1/L) = {threshold:.3f}: {pays}"
        if formula == "lb2.1":
            rule = "under lb2.1 DS(x) = 100x / (1 + wLx) rises with x: stopping early never pays"
        lines.append(
            f"early termination at the mean route length L = {length:.3f} km and the pooled I = "
            f"{coefficient:.4f}: x_max = {summary['x_max']:.3f} (stop after {summary['x_max'] * length:.3f} km), "
            f"DS(x_max) = {summary['ds_max']:.2f}; {rule}"
        )
    else:
        lines.append("early termination: needs route lengths and km driven (none known)")
    return lines


def _mismatch_lines(routes: pl.DataFrame, shown: int = 10) -> list[str]:
    differing = routes.filter(pl.col("is_mismatch") | pl.col("ds_mismatch"))
    lines = [
        f"  differs: {row['route']} ({row['source']}): IS {_number(row['is'], '.6f')} vs recorded "
        f"{_number(row['is_recorded'], '.6f')}, DS {_number(row['ds'], '.4f')} vs recorded "
        f"{_number(row['ds_recorded'], '.4f')}"
        for row in differing.head(shown).iter_rows(named=True)
    ]
    if differing.height > shown:
        lines.append(f"  ... and {differing.height - shown} more (--json lists every route)")
    return lines


def _are(count: int) -> str:
    return "is" if count == 1 else "are"


def input_notes(routes: pl.DataFrame, counts: Counter[str], formula: str) -> list[str]:
    """What the reader and the formulas could not do, in words (one note per cause, with a count)."""
    notes = []
    if counts["no_results"]:
        notes.append(
            f"{plural(counts['no_results'], 'route')} without a results record {_are(counts['no_results'])} left out"
        )
    if counts["bad_results"]:
        notes.append(
            f"{plural(counts['bad_results'], 'results.json.gz file')} with missing or wrongly typed fields "
            f"{_are(counts['bad_results'])} left out (`datacur index` names them as route errors)"
        )
    if counts["unreadable_results"]:
        notes.append(
            f"{plural(counts['unreadable_results'], 'unreadable results.json.gz file')} "
            f"{_are(counts['unreadable_results'])} left out"
        )
    if counts["empty_checkpoints"]:
        notes.append(
            f"{plural(counts['empty_checkpoints'], 'checkpoint file')} "
            f"{'holds' if counts['empty_checkpoints'] == 1 else 'hold'} no route records"
        )
    no_length = routes.filter(pl.col("route_length").is_null()).height
    if no_length:
        notes.append(
            f"{plural(no_length, 'route')} {'lacks' if no_length == 1 else 'lack'} meta.route_length: km, per-km "
            "rates, I, DS^ and early termination are null for them, and the pooled values leave them out"
        )
    if counts["manifest_no_length"]:
        notes.append(
            "a manifest's routes table holds infraction counts but no route length or messages: "
            "give the dataset root for I, DS^ and IS with min-speed or outside-lanes infractions"
        )
    zero = routes.filter(pl.col("km") == 0).height
    if zero:
        notes.append(f"{plural(zero, 'route')} drove 0 km: I is undefined there (null)")
    unknown = routes.filter(pl.col("is").is_null()).height
    if unknown:
        notes.append(
            f"IS could not be recomputed for {plural(unknown, 'route')} (a min-speed or outside-lanes infraction "
            "without its percentage, or an infractions entry that is not a list)"
        )
    if formula == "lb2.0" and routes.filter(~pl.col("min_speed_used")).height:
        notes.append(
            "Bench2Drive's leaderboard marks min-speed 'unused': its records' IS is recomputed "
            "without min-speed penalties"
        )
    differing = routes.filter(pl.col("is_mismatch")).height
    if formula == "lb2.1" and differing:
        notes.append(
            "the recorded scores come from the leaderboard that ran the routes: under --formula lb2.1 "
            "a Leaderboard 2.0 record differs whenever it has a penalised infraction"
        )
    return notes
