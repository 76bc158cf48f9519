"""How the commands' summaries say a count: with a thousands separator, the noun singular for one."""

from __future__ import annotations


def plural(number: int, noun: str, nouns: str | None = None) -> str:
    """`plural(1, "route")` -> `1 route`, `plural(1200, "route")` -> `1,200 routes`; `nouns` for
    a noun whose plural is not noun + s."""
    return f"{number:,} {noun if number == 1 else nouns or noun + 's'}"
