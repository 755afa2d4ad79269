"""The experience prior: exactly its base prior on an empty store (logits and whole episodes, every
experience method), the posterior formula against a plain recomputation, learning from recorded
houses, the memory of this home, and the planners' caches following the store."""

from __future__ import annotations

import math

import numpy as np
import pytest
from prophec_msgs_py.dataset import load_dataset_house
from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import Method, PlannerConfig, Scenario

from prophec_planner.decision import SearchState
from prophec_planner.experience.prior import ExperienceConfig, ExperiencePrior
from prophec_planner.experience.recorder import ExperienceRecorder, checks_of_graph
from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.experience.store import ROOM_ITSELF, ContainerCheck, RoomEntry
from prophec_planner.factory import make_planner
from prophec_planner.leaf_scoring import ContextScorer, leaf_key
from prophec_planner.methods import METHODS, PlannerFamily, experience_methods, method_spec, zero_shot_twin
from prophec_planner.priors import PriorKind, UniformPrior, make_prior, softmax_belief

#: Tuning-split houses the equality and learning tests use (the data set's first ones).
HOUSES = (0, 1, 2)
SEEDS = (3, 4)
TEMPERATURE = PlannerConfig().temperature


def first_object(house) -> str:  # type: ignore[no-untyped-def]
    """A target the house holds on a piece of furniture (deterministic: the first in node order)."""
    graph = house.graph
    for node in graph.of_class(NodeClass.OBJECT):
        parent = graph.parent(node.id)
        if parent is not None and graph.nodes[parent].node_class is NodeClass.FURNITURE:
            return node.label
    raise AssertionError(f"house {house.id} has no object on furniture")


def record_house(store, house, home_id: str, time_s: float = 0.0) -> None:  # type: ignore[no-untyped-def]
    """One finished episode that checked every container of ``house`` (its whole truth)."""
    seq = store.begin_episode(f"all-{home_id}", home_id, "anything", time_s)
    graph = house.graph
    for node in graph.nodes.values():
        if node.is_container:
            entry, check = checks_of_graph(graph, node.id, time_s)
            if entry is not None:
                store.record_room(seq, entry)
            store.record_check(seq, check)
    store.finish_episode(seq, "found", time_s)


def test_the_table_has_every_experience_method_with_its_zero_shot_twin() -> None:
    names = {m.value for m in experience_methods()}
    assert names == {f"{p}_exp_{k}" for p in ("prophec", "prophec_plus") for k in ("sm", "glove", "minilm", "uniform")}
    for method in experience_methods():
        twin = zero_shot_twin(method)
        spec = method_spec(method)
        if spec.prior is PriorKind.UNIFORM:
            assert twin is None
        else:
            assert twin is not None and METHODS[twin].prior is spec.prior and METHODS[twin].planner is spec.planner


@pytest.mark.parametrize("kind", [PriorKind.UNIFORM, PriorKind.SPACY_SM, PriorKind.MINILM])
def test_an_empty_store_gives_exactly_the_base_logits(dataset_dir, kind: PriorKind) -> None:
    base = make_prior(kind)
    prior = ExperiencePrior(base, open_store(None), TEMPERATURE, home_id="house_0000")
    for index in HOUSES:
        house = load_dataset_house(dataset_dir, index)
        leaves = list(house.graph.candidate_leaves())
        target = first_object(house)
        assert np.array_equal(prior.logits(house.graph, leaves, target), base.logits(house.graph, leaves, target))


@pytest.mark.dataset
@pytest.mark.parametrize("method", experience_methods(), ids=lambda m: m.value)
def test_an_empty_store_decides_as_the_zero_shot_method(dataset_dir, method: Method) -> None:
    from prophec_sim.episode.runner import Problem, run_episode

    twin = zero_shot_twin(method)
    for index in HOUSES[:2]:
        house = load_dataset_house(dataset_dir, index)
        target = first_object(house)
        for scenario in Scenario:
            problem = Problem(house.rooms()[0], target, scenario)
            for seed in SEEDS:
                config = PlannerConfig(seed=seed, hallucinations=3, trajectories=10)
                learning = run_episode(house, problem, method, config)
                if twin is None:  # uniform: the same planner family on the plain uniform prior
                    plus = METHODS[method].planner is PlannerFamily.PROPHEC_PLUS
                    family = Method.PROPHEC_PLUS_MINILM if plus else Method.PROPHEC_MINILM
                    other = make_planner(family, config, prior=UniformPrior())
                    zero_shot = run_episode(house, problem, family, config, planner=other)
                else:
                    zero_shot = run_episode(house, problem, twin, config)
                assert learning.leaves_visited == zero_shot.leaves_visited, (method, house.id, scenario, seed)
                assert [s.decision["belief"] for s in learning.steps] == [s.decision["belief"] for s in zero_shot.steps]


def _posterior_rate(s: float, mu: float, hits: float, checks: float) -> float:
    return (s * mu + hits) / (s + checks)


def test_the_posterior_follows_the_formula(dataset_dir) -> None:
    """Plain recomputation: belief ∝ (s mu_l + h_l) / (s + k_l), mu_l = a w_l, a matched to the store."""
    house = load_dataset_house(dataset_dir, 0)
    graph = house.graph
    leaves = [leaf for leaf in graph.candidate_leaves() if graph.nodes[leaf].node_class is NodeClass.FURNITURE]
    rooms = {graph.nodes[graph.room_of(leaf)].label for leaf in leaves}  # type: ignore[index]
    store = open_store(None)
    seq = store.begin_episode("e", "elsewhere", "cup", 0.0)
    contexts = sorted({(graph.nodes[graph.room_of(leaf)].label, graph.nodes[leaf].label) for leaf in leaves})  # type: ignore[index]
    checks = {c: 1 + i % 3 for i, c in enumerate(contexts[:4])}
    hits = {c: i % 2 for i, c in enumerate(contexts[:4])}
    for (room, furniture), n in checks.items():
        for j in range(n):
            seen = (("cup", f"cup{j}"),) if j < hits[(room, furniture)] else ()
            store.record_check(seq, ContainerCheck(f"x{room}{furniture}{j}", room, furniture, seen, 0.0))
    store.finish_episode(seq, "found", 0.0)
    s = 2.5
    base = UniformPrior()
    prior = ExperiencePrior(base, store, TEMPERATURE, ExperienceConfig(pseudo_count_strength=s))
    belief = softmax_belief(prior.logits(graph, leaves, "cup"), TEMPERATURE)
    # uniform base: w = 1 everywhere, so a = max(H, 1) / K
    total_hits, total_checks = sum(hits.values()), sum(checks.values())
    mu = max(total_hits, 1) / total_checks
    rates = []
    for leaf in leaves:
        context = (graph.nodes[graph.room_of(leaf)].label, graph.nodes[leaf].label)  # type: ignore[index]
        rates.append(_posterior_rate(s, mu, hits.get(context, 0), checks.get(context, 0)))
    expected = np.array(rates) / sum(rates)
    np.testing.assert_allclose(belief, expected, rtol=1e-12)
    assert rooms  # the house has furniture leaves in rooms


def _log_likelihood(prior, house, target: str) -> float:  # type: ignore[no-untyped-def]
    graph = house.graph
    leaves = list(graph.candidate_leaves())
    belief = softmax_belief(prior.logits(graph, leaves, target), TEMPERATURE)
    truth = {graph.parent(n.id) for n in graph.of_class(NodeClass.OBJECT) if n.label == target}
    return math.log(sum(b for leaf, b in zip(leaves, belief) if leaf in truth))


def test_experience_of_other_houses_raises_the_true_containers(dataset_dir) -> None:
    store = open_store(None)
    for index in range(10, 40):
        record_house(store, load_dataset_house(dataset_dir, index), f"h{index}")
    base = make_prior(PriorKind.SPACY_SM)
    learned = ExperiencePrior(base, store, TEMPERATURE)
    gains = []
    for index in range(0, 10):
        house = load_dataset_house(dataset_dir, index)
        target = first_object(house)
        gains.append(_log_likelihood(learned, house, target) - _log_likelihood(base, house, target))
    assert np.mean(gains) > 0.5, gains


def test_memory_raises_the_leaf_by_the_stay_probability(dataset_dir) -> None:
    house = load_dataset_house(dataset_dir, 0)
    graph = house.graph
    leaves = list(graph.candidate_leaves())
    remembered = next(leaf for leaf in leaves if graph.nodes[leaf].node_class is NodeClass.FURNITURE)
    store = open_store(None)
    seq = store.begin_episode("e1", house.id, "cup", 0.0)
    store.record_check(seq, ContainerCheck(remembered, "kitchen_unused", "nowhere", (("cup", "cup_a"),), 100.0))
    store.finish_episode(seq, "found", 100.0)
    config = ExperienceConfig(memory_half_life_s=1000.0, move_probability=0.2)
    base = make_prior(PriorKind.SPACY_SM)
    prior = ExperiencePrior(base, store, TEMPERATURE, config, home_id=house.id)
    prior.start_episode(house.id, 1100.0)
    b = softmax_belief(base.logits(graph, leaves, "cup"), TEMPERATURE)
    got = softmax_belief(prior.logits(graph, leaves, "cup"), TEMPERATURE)
    q = (1 - 0.2) ** 1 * 0.5 ** (1000.0 / 1000.0)
    i = leaves.index(remembered)
    expected = (1 - q) * b
    expected[i] += q
    # the stored context (kitchen_unused, nowhere) is no leaf's: the context part leaves every logit alone
    np.testing.assert_allclose(got, expected, rtol=1e-9)
    prior.start_episode("another_home", 1100.0)
    np.testing.assert_array_equal(prior.logits(graph, leaves, "cup"), base.logits(graph, leaves, "cup"))


def test_a_search_that_finds_the_object_elsewhere_moves_the_memory(dataset_dir) -> None:
    house = load_dataset_house(dataset_dir, 0)
    graph = house.graph
    furniture = [leaf for leaf in graph.candidate_leaves() if graph.nodes[leaf].node_class is NodeClass.FURNITURE]
    first, second = furniture[0], furniture[1]
    store = open_store(None)
    recorder = ExperienceRecorder(store, house.id)
    for leaf, time_s in ((first, 0.0), (second, 10.0)):
        recorder.begin(f"e{time_s}", "cup", time_s)
        seq = recorder.episode_seq
        assert seq is not None
        store.record_check(seq, ContainerCheck(leaf, "r", "f", (("cup", "cup_a"),), time_s))
        recorder.finish("found", time_s)
    prior = ExperiencePrior(UniformPrior(), store, TEMPERATURE, home_id=house.id)
    belief = softmax_belief(prior.logits(graph, furniture, "cup"), TEMPERATURE)
    assert int(np.argmax(belief)) == furniture.index(second)
    assert belief[furniture.index(first)] == pytest.approx(belief[furniture.index(furniture[2])])


def test_the_recorder_records_each_explored_container_once(dataset_dir) -> None:
    from prophec_sim.world.household import World

    house = load_dataset_house(dataset_dir, 0)
    world = World(house, Scenario.PARTIALLY_OBSERVED, house.rooms()[0], "cup")
    store = open_store(None)
    recorder = ExperienceRecorder(store, house.id)
    recorder.begin("e", "cup", 0.0)
    assert recorder.observe(world.observed, 0.0) == 1  # the start room
    assert recorder.observe(world.observed, 1.0) == 0
    leaf = next(c for c in world.observed.candidate_leaves() if world.observed.nodes[c].node_class is NodeClass.FURNITURE)
    world.check(leaf)
    assert recorder.observe(world.observed, 2.0) == 1
    recorder.finish("exhausted", 3.0)
    info = store.info()
    assert (info.checks, info.rooms) == (2, 1)
    start = world.observed.nodes[house.rooms()[0]].label
    assert store.room_counts() == {start: 1}
    assert (start, ROOM_ITSELF) in store.context_counts("cup")


def test_the_scorer_drops_its_cache_when_the_store_changes(dataset_dir) -> None:
    house = load_dataset_house(dataset_dir, 0)
    graph = house.graph
    leaves = list(graph.candidate_leaves())
    store = open_store(None)
    prior = ExperiencePrior(UniformPrior(), store, TEMPERATURE)
    scorer = ContextScorer(prior)
    keys = [leaf_key(graph, leaf) for leaf in leaves]
    before = scorer.known(graph, leaves, keys, "cup")
    assert np.all(before == 0.0)
    leaf = next(leaf for leaf in leaves if graph.nodes[leaf].node_class is NodeClass.FURNITURE)
    room = graph.nodes[graph.room_of(leaf)].label  # type: ignore[index]
    seq = store.begin_episode("e", "elsewhere", "cup", 0.0)
    store.record_room(seq, RoomEntry("r", room, (graph.nodes[leaf].label,), 0.0))
    store.record_check(seq, ContainerCheck("x", room, graph.nodes[leaf].label, (("cup", "c"),), 0.0))
    # a second context without a cup: the matched scale puts the first above the unchecked ones
    store.record_check(seq, ContainerCheck("y", "nowhere_room", "nothing", (), 0.0))
    assert np.array_equal(scorer.known(graph, leaves, keys, "cup"), before)  # unfinished: no change
    store.finish_episode(seq, "found", 0.0)
    after = scorer.known(graph, leaves, keys, "cup")
    assert after[leaves.index(leaf)] > 0.0
    np.testing.assert_array_equal(after, prior.logits(graph, leaves, "cup"))


def test_bad_parameters_are_refused_naming_them() -> None:
    from prophec_planner.prior_errors import PriorInputError

    for kwargs, word in (({"pseudo_count_strength": 0.0}, "pseudo_count_strength"),
                         ({"memory_half_life_s": -1.0}, "memory_half_life_s"),
                         ({"move_probability": 1.5}, "move_probability")):
        with pytest.raises(PriorInputError, match=word):
            ExperienceConfig(**kwargs)
    with pytest.raises(PriorInputError, match="temperature"):
        ExperiencePrior(UniformPrior(), open_store(None), 0.0)


@pytest.mark.parametrize("method", [Method.PROPHEC_EXP_MINILM, Method.PROPHEC_PLUS_EXP_UNIFORM], ids=lambda m: m.value)
def test_a_planner_goes_first_where_this_home_last_saw_the_target(dataset_dir, method: Method) -> None:
    from prophec_sim.world.household import World

    house = load_dataset_house(dataset_dir, 1)
    target = first_object(house)
    world = World(house, Scenario.FULLY_KNOWN, house.rooms()[0], target)
    config = PlannerConfig(seed=5, hallucinations=3, trajectories=10)
    state = SearchState(world.observed, world.robot_node, target, frozenset(), 0)
    zero_shot = make_planner(method, config).decide(state)
    remembered = next(leaf for leaf in reversed(world.observed.candidate_leaves())
                      if leaf != zero_shot.leaf and world.observed.nodes[leaf].node_class is NodeClass.FURNITURE)
    store = open_store(None)
    seq = store.begin_episode("earlier", house.id, target, 0.0)
    store.record_check(seq, ContainerCheck(remembered, "r", "f", ((target, "instance0"),), 0.0))
    store.finish_episode(seq, "found", 0.0)
    planner = make_planner(method, config, store=store, experience=ExperienceConfig(move_probability=0.0),
                           home_id=house.id)
    decision = planner.decide(state)
    assert decision.leaf == remembered
    assert decision.belief[remembered] > 0.9
    elsewhere = make_planner(method, config, store=store, home_id="another_home").decide(state)
    assert elsewhere.leaf == zero_shot.leaf
