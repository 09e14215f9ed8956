"""Names: a notebook name typed by a user (an unknown one stops with what it most likely meant), and
the title a reader sees for a name in code."""

from __future__ import annotations

import difflib


def closest(name: str, known: list[str] | tuple[str, ...]) -> str | None:
    """The known name ``name`` most likely means (a typo, or a prefix such as ``table2``), or None."""
    if name in known:
        return name
    starts = [k for k in known if k.startswith(name)]
    if len(starts) == 1:
        return starts[0]
    # each name's parts are matched too: "tabel2" is close to "table2" but far from "table2_mixture_optimisers"
    parts = {k: [k, *k.split("_")] for k in known}
    scores = {k: max(difflib.SequenceMatcher(None, name, p).ratio() for p in ps) for k, ps in parts.items()}
    best = max(scores, key=scores.get, default=None)
    return best if best is not None and scores[best] >= 0.6 else None


def check_names(names: list[str], known: list[str] | tuple[str, ...], what: str = "notebook") -> list[str]:
    """``names`` if all are ``known``; otherwise exit 1 naming the first unknown one and what it likely
    means, before anything runs."""
    for name in names:
        if name not in known:
            guess = closest(name, known)
            hint = f"; did you mean {guess}?" if guess else f"; the {what}s are: {', '.join(known)}"
            raise SystemExit(f"error: unknown {what} {name!r}{hint}")
    return list(names)


DOMAIN_TITLES = {"inverted_pendulum": "Inverted Pendulum", "lunar_lander": "Lunar Lander",
                 "bipedal_walker": "Bipedal Walker"}


def title(name: str) -> str:
    """A figure's or table's label for a name in code: a domain's title, else ``a_name`` -> "a name"."""
    return DOMAIN_TITLES.get(name, name.replace("_", " "))
