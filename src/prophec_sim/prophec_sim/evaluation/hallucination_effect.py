"""Where hallucination changes a decision: the first decision of each problem under each
``HallucinationModel``, per method (partially observed start).

Printed per (method, model): the share of first decisions that go to a frontier room (a neighbour
whose contents are unknown), the mean belief mass the decision credits to frontier rooms, the mass
on the frontier room that truly holds the target (over problems where one does), the mass on the
start room's known furniture (all problems, and those whose target lies on it), and how often the
first decision differs from the ``off`` model's. Why the first
decision: it is the one made with the least known, where a completion has the most to add.

With ``--runs OFF_DIR OTHER_DIR`` (two ``prophec_evaluate`` output folders over the same problems,
e.g. ``--hallucination-model off`` and ``fitted``) it prints instead the paired difference in A*
metres (other - off) per method, split by where the target's nearest true container lies at the
start: the start room (its furniture is known), a frontier room (known, contents unseen) or a room
not yet known.

``python -m prophec_sim.evaluation.hallucination_effect --dataset DIR [--split tuning] [--problems 100]``
``python -m prophec_sim.evaluation.hallucination_effect --dataset DIR --split test --runs OFF_DIR FITTED_DIR``
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from prophec_msgs_py.cli_errors import CliParser, report_bad_input
from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import HallucinationModel, Method, PlannerConfig, Scenario

from prophec_sim.evaluation.problems import EvaluationError, HouseSource, sample_problems, target_containers

DEFAULT_METHODS = (Method.PROPHEC_DOMAIN, Method.PROPHEC_MINILM)
#: Models compared on the data-set houses: ``fitted_floors`` is ``fitted`` on a floor-less house.
EFFECT_MODELS = (HallucinationModel.OFF, HallucinationModel.INDEPENDENT, HallucinationModel.FITTED)


def run(source: HouseSource, problems: int, seed: int, methods: Sequence[Method]) -> str:
    from prophec_planner.decision import SearchState
    from prophec_planner.factory import make_planner
    from prophec_planner.methods import prior_for_method
    from prophec_planner.priors import make_prior

    from prophec_sim.episode.runner import planner_maps
    from prophec_sim.world.household import World

    link = source.link_model()
    specs = sample_problems(source, problems, seed)
    lines = ["| method | model | first decision to a frontier room | belief on frontier rooms | belief on the "
             "frontier room holding the target (n) | belief on the start room's furniture | the same, target there (n) "
             "| first decision differs from off |", "|---|---|---|---|---|---|---|---|"]
    for method in methods:
        prior = make_prior(prior_for_method(method), link, PlannerConfig().similarity_scale)
        rows: dict[HallucinationModel, list[tuple[bool, float, float | None, str, float, float | None]]] = {
            m: [] for m in EFFECT_MODELS}
        for spec in specs:
            house = source.load(spec.house_ref)
            world = World(house, Scenario.PARTIALLY_OBSERVED, spec.start_room, spec.target)
            graph = world.observed
            frontier = {n.id for n in graph.of_class(NodeClass.ROOM) if graph.is_frontier_room(n.id)}
            truth_rooms = {house.graph.room_of(c) or c for c in target_containers(house.graph, spec.target)}
            holding = frontier & truth_rooms
            start_furniture = [c for c in graph.children(spec.start_room)
                               if graph.node(c).node_class is NodeClass.FURNITURE]
            target_at_start = spec.start_room in truth_rooms
            state = SearchState(graph, world.robot_node, spec.target, frozenset(world.checked), 0, planner_maps(house))
            for model in EFFECT_MODELS:
                config = PlannerConfig(hallucination_model=model, seed=spec.seed)  # the problem's planner seed
                decision = make_planner(method, config, link, prior).decide(state)
                mass = sum(decision.belief.get(f, 0.0) for f in frontier)
                on_truth = sum(decision.belief.get(f, 0.0) for f in holding) if holding else None
                at_start = sum(decision.belief.get(f, 0.0) for f in start_furniture)
                rows[model].append((decision.leaf in frontier, mass, on_truth, decision.leaf, at_start,
                                    at_start if target_at_start else None))
        for model in EFFECT_MODELS:
            r = rows[model]
            truth = [x[2] for x in r if x[2] is not None]
            there = [x[5] for x in r if x[5] is not None]
            differs = np.mean([a[3] != b[3] for a, b in zip(r, rows[HallucinationModel.OFF])])
            lines.append(f"| {method.value} | {model.value} | {np.mean([x[0] for x in r]):.3f} | "
                         f"{np.mean([x[1] for x in r]):.3f} | {np.mean(truth) if truth else float('nan'):.3f} "
                         f"({len(truth)}) | {np.mean([x[4] for x in r]):.3f} | "
                         f"{np.mean(there) if there else float('nan'):.3f} ({len(there)}) | {differs:.3f} |")
    return "\n".join(lines) + "\n"


def where_target_lies(source: HouseSource, spec) -> str:
    """``start``, ``frontier`` or ``unseen``: the room of the target's nearest true container (straight line)."""
    import math

    from prophec_sim.world.household import World

    house = source.load(spec.house_ref)
    world = World(house, Scenario.PARTIALLY_OBSERVED, spec.start_room, spec.target)
    graph = world.observed
    robot = house.graph.node(spec.start_room).position
    containers = target_containers(house.graph, spec.target)
    nearest = min(containers, key=lambda c: math.dist(robot, house.graph.node(c).position))
    room = house.graph.room_of(nearest) or nearest
    if room == spec.start_room:
        return "start"
    return "frontier" if room in graph.nodes else "unseen"


def split_by_target_room(source: HouseSource, seed: int, off_dir: Path, other_dir: Path) -> str:
    from prophec_sim.evaluation.bootstrap import bootstrap_mean
    from prophec_sim.evaluation.setting_comparison import load_run

    off, other = load_run(off_dir), load_run(other_dir)
    specs = {s.problem_id: s for s in sample_problems(source, len({r["problem_id"] for r in off.rows}), seed)}
    where = {pid: where_target_lies(source, spec) for pid, spec in specs.items()}

    def metres(rows) -> dict[tuple[str, str], float]:
        return {(r["method"], r["problem_id"]): float(r["astar_m"]) for r in rows
                if r["scenario"] == Scenario.PARTIALLY_OBSERVED.value and r["found"] == "1"}

    a, b = metres(off.rows), metres(other.rows)
    methods = sorted({m for m, _ in a})
    groups = ("start", "frontier", "unseen")
    counts = {g: sum(1 for w in where.values() if w == g) for g in groups}
    lines = ["| method | " + " | ".join(f"target in {g} room (n={counts[g]})" for g in groups) + " |",
             "|---|" + "---|" * len(groups)]
    rng = np.random.default_rng(seed)
    for method in methods:
        cells = []
        for g in groups:
            diff = [b[(method, p)] - a[(method, p)] for p in specs if where[p] == g and (method, p) in a and (method, p) in b]
            cells.append(bootstrap_mean(np.array(diff), rng).text(1))
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    from prophec_msgs_py.dataset import Split

    parser = CliParser(prog="hallucination_effect", description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--split", choices=[s.value for s in Split], default=Split.TUNING.value)
    parser.add_argument("--problems", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--methods", default=",".join(m.value for m in DEFAULT_METHODS))
    parser.add_argument("--runs", nargs=2, type=Path, default=None, metavar=("OFF_DIR", "OTHER_DIR"),
                        help="paired metres (OTHER - OFF) by where the target lies (module doc)")
    args = parser.parse_args(argv)
    try:
        methods = [Method(m.strip()) for m in args.methods.split(",") if m.strip()]
        if not args.dataset.is_dir():
            raise EvaluationError(f"--dataset: {args.dataset} is not a folder")
        if args.problems < 1:
            raise EvaluationError("--problems must be >= 1")
        source = HouseSource(args.dataset, split=args.split)
        if args.runs is not None:
            text = split_by_target_room(source, args.seed, *args.runs)
        else:
            text = run(source, args.problems, args.seed, methods)
    except (EvaluationError, ValueError, OSError) as err:
        return report_bad_input("hallucination_effect", err)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
