"""Planning-time benchmark of PROPHE-C: milliseconds per decision, median and 95th percentile.

Episodes run through ``prophec_sim.world.household.World`` (the robot checks each chosen leaf, the observed
graph grows as in a real search) on data-set houses in both scenarios and on synthetic large
buildings generated here with a fixed seed (grids of rooms joined by doorways, furniture in near
cliques, as in the data set). Decisions are timed with the prior already loaded and warmed (one
untimed decision first), which is what an episode runner sees after its first decision. Targets
with the paper's parameters (g=10, m=50, n=3): median < 5 ms on data-set houses, < 50 ms at about
36 rooms / 150 furniture, < 250 ms at 100 rooms / 2,000 leaves.

Before planning it prints the prior's load time (import, load and self-check of a language model)
and the resident memory it added.

Run: ``python -m prophec_sim.episode.planner_benchmark [--dataset DIR] [--prior minilm] [--decisions 200]``.
"""

from __future__ import annotations

import logging
import math
import resource
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from prophec_msgs_py.cli_errors import CliParser, bad_input_guard, positive_int
from prophec_msgs_py.house import House
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import HallucinationModel, Method, PlannerConfig, Scenario
from prophec_msgs_py.statistics import dataset_link_model
from prophec_msgs_py.dataset import default_dataset_dir
from prophec_planner.decision import NoCandidateLeaves, SearchPlanner, SearchState
from prophec_planner.experience.prior import ExperiencePrior
from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.methods import PlannerFamily, methods_with_prior
from prophec_planner.planner import ProphecPlanner
from prophec_planner.priors import Prior, PriorKind, make_prior
from prophec_planner.prophec_plus import ProphecPlusPlanner

LOG = logging.getLogger(__name__)

#: Where the shared data set lives on the development machines.
DEFAULT_DATASET_DIR = default_dataset_dir()
#: Distance between neighbouring room centres of a synthetic building (metres; data set: ~6.8 m).
SYNTHETIC_ROOM_SPACING_M = 6.5
#: Furniture of a synthetic room lies within this distance of the room centre (metres).
SYNTHETIC_FURNITURE_RADIUS_M = 2.8
#: Share of extra doorways (beyond a spanning tree) between neighbouring synthetic rooms.
SYNTHETIC_EXTRA_DOOR_SHARE = 0.3
#: Objects per synthetic furniture piece (so targets exist; they are never planned over).
SYNTHETIC_OBJECTS_PER_FURNITURE = 1
#: Fixed seed of the synthetic buildings.
SYNTHETIC_SEED = 20230

#: The method label of the uniform prior's runs (no PROPHE-C method uses it), per rule.
UNIFORM_METHOD = {"prophec": Method.PROPHEC_DOMAIN, "plus": Method.PROPHEC_PLUS_DOMAIN}


@dataclass
class Timings:
    name: str
    times_s: list[float]
    leaves: list[int]

    def row(self) -> str:
        if not self.times_s:
            return f"{self.name:<44} (no decisions)"
        ms = np.array(self.times_s) * 1e3
        return (
            f"{self.name:<44} n={ms.size:<5d} median {np.median(ms):8.2f} ms   p95 {np.percentile(ms, 95):8.2f} ms"
            f"   max {ms.max():8.2f} ms   leaves median {int(np.median(self.leaves))}"
        )


def synthetic_building(rooms: int, furniture: int, link_model: LinkModel, seed: int = SYNTHETIC_SEED) -> House:
    """A grid of ``rooms`` rooms (spanning tree of doorways plus extra ones) with ``furniture`` pieces."""
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(rooms))
    cells = [(i // side, i % side) for i in range(rooms)]
    room_types = list(link_model.room_type)
    type_p = np.array([link_model.room_type[t] for t in room_types])
    nodes = [Node("building", NodeClass.BUILDING, "house", (0.0, 0.0))]
    edges: list[Edge] = []
    room_ids = []
    for i, (r, c) in enumerate(cells):
        rid = f"room{i}"
        room_ids.append(rid)
        label = room_types[int(rng.choice(len(room_types), p=type_p))]
        centre = (c * SYNTHETIC_ROOM_SPACING_M, r * SYNTHETIC_ROOM_SPACING_M)
        half = SYNTHETIC_ROOM_SPACING_M / 2 - 0.2
        contour = tuple((centre[0] + dx, centre[1] + dy) for dx, dy in ((-half, -half), (half, -half), (half, half), (-half, half)))
        nodes.append(Node(rid, NodeClass.ROOM, label, centre, contour=contour, doorways=(centre,)))
        edges.append(Edge("building", rid, Relation.CONTAINS))
    index = {cell: i for i, cell in enumerate(cells)}
    neighbours = [(index[a], index[b]) for a in cells for b in ((a[0] + 1, a[1]), (a[0], a[1] + 1)) if b in index]
    order = rng.permutation(len(neighbours))
    parent = list(range(rooms))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for k in order.tolist():
        a, b = neighbours[k]
        ra, rb = find(a), find(b)
        if ra != rb or rng.random() < SYNTHETIC_EXTRA_DOOR_SHARE:
            parent[ra] = rb
            edges.append(Edge(room_ids[a], room_ids[b], Relation.ADJACENT))
    counts = np.full(rooms, furniture // rooms)
    counts[: furniture % rooms] += 1
    object_types = link_model.object_types
    for i, rid in enumerate(room_ids):
        label = nodes[i + 1].label
        row = link_model.furniture_given_room.get(label) or {"table": 1.0}
        kinds, p = list(row), np.array(list(row.values()))
        members = []
        for j in range(int(counts[i])):
            fid = f"{rid}_f{j}"
            radius = SYNTHETIC_FURNITURE_RADIUS_M * math.sqrt(rng.random())
            angle = 2 * math.pi * rng.random()
            centre = nodes[i + 1].position
            position = (centre[0] + radius * math.cos(angle), centre[1] + radius * math.sin(angle))
            nodes.append(Node(fid, NodeClass.FURNITURE, kinds[int(rng.choice(len(kinds), p=p / p.sum()))], position))
            edges.append(Edge(rid, fid, Relation.CONTAINS))
            members.append(fid)
            for k in range(SYNTHETIC_OBJECTS_PER_FURNITURE):
                oid = f"{fid}_o{k}"
                nodes.append(Node(oid, NodeClass.OBJECT, object_types[int(rng.integers(len(object_types)))], position))
                edges.append(Edge(fid, oid, Relation.CONTAINS))
        edges.extend(Edge(a, b, Relation.NEAR) for x, a in enumerate(members) for b in members[x + 1 :])
    grid = OccupancyGrid(np.zeros((1, 1), dtype=bool), 1.0)
    return House(f"synthetic_{rooms}r_{furniture}f", SceneGraph(nodes, edges), grid, f"benchmark:seed={seed}")


def episodes(
    houses: Iterator[House], scenario: Scenario, planner_factory, decisions: int, seed: int, name: str,
    max_per_episode: int | None = None, with_maps: bool = False,
) -> Timings:
    """Run episodes until ``decisions`` decisions were timed (the first of each planner is a warm-up).
    ``with_maps``: each state carries the house's floor plans (``SearchState.maps``)."""
    from prophec_sim.episode.runner import planner_maps
    from prophec_sim.world.household import World

    timings = Timings(name, [], [])
    rng = np.random.default_rng(seed)
    for house in houses:
        rooms = house.rooms()
        objects = house.object_types()
        if not rooms or not objects:
            continue
        start = rooms[int(rng.integers(len(rooms)))]
        target = objects[int(rng.integers(len(objects)))]
        world = World(house, scenario, start, target)
        planner = planner_factory()
        maps = planner_maps(house) if with_maps else None
        tried: set[str] = set()
        warm = True
        index = 0
        while not world.found and (max_per_episode is None or index < max_per_episode):
            state = SearchState(world.observed, world.robot_node, target, frozenset(tried), index, maps)
            try:
                decision = planner.decide(state)
            except NoCandidateLeaves:
                break
            if warm:
                warm = False  # first decision: scoring vocabularies, building caches
            else:
                timings.times_s.append(decision.planning_time_s)
                timings.leaves.append(len(decision.belief))
            world.check(decision.leaf)
            tried.add(decision.leaf)
            index += 1
            if len(timings.times_s) >= decisions:
                return timings
    return timings


def dataset_houses(directory: Path, limit: int) -> Iterator[House]:
    from prophec_msgs_py.dataset import list_houses, load_house

    for k, path in enumerate(list_houses(directory)):
        if k >= limit:
            return
        yield load_house(path, dataset_dir=directory)


def repeat(house: House) -> Iterator[House]:
    while True:
        yield house


def rss_mb() -> tuple[float, float]:
    """(current RSS from psutil, peak RSS from getrusage), MiB."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    try:
        import psutil

        current = psutil.Process().memory_info().rss / 2**20
    except ImportError:
        current = float("nan")
    return current, peak


def load_prior(kind: str, link_model: LinkModel, config: PlannerConfig) -> Prior:
    """The prior with its model loaded and self-checked (one logits call on a one-room graph)."""
    prior = make_prior(kind, link_model, config.similarity_scale)
    graph = SceneGraph(
        [Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)), Node("kitchen0", NodeClass.ROOM, "kitchen", (1.0, 1.0))],
        [Edge("house", "kitchen0", Relation.CONTAINS)],
    )
    prior.logits(graph, ["kitchen0"], link_model.object_types[0])
    return prior


@bad_input_guard("planner_benchmark")
def main(argv: Sequence[str] | None = None) -> int:
    parser = CliParser(prog="planner_benchmark", description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, default=DEFAULT_DATASET_DIR, help="data-set folder (house_*.json)")
    parser.add_argument("--prior", choices=[k.value for k in PriorKind], default="domain")
    parser.add_argument("--decisions", type=positive_int, default=200, help="timed decisions per configuration")
    parser.add_argument("--houses", type=positive_int, default=200, help="data-set houses to draw episodes from, at most")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-large", action="store_true", help="skip the 100-room building")
    parser.add_argument("--rule", choices=("prophec", "plus"), default="prophec",
                        help="the paper's PROPHE-C or PROPHE-C+ (prophec_plus_*)")
    parser.add_argument("--hallucination-model", choices=[m.value for m in HallucinationModel],
                        default=PlannerConfig().hallucination_model.value,
                        help="PlannerConfig.hallucination_model (fitted: uses --link-model dataset's completion tables)")
    parser.add_argument("--link-model", choices=("household", "dataset"), default="household",
                        help="household: the hand-written tables (default); dataset: the model fitted on the tuning split")
    parser.add_argument("--experience-store", type=Path, default=None,
                        help="wrap the prior in an experience prior over this store (read-only; e.g. one written by "
                             "prophec_fit_experience --save-store): the prophec_exp / prophec_plus_exp methods")
    parser.add_argument("--maps", action="store_true",
                        help="give every decision the house's occupancy grid (SearchState.maps)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    link_model = default_link_model() if args.link_model == "household" else dataset_link_model()
    config = PlannerConfig(seed=args.seed, hallucination_model=HallucinationModel(args.hallucination_model))
    rss_before, _ = rss_mb()
    loading = time.perf_counter()
    prior = load_prior(args.prior, link_model, config)
    store = None if args.experience_store is None else open_store(args.experience_store, read_only=True)
    if store is not None:
        prior = ExperiencePrior(prior, store, config.temperature)
    load_s = time.perf_counter() - loading
    rss_after, _ = rss_mb()
    family = PlannerFamily.PROPHEC if args.rule == "prophec" else PlannerFamily.PROPHEC_PLUS
    methods = methods_with_prior(args.prior, family, experience=args.experience_store is not None)
    method = methods[0] if methods else UNIFORM_METHOD[args.rule]

    def factory() -> SearchPlanner:
        if args.rule == "plus":
            return ProphecPlusPlanner(method, config, prior, link_model)
        return ProphecPlanner(method, config, prior, link_model)

    context = getattr(getattr(prior, "base", prior), "context", None)  # an experience prior's base prior's
    title = "PROPHE-C" if args.rule == "prophec" else "PROPHE-C+"
    print(f"{title} planning time, prior={args.prior}{f' (context {context.value})' if context else ''}"
          f"{' + experience' if store is not None else ''}, "
          f"g={config.hallucinations} m={config.trajectories} n={config.horizon} eta={config.eta_per_m}/m, "
          f"hallucination {config.hallucination_model.value}, link model {args.link_model}"
          f"{', maps' if args.maps else ''}")
    if store is not None:
        info = store.info()
        print(f"experience store {args.experience_store}: {info.finished_episodes} episodes, {info.checks} checks")
    print(f"prior {args.prior}: loaded in {load_s:.2f} s, resident memory +{rss_after - rss_before:.0f} MiB "
          f"({rss_before:.0f} -> {rss_after:.0f} MiB)", flush=True)
    started = time.perf_counter()
    results: list[Timings] = []
    if (args.dataset / "house_0000.json").is_file():
        for scenario in Scenario:
            houses = dataset_houses(args.dataset, args.houses)
            results.append(episodes(houses, scenario, factory, args.decisions, args.seed, f"data set, {scenario.value}",
                                    with_maps=args.maps))
            print(results[-1].row(), flush=True)
    else:
        print(f"no data set at {args.dataset}: skipping data-set houses")
    sizes = [(36, 150)] + ([] if args.skip_large else [(100, 2000)])
    for rooms, furniture in sizes:
        house = synthetic_building(rooms, furniture, link_model)
        budget = args.decisions if rooms < 100 else max(10, args.decisions // 5)
        for scenario in Scenario:
            name = f"synthetic {rooms} rooms/{furniture} furniture, {scenario.value}"
            results.append(
                episodes(repeat(house), scenario, factory, budget, args.seed, name, max_per_episode=budget + 1)
            )
            print(results[-1].row(), flush=True)
    current, peak = rss_mb()
    print(f"RSS now {current:.0f} MiB, peak {peak:.0f} MiB; wall time {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
