"""The fast PROPHE-C planner against its readable twin (``reference_planner``), on the same draws.

Property tests (hypothesis) over generated and data-set houses, both scenarios, states a few checks
into an episode and random valid ``PlannerConfig``s: per completion equal beliefs, equal sampled
trajectories, equal values, the same best trajectory, and the same decision. Priors that need no
language model (domain, uniform) carry the bulk; a few cases use the spaCy small model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from prophec_msgs_py.dataset import load_dataset_house
from prophec_msgs_py.house import House
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import HallucinationModel, Method, PlannerConfig, Scenario
from prophec_msgs_py.statistics import dataset_link_model
from prophec_planner.decision import SearchState
from prophec_planner.experience.prior import ExperiencePrior
from prophec_planner.experience.recorder import checks_of_graph
from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.experience.store import ExperienceStore
from prophec_planner.planner import DecisionTrace, ProphecPlanner
from prophec_planner.planner_maps import PlannerMaps
from prophec_planner.priors import Prior, PriorKind, UniformPrior, make_prior
from prophec_planner.reference_planner import ReferencePlanner, ReferenceTrace
from prophec_planner.rollout import MIN_REMAINING_MASS
from prophec_sim.world.generator import generate_house
from prophec_sim.world.household import World

#: Relative and absolute tolerance of beliefs and values (metres enter through two Dijkstra runs
#: over differently built graphs, so the last bits differ).
REL_TOL = 1e-9
ABS_TOL = 1e-9
#: Rounding of a belief computed two ways (softmax over differently ordered sums), absolute.
BELIEF_ROUNDING = 1e-15
#: Data-set houses the properties draw from (the whole data set: a test, not tuning).
DATASET_HOUSES = 700
#: Checks made before the decision under test (states deeper into an episode).
MAX_STEPS = 4
TARGETS = ("laptop", "milk", "book", "toothbrush", "plate", "wrench")


@dataclass(frozen=True)
class Case:
    house: str  # "generated:<seed>" or "dataset:<index>"
    scenario: Scenario
    start: int  # index into the house's rooms
    target: str
    steps: int
    step_seed: int
    config: PlannerConfig


@lru_cache(maxsize=64)
def _house(name: str, dataset_dir: Path) -> House:
    kind, number = name.split(":")
    if kind == "generated":
        return generate_house(int(number))
    return load_dataset_house(dataset_dir, int(number))


def _state(case: Case, dataset_dir: Path) -> SearchState | None:
    """The state after ``case.steps`` random checks, or None when the episode ended before."""
    house = _house(case.house, dataset_dir)
    rooms = house.rooms()
    world = World(house, case.scenario, rooms[case.start % len(rooms)], case.target)
    rng = np.random.default_rng(case.step_seed)
    for _ in range(case.steps):
        if world.found or world.exhausted:
            return None
        leaves = [c for c in world.observed.candidate_leaves() if c not in world.checked]
        world.check(leaves[int(rng.integers(len(leaves)))])
    if world.found or world.exhausted:
        return None
    return SearchState(world.observed, world.robot_node, case.target, frozenset(world.checked), case.steps)


configs = st.builds(
    PlannerConfig,
    horizon=st.integers(1, 5),
    trajectories=st.integers(1, 25),
    hallucinations=st.integers(1, 5),
    eta_per_m=st.floats(0.0, 0.2),
    temperature=st.floats(0.25, 4.0),
    similarity_scale=st.floats(0.0, 20.0),
    max_rooms=st.integers(1, 14),
    max_furniture_per_room=st.integers(0, 9),
    seed=st.integers(0, 2**32),
)
houses = st.one_of(
    st.integers(0, 10_000).map(lambda s: f"generated:{s}"),
    st.integers(0, DATASET_HOUSES - 1).map(lambda i: f"dataset:{i}"),
)
cases = st.builds(
    Case,
    house=houses,
    scenario=st.sampled_from(list(Scenario)),
    start=st.integers(0, 20),
    target=st.sampled_from(TARGETS),
    steps=st.integers(0, MAX_STEPS),
    step_seed=st.integers(0, 2**32),
    config=configs,
)

#: A hard case: house_0000 partially observed, no hallucinated furniture, no extra rooms.
CRASH_CASE = Case("dataset:0", Scenario.PARTIALLY_OBSERVED, 0, "laptop", 0, 0,
                  PlannerConfig(max_furniture_per_room=0, max_rooms=1))


def _planners(kind: PriorKind, config: PlannerConfig, link_model: LinkModel | None = None,
              prior: Prior | None = None) -> tuple[ProphecPlanner, ReferencePlanner]:
    link_model = default_link_model() if link_model is None else link_model
    prior = make_prior(kind, link_model, config.similarity_scale) if prior is None else prior
    return (ProphecPlanner(Method.PROPHEC_DOMAIN, config, prior, link_model),
            ReferencePlanner(Method.PROPHEC_DOMAIN, config, prior, link_model))


def _close(a: float, b: float) -> bool:
    return a == b or math.isclose(a, b, rel_tol=REL_TOL, abs_tol=ABS_TOL)


def assert_same(fast: DecisionTrace, slow: ReferenceTrace) -> None:
    """Equal beliefs, trajectories, values and choices; where two trajectories' values are equal up
    to rounding, either may be the best (and then the decision is only checked for validity)."""
    assert fast.candidates == slow.candidates
    assert len(fast.completions) == len(slow.completions)
    near_tie = False
    for i, (f, s) in enumerate(zip(fast.completions, slow.completions)):
        np.testing.assert_allclose(f.belief, s.belief, rtol=REL_TOL, atol=1e-15, err_msg=f"belief, completion {i}")
        assert [fast.candidates[a] for a in f.executable] == list(s.anchors), f"anchors, completion {i}"
        assert [tuple(t) for t in f.trajectories.tolist()] == list(s.trajectories), f"trajectories, completion {i}"
        tolerances = []
        for j, (fv, sv) in enumerate(zip(f.values.tolist(), s.values)):
            # b_k / (1 - mass before k) amplifies rounding of the beliefs by 1 / (1 - mass before k)
            remaining = 1.0 - np.concatenate([[0.0], np.cumsum([s.belief[a] for a in s.trajectories[j]])[:-1]])
            amplification = 1.0 / max(float(remaining.min()), MIN_REMAINING_MASS)
            tolerance = max(ABS_TOL + BELIEF_ROUNDING * amplification, REL_TOL * abs(sv))
            tolerances.append(tolerance)
            assert fv == sv or abs(fv - sv) <= tolerance, f"value of trajectory {j}, completion {i}: fast {fv} reference {sv}"
        top = s.values[s.best]
        slack = 2.0 * max(tolerances)

        def tied_with_top(v: float) -> bool:
            return v == top or abs(v - top) <= slack

        if f.best != s.best:
            assert tied_with_top(s.values[f.best]), f"best trajectory, completion {i}"
            near_tie = True
        tied = {s.trajectories[j][0] for j, v in enumerate(s.values) if tied_with_top(v) and v != top}
        near_tie = near_tie or len(tied) > 0 or slack > 1e-6
    summed: dict[str, float] = {}
    for leaf, value in zip(slow.decision.first_actions, slow.decision.best_values):
        summed[leaf] = summed.get(leaf, 0.0) + value
    sums = sorted(summed.values(), reverse=True)
    near_tie = near_tie or any(_close(a, b) and a != b for a, b in zip(sums, sums[1:]))
    if not near_tie:
        assert fast.decision.first_actions == slow.decision.first_actions
        assert fast.decision.leaf == slow.decision.leaf
    assert fast.decision.leaf in fast.candidates
    assert fast.decision.seed == slow.decision.seed
    for leaf in fast.candidates:
        assert _close(fast.decision.belief[leaf], slow.decision.belief[leaf]), f"mean belief of {leaf}"


def _check(case: Case, kind: PriorKind, dataset_dir: Path, link_model: LinkModel | None = None,
           prior: Prior | None = None) -> None:
    state = _state(case, dataset_dir)
    if state is None:
        return
    fast, slow = _planners(kind, case.config, link_model, prior)
    assert_same(fast.plan(state), slow.plan(state))


@lru_cache(maxsize=1)
def _experience_store(dataset_dir: Path) -> ExperienceStore:
    """Every container of data-set houses 100..119 checked once (their truth), one episode each."""
    store = open_store(None)
    for number in range(100, 120):
        house = load_dataset_house(dataset_dir, number)
        seq = store.begin_episode(f"truth-{number}", house.id, "anything", 0.0)
        for node in house.graph.nodes.values():
            if node.is_container:
                entry, check = checks_of_graph(house.graph, node.id, 0.0)
                if entry is not None:
                    store.record_room(seq, entry)
                store.record_check(seq, check)
        store.finish_episode(seq, "found", 0.0)
    return store


@pytest.mark.dataset
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=cases)
def test_fast_planner_equals_reference_on_an_experience_prior(dataset_dir: Path, case: Case) -> None:
    """The scorer's cached context logits (and the vocabulary graph's) equal the prior's own logits
    on every completed graph: the counts part of the experience prior depends on a leaf's key only."""
    prior = ExperiencePrior(UniformPrior(), _experience_store(dataset_dir), case.config.temperature)
    _check(case, PriorKind.UNIFORM, dataset_dir, prior=prior)


@pytest.mark.dataset
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=cases, model=st.sampled_from(list(HallucinationModel)))
def test_fast_planner_equals_reference_under_every_hallucination_model(
    dataset_dir: Path, case: Case, model: HallucinationModel
) -> None:
    """Same decisions under ``off``, ``independent`` and ``fitted`` with the data set's fitted model."""
    case = replace(case, config=replace(case.config, hallucination_model=model))
    _check(case, PriorKind.DOMAIN, dataset_dir, dataset_link_model())


@pytest.mark.dataset
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=cases, kind=st.sampled_from([PriorKind.DOMAIN, PriorKind.UNIFORM]))
@example(case=CRASH_CASE, kind=PriorKind.DOMAIN)
def test_fast_planner_equals_reference(dataset_dir: Path, case: Case, kind: PriorKind) -> None:
    _check(case, kind, dataset_dir)


@pytest.mark.dataset
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=cases)
def test_fast_planner_equals_reference_spacy_sm(dataset_dir: Path, case: Case) -> None:
    _check(case, PriorKind.SPACY_SM, dataset_dir)


@pytest.mark.dataset
def test_two_frontier_rooms_and_an_empty_completion_plan_alike(dataset_dir: Path) -> None:
    """Two frontier rooms and a completion that adds nothing: the plain point set covers the frontier slots."""
    state = _state(CRASH_CASE, dataset_dir)
    assert state is not None
    fast, slow = _planners(PriorKind.DOMAIN, CRASH_CASE.config)
    trace = fast.plan(state)
    assert all(c.executable.size == len(trace.candidates) for c in trace.completions), "nothing hallucinated"
    assert_same(trace, slow.plan(state))


@pytest.mark.dataset
def test_unknown_frontier_room_types_at_max_rooms(dataset_dir: Path) -> None:
    """The crash's other road: frontier rooms the link model does not know, house at ``max_rooms``."""
    house = _house("dataset:0", dataset_dir)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
    observed = world.observed
    frontier = [n.id for n in observed if n.node_class is NodeClass.ROOM and not n.explored]
    assert len(frontier) >= 2
    renamed = observed.with_changes(
        [replace(observed.node(nid), label=f"unknown_room_type_{i}") for i, nid in enumerate(frontier)]
    )
    rooms = sum(1 for n in renamed if n.node_class is NodeClass.ROOM)
    config = PlannerConfig(max_rooms=rooms)
    state = SearchState(renamed, world.robot_node, "laptop")
    fast, slow = _planners(PriorKind.DOMAIN, config)
    assert_same(fast.plan(state), slow.plan(state))


@pytest.mark.dataset
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=cases)
def test_fast_planner_equals_reference_on_the_house_map(dataset_dir: Path, case: Case) -> None:
    """With ``SearchState.maps`` both planners draw the same map-placed fitted completions."""
    case = replace(case, config=replace(case.config, hallucination_model=HallucinationModel.FITTED))
    state = _state(case, dataset_dir)
    if state is None:
        return
    state = replace(state, maps=PlannerMaps.from_house(_house(case.house, dataset_dir)))
    fast, slow = _planners(PriorKind.DOMAIN, case.config, dataset_link_model())
    assert_same(fast.plan(state), slow.plan(state))


@pytest.mark.dataset
def test_a_decision_with_the_map_imagines_only_on_unseen_free_floor(dataset_dir: Path) -> None:
    from prophec_planner.unseen_space import frontier_space

    config = PlannerConfig(seed=3, hallucination_model=HallucinationModel.FITTED)
    checked = 0
    for number in (0, 7, 42, 123, 321):  # tuning-split houses
        house = load_dataset_house(dataset_dir, number)
        world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "laptop")
        state = SearchState(world.observed, world.robot_node, "laptop", frozenset(), 0, PlannerMaps.from_house(house))
        _, slow = _planners(PriorKind.DOMAIN, config, dataset_link_model())
        graph = world.observed
        frontier = [r.id for r in graph.of_class(NodeClass.ROOM) if graph.is_frontier_room(r.id)]
        space = frontier_space(house.grid, graph, frontier).space
        without = slow.plan(replace(state, maps=None))
        trace = slow.plan(state)
        moved = False
        for completion, plain in zip(trace.completions, without.completions):
            for node in completion.graph:
                if node.id.startswith("hallucinated/"):
                    assert house.grid.is_free(house.grid.cell_of(node.position)), (house.id, node.id)
                    assert space.unseen[space.cell_of(node.position)], (house.id, node.id)
                    checked += 1
                    if node.id in plain.graph.nodes and plain.graph.nodes[node.id].position != node.position:
                        moved = True
        assert moved, house.id  # the map moved the imagined nodes
    assert checked > 100
