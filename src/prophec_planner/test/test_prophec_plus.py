"""PROPHE-C+: the vectorised exact search and sampled scoring against plain twins, the rule's
validation, a case whose optimum is known by hand, and the method plumbing."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from itertools import permutations
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from prophec_msgs_py.dataset import load_dataset_house
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_planner.baselines import GreedyPlanner
from prophec_planner.decision import SearchState
from prophec_planner.factory import make_planner
from prophec_planner.planner import CompletionBuilder, CompletionView
from prophec_planner.methods import METHODS, PlannerFamily, prior_for_method
from prophec_planner.priors import PriorKind, make_prior
from prophec_planner.prophec_plus import (
    MAX_SEQUENCES,
    Aggregate,
    Metric,
    Objective,
    PlusRule,
    PlusRuleError,
    ProphecPlusPlanner,
    Search,
    Tail,
    _terminal_set,
    exact_costs,
    sampled_costs,
    sequence_cost,
    sequence_plan,
)
from prophec_sim.world.generator import generate_house
from prophec_sim.world.household import World

DOOR = ((0.0, 0.0),)


class LabelPrior:
    """Logit by the leaf's own label (0 when not listed)."""

    kind = "fake"

    def __init__(self, table: Mapping[str, float]) -> None:
        self.table = dict(table)

    def logits(self, graph: SceneGraph, leaves: Sequence[str], target: str) -> np.ndarray:
        return np.array([self.table.get(graph.node(leaf).label, 0.0) for leaf in leaves])


def _views(house_name: str, scenario: Scenario, start: int, config: PlannerConfig, dataset_dir: Path,
           kind: PriorKind) -> tuple[CompletionView, ...]:
    kind_, number = house_name.split(":")
    house = generate_house(int(number)) if kind_ == "generated" else load_dataset_house(dataset_dir, int(number))
    rooms = house.rooms()
    world = World(house, scenario, rooms[start % len(rooms)], "laptop")
    link_model = default_link_model()
    builder = CompletionBuilder(make_prior(kind, link_model, config.similarity_scale), link_model)
    return builder.build(SearchState(world.observed, world.robot_node, "laptop"), config).views


def brute_force(view: CompletionView, horizon: int, shortlist: int, metric: Metric, tail: Tail,
                firsts: int) -> np.ndarray:
    """Every first point x every ordered choice of later steps among the shortlist, plainly."""
    count = view.belief.size
    size, rest = sequence_plan(count, horizon, shortlist, firsts)
    terminal = _terminal_set(view.belief, size)
    short = terminal[:size].tolist()
    best = []
    for first in range(firsts):
        costs = [sequence_cost(view, [first, *later], terminal, metric, tail)
                 for later in permutations([s for s in short if s != first], rest)]
        best.append(min(costs))
    return np.array(best)


houses = st.one_of(st.integers(0, 10_000).map(lambda s: f"generated:{s}"),
                   st.integers(0, 699).map(lambda i: f"dataset:{i}"))


@pytest.mark.dataset
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(house=houses, scenario=st.sampled_from(list(Scenario)), start=st.integers(0, 20),
       horizon=st.integers(1, 3), shortlist=st.integers(1, 6), metric=st.sampled_from(list(Metric)),
       tail=st.sampled_from(list(Tail)),
       seed=st.integers(0, 2**32), kind=st.sampled_from([PriorKind.DOMAIN, PriorKind.UNIFORM]))
def test_exact_search_equals_brute_force(dataset_dir: Path, house: str, scenario: Scenario, start: int, horizon: int,
                                         shortlist: int, metric: Metric, tail: Tail, seed: int,
                                         kind: PriorKind) -> None:
    config = PlannerConfig(hallucinations=1, trajectories=7, horizon=horizon, seed=seed)
    for view in _views(house, scenario, start, config, dataset_dir, kind):
        for firsts in (view.belief.size, int(view.executable.max()) + 1):  # all points, known candidates
            fast = exact_costs(view, horizon, shortlist, metric, tail, firsts)
            plain = brute_force(view, horizon, shortlist, metric, tail, firsts)
            np.testing.assert_allclose(fast, plain, rtol=1e-9, atol=1e-9)
        trajectories, costs = sampled_costs(view, horizon, metric, tail)
        terminal = _terminal_set(view.belief, 8)
        plain = [sequence_cost(view, row, terminal, metric, tail) for row in trajectories.tolist()]
        np.testing.assert_allclose(costs, plain, rtol=1e-9, atol=1e-9)


@given(points=st.integers(1, 3000), horizon=st.integers(1, 100), shortlist=st.integers(1, 32))
def test_sequence_plan_stays_within_budget(points: int, horizon: int, shortlist: int) -> None:
    size, rest = sequence_plan(points, horizon, shortlist)
    assert 1 <= size <= min(shortlist, points)
    assert 0 <= rest < size or (rest == 0 and size == 1)
    assert rest <= horizon - 1
    assert rest == 0 or points * math.perm(size, rest) <= MAX_SEQUENCES


def test_inconsistent_rules_are_refused() -> None:
    with pytest.raises(PlusRuleError, match="mean"):
        PlusRule(Objective.EXPECTED_TRAVEL, Search.SAMPLED, Aggregate.MEAN)
    with pytest.raises(PlusRuleError, match="exact"):
        PlusRule(Objective.PAPER, Search.EXACT, Aggregate.MODE)
    with pytest.raises(PlusRuleError, match="shortlist"):
        PlusRule(shortlist=0)


def line_graph() -> SceneGraph:
    """Robot room r at x=0; a desk 1 m away in r, a bed in room b 10 m away (all on one line)."""
    nodes = [
        Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)),
        Node("r", NodeClass.ROOM, "kitchen", (0.0, 0.0), explored=True, doorways=DOOR),
        Node("b", NodeClass.ROOM, "bedroom", (9.0, 0.0), explored=True, doorways=DOOR),
        Node("desk", NodeClass.FURNITURE, "desk", (1.0, 0.0)),
        Node("bed", NodeClass.FURNITURE, "bed", (10.0, 0.0)),
    ]
    edges = [Edge("house", "r", Relation.CONTAINS), Edge("house", "b", Relation.CONTAINS),
             Edge("r", "b", Relation.ADJACENT), Edge("r", "desk", Relation.CONTAINS), Edge("b", "bed", Relation.CONTAINS)]
    return SceneGraph(nodes, edges)


def test_expected_travel_checks_the_near_leaf_first_where_greedy_goes_far() -> None:
    """b(desk) = 0.4 at 1 m, b(bed) = 0.6 at 10 m (9 m apart in a straight line, 11 m through the
    room nodes). Ratio tail, straight lines (PROPHE-C+): desk first (1 + 0.6 * 9) / 1 = 6.4 m per
    unit of belief, bed first 10 + 0.4 * 9 = 13.6. Greedy tail, graph metric, exact search: desk
    first 1 + 0.6 * 11 = 7.6 m, bed first 10 + 0.4 * 11 = 14.4 m. Greedy goes to the bed."""
    prior = LabelPrior({"desk": math.log(0.4), "bed": math.log(0.6)})
    config = PlannerConfig(seed=1)
    state = SearchState(line_graph(), "r", "laptop")
    link_model = default_link_model()
    plus = ProphecPlusPlanner(Method.PROPHEC_PLUS_DOMAIN, config, prior, link_model).decide(state)
    assert plus.leaf == "desk"
    assert plus.best_values == pytest.approx((-6.4,) * config.hallucinations)
    exact_rule = PlusRule(Objective.EXPECTED_TRAVEL, Search.EXACT, Aggregate.MEAN, metric=Metric.GRAPH, tail=Tail.GREEDY)
    exact = ProphecPlusPlanner(Method.PROPHEC_PLUS_DOMAIN, config, prior, link_model, exact_rule).decide(state)
    assert exact.leaf == "desk"
    assert exact.best_values == pytest.approx((-7.6,) * config.hallucinations)
    assert GreedyPlanner(Method.GREEDY_DOMAIN, config, prior).decide(state).leaf == "bed"


def test_plus_methods_are_planners_everywhere() -> None:
    plus = {m for m, spec in METHODS.items() if spec.planner is PlannerFamily.PROPHEC_PLUS}
    assert plus == {Method.PROPHEC_PLUS_SM, Method.PROPHEC_PLUS_GLOVE, Method.PROPHEC_PLUS_MINILM, Method.PROPHEC_PLUS_DOMAIN,
                    Method.PROPHEC_PLUS_EXP_SM, Method.PROPHEC_PLUS_EXP_GLOVE, Method.PROPHEC_PLUS_EXP_MINILM,
                    Method.PROPHEC_PLUS_EXP_UNIFORM}
    assert prior_for_method(Method.PROPHEC_PLUS_DOMAIN) is PriorKind.DOMAIN
    assert prior_for_method(Method.PROPHEC_PLUS_SM) is PriorKind.SPACY_SM
    house = generate_house(4)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
    state = SearchState(world.observed, world.robot_node, "laptop")
    first = make_planner(Method.PROPHEC_PLUS_DOMAIN, PlannerConfig(seed=5))
    assert isinstance(first, ProphecPlusPlanner) and first.method is Method.PROPHEC_PLUS_DOMAIN
    decision = first.decide(state)
    assert decision.leaf in world.observed.candidate_leaves()
    assert sum(decision.belief.values()) == pytest.approx(1.0)
    again = make_planner(Method.PROPHEC_PLUS_DOMAIN, PlannerConfig(seed=5)).decide(state)
    assert decision.same_choice(again)


def test_plus_episode_through_the_runner_is_found_and_repeatable() -> None:
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode

    house = generate_house(4)
    problem = Problem(house.rooms()[0], "laptop", Scenario.PARTIALLY_OBSERVED)
    a = run_episode(house, problem, Method.PROPHEC_PLUS_DOMAIN, PlannerConfig(seed=2))
    b = run_episode(house, problem, Method.PROPHEC_PLUS_DOMAIN, PlannerConfig(seed=2))
    assert a.found, a.reason
    assert a.leaves_visited == b.leaves_visited
