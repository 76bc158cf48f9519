"""Checking a leaderboard route record (a PDM-Lite route's `results.json.gz`) before its fields are
used: the index makes a bad one a route error, `datacur metrics` leaves it out. Also the typed reads
of JSON values both take the fields with (`json_object`, `json_number`, `json_integer`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from datacur.schema import INFRACTION_KINDS

#: (key, what it must be, its test): a record the leaderboard wrote has the route's status, its
#: scores and its infraction lists; the other keys datacur reads (meta, num_infractions) may be absent.
REQUIRED: tuple[tuple[str, str, Callable[[Any], bool]], ...] = (
    ("status", "a string", lambda value: isinstance(value, str)),
    ("scores", "an object", lambda value: isinstance(value, dict)),
    ("infractions", "an object", lambda value: isinstance(value, dict)),
)
SCORE_KEYS = ("score_composed", "score_route", "score_penalty")


def json_object(value: object) -> dict[str, Any]:
    """`value` if it is a JSON object, else an empty one (missing, a list, a number)."""
    return value if isinstance(value, dict) else {}


def json_number(value: object) -> float | None:
    """`value` as a float if it is a JSON number (not true / false), else None."""
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def json_integer(value: object) -> int | None:
    """`value` if it is a JSON integer (not true / false), else None."""
    return int(value) if isinstance(value, int) and not isinstance(value, bool) else None


def record_problems(record: Mapping[str, Any]) -> list[str]:
    """What is missing or of the wrong type in a route record, each as `no KEY` or `KEY is VALUE,
    not TYPE`; [] for a usable record. A present optional value of the wrong type counts too."""
    problems = []
    for key, kind, test in REQUIRED:
        if key not in record:
            problems.append(f"no {key}")
        elif not test(record[key]):
            problems.append(f"{key} is {_shown(record[key])}, not {kind}")
    scores, infractions = (json_object(record.get(key)) for key in ("scores", "infractions"))
    for key in SCORE_KEYS:
        if scores.get(key) is not None and json_number(scores[key]) is None:
            problems.append(f"scores.{key} is {_shown(scores[key])}, not a number")
    count = record.get("num_infractions")
    if count is not None and json_integer(count) is None:
        problems.append(f"num_infractions is {_shown(count)}, not an integer")
    for kind in INFRACTION_KINDS:
        if infractions.get(kind) is not None and not isinstance(infractions[kind], list):
            problems.append(f"infractions.{kind} is {_shown(infractions[kind])}, not a list")
    return problems


def _shown(value: object) -> str:
    """A value for a message, cut to 30 characters."""
    text = repr(value)
    return text if len(text) <= 30 else text[:27] + "..."
