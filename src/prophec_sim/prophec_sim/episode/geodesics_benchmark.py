"""Grid-metric benchmark: milliseconds per decision on the geodesic tables, and the table build time.

Episodes on data-set houses (the tuning split's first houses, both scenarios) with a planner that
measures on the grid (PROPHE-C+ ``Metric.GRID``, or the paper's rule with ``grid_metric``), each
house's maps unseen by the process (tables and fields forgotten), so every episode's first decision
is "right after the map arrived". Decisions are reported in three groups: the first, those right
after a reveal (the observed graph gained candidate leaves since the decision before), the others.
Three modes:

- *cold*: nothing computed ahead; every decision enters the cells it lacks itself (the runner's
  case);
- *worker behind*: the planner node's case when a decision follows a reveal at once: its worker
  prepared the graph of the decision before (during the drive: its stand points made hubs, a
  ``fitted`` planner's unseen-space partition computed), not the leaves just revealed, which the
  decision enters itself (look-ups and bounded searches); the first decision is cold;
- *worker ahead*: the node's case once its worker had the time: when the map arrives and after
  every reveal the graph is prepared (as above) before the decision.

The worker's work is timed apart ("worker", off the decision path). The same episodes with the planner's own metric (no grid) are the reference. Then the table of a
200-room, 5-floor office (``world.building_generator`` preset ``office200``): its portals (built when
the maps arrive), the first graph of an episode, and the rate of fields over its stand points.

Run: ``python -m prophec_sim.episode.geodesics_benchmark [--houses 10] [--rule plus] [--min-cell-m 0.04]``.
"""

from __future__ import annotations

import importlib
import logging
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from prophec_msgs_py.cli_errors import CliParser, bad_input_guard, positive_int
from prophec_msgs_py.dataset import default_dataset_dir, load_dataset_house
from prophec_msgs_py.house import House
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.scene_graph import SceneGraph
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_planner.decision import NoCandidateLeaves, SearchPlanner, SearchState
from prophec_planner.geodesic_tables import GeodesicTable, configure_tables, stand_points, tables_for
from prophec_planner.geodesic_fields import MIN_CELL_M
from prophec_planner.planner import ProphecPlanner
from prophec_planner.planner_maps import SINGLE_FLOOR, PlannerMaps
from prophec_planner.priors import PriorKind, make_prior
from prophec_planner.prophec_plus import Metric, PlusRule, ProphecPlusPlanner
from prophec_planner.sampling import places_on_map
from prophec_planner.unseen_space import forget_spaces, prepare_unseen_space

#: Decisions per episode at most (an episode ends earlier when the target is found).
DEFAULT_DECISIONS_PER_EPISODE = 12
#: Building preset whose table build is timed.
OFFICE_PRESET = "office200"
PERCENTILE_95 = 95
MS_PER_S = 1e3


def _stats(times_s: Sequence[float]) -> str:
    if not times_s:
        return "n=0"
    ms = np.asarray(times_s) * MS_PER_S
    return f"n={ms.size:4d} median {np.median(ms):7.1f} ms, p95 {np.percentile(ms, PERCENTILE_95):7.1f} ms, max {ms.max():7.1f} ms"


def _report(scenario: str, mode: str, timings: Timings) -> None:
    rows = [("first decision", timings.first), ("after a reveal", timings.revealed), ("other decisions", timings.other),
            ("all decisions", timings.every)]
    if timings.worker:
        rows.append(("worker (off path)", timings.worker))
    for k, (name, values) in enumerate(rows):
        print(f"{scenario if k == 0 else '':20s} {mode if k == 0 else '':25s} {name:17s} {_stats(values)}", flush=True)


def _planner(rule: str, config: PlannerConfig, grid: bool = True) -> SearchPlanner:
    """The planner of ``rule`` on the grid metric (``grid`` False: its default metric, the reference)."""
    link_model = default_link_model()
    prior = make_prior(PriorKind.DOMAIN, link_model, config.similarity_scale)
    if rule == "plus":
        plus = PlusRule(metric=Metric.GRID) if grid else PlusRule()
        return ProphecPlusPlanner(Method.PROPHEC_PLUS_DOMAIN, config, prior, link_model, plus)
    return ProphecPlanner(Method.PROPHEC_DOMAIN, config, prior, link_model, grid_metric=grid)


def _warm_up(planner: SearchPlanner, seed: int) -> None:
    """One untimed decision on a generated house: the prior's caches, scipy's import (what every
    process pays once, not per map)."""
    from prophec_sim.world.generator import generate_house
    from prophec_sim.world.household import World

    house = generate_house(seed)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], house.object_types()[0])
    planner.decide(SearchState(world.observed, world.robot_node, world.target, maps=PlannerMaps.from_house(house)))


@dataclass
class Timings:
    """Decision seconds of episodes by group (first, right after a reveal, other) and worker seconds."""

    first: list[float] = field(default_factory=list)
    revealed: list[float] = field(default_factory=list)
    other: list[float] = field(default_factory=list)
    worker: list[float] = field(default_factory=list)

    @property
    def every(self) -> list[float]:
        return self.first + self.revealed + self.other


#: The modes of the module doc: (name, prepare the graph before each decision, prepare it after).
MODES = (("cold (decision computes)", False, False), ("worker behind", False, True), ("worker ahead", True, False))


def _prepare(maps: PlannerMaps, planner: SearchPlanner, graph: SceneGraph, robot_node: str) -> None:
    """What the planner node's table worker computes for ``graph`` (``TableWorker``)."""
    leaves = sorted(graph.candidate_leaves(planner.config.leaf_rule))  # type: ignore[attr-defined]
    tables_for(maps).add_points(stand_points(graph, robot_node, leaves), batch=1)
    grid = maps.grid(SINGLE_FLOOR)
    if places_on_map(planner.config) and grid is not None:  # type: ignore[attr-defined]
        prepare_unseen_space(grid, graph)


def run_house(house: House, scenario: Scenario, planner: SearchPlanner, before: bool, after: bool,
              decisions: int, min_cell_m: float, seed: int, timings: Timings) -> None:
    """One episode into ``timings``: the graph prepared ``before`` each decision (when the map
    arrives and after every reveal) or ``after`` it (for the next decision), or neither."""
    from prophec_sim.world.household import World

    rng = np.random.default_rng(seed)
    rooms, objects = house.rooms(), house.object_types()
    world = World(house, scenario, rooms[int(rng.integers(len(rooms)))], objects[int(rng.integers(len(objects)))])
    maps = PlannerMaps.from_house(house)
    assert maps is not None
    configure_tables(min_cell_m)  # a process that never saw the map
    forget_spaces()
    rule = planner.config.leaf_rule  # type: ignore[attr-defined]
    tried: set[str] = set()
    known: frozenset[str] = frozenset()
    for index in range(decisions):
        if world.found:
            break
        leaves = frozenset(world.observed.candidate_leaves(rule))
        revealed = index > 0 and bool(leaves - known)
        if before and (index == 0 or revealed):
            started = time.perf_counter()
            _prepare(maps, planner, world.observed, world.robot_node)
            timings.worker.append(time.perf_counter() - started)
        known = leaves
        state = SearchState(world.observed, world.robot_node, world.target, frozenset(tried), index, maps)
        try:
            decision = planner.decide(state)
        except NoCandidateLeaves:
            break
        group = timings.first if index == 0 else timings.revealed if revealed else timings.other
        group.append(decision.planning_time_s)
        if after:
            started = time.perf_counter()
            _prepare(maps, planner, state.graph, state.robot_node)
            timings.worker.append(time.perf_counter() - started)
        world.check(decision.leaf)
        tried.add(decision.leaf)


#: Stand points of the office whose fields are timed (the rate extrapolates to all of them).
OFFICE_SAMPLE_POINTS = 20


def office_build(min_cell_m: float, seed: int) -> str:
    """The table of ``OFFICE_PRESET``: its portals (stairs and lifts: built when the maps arrive), the
    fields of a partially observed episode's first graph, and the rate of fields over a sample of
    the building's stand points (with what all of them would take at that rate)."""
    from prophec_msgs_py.scene_graph import LeafRule

    from prophec_sim.world.building_generator import generate_preset
    from prophec_sim.world.household import World

    house = generate_preset(OFFICE_PRESET, seed)
    maps = PlannerMaps.from_house(house)
    assert maps is not None
    importlib.import_module("scipy.sparse.csgraph")  # the process's one-time import, not the map's cost

    configure_tables(min_cell_m)  # no plan or field of the office in memory
    started, cpu = time.perf_counter(), time.process_time()
    table = GeodesicTable(maps, min_cell_m)
    portals_s, portals_cpu_s = time.perf_counter() - started, time.process_time() - cpu
    portal_fields = table.fields_computed
    start_room = house.rooms()[0]
    world = World(house, Scenario.PARTIALLY_OBSERVED, start_room, house.object_types()[0])
    started = time.perf_counter()
    first = table.add_points(stand_points(world.observed, world.robot_node,
                                          world.observed.candidate_leaves(LeafRule.PAPER)))
    first_s = time.perf_counter() - started
    everything = stand_points(house.graph, None, house.graph.candidate_leaves(LeafRule.PAPER))
    sample = everything[:: max(1, len(everything) // OFFICE_SAMPLE_POINTS)][:OFFICE_SAMPLE_POINTS]
    started = time.perf_counter()
    sampled = table.add_points(sample)
    sample_s = time.perf_counter() - started
    per_field_s = sample_s / max(1, sampled)
    cells = sum(int(t.fields.free.sum()) for t in table.floors.values())
    return (f"{OFFICE_PRESET} seed {seed}: {len(maps.grids)} floors, {len(maps.portals)} portals, {cells} free cells "
            f"(merged {min_cell_m:g} m); portal table ({portal_fields} fields) {portals_s:.2f} s "
            f"(CPU {portals_cpu_s:.2f} s: less sensitive to a loaded host); first graph of a "
            f"partially observed episode: {first} fields {first_s:.2f} s; {per_field_s * MS_PER_S:.0f} ms per field "
            f"({sampled} sampled): all {len(everything)} stand points would take about "
            f"{per_field_s * len(everything):.0f} s")


@bad_input_guard("geodesics_benchmark")
def main(argv: Sequence[str] | None = None) -> int:
    parser = CliParser(prog="geodesics_benchmark", description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, default=default_dataset_dir(), help="data-set folder (house_*.json)")
    parser.add_argument("--houses", type=positive_int, default=10, help="tuning-split houses 0..N-1")
    parser.add_argument("--decisions", type=positive_int, default=DEFAULT_DECISIONS_PER_EPISODE,
                        help="decisions per episode at most")
    parser.add_argument("--rule", choices=("plus", "paper"), default="plus",
                        help="PROPHE-C+ Metric.GRID, or the paper's rule with grid_metric")
    parser.add_argument("--min-cell-m", type=float, default=MIN_CELL_M,
                        help="merged cell the fields are computed on (m; default geodesic_fields.MIN_CELL_M)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-office", action="store_true", help=f"skip the {OFFICE_PRESET} table build")
    parser.add_argument("--office-only", action="store_true", help=f"only the {OFFICE_PRESET} table build")
    args = parser.parse_args(argv)
    if args.office_only:
        if args.skip_office:
            parser.error("--office-only and --skip-office exclude each other")
        print(office_build(args.min_cell_m, args.seed), flush=True)
        return 0
    if not args.min_cell_m > 0:
        parser.error(f"--min-cell-m: {args.min_cell_m} must be > 0")
    if args.houses > 500:
        parser.error(f"--houses: {args.houses} reaches past the tuning split (houses 0..499)")
    logging.basicConfig(level=logging.WARNING)
    config = PlannerConfig(seed=args.seed)
    planner = _planner(args.rule, config)
    reference = _planner(args.rule, config, grid=False)
    _warm_up(planner, args.seed)
    _warm_up(reference, args.seed)
    houses = [load_dataset_house(args.dataset, i) for i in range(args.houses)]
    print(f"grid metric ({args.rule}), {args.houses} data-set houses, merged cells of {args.min_cell_m:g} m, "
          f"up to {args.decisions} decisions per episode", flush=True)
    for scenario in Scenario:
        plain = Timings()
        for k, house in enumerate(houses):
            run_house(house, scenario, reference, False, False, args.decisions, args.min_cell_m, args.seed + k, plain)
        _report(scenario.value, "reference (no grid)", plain)
        for mode, before, after in MODES:
            timings = Timings()
            for k, house in enumerate(houses):
                run_house(house, scenario, planner, before, after, args.decisions, args.min_cell_m, args.seed + k,
                          timings)
            _report(scenario.value, mode, timings)
    if not args.skip_office:
        print(office_build(args.min_cell_m, args.seed), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
