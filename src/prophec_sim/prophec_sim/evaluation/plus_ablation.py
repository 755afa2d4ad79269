"""PROPHE-C+ ablation on the tuning split (data-set houses 0..499): which fix gives how much.

Each problem (house, start room, target not visible at the start, planner seed) is drawn from
``SeedSequence([seed, i])`` among houses 0..499; every variant and baseline runs on the same
problems (paired) through the episode runner (A* metres on the occupancy grid). Variants: greedy and the
paper's PROPHE-C with the same prior; then PROPHE-C+'s path, one change at a time (``+travel``:
expected-travel objective with a greedy continuation, sampled trajectories; ``+ratio tail``:
expected metres per unit of belief covered instead of the continuation; ``+straight``: straight-line
metres instead of scene-graph paths through room centres; ``+exact``: exact shortlist search instead
of sampling = ``prophec_plus_*``); then the rejected candidates (completions as particles, with the
chosen score and with the greedy continuation on the graph metric) and ``+ grid metres`` (PROPHE-C+
with ``Metric.GRID``: geodesic metres on the house's occupancy grid, the map handed to the planner).

Prints (and with ``--out`` writes) a Markdown table per prior and scenario: mean A* metres with 95%
bootstrap intervals, the paired difference to the paper's PROPHE-C and to greedy, leaf steps, and
median decision time. The test split (houses 500..699) is read only with ``--split test``, which
runs the baselines and the chosen rule and nothing else (the final report; nothing is selected there).

Run: ``python -m prophec_sim.evaluation.plus_ablation --problems 150 [--priors domain,spacy_sm]``
(``--only "+exact = PROPHE-C+" "+ grid metres"``: those variants beside the two baselines).
"""

from __future__ import annotations

import argparse
import logging
import math
import multiprocessing
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from prophec_msgs_py.dataset import load_dataset_house
from prophec_msgs_py.house import House
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_msgs_py.dataset import default_dataset_dir
from prophec_planner.baselines import GreedyPlanner
from prophec_planner.decision import SearchPlanner
from prophec_planner.planner import ProphecPlanner
from prophec_planner.priors import PriorKind, make_prior
from prophec_planner.prophec_plus import (
    PROPHEC_PLUS_RULE,
    Aggregate,
    Metric,
    Objective,
    PlusRule,
    ProphecPlusPlanner,
    Search,
    Tail,
)

from prophec_sim.episode.record import Problem
from prophec_sim.episode.runner import oracle_distances, run_episode
from prophec_sim.evaluation.problems import candidate_targets, target_containers
from prophec_sim.evaluation.summary import bootstrap_mean

LOG = logging.getLogger(__name__)

EXPECTED = Objective.EXPECTED_TRAVEL

#: The tuning split: data-set houses 0 .. TUNING_HOUSES - 1; the test split: TUNING_HOUSES .. TEST_END - 1.
TUNING_HOUSES = 500
TEST_END = 700
#: Houses [first, end) of each split.
SPLITS = {"tuning": (0, TUNING_HOUSES), "test": (TUNING_HOUSES, TEST_END)}
#: What runs on the test split: the baselines and the chosen rule only (nothing is selected there).
TEST_VARIANTS = ("greedy", "prophec (paper)", "+exact = PROPHE-C+")
DEFAULT_DATASET_DIR = default_dataset_dir()
DEFAULT_PROBLEMS = 150
DEFAULT_SEED = 14
#: Draws per problem before giving up (a target unreachable from the start room is drawn again).
MAX_DRAWS = 100
BOOTSTRAP_SEED = 0

#: Per prior: (greedy method, PROPHE-C method, PROPHE-C+ method).
PRIOR_METHODS: dict[str, tuple[Method, Method, Method]] = {
    PriorKind.DOMAIN.value: (Method.GREEDY_DOMAIN, Method.PROPHEC_DOMAIN, Method.PROPHEC_PLUS_DOMAIN),
    PriorKind.SPACY_SM.value: (Method.GREEDY_LANG_SM, Method.PROPHEC_SM, Method.PROPHEC_PLUS_SM),
}

GRID_VARIANT = "+ grid metres"

#: Variant name -> PROPHE-C+ rule (None: the baseline planners).
VARIANTS: dict[str, PlusRule | None] = {
    "greedy": None,
    "prophec (paper)": None,
    # the chosen path, one change at a time
    "+travel": PlusRule(EXPECTED, Search.SAMPLED, Aggregate.MODE, metric=Metric.GRAPH, tail=Tail.GREEDY),
    "+ratio tail": PlusRule(EXPECTED, Search.SAMPLED, Aggregate.MODE, metric=Metric.GRAPH, tail=Tail.RATIO),
    "+straight": PlusRule(EXPECTED, Search.SAMPLED, Aggregate.MODE, metric=Metric.STRAIGHT, tail=Tail.RATIO),
    "+exact = PROPHE-C+": PROPHEC_PLUS_RULE,
    # measured and rejected: completions as particles
    "+particles": PlusRule(EXPECTED, Search.EXACT, Aggregate.MEAN, metric=Metric.STRAIGHT, tail=Tail.RATIO),
    "exact + particles (greedy tail, graph)": PlusRule(EXPECTED, Search.EXACT, Aggregate.MEAN, metric=Metric.GRAPH,
                                                       tail=Tail.GREEDY),
    # PROPHE-C+ with grid metres (A* geodesics between stand points) instead of straight lines
    GRID_VARIANT: PlusRule(metric=Metric.GRID),
}
PAPER, GREEDY, CHOSEN = "prophec (paper)", "greedy", "+exact = PROPHE-C+"


@dataclass(frozen=True)
class TuningProblem:
    index: int
    house: int  # data-set index, inside the split's range
    start_room: str
    target: str
    seed: int


def tuning_problems(dataset_dir: Path, count: int, seed: int, split: str = "tuning") -> list[TuningProblem]:
    """Problem i from ``SeedSequence([seed, i])``, houses drawn among the split's houses only."""
    first_house, end_house = SPLITS[split]
    problems = []
    for index in range(count):
        draw_stream, seed_stream = np.random.SeedSequence([seed, index]).spawn(2)
        rng = np.random.default_rng(draw_stream)
        planner_seed = int(seed_stream.generate_state(1, np.uint64)[0] >> np.uint64(1))
        for _ in range(MAX_DRAWS):
            number = first_house + int(rng.integers(end_house - first_house))
            house = load_dataset_house(dataset_dir, number)
            rooms = house.rooms()
            start = rooms[int(rng.integers(len(rooms)))]
            targets = candidate_targets(house, start)
            if not targets:
                continue
            target = targets[int(rng.integers(len(targets)))]
            if math.isfinite(oracle_distances(house, start, target_containers(house.graph, target))[1]):
                problems.append(TuningProblem(index, number, start, target, planner_seed))
                break
        else:
            raise RuntimeError(f"problem {index}: no reachable problem in {MAX_DRAWS} draws")
    return problems


def _planner(variant: str, prior_name: str, config: PlannerConfig, house: House) -> SearchPlanner:
    """The variant's planner; a ``Metric.GRID`` rule gets the house's map (data-set houses have one floor)."""
    link_model = default_link_model()
    prior = make_prior(prior_name, link_model, config.similarity_scale)
    greedy, paper, plus = PRIOR_METHODS[prior_name]
    if variant == GREEDY:
        return GreedyPlanner(greedy, config, prior)
    if variant == PAPER:
        return ProphecPlanner(paper, config, prior, link_model)
    rule = VARIANTS[variant]
    assert rule is not None
    grid = house.grid if rule.metric is Metric.GRID and not house.is_multi_floor else None
    return ProphecPlusPlanner(plus, config, prior, link_model, rule, grid=grid)


_DATASET: Path = DEFAULT_DATASET_DIR
_HOUSES: dict[int, House] = {}


def _init(dataset_dir: Path) -> None:
    global _DATASET
    _DATASET = dataset_dir
    logging.getLogger("prophec_planner").setLevel(logging.ERROR)


def _run(
    task: tuple[str, str, TuningProblem, tuple[str, ...]],
) -> tuple[str, str, int, dict[str, tuple[float, int, float, bool]]]:
    """The variants on one (prior, scenario, problem): variant -> (A* m, leaf steps, median ms, found)."""
    prior_name, scenario, problem, variants = task
    house = _HOUSES.get(problem.house)
    if house is None:
        _HOUSES.clear()
        house = _HOUSES[problem.house] = load_dataset_house(_DATASET, problem.house)
    config = PlannerConfig(seed=problem.seed)
    out = {}
    for variant in variants:
        planner = _planner(variant, prior_name, config, house)
        result = run_episode(house, Problem(problem.start_room, problem.target, Scenario(scenario)), planner.method,
                             config, planner=planner)
        times = [s.planning_time_s for s in result.steps]
        out[variant] = (result.astar_distance_m, result.leaf_steps, 1e3 * float(np.median(times)) if times else 0.0,
                        result.found)
    return prior_name, scenario, problem.index, out


def _table(prior_name: str, scenario: str, rows: dict[int, dict[str, tuple[float, int, float, bool]]],
           variants: tuple[str, ...], split: str) -> str:
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    indices = sorted(rows)
    lines = [
        f"#### prior {prior_name}, {scenario} ({len(indices)} {split} problems)",
        "",
        "| variant | found % | A* m | vs paper PROPHE-C (paired) | vs greedy (paired) | leaf steps | decision ms median |",
        "|---|---|---|---|---|---|---|",
    ]
    metres = {v: np.array([rows[i][v][0] for i in indices]) for v in variants}
    for variant in variants:
        found = np.array([rows[i][variant][3] for i in indices], dtype=float)
        steps = np.array([rows[i][variant][1] for i in indices], dtype=float)
        ms = np.array([rows[i][variant][2] for i in indices])
        cells = [variant, f"{100 * found.mean():.1f}", bootstrap_mean(metres[variant], rng).text()]
        for other in (PAPER, GREEDY):
            cells.append("-" if other == variant else bootstrap_mean(metres[variant] - metres[other], rng).text())
        cells += [bootstrap_mean(steps, rng).text(), f"{np.median(ms):.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _grid_against_straight(results: dict[tuple[str, str], dict[int, dict[str, tuple[float, int, float, bool]]]],
                           cells: list[tuple[str, str]]) -> str:
    """Paired A* metres of ``+ grid metres`` minus PROPHE-C+ on straight lines, per (prior, scenario)."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    lines = [f"{GRID_VARIANT} minus {CHOSEN} (straight lines), paired A* m [95% bootstrap interval]:", ""]
    for prior_name, scenario in cells:
        rows = results[(prior_name, scenario)]
        delta = np.array([rows[i][GRID_VARIANT][0] - rows[i][CHOSEN][0] for i in sorted(rows)])
        lines.append(f"- {prior_name}, {scenario}: {bootstrap_mean(delta, rng).text()}")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--dataset", type=Path, default=DEFAULT_DATASET_DIR)
    parser.add_argument("--problems", type=int, default=DEFAULT_PROBLEMS, help="tuning problems per scenario")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--priors", default="domain,spacy_sm", help=f"comma list of {sorted(PRIOR_METHODS)}")
    parser.add_argument("--scenarios", default=",".join(s.value for s in Scenario))
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--split", choices=sorted(SPLITS), default="tuning",
                        help="tuning (every variant) or test (greedy, paper, PROPHE-C+ only: the final report)")
    parser.add_argument("--only", nargs="+", choices=[v for v in VARIANTS if v not in (GREEDY, PAPER)], default=None,
                        help="tuning split: run these variants besides greedy and the paper's rule (default: all)")
    parser.add_argument("--out", type=Path, default=None, help="write the Markdown tables here")
    args = parser.parse_args(argv)
    priors = [p.strip() for p in args.priors.split(",") if p.strip()]
    unknown = [p for p in priors if p not in PRIOR_METHODS]
    if unknown or args.problems < 1 or args.workers < 1:
        parser.error(f"unknown priors {unknown}, or --problems / --workers below 1")
    scenarios = [Scenario(s.strip()).value for s in args.scenarios.split(",") if s.strip()]
    started = time.perf_counter()
    problems = tuning_problems(args.dataset, args.problems, args.seed, args.split)
    variants = tuple(VARIANTS) if args.split == "tuning" else TEST_VARIANTS
    if args.only and args.split == "tuning":
        variants = (GREEDY, PAPER, *[v for v in VARIANTS if v in args.only])
    tasks = [(p, s, problem, variants) for p in priors for s in scenarios for problem in problems]
    results: dict[tuple[str, str], dict[int, dict[str, tuple[float, int, float, bool]]]] = {}
    with multiprocessing.get_context("spawn").Pool(args.workers, initializer=_init, initargs=(args.dataset,)) as pool:
        for done, (prior_name, scenario, index, out) in enumerate(pool.imap_unordered(_run, tasks), start=1):
            results.setdefault((prior_name, scenario), {})[index] = out
            if done % 50 == 0:
                print(f"{done}/{len(tasks)} problem runs, {time.perf_counter() - started:.0f} s", file=sys.stderr)
    text = "".join(_table(p, s, results[(p, s)], variants, args.split) + "\n" for p in priors for s in scenarios)
    if GRID_VARIANT in variants and CHOSEN in variants:
        text += _grid_against_straight(results, [(p, s) for p in priors for s in scenarios]) + "\n"
    text += f"({len(tasks)} problem runs x {len(variants)} variants in {time.perf_counter() - started:.0f} s, seed {args.seed})\n"
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
