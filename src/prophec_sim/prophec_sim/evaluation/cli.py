"""``prophec_evaluate``: the evaluation from the command line.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from prophec_msgs_py.cli_errors import CliParser, bad_input_guard
from prophec_msgs_py.dataset import Split
from prophec_msgs_py.scene_graph import LeafRule
from prophec_msgs_py.search import FloorHallucination, HallucinationModel, Method, PlannerConfig, Scenario

from prophec_sim.evaluation.bounds import (
    DEFAULT_MAX_LEAVES,
    HARD_MAX_LEAVES,
)
from prophec_sim.evaluation.harness import (
    DEFAULT_METHODS,
    DEFAULT_OUT_DIR,
    DEFAULT_FLOOR_PROBLEMS,
    DEFAULT_PROBLEMS,
    DEFAULT_SCENARIOS,
    EvaluationOptions,
    run_evaluation,
)
from prophec_sim.evaluation.problems import (
    DEFAULT_HOUSE_POOL,
    EvaluationError,
    HouseSource,
    sample_problems,
)
from prophec_sim.evaluation.metric_choice import PlannerMetric
from prophec_sim.evaluation.building_set import BUILDING_TEST_SEED_BASE, DEFAULT_BUILDINGS, parse_buildings
from prophec_sim.evaluation.results import EPISODES_CSV
from prophec_sim.evaluation.summary import BOOTSTRAP_RESAMPLES, SUMMARY_MD
from prophec_sim.evaluation.via_ros import verify_via_ros

LOG = logging.getLogger(__name__)


#: The evaluation's problem sets: the paper's houses (data set or generated) or generated buildings.
SET_HOUSES = "houses"
SET_BUILDINGS = "buildings"


#: Output folder of ``--set buildings`` when ``--out`` is not given.
DEFAULT_BUILDINGS_OUT_DIR = Path("out/evaluation_buildings")


def _names(text: str, kind: type, what: str) -> tuple[Any, ...]:
    values = [v.strip() for v in text.split(",") if v.strip()]
    try:
        return tuple(kind(v) for v in values)
    except ValueError:
        known = ", ".join(k.value for k in kind)
        raise argparse.ArgumentTypeError(f"{what}: {text!r} holds an unknown name; known: {known}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = CliParser(prog="prophec_evaluate", 
        description="Evaluate the search methods on seeded object-search problems (the paper's protocol).",
    )
    parser.add_argument(
        "--set", dest="problem_set", choices=[SET_HOUSES, SET_BUILDINGS], default=SET_HOUSES,
        help="houses (default: the paper's houses, --dataset or generated) or buildings (generated multi-floor "
        f"homes and offices, generator seeds from {BUILDING_TEST_SEED_BASE}; see --buildings; --problems and "
        "--floor-problems apply to houses only)",
    )
    default_buildings = ",".join(f"{p}={n}" for p, n in DEFAULT_BUILDINGS)
    parser.add_argument(
        "--buildings", default=default_buildings,
        help=f"--set buildings: problems per scenario of each building preset (default {default_buildings})",
    )
    parser.add_argument(
        "--building-seed-base", type=int, default=BUILDING_TEST_SEED_BASE,
        help=f"--set buildings: first generator seed (default {BUILDING_TEST_SEED_BASE}: the test set; 0: the "
        "tuning seeds 0..199 the building tables were measured on, for choosing settings)",
    )
    parser.add_argument(
        "--floor-hallucination", choices=[f.value for f in FloorHallucination],
        default=PlannerConfig().floor_hallucination.value,
        help="how the planners complete a multi-floor building (PlannerConfig.floor_hallucination; default "
        f"{PlannerConfig().floor_hallucination.value}); floor-less houses are unaffected",
    )
    parser.add_argument(
        "--hallucination-model", choices=[m.value for m in HallucinationModel],
        default=PlannerConfig().hallucination_model.value,
        help="which model completes the unobserved graph (PlannerConfig.hallucination_model; default "
        f"{PlannerConfig().hallucination_model.value}); off: the observed graph is the only completion (the "
        "ablation: pair the runs with python -m prophec_sim.evaluation.setting_comparison)",
    )
    parser.add_argument(
        "--metric", choices=[m.value for m in PlannerMetric], default=PlannerMetric.OWN.value,
        help="what PROPHE-C and PROPHE-C+ measure travel with: own (default: scene-graph paths for the paper's "
        "rule, straight lines for PROPHE-C+) or grid (geodesic metres on the house's map); the baselines do not "
        "weigh distance (pair the runs with python -m prophec_sim.evaluation.metric_choice)",
    )
    parser.add_argument(
        "--unseen-floor-rooms", type=int, default=None, metavar="ROOMS",
        help="imagined rooms per unseen floor, at most (PlannerConfig.unseen_floor_rooms; default: max_rooms)",
    )
    parser.add_argument(
        "--out", type=Path, default=None,
        help=f"output folder (default {DEFAULT_OUT_DIR}; --set buildings: {DEFAULT_BUILDINGS_OUT_DIR})",
    )
    parser.add_argument("--problems", type=int, default=DEFAULT_PROBLEMS, help=f"problems per scenario (default {DEFAULT_PROBLEMS})")
    parser.add_argument(
        "--floor-problems", type=int, default=DEFAULT_FLOOR_PROBLEMS,
        help=f"extra problems per scenario with targets on a room's floor, reported apart (default {DEFAULT_FLOOR_PROBLEMS})",
    )
    parser.add_argument(
        "--methods", type=lambda t: _names(t, Method, "--methods"), default=DEFAULT_METHODS,
        help="comma-separated methods (default: " + ",".join(m.value for m in DEFAULT_METHODS) + ")",
    )
    parser.add_argument(
        "--scenarios", type=lambda t: _names(t, Scenario, "--scenarios"), default=DEFAULT_SCENARIOS,
        help="comma-separated scenarios (default: both)",
    )
    parser.add_argument("--dataset", type=Path, default=None, help="data-set folder of house_NNNN.json (default: generated houses)")
    parser.add_argument(
        "--split", choices=[s.value for s in Split], default=Split.TEST.value,
        help="data-set houses to use: test = 500..699 (default; what results are reported on), tuning = 0..499",
    )
    parser.add_argument(
        "--household-tables", action="store_true",
        help="data set: use the hand-written household tables for the domain prior and hallucination "
        "instead of the link model fitted on the tuning split (to report both priors)",
    )
    parser.add_argument("--house-pool", type=int, default=DEFAULT_HOUSE_POOL, help="generated houses: seeds 0..N-1")
    parser.add_argument("--seed", type=int, default=0, help="master seed (problems and planner seeds derive from it)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: all cores)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--resume", dest="resume", action="store_true", default=True, help="skip episodes already in the CSV (default)")
    group.add_argument("--fresh", dest="resume", action="store_false", help="delete earlier results in --out and start over")
    parser.add_argument("--bound-max-leaves", type=int, default=DEFAULT_MAX_LEAVES, help=f"exact DP up to this many leaves (default {DEFAULT_MAX_LEAVES}, at most {HARD_MAX_LEAVES})")
    parser.add_argument("--bootstrap-resamples", type=int, default=BOOTSTRAP_RESAMPLES, help=f"bootstrap resamples per interval (default {BOOTSTRAP_RESAMPLES})")
    parser.add_argument(
        "--leaf-rule", choices=[r.value for r in LeafRule], default=PlannerConfig().leaf_rule.value,
        help="which unexplored containers are actions (default paper: furniture and rooms without furniture)",
    )
    parser.add_argument(
        "--max-decisions", type=int, default=PlannerConfig().max_decisions,
        help="step cap: decisions before an episode fails (counted as capped in the buildings summary)",
    )
    parser.add_argument("--via-ros", type=int, default=0, metavar="K", help="also run the first K problems through the ROS nodes and compare")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return parser


@bad_input_guard("prophec_evaluate")
def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    buildings_set = args.problem_set == SET_BUILDINGS
    if args.out is None:
        args.out = DEFAULT_BUILDINGS_OUT_DIR if buildings_set else DEFAULT_OUT_DIR
    level = getattr(logging, args.log_level)
    logging.basicConfig(level=min(level, logging.INFO), format="%(levelname)s %(name)s: %(message)s")
    try:
        if buildings_set and (args.dataset is not None or args.household_tables):
            raise EvaluationError("--set buildings: the buildings are generated; --dataset and --household-tables do not apply")
        if buildings_set and args.via_ros:
            raise EvaluationError("--set buildings: --via-ros is not available (the nodes serving buildings are separate work)")
        if args.via_ros and args.metric != PlannerMetric.OWN.value:
            raise EvaluationError("--via-ros compares with the nodes, which plan on each planner's own metric: "
                                  "use --metric own")
        if not buildings_set and args.building_seed_base != BUILDING_TEST_SEED_BASE:
            raise EvaluationError("--building-seed-base applies to --set buildings only")
        buildings = parse_buildings(args.buildings) if buildings_set else ()
        options = EvaluationOptions(
            out_dir=args.out,
            problems=args.problems,
            floor_problems=args.floor_problems,
            methods=tuple(args.methods),
            scenarios=tuple(args.scenarios),
            source=HouseSource(args.dataset, args.house_pool, args.split, args.household_tables, buildings,
                               args.building_seed_base),
            seed=args.seed,
            workers=args.workers,
            resume=args.resume,
            bound_max_leaves=args.bound_max_leaves,
            bootstrap_resamples=args.bootstrap_resamples,
            config=replace(PlannerConfig(), max_decisions=args.max_decisions, leaf_rule=LeafRule(args.leaf_rule),
                           floor_hallucination=FloorHallucination(args.floor_hallucination),
                           unseen_floor_rooms=args.unseen_floor_rooms,
                           hallucination_model=HallucinationModel(args.hallucination_model)),
            metric=PlannerMetric(args.metric),
            progress=not args.no_progress,
            log_level=level,
        ).validate()
        report = run_evaluation(options)
    except (EvaluationError, ValueError, OSError) as err:
        parser.exit(2, f"prophec_evaluate: {err}\n")
    except KeyboardInterrupt:
        sys.stderr.write(f"interrupted: finished episodes are in {args.out / EPISODES_CSV}; run again to resume\n")
        return 130
    LOG.info("%d episodes run, %d resumed, %.1f s; summary in %s", report.ran, report.skipped, report.wall_s, args.out / SUMMARY_MD)
    sys.stdout.write((args.out / SUMMARY_MD).read_text(encoding="utf-8") + "\n")
    status = 0
    if report.errors:
        sys.stderr.write(f"{len(report.errors)} episodes failed:\n" + "\n".join(report.errors) + "\n")
        status = 1
    if args.via_ros:
        problems = sample_problems(options.source, min(args.via_ros, options.problems), options.seed)
        mismatches = verify_via_ros(problems, options, report.rows, args.out / "ros_logs")
        if mismatches:
            sys.stderr.write("via ROS: results differ from the pure-Python runner:\n" + "\n".join(mismatches) + "\n")
            status = 1
        else:
            sys.stdout.write(f"via ROS: {len(problems)} problems x {len(options.scenarios)} scenarios x "
                             f"{len(options.methods)} methods match the pure-Python runner\n")
    return status


if __name__ == "__main__":
    sys.exit(main())
