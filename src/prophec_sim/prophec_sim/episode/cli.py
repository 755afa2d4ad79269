"""``prophec_episode``: one search episode from the command line (house, problem, method, planner
parameters), and the argument helpers the demo shares."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

from prophec_msgs_py.cli_errors import SEARCH_EXIT_CODES_EPILOG, CliParser, bad_input_guard, search_exit_code
from prophec_msgs_py.house import House
from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_planner.link_model_choice import choose_link_model

from prophec_sim.episode.record import Problem, Step
from prophec_sim.episode.runner import DEFAULT_METHOD, DEFAULT_TARGET, run_episode
from prophec_sim.episode.wording import counted, metres
from prophec_sim.world.generator import DEFAULT_HOUSE_SEED

log = logging.getLogger(__name__)


def load_house_from_args(
    seed: int | None,
    dataset_file: str | None,
    dsg_file: str | None = None,
    container_list: str | None = None,
    building: str | None = None,
) -> House:
    """The house named on a command line: a Spark-DSG graph (no grid), a data-set file, a generated
    multi-floor building (``--building`` preset, seeded by ``--house-seed``, default 0), else a
    generated house (default seed)."""
    if dsg_file:
        from prophec_msgs_py.spark_dsg_convert import ImportRules
        from prophec_sim.hydra.ground_truth import house_from_dsg_file

        return house_from_dsg_file(Path(dsg_file), ImportRules.from_yaml(container_list) if container_list else None)
    if building:
        from prophec_sim.world.building_generator import generate_preset

        return generate_preset(building, 0 if seed is None else seed)
    if dataset_file:
        from prophec_msgs_py.dataset import load_house

        return load_house(Path(dataset_file))
    from prophec_sim.world.generator import generate_house

    return generate_house(DEFAULT_HOUSE_SEED if seed is None else seed)


def default_start_room(house: House) -> str:
    """First room in node order: deterministic, and the living room in most data-set houses."""
    rooms = house.rooms()
    if not rooms:
        raise ValueError(f"house {house.id} has no rooms")
    return rooms[0]


def start_room_from_args(house: House, start_room: str | None) -> str:
    """``--start-room`` checked against the house before anything runs (default: the first room), so
    a mistyped room is bad input named on one line rather than an error from inside the world. On a
    Spark-DSG house the room's id (``kitchen0``) or its Spark-DSG symbol (Hydra's ``R0``) is
    resolved to the id (a ``ValueError`` listing both forms when it names no room)."""
    if not start_room:
        return default_start_room(house)
    from prophec_msgs_py.spark_dsg_rooms import ROOM_ALIASES_KEY, resolve_room

    aliases = house.meta.get(ROOM_ALIASES_KEY)
    if isinstance(aliases, Mapping):
        return resolve_room(start_room, house.graph, aliases)
    rooms = house.rooms()
    if start_room not in rooms:
        raise ValueError(f"no room {start_room} in house {house.id}; rooms: {', '.join(rooms) or 'none'}")
    return start_room


def add_problem_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by the episode CLI and the demo."""
    parser.add_argument("--house-seed", type=int, default=None, help=f"generated house seed (default {DEFAULT_HOUSE_SEED})")
    parser.add_argument("--dataset-file", default=None, help="a data-set house_NNNN.json instead of a generated house")
    from prophec_sim.world.building_generator import PRESETS

    parser.add_argument("--building", default=None, choices=sorted(PRESETS),
                        help="a generated multi-floor building instead of a house (seed: --house-seed, default 0)")
    parser.add_argument("--start-room", default=None,
                        help="start room id (default: the first room); a Spark-DSG graph's room also by its symbol (R0)")
    parser.add_argument("--target", default=DEFAULT_TARGET, help="object type to find (default %(default)s)")
    parser.add_argument("--scenario", default=Scenario.PARTIALLY_OBSERVED.value, choices=[s.value for s in Scenario],
                        help="what the robot knows at the start (default %(default)s)")
    parser.add_argument("--method", default=DEFAULT_METHOD.value, choices=[m.value for m in Method],
                        help="search method (default %(default)s)")
    parser.add_argument("--experience-store", default=None, metavar="PATH",
                        help="SQLite experience store: the episode is recorded into it (created if missing) and "
                        "the experience methods (prophec_exp_*, prophec_plus_exp_*) learn from it; the memory's "
                        "clock is the wall clock (default: none, experience methods decide as their zero-shot twins)")
    defaults = PlannerConfig()
    for f in fields(PlannerConfig):
        parser.add_argument(
            f"--{f.name.replace('_', '-')}", type=PlannerConfig.text_type(f.name), default=getattr(defaults, f.name),
            help=f"planner parameter {f.name} (default {getattr(defaults, f.name)})",
        )


def absent_target_warning(house: House, target: str) -> str | None:
    """The warning to print before searching for a target the house does not hold (the search can only
    end exhausted); None when it is there. Lists the object types the house holds."""
    present = sorted({node.label for node in house.graph.of_class(NodeClass.OBJECT)})
    if target in present:
        return None
    return f"warning: {target} is not in this house (objects here: {', '.join(present) or 'none'})"


def config_from_args(args: argparse.Namespace) -> PlannerConfig:
    return PlannerConfig(**{f.name: getattr(args, f.name) for f in fields(PlannerConfig)})


def record_json(record: dict[str, Any]) -> str:
    """The result record as strict JSON (a non-finite number is a bug, never a bare ``NaN``)."""
    return json.dumps(record, indent=1, allow_nan=False)


@bad_input_guard("prophec_episode")
def main(argv: Sequence[str] | None = None) -> int:
    parser = CliParser(prog="prophec_episode", description="Run one prophec search episode without ROS.",
                                     epilog=SEARCH_EXIT_CODES_EPILOG)
    add_problem_arguments(parser)
    parser.add_argument("--dsg-file", default=None,
                        help="a Spark-DSG graph (JSON or binary) instead; no grid: travel is measured on the graph")
    parser.add_argument("--container-list", default=None,
                        help="YAML 'containers: [...]' of the labels a Spark-DSG import treats as furniture")
    parser.add_argument("--out-json", default=None, help="write the result record here")
    parser.add_argument("--out-png", default=None, help="draw the episode here")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    house = load_house_from_args(args.house_seed, args.dataset_file, args.dsg_file, args.container_list, args.building)
    config = config_from_args(args)
    problem = Problem(start_room_from_args(house, args.start_room), args.target, Scenario(args.scenario))

    travel = "A*" if house.grid is not None else "on the scene graph"
    warning = absent_target_warning(house, problem.target)
    if warning:
        log.warning(warning)

    def report(step: Step) -> None:
        log.info(
            "decision %d: go to %s (%s %s, planned in %.1f ms) -> %s",
            step.index, step.leaf, metres(step.astar_m), travel, 1e3 * step.planning_time_s,
            "FOUND" if step.found else ("unreachable" if not step.reached else "not here"),
        )

    started = time.perf_counter()
    # the planner node's rule (``link_model_choice``): buildings their own tables, data-set houses the
    # model fitted on the tuning split, other houses the household tables
    link_model = choose_link_model(house.graph, house.id)
    if args.experience_store:
        from prophec_planner.experience.sqlite_store import open_store

        with open_store(args.experience_store) as store:
            log.info("experience store %s: %d finished episodes", args.experience_store, store.info().finished_episodes)
            result = run_episode(house, problem, Method(args.method), config, link_model, on_step=report,
                                 experience=store, now_s=time.time())
    else:
        result = run_episode(house, problem, Method(args.method), config, link_model, on_step=report)
    log.info(
        "%s: %s after %s, %s %s (oracle %s), %.2f s",
        result.outcome.value, result.reason, counted(result.leaf_steps, "leaf step"), metres(result.astar_distance_m),
        travel, metres(result.oracle_astar_m), time.perf_counter() - started,
    )
    if args.out_json:
        Path(args.out_json).write_text(record_json(result.to_dict(with_paths=True)), encoding="utf-8")
    if args.out_png and house.grid is None:
        log.warning("no picture: the house has no floor plan (--dsg-file)")
    elif args.out_png:
        from prophec_sim.episode.picture import draw_episode

        draw_episode(house, result, Path(args.out_png))
    return search_exit_code(result.found)


if __name__ == "__main__":
    sys.exit(main())
