"""The load-time self-check of a language model: facts any sane English embedding satisfies.

Checked, in this order, over unit vectors of the vocabulary the model will be asked about (the
household labels) plus the check words:

1. **coverage**: at least ``MIN_COVERAGE_SHARE`` of the labels have a vector at all;
2. **distinct vectors**: at least ``MIN_DISTINCT_SHARE`` of the labels with a vector have a vector
   no other label shares (a pruned or damaged table maps related words onto one row);
3. **dog/cat**: cos(dog, cat) < ``MAX_RELATED_COSINE`` (related, never identical words);
4. **orderings**: each target is closer to its first word than to its second (milk: fridge over
   bathtub; toothbrush: sink over oven).

A model that fails one is refused with ``ModelCheckFailed`` naming the check and the figures.
It costs one embedding per label (cached afterwards, so the planner pays nothing twice).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from prophec_planner.prior_errors import ModelCheckFailed

LOGGER = logging.getLogger(__name__)

#: Smallest share of the checked labels that must have a (non-zero) vector.
MIN_COVERAGE_SHARE = 0.9
#: Smallest share of the labels with a vector whose vector no other label shares.
MIN_DISTINCT_SHARE = 0.95
#: Decimals unit vectors are rounded to before rows count as the same vector.
DISTINCT_DECIMALS = 6
#: cos(dog, cat) must stay below this (1.0 means the two words share one vector).
MAX_RELATED_COSINE = 0.99
#: The related pair checked against ``MAX_RELATED_COSINE``.
RELATED_PAIR = ("dog", "cat")
#: (target, nearer word, farther word): cos(target, nearer) must exceed cos(target, farther).
ORDERINGS: tuple[tuple[str, str, str], ...] = (
    ("milk", "fridge", "bathtub"),
    ("toothbrush", "sink", "oven"),
)
#: Every word the checks themselves use.
CHECK_WORDS: tuple[str, ...] = tuple(dict.fromkeys((*RELATED_PAIR, *(w for o in ORDERINGS for w in o))))


@dataclass(frozen=True)
class CheckReport:
    """What the self-check measured (logged at load; the similarity CLI can show it)."""

    labels: int
    with_vector: int
    distinct: int
    related_cosine: float
    orderings: tuple[tuple[str, str, str, float, float], ...]

    @property
    def coverage_share(self) -> float:
        return self.with_vector / self.labels if self.labels else 0.0

    @property
    def distinct_share(self) -> float:
        return self.distinct / self.with_vector if self.with_vector else 0.0


def distinct_count(unit: np.ndarray) -> int:
    """How many rows no other row equals (after rounding to ``DISTINCT_DECIMALS``)."""
    if unit.shape[0] == 0:
        return 0
    _, inverse, counts = np.unique(np.round(unit, DISTINCT_DECIMALS), axis=0, return_inverse=True, return_counts=True)
    return int(np.sum(counts[np.ravel(inverse)] == 1))


def check_model(name: str, embed: Callable[[Sequence[str]], np.ndarray], vocabulary: Sequence[str]) -> CheckReport:
    """Run the checks on ``embed`` (labels -> rows of unit vectors, zero rows for "no vector").

    Raises ``ModelCheckFailed`` naming the first failed check.
    """
    labels = list(dict.fromkeys([*vocabulary, *CHECK_WORDS]))
    unit = np.asarray(embed(labels), dtype=np.float64)
    row = {label: i for i, label in enumerate(labels)}
    has = np.any(unit != 0.0, axis=1)

    def refuse(check: str, detail: str) -> ModelCheckFailed:
        return ModelCheckFailed(f"language model {name!r} refused: self-check {check!r} failed: {detail}")

    with_vector = int(has.sum())
    if with_vector < MIN_COVERAGE_SHARE * len(labels):
        raise refuse("coverage", f"{with_vector} of {len(labels)} labels have a vector, need {MIN_COVERAGE_SHARE:.0%}")
    distinct = distinct_count(unit[has])
    if distinct < MIN_DISTINCT_SHARE * with_vector:
        raise refuse(
            "distinct vectors",
            f"{distinct} of {with_vector} labels have a vector of their own ({distinct / with_vector:.1%}), "
            f"need {MIN_DISTINCT_SHARE:.0%}",
        )
    missing = [w for w in CHECK_WORDS if not has[row[w]]]
    if missing:
        raise refuse("check words", f"no vector for {missing}")

    def cos(a: str, b: str) -> float:
        return float(unit[row[a]] @ unit[row[b]])

    related = cos(*RELATED_PAIR)
    if not related < MAX_RELATED_COSINE:
        raise refuse(f"{RELATED_PAIR[0]}/{RELATED_PAIR[1]}", f"cosine {related:.4f}, need < {MAX_RELATED_COSINE}")
    measured = []
    for target, near, far in ORDERINGS:
        c_near, c_far = cos(target, near), cos(target, far)
        if not c_near > c_far:
            raise refuse(
                f"{target}: {near} over {far}",
                f"cos({target}, {near}) = {c_near:.4f} is not above cos({target}, {far}) = {c_far:.4f}",
            )
        measured.append((target, near, far, c_near, c_far))
    report = CheckReport(len(labels), with_vector, distinct, related, tuple(measured))
    LOGGER.info(
        "language model %s passed its self-check: %d/%d labels with a vector, %.1f%% distinct, cos(dog, cat) = %.3f",
        name, with_vector, len(labels), 100 * report.distinct_share, related,
    )
    return report
