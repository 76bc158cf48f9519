"""Checking a leaderboard route record (a PDM-Lite route's `results.json.gz`) before its fields are
used: the index makes a bad one a route error, `datacur metrics` leaves it out."""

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


def _object(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def record_problems(record: Mapping[str, Any]) -> list[str]:
    """What is missing or of the wrong type in a route record, each as `no KEY` or `KEY is VALUE,
    not TYPE`; [] for a usable record. A present optional value of the wrong type counts too."""
    problems = []
    for key, kind, test in REQUIRED:
        if key not in record:
            problems.append(f"no {key}")
        elif not test(record[key]):
            problems.append(f"{key} is {_shown(record[key])}, not {kind}")
    scores, infractions = (_object(record.get(key)) for key in ("scores", "infractions"))
    for key in SCORE_KEYS:
        if scores.get(key) is not None and not _number(scores[key]):
            problems.append(f"scores.{key} is {_shown(scores[key])}, not a number")
    count = record.get("num_infractions")
    if count is not None and (not isinstance(count, int) or isinstance(count, bool)):
        problems.append(f"num_infractions is {_shown(count)}, not an integer")
    for kind in INFRACTION_KINDS:
        if infractions.get(kind) is not None and not isinstance(infractions[kind], list):
            problems.append(f"infractions.{kind} is {_shown(infractions[kind])}, not a list")
    return problems


def _shown(value: object) -> str:
    """A value for a message, cut to 30 characters."""
    text = repr(value)
    return text if len(text) <= 30 else text[:27] + "..."
