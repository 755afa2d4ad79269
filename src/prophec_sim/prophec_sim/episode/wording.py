"""How the episode tools say figures to a person: counted nouns ("1 leaf step", "3 leaf steps") and
distances that may be unreachable ("unreachable", not "inf m"). One place, so the demo, the episode
CLI and the logs say it the same way."""

from __future__ import annotations

import math

#: Decimals of a distance in messages (centimetres).
DISTANCE_DECIMALS = 2


def counted(n: int, noun: str, plural: str | None = None) -> str:
    """``1 node``, ``2 nodes``; ``plural`` for nouns that do not take an ``s``."""
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"


def metres(value: float) -> str:
    """``12.34 m``, or ``unreachable`` for an infinite (or undefined) distance."""
    return f"{value:.{DISTANCE_DECIMALS}f} m" if math.isfinite(value) else "unreachable"
