"""How the commands word things: a count with its noun (`plural`), a did-you-mean (`did_you_mean`)."""

from __future__ import annotations

from collections.abc import Sequence


def plural(number: int, noun: str, nouns: str | None = None) -> str:
    """`plural(1, "route")` -> `1 route`, `plural(1200, "route")` -> `1,200 routes`; `nouns` for
    a noun whose plural is not noun + s."""
    return f"{number:,} {noun if number == 1 else nouns or noun + 's'}"


def did_you_mean(name: str, known: Sequence[str]) -> str:
    """` Did you mean 'x'?` for the known name `name` most likely meant, else "": the first known
    name it begins (`pdm` -> `pdm-lite`, case-insensitive), or difflib's closest (`indx` -> `index`)."""
    import difflib  # here, not at the top: only a name that is not found needs it

    folded = name.casefold()
    starting = [item for item in known if folded and item.casefold().startswith(folded)]
    close = starting[:1] or difflib.get_close_matches(folded, list(known), n=1)
    return f" Did you mean {close[0]!r}?" if close else ""
