"""Figures for multi-floor buildings: generation time per size, scene-graph message sizes, and the
planner's decision time on generated offices.

    building_benchmark [--buildings 10] [--decisions 30] [--method prophec_domain --method prophec_plus_domain]
    building_benchmark --decisions-only --method prophec_plus_domain --method prophec_plus_glove
    building_benchmark --measure 200         # prints the office tables' "measured" section (office36 preset)
    building_benchmark --measure-floors 200  # prints the tables' "floors" section (offices and homes)
    building_benchmark --fit-completion 200  # prints building_completion_tables.json (fitted per floor group)
    building_benchmark --upper-floor 20      # episodes on upper-floor-only targets, floors hallucinated or not

Speed and size targets are checked here (printed figures), never by timed test assertions.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence

import dataclasses

import numpy as np

from prophec_msgs_py.building_tables import office_link_model
from prophec_msgs_py.cli_errors import CliParser, bad_input_guard, positive_int
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.messages import delta_between, encode, snapshot_of
from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import HallucinationModel, Method, PlannerConfig, Scenario
from prophec_planner.decision import SearchPlanner
from prophec_planner.factory import make_planner
from prophec_planner.methods import PlannerFamily, method_spec
from prophec_planner.priors import make_prior
from prophec_planner.prophec_plus import PROPHEC_PLUS_RULE, ProphecPlusPlanner

from prophec_sim.episode.planner_benchmark import episodes, repeat, rss_mb
from prophec_sim.episode.record import Problem
from prophec_sim.episode.runner import run_episode
from prophec_sim.world.building_generator import (
    PRESETS,
    generate_preset,
    fit_building_completion,
    measure_floor_statistics,
    measure_office_statistics,
)
from prophec_sim.world.building_navigation import plan_route
from prophec_sim.world.household import World

#: Buildings timed per preset by default.
DEFAULT_BUILDINGS = 10
#: Decisions timed per (size, scenario) by default (the first decision of each episode is a warm-up).
DEFAULT_DECISIONS = 30
#: Offices whose decisions are timed (the 36- and 200-room decision targets).
DECISION_PRESETS = ("office36", "office200")
#: Seed of the buildings used for message sizes and decisions.
BENCHMARK_SEED = 0
#: Checks replayed to measure delta sizes.
DELTA_CHECKS = 10
#: Routes timed per office (random container pairs, seeded).
ROUTES = 50
#: Methods whose decisions are timed by default (PROPHE-C and PROPHE-C+ on the domain prior).
DEFAULT_METHODS = (Method.PROPHEC_DOMAIN.value, Method.PROPHEC_PLUS_DOMAIN.value)
#: Decision-median targets (milliseconds) per timed preset.
DECISION_TARGET_MS = {"office36": 50.0, "office200": 250.0}
#: Methods of the upper-floor comparison (``--upper-floor``).
UPPER_FLOOR_METHODS = (Method.PROPHEC_DOMAIN, Method.PROPHEC_PLUS_DOMAIN)
#: Office preset of the upper-floor comparison (tuning seeds 0.. only; the evaluation keeps 1000+).
UPPER_FLOOR_PRESET = "office36"


def time_generation(name: str, seeds: Sequence[int]) -> np.ndarray:
    """Wall time per building, milliseconds (tables and imports warmed before the first timing)."""
    generate_preset(name, seeds[0])
    times = np.empty(len(seeds))
    for i, seed in enumerate(seeds):
        start = time.perf_counter()
        generate_preset(name, seed)
        times[i] = (time.perf_counter() - start) * 1000.0
    return times


def message_sizes(name: str) -> dict[str, float]:
    """Bytes on the wire: the ground truth as one snapshot, each scenario's initial snapshot, and the
    deltas of the first checks of a partially observed episode (largest and median)."""
    house = generate_preset(name, BENCHMARK_SEED)
    sizes: dict[str, float] = {"truth_snapshot_bytes": len(encode(snapshot_of(house.graph, 0, house.id)))}
    for scenario in Scenario:
        world = World(house, scenario, house.rooms()[0], "stapler")
        sizes[f"{scenario.value}_snapshot_bytes"] = len(encode(snapshot_of(world.observed, 0, house.id)))
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "stapler")
    deltas = []
    for seq in range(1, DELTA_CHECKS + 1):
        leaves = world.observed.candidate_leaves()
        if not leaves:
            break
        before = world.observed
        world.check(leaves[0])
        deltas.append(len(encode(delta_between(before, world.observed, seq, house.id))))
    sizes["delta_bytes_max"] = float(max(deltas))
    sizes["delta_bytes_median"] = float(np.median(deltas))
    return sizes


def route_times(name: str, routes: int) -> tuple[float, np.ndarray, float]:
    """(first route, which builds the portal graph, ms; later routes, ms; share of later routes that
    change floors) between random containers of one office."""
    house = generate_preset(name, BENCHMARK_SEED)
    containers = [n.id for n in house.graph if n.is_container]
    rng = np.random.default_rng(BENCHMARK_SEED)
    pairs = [tuple(containers[i] for i in rng.choice(len(containers), 2, replace=False)) for _ in range(routes + 1)]
    times = np.empty(len(pairs))
    crossing = 0
    for k, (a, b) in enumerate(pairs):
        start = time.perf_counter()
        route = plan_route(house, a, b)
        times[k] = (time.perf_counter() - start) * 1000.0
        crossing += bool(route.transitions) and k > 0
    return float(times[0]), times[1:], crossing / routes


def decision_times(name: str, scenario: Scenario, method: Method, decisions: int,
                   config: PlannerConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Planning time per decision (seconds) and candidate leaves per decision, on one office
    (``config``: the planner's; None: the defaults)."""
    house = generate_preset(name, BENCHMARK_SEED)
    link_model = office_link_model()
    planner_config = PlannerConfig() if config is None else config
    timings = episodes(repeat(house), scenario, lambda: make_planner(method, planner_config, link_model),
                       decisions, BENCHMARK_SEED, name)
    return np.asarray(timings.times_s), np.asarray(timings.leaves)


def decision_lines(methods: Sequence[Method], decisions: int, config: PlannerConfig | None = None) -> list[str]:
    """One line per (preset, scenario, method): decisions timed, leaves, median and p95 against the
    preset's target (``DECISION_TARGET_MS``)."""
    lines = []
    for method in methods:
        for name in DECISION_PRESETS:
            for scenario in Scenario:
                times, leaves = decision_times(name, scenario, method, decisions, config)
                if times.size == 0:
                    lines.append(f"decide {name} {scenario.value} {method.value}: no decision timed")
                    continue
                median = float(np.median(times)) * 1e3
                target = DECISION_TARGET_MS[name]
                lines.append(
                    f"decide {name} {scenario.value} {method.value}: decisions={times.size} "
                    f"leaves_median={np.median(leaves):.0f} median_ms={median:.2f} "
                    f"p95_ms={np.percentile(times, 95) * 1e3:.2f} target_median_ms<{target:.0f} "
                    f"{'met' if median < target else 'MISSED'}"
                )
    return lines


def without_floors(model: LinkModel) -> LinkModel:
    """``model`` without its floor tables: the planner then hallucinates a building as one house."""
    return dataclasses.replace(model, floor_labels=None, floor_count=None, floor_room_count=None)


def upper_floor_problems(seeds: Sequence[int]) -> list[tuple[int, Problem]]:
    """Per office seed, one problem whose target lies on upper floors only: the first object type
    (sorted) held by no ground-floor container, searched from the building's first room (ground
    floor), partially observed. Seeds without such a type give none."""
    problems = []
    for seed in seeds:
        house = generate_preset(UPPER_FLOOR_PRESET, seed)
        graph = house.graph
        ground = house.floors()[0]
        on_ground = {n.label for n in graph.of_class(NodeClass.OBJECT) if graph.floor_of(n.id) == ground}
        upper = sorted({n.label for n in graph.of_class(NodeClass.OBJECT)} - on_ground)
        if upper:
            problems.append((seed, Problem(house.rooms()[0], upper[0], Scenario.PARTIALLY_OBSERVED)))
    return problems


def _variant_planner(method: Method, config: PlannerConfig, link_model: LinkModel, variant: str) -> SearchPlanner:
    """``method`` as one variant of the comparison plans (``UPPER_FLOOR_VARIANTS``)."""
    tables = variant != "before"
    model = link_model if tables else without_floors(link_model)
    if method_spec(method).planner is PlannerFamily.PROPHEC_PLUS and variant != "after":
        prior = make_prior(method_spec(method).prior, model, config.similarity_scale)
        rule = dataclasses.replace(PROPHEC_PLUS_RULE, floors_by_graph=False)
        return ProphecPlusPlanner(method, config, prior, model, rule=rule)
    return make_planner(method, config, model)


#: Variants of the upper-floor comparison: floor-blind ("before": no floor tables, PROPHE-C+'s plan-view
#: straight lines), floor tables only (PROPHE-C+ still on plan-view lines), floor-aware ("after").
UPPER_FLOOR_VARIANTS = ("before", "tables_only", "after")


def upper_floor_effect(seeds: Sequence[int], config: PlannerConfig) -> list[str]:
    """Lines comparing, on the same problems, each method floor-aware (floor tables, unseen floors
    hallucinated as ``config`` says, PROPHE-C+'s straight lines only within a floor) and floor-blind
    (PROPHE-C+ also with the floor tables alone)."""
    model = office_link_model()
    problems = upper_floor_problems(seeds)
    lines = [f"upper-floor problems: {len(problems)} of {len(seeds)} {UPPER_FLOOR_PRESET} seeds "
             f"{seeds[0]}..{seeds[-1]} (partially observed, start on the ground floor)"]
    for method in UPPER_FLOOR_METHODS:
        variants = UPPER_FLOOR_VARIANTS if method_spec(method).planner is PlannerFamily.PROPHEC_PLUS else ("before", "after")
        figures: dict[str, list[tuple[int, float, bool]]] = {v: [] for v in variants}
        for seed, problem in problems:
            house = generate_preset(UPPER_FLOOR_PRESET, seed)
            for variant in variants:
                planner = _variant_planner(method, config, model, variant)
                result = run_episode(house, problem, method, config, model, planner=planner)
                figures[variant].append((result.leaf_steps, result.astar_distance_m, result.found))
        before = np.array([f[:2] for f in figures["before"]], dtype=float)
        for variant in variants[1:]:
            after = np.array([f[:2] for f in figures[variant]], dtype=float)
            steps_diff, metres_diff = (after - before).T
            lines.append(
                f"upper-floor {method.value} before -> {variant}: problems={len(problems)} "
                f"found={sum(f[2] for f in figures['before'])} -> {sum(f[2] for f in figures[variant])} "
                f"leaf_steps mean {before[:, 0].mean():.1f} -> {after[:, 0].mean():.1f} "
                f"(median {np.median(before[:, 0]):.0f} -> {np.median(after[:, 0]):.0f}; paired mean diff {steps_diff.mean():+.1f}) "
                f"astar_m mean {before[:, 1].mean():.1f} -> {after[:, 1].mean():.1f} "
                f"(median {np.median(before[:, 1]):.1f} -> {np.median(after[:, 1]):.1f}; paired mean diff {metres_diff.mean():+.1f}) "
                f"shorter/equal/longer={int((metres_diff < 0).sum())}/{int((metres_diff == 0).sum())}/{int((metres_diff > 0).sum())}"
            )
    return lines


@bad_input_guard("building_benchmark")
def main(argv: Sequence[str] | None = None) -> int:
    parser = CliParser(prog="building_benchmark", description=__doc__.splitlines()[0])
    parser.add_argument("--buildings", type=positive_int, default=DEFAULT_BUILDINGS, help="buildings timed per preset")
    parser.add_argument("--decisions", type=positive_int, default=DEFAULT_DECISIONS, help="decisions timed per size and scenario")
    parser.add_argument("--method", action="append", choices=[m.value for m in Method],
                        help=f"method whose decisions are timed (repeat for several; default {' '.join(DEFAULT_METHODS)})")
    parser.add_argument("--decisions-only", action="store_true", help="time decisions only (no generation, sizes, routes)")
    parser.add_argument("--measure", type=int, default=0, metavar="N",
                        help="instead, print the office tables' measured section over N office36 buildings as JSON")
    parser.add_argument("--measure-floors", type=int, default=0, metavar="N",
                        help="instead, print the tables' floors section over seeds 0..N-1 of every office and home preset")
    parser.add_argument("--upper-floor", type=int, default=0, metavar="N",
                        help=f"instead, run episodes on {UPPER_FLOOR_PRESET} seeds 0..N-1 whose target lies on upper "
                             "floors only, with and without the floor tables, and print the paired figures")
    parser.add_argument("--fit-completion", type=int, default=0, metavar="N",
                        help="instead, print the fitted building completion tables over seeds 0..N-1 of every "
                             "office and home preset as JSON (building_completion_tables.json)")
    parser.add_argument("--hallucination-model", choices=[m.value for m in HallucinationModel], default=None,
                        help="hallucination model of the timed decisions (PlannerConfig.hallucination_model; "
                             "default: the PlannerConfig default)")
    args = parser.parse_args(argv)
    decision_config = (PlannerConfig() if args.hallucination_model is None
                       else PlannerConfig(hallucination_model=HallucinationModel(args.hallucination_model)))
    if args.fit_completion < 0:
        parser.error(f"--fit-completion: {args.fit_completion} must be a number of seeds >= 1 (0: off)")
    if args.fit_completion:
        document = fit_building_completion(range(args.fit_completion))
        sys.stdout.write(json.dumps(document, indent=1, sort_keys=False) + "\n")
        return 0
    if args.upper_floor:
        for line in upper_floor_effect(list(range(args.upper_floor)), PlannerConfig()):
            sys.stdout.write(line + "\n")
        return 0
    if args.measure_floors:
        seeds = range(args.measure_floors)
        floors: dict[str, object] = {kind: measure_floor_statistics(seeds, kind) for kind in ("office", "home")}
        floors["seeds"] = f"0..{args.measure_floors - 1}"
        sys.stdout.write(json.dumps(floors, indent=1) + "\n")
        return 0
    if args.measure:
        stats = measure_office_statistics(range(args.measure))
        stats["seeds"] = f"0..{args.measure - 1}"
        stats["config"] = 'PRESETS["office36"]'
        sys.stdout.write(json.dumps(stats, indent=1) + "\n")
        return 0
    methods = [Method(m) for m in (args.method or DEFAULT_METHODS)]
    if args.decisions_only:
        for line in decision_lines(methods, args.decisions, decision_config):
            sys.stdout.write(line + "\n")
        return 0
    for name in PRESETS:
        times = time_generation(name, list(range(args.buildings)))
        house = generate_preset(name, BENCHMARK_SEED)
        sys.stdout.write(
            f"generate {name}: buildings={len(times)} rooms(seed {BENCHMARK_SEED})={len(house.rooms())} "
            f"floors={len(house.floors())} nodes={len(house.graph)} median_ms={np.median(times):.1f} "
            f"max_ms={times.max():.1f}\n"
        )
    for name in DECISION_PRESETS:
        sizes = message_sizes(name)
        sys.stdout.write(f"messages {name}: " + " ".join(f"{k}={v:.0f}" for k, v in sizes.items()) + "\n")
    for name in DECISION_PRESETS:
        first, times, crossing = route_times(name, ROUTES)
        sys.stdout.write(f"routes {name}: first_ms={first:.1f} (builds the portal graph) routes={times.size} "
                         f"median_ms={np.median(times):.1f} p95_ms={np.percentile(times, 95):.1f} "
                         f"changing_floors={crossing:.0%}\n")
    for line in decision_lines(methods, args.decisions, decision_config):
        sys.stdout.write(line + "\n")
    current, peak = rss_mb()
    sys.stdout.write(f"memory: this process (generator, world and planner together) rss_mib={current:.0f} "
                     f"peak_rss_mib={peak:.0f}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
