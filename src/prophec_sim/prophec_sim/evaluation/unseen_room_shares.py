"""Unseen room-type shares over every (house, start room) pair: the ``fitted`` rule's exact
expectation against the truth, with the tables fitted on one set of houses and measured on another.

Why: ``prophec_hallucination_check`` compares sampled completions with one split's problems; when a
share lies outside the truth's interval (basement on the test split), this says whether the model
misses something it could know (held-out houses of the tuning split show the same gap) or the
split itself differs from the houses the tables were fitted on (the gap appears only there).

Per pair, as the partially observed start has it (``statistics`` counting rules): the start room
and its ``adjacent`` neighbours are known, every other room is unseen; each house weighs 1 (its
pairs 1/rooms each). Truth: the unseen rooms' types. Fitted: the expected types of the unseen rooms
under ``FittedTables.unseen_rooms`` (the sampler's own distribution, ``PlannerConfig.max_rooms``),
summed exactly over its outcomes. Evaluations: the tuning split in two folds (even / odd house
numbers, each fitted on the other), the tuning split in sample, and the test split fitted on tuning.

    python -m prophec_sim.evaluation.unseen_room_shares --dataset DIR
"""

from __future__ import annotations

import logging
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from prophec_msgs_py.cli_errors import CliParser, report_bad_input
from prophec_msgs_py.house import House
from prophec_msgs_py.scene_graph import NodeClass, Relation
from prophec_msgs_py.search import PlannerConfig
from prophec_msgs_py.statistics import ROOM_SET_PSEUDO_HOUSES, fit_link_model
from prophec_planner.fitted_hallucination import fitted_tables
from prophec_planner.hallucination import HallucinationTables

from prophec_sim.evaluation.problems import EvaluationError

LOG = logging.getLogger(__name__)

#: The room type whose share the test split's check put outside the truth's interval.
WATCHED_TYPE = "basement"


@dataclass(frozen=True)
class Shares:
    """Unseen rooms per room type (house-weighted sums), truth and fitted, over ``houses`` houses;
    ``no_candidate``: pairs whose known rooms no fitted room set contains (nothing imagined)."""

    truth: Counter[str]
    fitted: Counter[str]
    houses: int
    holding: int
    no_candidate: int

    def share(self, counts: Counter[str], room_type: str) -> float:
        total = sum(counts.values())
        return counts[room_type] / total if total else 0.0


@dataclass(frozen=True)
class StartPair:
    """One (house, start room) pair as the partially observed start has it: the known room labels
    (the start room first, then its neighbours), the unseen ones, and the pair's weight (1 / rooms)."""

    known: tuple[str, ...]
    unseen: tuple[str, ...]
    weight: float


def start_pairs(house: House) -> list[StartPair]:
    """Every start room of ``house`` (module doc): known = it and its ``adjacent`` neighbours."""
    graph = house.graph
    rooms = graph.of_class(NodeClass.ROOM)
    neighbours: dict[str, set[str]] = {room.id: set() for room in rooms}
    for edge in graph.edges:
        if edge.relation is Relation.ADJACENT and edge.source != edge.target and edge.source in neighbours \
                and edge.target in neighbours:
            neighbours[edge.source].add(edge.target)
            neighbours[edge.target].add(edge.source)
    pairs = []
    for start in rooms:
        known = [start.id, *sorted(neighbours[start.id])]
        pairs.append(StartPair(tuple(graph.nodes[r].label for r in known),
                               tuple(room.label for room in rooms if room.id not in known), 1.0 / len(rooms)))
    return pairs


def pair_shares(fit_on: Sequence[House], measure_on: Sequence[House], config: PlannerConfig,
                room_set_smoothing: float = ROOM_SET_PSEUDO_HOUSES) -> Shares:
    """Truth and fitted unseen-room counts per type (module doc) on ``measure_on``, tables from
    ``fit_on`` (``room_set_smoothing``: ``fit_link_model``'s)."""
    if not fit_on or not measure_on:
        raise EvaluationError("unseen room shares: no houses to fit on or to measure on")
    tables = HallucinationTables(fit_link_model(fit_on, source="unseen_room_shares",
                                                room_set_smoothing=room_set_smoothing))
    compiled = fitted_tables(tables)
    if compiled is None:
        raise EvaluationError("unseen room shares: the fitted houses give no completion tables")
    truth: Counter[str] = Counter()
    fitted: Counter[str] = Counter()
    no_candidate = 0
    holding = 0
    for house in measure_on:
        holding += any(room.label == WATCHED_TYPE for room in house.graph.of_class(NodeClass.ROOM))
        for pair in start_pairs(house):
            for label in pair.unseen:
                truth[label] += pair.weight
            distribution = compiled.unseen_rooms([tables.row(label) for label in pair.known], config.max_rooms,
                                                 [tables.row(pair.known[0])])
            if distribution is None:
                no_candidate += 1
                continue
            lists, cdf = distribution
            previous = 0.0
            for unseen, level in zip(lists, cdf):
                p, previous = level - previous, level
                for row in unseen:
                    fitted[tables.room_labels[row]] += pair.weight * p
    return Shares(truth, fitted, len(measure_on), holding, no_candidate)


def _split(dataset_dir: Path) -> tuple[list[House], list[House]]:
    from prophec_msgs_py.dataset import Split, load_house, split_houses

    tuning = [load_house(p, dataset_dir=dataset_dir) for p in split_houses(dataset_dir, Split.TUNING)]
    test = [load_house(p, dataset_dir=dataset_dir) for p in split_houses(dataset_dir, Split.TEST)]
    return tuning, test


def markdown(evaluations: Sequence[tuple[str, Shares]]) -> str:
    """One row per evaluation: houses holding the watched type, then truth / fitted share per type."""
    types = sorted({t for _, s in evaluations for t in s.truth} | {t for _, s in evaluations for t in s.fitted})
    lines = ["| evaluation | houses | holding a " + WATCHED_TYPE + " | pairs with no candidate | "
             + " | ".join(f"{t}: truth / fitted" for t in types) + " |",
             "|" + "---|" * (4 + len(types))]
    for name, shares in evaluations:
        cells = [f"{shares.share(shares.truth, t):.3f} / {shares.share(shares.fitted, t):.3f}" for t in types]
        lines.append(f"| {name} | {shares.houses} | {shares.holding / shares.houses:.3f} | {shares.no_candidate} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run(dataset_dir: Path, config: PlannerConfig) -> str:
    tuning, test = _split(dataset_dir)
    even = [h for i, h in enumerate(tuning) if i % 2 == 0]
    odd = [h for i, h in enumerate(tuning) if i % 2 == 1]
    evaluations = [
        ("tuning odd -> tuning even", pair_shares(odd, even, config)),
        ("tuning even -> tuning odd", pair_shares(even, odd, config)),
        ("tuning -> tuning (in sample)", pair_shares(tuning, tuning, config)),
        ("tuning -> test", pair_shares(tuning, test, config)),
    ]
    return markdown(evaluations)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m prophec_sim.evaluation.unseen_room_shares --dataset DIR``: print the table."""
    parser = CliParser(prog="unseen_room_shares", description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", type=Path, required=True, help="data-set folder (house_NNNN.json + PNG)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        if not args.dataset.is_dir():
            raise EvaluationError(f"--dataset: {args.dataset} is not a folder")
        text = run(args.dataset, PlannerConfig())
    except (EvaluationError, ValueError, OSError) as err:
        return report_bad_input("unseen_room_shares", err)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
