"""Figures for multi-floor buildings: generation time per size, scene-graph message sizes, and the
planner's decision time on generated offices.

    building_benchmark [--buildings 10] [--decisions 30] [--method prophec_domain]
    building_benchmark --measure 200    # prints the office tables' "measured" section (office36 preset)

Speed and size targets are checked here (printed figures), never by timed test assertions.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

import numpy as np

from prophec_msgs_py.building_tables import office_link_model
from prophec_msgs_py.messages import delta_between, encode, snapshot_of
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_planner.factory import make_planner

from prophec_sim.episode.planner_benchmark import episodes, repeat, rss_mb
from prophec_sim.world.building_generator import PRESETS, generate_preset, measure_office_statistics
from prophec_sim.world.building_navigation import plan_route
from prophec_sim.world.household import World

#: Buildings timed per preset by default.
DEFAULT_BUILDINGS = 10
#: Decisions timed per (size, scenario) by default (the first decision of each episode is a warm-up).
DEFAULT_DECISIONS = 30
#: Offices whose decisions are timed (the issue's 36- and 200-room targets).
DECISION_PRESETS = ("office36", "office200")
#: Seed of the buildings used for message sizes and decisions.
BENCHMARK_SEED = 0
#: Checks replayed to measure delta sizes.
DELTA_CHECKS = 10
#: Routes timed per office (random container pairs, seeded).
ROUTES = 50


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


def decision_times(name: str, scenario: Scenario, method: Method, decisions: int) -> tuple[np.ndarray, np.ndarray]:
    """Planning time per decision (seconds) and candidate leaves per decision, on one office."""
    house = generate_preset(name, BENCHMARK_SEED)
    link_model = office_link_model()
    timings = episodes(repeat(house), scenario, lambda: make_planner(method, PlannerConfig(), link_model),
                       decisions, BENCHMARK_SEED, name)
    return np.asarray(timings.times_s), np.asarray(timings.leaves)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--buildings", type=int, default=DEFAULT_BUILDINGS, help="buildings timed per preset")
    parser.add_argument("--decisions", type=int, default=DEFAULT_DECISIONS, help="decisions timed per size and scenario")
    parser.add_argument("--method", default=Method.PROPHEC_DOMAIN.value, choices=[m.value for m in Method])
    parser.add_argument("--measure", type=int, default=0, metavar="N",
                        help="instead, print the office tables' measured section over N office36 buildings as JSON")
    args = parser.parse_args(argv)
    if args.measure:
        stats = measure_office_statistics(range(args.measure))
        stats["seeds"] = f"0..{args.measure - 1}"
        stats["config"] = 'PRESETS["office36"]'
        sys.stdout.write(json.dumps(stats, indent=1) + "\n")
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
    method = Method(args.method)
    for name in DECISION_PRESETS:
        for scenario in Scenario:
            times, leaves = decision_times(name, scenario, method, args.decisions)
            if times.size == 0:
                sys.stdout.write(f"decide {name} {scenario.value}: no decision timed\n")
                continue
            sys.stdout.write(
                f"decide {name} {scenario.value} {method.value}: decisions={times.size} "
                f"leaves_median={np.median(leaves):.0f} median_ms={np.median(times) * 1e3:.2f} "
                f"p95_ms={np.percentile(times, 95) * 1e3:.2f}\n"
            )
    current, peak = rss_mb()
    sys.stdout.write(f"memory: this process (generator, world and planner together) rss_mib={current:.0f} "
                     f"peak_rss_mib={peak:.0f}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
