"""``prophec_fit_experience``: choose the experience prior's ``pseudo_count_strength`` on the data
set's TUNING split (houses 0..499) only.

The rule, fixed before the run:

- *folds*: the 500 tuning houses in ``FOLDS`` = 5 folds by house number modulo 5;
- *experience*: for each fold, ``--experience-houses`` (default 50: the learning evaluation's headline point, after 50 houses of experience)
  houses drawn (seeded) from the other four folds; in each, one search as a zero-shot robot does it:
  a problem drawn per house (start room and a target held by furniture, ``SeedSequence([seed,
  house number])``), the fully known scenario, containers checked in the order of the base prior's
  belief (greedy) until one holds the target, every checked container and entered room recorded
  through ``ExperienceRecorder`` (the recorder the runner and the node use);
- *score*: on each held-out house of the fold, its drawn problem: the log of the posterior belief
  of the containers holding the target, over the candidate leaves of the fully known start (the
  planner's leaf rule); the score of a strength is the mean over the 500 held-out problems;
- *choice*: the strength of ``STRENGTH_GRID`` with the highest score for MiniLM (the headline
  model); ties (within ``TIE_TOLERANCE``) go to the larger strength (closer to the zero-shot prior).
  The other base priors' scores are reported, not used. The memory parameters are set, not fitted
  (the tuning split has one configuration per house: nothing moves between searches).
"""

from __future__ import annotations

import json
import logging
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from prophec_msgs_py.cli_errors import EXIT_OK, TOOL_EXIT_CODES_EPILOG, CliParser, bad_input_guard, positive_int
from prophec_msgs_py.dataset import Split, default_dataset_dir, house_number, load_house, split_houses
from prophec_msgs_py.house import House
from prophec_msgs_py.search import LeafRule, PlannerConfig, Scenario
from prophec_planner.experience.prior import ExperienceConfig, ExperiencePrior
from prophec_planner.experience.recorder import ExperienceRecorder
from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.experience.store import ExperienceStore
from prophec_planner.priors import Prior, PriorKind, make_prior, softmax_belief

from prophec_sim.evaluation.problems import EvaluationError, candidate_targets, target_containers
from prophec_sim.world.household import World

LOG = logging.getLogger(__name__)

PROG = "prophec_fit_experience"
FOLDS = 5
#: Strengths tried (checks the base prior is worth).
STRENGTH_GRID = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)
#: Scores closer than this (mean log-likelihood, nats) are a tie.
TIE_TOLERANCE = 1e-9
DEFAULT_SEED = 29
DEFAULT_EXPERIENCE_HOUSES = 50
#: The model whose score chooses the strength.
CHOOSING_PRIOR = PriorKind.MINILM


def draw_problem(house: House, number: int, seed: int) -> tuple[str, str] | None:
    """(start room, target) of house ``number``, from ``SeedSequence([seed, number])``; None: no target."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, number]))
    rooms = house.rooms()
    start = rooms[int(rng.integers(len(rooms)))]
    targets = candidate_targets(house, start)
    if not targets:
        return None
    return start, targets[int(rng.integers(len(targets)))]


def greedy_search(house: House, start: str, target: str, prior: Prior, recorder: ExperienceRecorder,
                  episode: str, leaf_rule: LeafRule) -> int:
    """One zero-shot greedy search, recorded; returns the containers checked."""
    world = World(house, Scenario.FULLY_KNOWN, start, target)
    graph = world.observed
    leaves = list(graph.candidate_leaves(leaf_rule))
    order = np.argsort(-np.asarray(prior.logits(graph, leaves, target)), kind="stable")
    recorder.begin(episode, target, 0.0)
    recorder.observe(world.observed, 0.0)
    checked = 0
    for step, index in enumerate(order, start=1):
        reveal = world.check(leaves[int(index)])
        recorder.observe(world.observed, float(step))
        checked += 1
        if reveal.found:
            break
    recorder.finish("found" if world.found else "exhausted", float(checked))
    return checked


def log_likelihood(prior: Prior, house: House, start: str, target: str, config: PlannerConfig) -> float:
    world = World(house, Scenario.FULLY_KNOWN, start, target)
    graph = world.observed
    leaves = list(graph.candidate_leaves(config.leaf_rule))
    belief = softmax_belief(prior.logits(graph, leaves, target), config.temperature)
    truth = set(target_containers(house.graph, target))
    mass = float(sum(b for leaf, b in zip(leaves, belief) if leaf in truth))
    return math.log(max(mass, sys.float_info.min))


def fold_store(houses: Sequence[tuple[int, House]], problems: dict[str, tuple[str, str]], fold: int, experience_houses: int,
               seed: int, base: Prior, config: PlannerConfig, path: Path | None = None) -> ExperienceStore:
    """The experience of ``experience_houses`` houses outside ``fold`` (module docstring), in memory
    or in the SQLite file ``path``."""
    pool = [h for n, h in houses if n % FOLDS != fold and h.id in problems]
    rng = np.random.default_rng(np.random.SeedSequence([seed, FOLDS, fold]))
    chosen = [pool[int(i)] for i in rng.permutation(len(pool))[:experience_houses]]
    store = open_store(path)
    for house in chosen:
        start, target = problems[house.id]
        greedy_search(house, start, target, base, ExperienceRecorder(store, house.id), f"fit-{house.id}",
                      config.leaf_rule)
    return store


def tuning_problems(dataset_dir: Path, seed: int) -> tuple[list[tuple[int, House]], dict[str, tuple[str, str]]]:
    houses = [(house_number(p), load_house(p, dataset_dir=dataset_dir)) for p in split_houses(dataset_dir, Split.TUNING)]
    return houses, {h.id: p for n, h in houses if (p := draw_problem(h, n, seed)) is not None}


def save_store(dataset_dir: Path, experience_houses: int, seed: int, kind: PriorKind, path: Path) -> None:
    """Write fold 0's experience (base prior ``kind``) to ``path`` (``--save-store``)."""
    if path.exists():
        raise EvaluationError(f"--save-store {path}: exists already (pick a new file)")
    config = PlannerConfig()
    houses, problems = tuning_problems(dataset_dir, seed)
    base = make_prior(kind, similarity_scale=config.similarity_scale)
    fold_store(houses, problems, 0, experience_houses, seed, base, config, path).close()


def choose_strength(scores: Mapping[str, float]) -> float:
    """The grid strength with the best score (keys ``str(strength)``); ties go to the larger one."""
    best = max(scores[str(s)] for s in STRENGTH_GRID)
    return max(s for s in STRENGTH_GRID if scores[str(s)] >= best - TIE_TOLERANCE)


def fit(dataset_dir: Path, experience_houses: int, seed: int, kinds: Sequence[PriorKind]) -> dict[str, object]:
    config = PlannerConfig()
    houses, problems = tuning_problems(dataset_dir, seed)
    scores: dict[str, dict[str, float]] = {}
    for kind in kinds:
        base = make_prior(kind, similarity_scale=config.similarity_scale)
        totals = {s: 0.0 for s in STRENGTH_GRID}
        zero_shot = 0.0
        count = 0
        for fold in range(FOLDS):
            store = fold_store(houses, problems, fold, experience_houses, seed, base, config)
            held_out = [h for n, h in houses if n % FOLDS == fold and h.id in problems]
            priors = {s: ExperiencePrior(base, store, config.temperature, ExperienceConfig(pseudo_count_strength=s))
                      for s in STRENGTH_GRID}
            for house in held_out:
                start, target = problems[house.id]
                zero_shot += log_likelihood(base, house, start, target, config)
                for s, prior in priors.items():
                    totals[s] += log_likelihood(prior, house, start, target, config)
                count += 1
            LOG.info("%s fold %d: %d experience checks", kind.value, fold, store.info().checks)
        scores[kind.value] = {"zero_shot": zero_shot / count, **{str(s): totals[s] / count for s in STRENGTH_GRID}}
        scores[kind.value]["problems"] = float(count)
    choosing = scores[CHOOSING_PRIOR.value] if CHOOSING_PRIOR.value in scores else scores[kinds[0].value]
    chosen = choose_strength(choosing)
    return {"chosen_pseudo_count_strength": chosen, "experience_houses": experience_houses, "seed": seed,
            "folds": FOLDS, "scores": scores}


def markdown(result: dict[str, object]) -> str:
    scores = result["scores"]
    assert isinstance(scores, dict)
    head = "| base prior | problems | zero-shot | " + " | ".join(f"s={s:g}" for s in STRENGTH_GRID) + " |"
    lines = [head, "|" + "---|" * (3 + len(STRENGTH_GRID))]
    for kind, row in scores.items():
        cells = [f"{row[str(s)]:.3f}" for s in STRENGTH_GRID]
        lines.append(f"| {kind} | {int(row['problems'])} | {row['zero_shot']:.3f} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"Mean held-out log-likelihood of the true container (nats; higher is better), "
                 f"{result['experience_houses']} experience houses per fold, seed {result['seed']}. "
                 f"Chosen (MiniLM's best): pseudo_count_strength = {result['chosen_pseudo_count_strength']:g}.")
    return "\n".join(lines) + "\n"


@bad_input_guard(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    parser = CliParser(prog=PROG, description=__doc__.splitlines()[0], epilog=TOOL_EXIT_CODES_EPILOG)
    parser.add_argument("--dataset", type=Path, default=None, help="data-set folder (default: the shared one)")
    parser.add_argument("--experience-houses", type=positive_int, default=DEFAULT_EXPERIENCE_HOUSES)
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--priors", default="minilm,spacy_sm,glove,uniform", help="comma-separated base priors")
    parser.add_argument("--out-json", type=Path, help="also write the scores here")
    parser.add_argument("--save-store", type=Path, help="only write fold 0's experience (the first prior's) to this "
                        "new SQLite file, e.g. for planner_benchmark --experience-store; no fit")
    args = parser.parse_args(argv)
    try:
        kinds = [PriorKind(k.strip()) for k in args.priors.split(",") if k.strip()]
    except ValueError:
        raise EvaluationError(f"--priors {args.priors!r}: each must be one of spacy_sm, glove, minilm, uniform") from None
    if not kinds or PriorKind.DOMAIN in kinds:
        raise EvaluationError(f"--priors {args.priors!r}: need language or uniform priors (not domain)")
    dataset = args.dataset or default_dataset_dir()
    if not Path(dataset).is_dir():
        raise EvaluationError(f"--dataset {dataset}: no such folder")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.save_store is not None:
        save_store(Path(dataset), args.experience_houses, args.seed, kinds[0], args.save_store)
        sys.stdout.write(f"{args.save_store}: fold 0's experience of {args.experience_houses} houses ({kinds[0].value})\n")
        return EXIT_OK
    result = fit(Path(dataset), args.experience_houses, args.seed, kinds)
    sys.stdout.write(markdown(result))
    if args.out_json is not None:
        args.out_json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
