"""The ``room_sets`` pseudo-count (``statistics.ROOM_SET_PSEUDO_HOUSES``), chosen by held-out
log-likelihood on the tuning split.

Why: the fitted ``room_sets`` table comes from 500 houses; taken as it is, a room set the fit never
saw is impossible and rare types get the share those houses happen to hold. Dirichlet smoothing
toward the base measure (``statistics`` module doc) spreads some mass; how much is a question for
held-out data, not for taste, and never for the test split.

The rule, fixed before any run:

- houses: the tuning split only (``Split.TUNING``), in two folds by position (even / odd);
- each fold is scored with the tables fitted on the other fold (``fit_link_model`` with the
  candidate pseudo-count), on every (house, start room) pair with at least one neighbour
  (``unseen_room_shares.start_pairs``; without a frontier room nothing is imagined, whatever the
  tables), each house weighing 1 (its pairs 1 / rooms);
- a pair's score is the log-probability of its true unseen room multiset under the sampler's own
  rule (``FittedTables.unseen_rooms`` with ``PlannerConfig.max_rooms``, the start room explored), not floored: a zero is
  minus infinity (the tables call impossible what a held-out house holds);
- criterion: the house-weighted mean over both folds; candidates ``CANDIDATES_PSEUDO_HOUSES``; the
  largest criterion wins, a tie goes to the smaller pseudo-count.

    python -m prophec_sim.evaluation.room_set_smoothing --dataset DIR
"""

from __future__ import annotations

import logging
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from prophec_msgs_py.cli_errors import CliParser, report_bad_input
from prophec_msgs_py.house import House
from prophec_msgs_py.search import PlannerConfig
from prophec_msgs_py.statistics import fit_link_model
from prophec_planner.fitted_hallucination import fitted_tables
from prophec_planner.hallucination import HallucinationTables

from prophec_sim.evaluation.problems import EvaluationError
from prophec_sim.evaluation.unseen_room_shares import start_pairs

LOG = logging.getLogger(__name__)

#: Pseudo-counts tried (in houses of the base measure), a geometric ladder from none to a fifth of
#: the 500 tuning houses.
CANDIDATES_PSEUDO_HOUSES = (0.0, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)


@dataclass(frozen=True)
class HeldOut:
    """Held-out score of one pseudo-count on one fold: house-weighted log-likelihood sum (nats),
    house weight, and the pairs given probability 0."""

    log_likelihood: float
    houses: float
    impossible: int


def held_out(fit_on: Sequence[House], score_on: Sequence[House], pseudo_houses: float,
             config: PlannerConfig) -> HeldOut:
    """Score ``score_on``'s pairs under the tables fitted on ``fit_on`` (module doc)."""
    if not fit_on or not score_on:
        raise EvaluationError("room set smoothing: no houses to fit on or to score on")
    tables = HallucinationTables(fit_link_model(fit_on, source="room_set_smoothing", room_set_smoothing=pseudo_houses))
    compiled = fitted_tables(tables)
    if compiled is None:
        raise EvaluationError("room set smoothing: the fitted houses give no completion tables")
    total, weight, impossible = 0.0, 0.0, 0
    for house in score_on:
        for pair in start_pairs(house):
            if len(pair.known) < 2:
                continue
            truth = sorted(tables.row(label) for label in pair.unseen)
            distribution = compiled.unseen_rooms([tables.row(label) for label in pair.known], config.max_rooms,
                                                 [tables.row(pair.known[0])])
            p = 0.0
            if distribution is None:
                p = 1.0 if not truth else 0.0
            else:
                previous = 0.0
                for unseen, level in zip(*distribution):
                    if sorted(unseen) == truth:
                        p += level - previous
                    previous = level
            weight += pair.weight
            if p <= 0.0:
                impossible += 1
                total = -math.inf
            else:
                total += pair.weight * math.log(p)
    return HeldOut(total, weight, impossible)


def choose(houses: Sequence[House], config: PlannerConfig,
           candidates: Sequence[float] = CANDIDATES_PSEUDO_HOUSES) -> tuple[float, list[tuple[float, HeldOut, HeldOut]]]:
    """(chosen pseudo-count, per candidate its (even fold, odd fold) scores) by the module doc's rule."""
    even = [h for i, h in enumerate(houses) if i % 2 == 0]
    odd = [h for i, h in enumerate(houses) if i % 2 == 1]
    rows = [(a, held_out(odd, even, a, config), held_out(even, odd, a, config)) for a in candidates]
    best = max(rows, key=lambda row: (_criterion(row[1], row[2]), -row[0]))
    return best[0], rows


def _criterion(a: HeldOut, b: HeldOut) -> float:
    return (a.log_likelihood + b.log_likelihood) / (a.houses + b.houses)


def markdown(chosen: float, rows: Sequence[tuple[float, HeldOut, HeldOut]]) -> str:
    lines = ["| pseudo-houses | odd -> even (nats / house) | even -> odd (nats / house) | both folds | "
             "held-out pairs with p = 0 |", "|---|---|---|---|---|"]
    for a, even, odd in rows:
        mark = " (chosen)" if a == chosen else ""
        lines.append(f"| {a:g}{mark} | {even.log_likelihood / even.houses:.4f} | {odd.log_likelihood / odd.houses:.4f} "
                     f"| {_criterion(even, odd):.4f} | {even.impossible + odd.impossible} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m prophec_sim.evaluation.room_set_smoothing --dataset DIR``: print the table."""
    from prophec_msgs_py.dataset import Split, load_house, split_houses

    parser = CliParser(prog="room_set_smoothing", description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", type=Path, required=True, help="data-set folder (house_NNNN.json + PNG)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        if not args.dataset.is_dir():
            raise EvaluationError(f"--dataset: {args.dataset} is not a folder")
        houses = [load_house(p, dataset_dir=args.dataset) for p in split_houses(args.dataset, Split.TUNING)]
        chosen, rows = choose(houses, PlannerConfig())
    except (EvaluationError, ValueError, OSError) as err:
        return report_bad_input("room_set_smoothing", err)
    sys.stdout.write(markdown(chosen, rows))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
