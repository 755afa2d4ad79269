"""PROPHE-C decisions and the baselines, with a tiny hand-made prior."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence

import numpy as np
import pytest
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import Edge, LeafRule, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import ConfigError, Method, PlannerConfig
from prophec_planner.baselines import GreedyPlanner, RandomPlanner
from prophec_planner.decision import (
    Decision,
    NoCandidateLeaves,
    PlannerError,
    SearchState,
)
from prophec_planner.factory import make_planner
from prophec_planner.hallucination import (
    Completion,
    HallucinationTables,
    hallucinate,
)
from prophec_planner.completion_graph import to_scene_graph
from prophec_planner.leaf_scoring import ContextScorer
from prophec_planner.planner import ProphecPlanner, _completion_logits, paper_leaf_belief

DOOR = ((0.0, 0.0),)  # rooms of the fully known scenario carry doorways: nothing to hallucinate


class LabelPrior:
    """Logit by the leaf's own label (0 when not listed); counts its calls."""

    kind = "fake"

    def __init__(self, table: Mapping[str, float]) -> None:
        self.table = dict(table)
        self.calls = 0

    def logits(self, graph: SceneGraph, leaves: Sequence[str], target: str) -> np.ndarray:
        self.calls += 1
        return np.array([self.table.get(graph.node(leaf).label, 0.0) for leaf in leaves])


def link_model() -> LinkModel:
    return LinkModel(
        room_count={"3": 0.2, "4": 0.3, "5": 0.5},
        room_type={"kitchen": 0.5, "bedroom": 0.5},
        room_adjacency={"kitchen": {"bedroom": 1.0}, "bedroom": {"kitchen": 0.5, "bedroom": 0.5}},
        furniture_count={"kitchen": {"1": 0.5, "2": 0.5}, "bedroom": {"2": 1.0}},
        furniture_given_room={"kitchen": {"fridge": 0.7, "table": 0.3}, "bedroom": {"bed": 0.6, "desk": 0.4}},
        object_given_furniture={"fridge": {"milk": 1.0}, "table": {"plate": 1.0}, "bed": {"laptop": 0.2, "pillow": 0.8},
                                "desk": {"laptop": 1.0}},
        object_given_room={"kitchen": {"milk": 0.5, "plate": 0.5}, "bedroom": {"pillow": 0.5, "laptop": 0.5}},
        direct_in_room={"pillow": 0.1},
    ).validate()


def fully_known(far_m: float = 30.0) -> SceneGraph:
    """Robot room ``a`` (explored) with three chairs around it, and a desk ``far_m`` metres away."""
    nodes = [
        Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)),
        Node("a", NodeClass.ROOM, "kitchen", (0.0, 0.0), explored=True, doorways=DOOR),
        Node("b", NodeClass.ROOM, "bedroom", (far_m, 0.0), explored=True, doorways=DOOR),
        Node("c1", NodeClass.FURNITURE, "chair", (1.0, 0.0)),
        Node("c2", NodeClass.FURNITURE, "chair", (0.0, 1.0)),
        Node("c3", NodeClass.FURNITURE, "chair", (-1.0, 0.0)),
        Node("desk", NodeClass.FURNITURE, "desk", (far_m + 1.0, 0.0)),
    ]
    edges = [Edge("house", "a", Relation.CONTAINS), Edge("house", "b", Relation.CONTAINS), Edge("a", "b", Relation.ADJACENT)]
    edges += [Edge("a", c, Relation.CONTAINS) for c in ("c1", "c2", "c3")] + [Edge("b", "desk", Relation.CONTAINS)]
    edges += [Edge("c1", "c2", Relation.NEAR), Edge("c2", "c3", Relation.NEAR), Edge("c1", "c3", Relation.NEAR)]
    return SceneGraph(nodes, edges)


def partially_observed() -> SceneGraph:
    """An explored kitchen with a fridge and a table, and two unexplored bedrooms behind doorways."""
    nodes = [
        Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)),
        Node("k", NodeClass.ROOM, "kitchen", (0.0, 0.0), explored=True, doorways=((2.0, 0.0), (0.0, -2.0))),
        Node("fridge", NodeClass.FURNITURE, "fridge", (1.0, 1.0)),
        Node("table", NodeClass.FURNITURE, "table", (-1.0, 1.0)),
        Node("b0", NodeClass.ROOM, "bedroom", (6.0, 0.0)),
        Node("b1", NodeClass.ROOM, "bedroom", (0.0, -9.0)),
    ]
    edges = [Edge("house", r, Relation.CONTAINS) for r in ("k", "b0", "b1")]
    edges += [Edge("k", "fridge", Relation.CONTAINS), Edge("k", "table", Relation.CONTAINS), Edge("fridge", "table", Relation.NEAR)]
    edges += [Edge("k", "b0", Relation.ADJACENT), Edge("k", "b1", Relation.ADJACENT)]
    return SceneGraph(nodes, edges)


def prophec(config: PlannerConfig = PlannerConfig(), prior: LabelPrior | None = None) -> ProphecPlanner:
    prior = prior or LabelPrior({"desk": 3.0, "bed": 1.0})
    return ProphecPlanner(Method.PROPHEC_DOMAIN, config, prior, link_model())


def state(graph: SceneGraph, robot: str = "a", tried: frozenset[str] = frozenset(), index: int = 0) -> SearchState:
    return SearchState(graph=graph, robot_node=robot, target="laptop", tried=tried, decision_index=index)


# -- hand-checkable decisions ---------------------------------------------------------------------


def test_three_leaves_by_hand() -> None:
    """Leaves c1 (0.5), c2 (0.3), desk (0.2) with exact distances; g = 1, nothing hallucinated."""
    graph = fully_known(far_m=4.0).with_changes(
        [
            Node("c2", NodeClass.FURNITURE, "stool", (0.0, 1.0)),
            Node("c3", NodeClass.FURNITURE, "chair", (-1.0, 0.0), explored=True),
        ]
    )
    # Logits depend on the context only (the priors' contract): c1 is a chair, c2 a stool.
    prior = LabelPrior({"chair": math.log(0.5), "stool": math.log(0.3), "desk": math.log(0.2)})
    config = PlannerConfig(hallucinations=1, trajectories=200, horizon=3, eta_per_m=0.1)
    decision = prophec(config, prior).decide(state(graph, tried=frozenset({"c3"})))
    # Robot at a (0, 0): d(a, c1) = 1, d(a, c2) = 1, d(c1, c2) = sqrt 2, d(a, desk) = 4 + 1 = 5,
    # d(c1, desk) = 1 + 5, d(c2, desk) = 1 + 5 (through the room a, then b).
    eta = 0.1
    d = {("a", "c1"): 1.0, ("a", "c2"): 1.0, ("c1", "c2"): math.sqrt(2), ("a", "desk"): 5.0,
         ("c1", "desk"): 6.0, ("c2", "desk"): 6.0}
    b = {"c1": 0.5, "c2": 0.3, "desk": 0.2}

    def dist(x: str, y: str) -> float:
        return d.get((x, y), d.get((y, x), 0.0))

    def value(order: tuple[str, ...]) -> float:
        total, collected, previous = 0.0, 0.0, "a"
        for leaf in order:
            total += b[leaf] / (1 - collected) - eta * dist(previous, leaf)
            collected += b[leaf]
            previous = leaf
        return total

    import itertools

    orders = list(itertools.permutations(b))
    best = max(orders, key=value)
    assert decision.leaf == best[0] == "c1"
    assert decision.first_actions == ("c1",)
    assert decision.best_values[0] == pytest.approx(value(best))
    assert decision.belief == pytest.approx(b)


def test_prophec_prefers_the_near_cluster_where_greedy_goes_far() -> None:
    graph = fully_known(far_m=30.0)
    prior = LabelPrior({"desk": 1.5, "chair": 1.0})
    greedy = GreedyPlanner(Method.GREEDY_DOMAIN, PlannerConfig(), prior).decide(state(graph))
    decision = prophec(PlannerConfig(), prior).decide(state(graph))
    assert greedy.leaf == "desk"
    assert decision.leaf in {"c1", "c2", "c3"}
    assert max(decision.belief, key=decision.belief.__getitem__) == "desk"


def test_tried_leaves_are_never_chosen() -> None:
    graph = fully_known()
    planner = prophec()
    tried: set[str] = set()
    for index in range(4):
        decision = planner.decide(state(graph, tried=frozenset(tried), index=index))
        assert decision.leaf not in tried
        assert not set(decision.first_actions) & tried
        assert set(decision.belief) == set(graph.candidate_leaves()) - tried
        tried.add(decision.leaf)
    with pytest.raises(NoCandidateLeaves):
        planner.decide(state(graph, tried=frozenset(tried), index=4))


def test_no_candidates_at_all() -> None:
    graph = fully_known()
    explored = graph.with_changes([Node(n.id, n.node_class, n.label, n.position, explored=True, doorways=n.doorways)
                                   for n in graph if n.is_container])
    for planner in (prophec(), GreedyPlanner(Method.GREEDY_DOMAIN, PlannerConfig(), LabelPrior({})), RandomPlanner(PlannerConfig())):
        with pytest.raises(NoCandidateLeaves):
            planner.decide(state(explored))


@pytest.mark.parametrize("seed", range(25))
def test_hallucinated_nodes_are_never_executed(seed: int) -> None:
    graph = partially_observed()
    config = PlannerConfig(seed=seed, hallucinations=4, trajectories=20)
    decision = prophec(config, LabelPrior({"desk": 4.0, "bed": 2.0})).decide(state(graph, robot="k"))
    candidates = set(graph.candidate_leaves())
    assert decision.leaf in candidates
    assert set(decision.first_actions) <= candidates
    assert len(decision.first_actions) == len(decision.best_values) == 4
    assert sum(decision.belief.values()) == pytest.approx(1.0)
    assert set(decision.belief) == candidates


def test_hallucination_moves_mass_to_the_frontier() -> None:
    """The desk logit only exists in hallucinated bedrooms: the frontier gets the mass."""
    graph = partially_observed()
    decision = prophec(PlannerConfig(), LabelPrior({"desk": 5.0})).decide(state(graph, robot="k"))
    assert decision.belief["b0"] + decision.belief["b1"] > 0.9
    assert decision.leaf == "b0"  # the nearer frontier room


def test_beliefs_sum_to_one_for_every_method() -> None:
    graph = fully_known()
    prior = LabelPrior({"desk": 2.0})
    for planner in (prophec(), GreedyPlanner(Method.GREEDY_DOMAIN, PlannerConfig(), prior), RandomPlanner(PlannerConfig())):
        decision = planner.decide(state(graph))
        assert sum(decision.belief.values()) == pytest.approx(1.0)
        assert all(v >= 0 for v in decision.belief.values())


# -- determinism and records ----------------------------------------------------------------------


def test_same_seed_same_decision_in_a_fresh_planner() -> None:
    graph = partially_observed()
    one = prophec(PlannerConfig(seed=3)).decide(state(graph, robot="k", index=2))
    two = prophec(PlannerConfig(seed=3)).decide(state(graph, robot="k", index=2))
    assert one.same_choice(two)
    assert one.first_actions == two.first_actions and one.best_values == two.best_values


def test_different_seeds_sample_differently() -> None:
    graph = partially_observed()
    values = {prophec(PlannerConfig(seed=s)).decide(state(graph, robot="k")).best_values for s in range(4)}
    assert len(values) == 4
    indices = {prophec(PlannerConfig(seed=0)).decide(state(graph, robot="k", index=i)).best_values for i in range(3)}
    assert len(indices) == 3


def test_random_baseline_is_seeded_and_uniform() -> None:
    graph = fully_known()
    picks = [RandomPlanner(PlannerConfig(seed=s)).decide(state(graph)).leaf for s in range(60)]
    assert set(picks) == set(graph.candidate_leaves())
    again = [RandomPlanner(PlannerConfig(seed=s)).decide(state(graph)).leaf for s in range(60)]
    assert picks == again


def test_greedy_ties_go_to_the_lowest_id() -> None:
    graph = fully_known()
    decision = GreedyPlanner(Method.GREEDY_DOMAIN, PlannerConfig(), LabelPrior({"chair": 2.0})).decide(state(graph))
    assert decision.leaf == "c1"
    assert decision.first_actions == () and decision.best_values == ()


def test_decision_record_is_json_ready() -> None:
    decision = prophec().decide(state(partially_observed(), robot="k"))
    data = json.loads(json.dumps(decision.to_dict()))
    assert data["leaf"] == decision.leaf and data["method"] == "prophec_domain"
    assert data["seed"] == decision.seed and len(data["first_actions"]) == 10
    assert 0 <= decision.seed < 2**63  # the wire format's signed 64-bit Seed
    assert Decision(leaf="x", method=Method.RANDOM, belief={"x": 1.0}, best_values=(-math.inf,)).to_dict()["best_values"] == [None]


def test_bad_states_are_named() -> None:
    planner = prophec()
    with pytest.raises(PlannerError, match="robot_node"):
        planner.decide(state(fully_known(), robot="nowhere"))
    with pytest.raises(PlannerError, match="tried"):
        planner.decide(state(fully_known(), tried=frozenset({"ghost"})))
    with pytest.raises(PlannerError, match="decision_index"):
        planner.decide(state(fully_known(), index=-1))


def test_prior_is_called_once_per_new_context() -> None:
    prior = LabelPrior({"desk": 4.0})
    planner = prophec(PlannerConfig(), prior)
    graph = partially_observed()
    planner.decide(state(graph, robot="k", index=0))
    calls = prior.calls
    assert calls <= 2  # known leaves once, hallucination vocabulary once
    for index in range(1, 5):
        planner.decide(state(graph, robot="k", index=index))
    assert prior.calls == calls


def test_completion_logits_match_the_prior_on_the_completed_graph() -> None:
    """Cached logits of a completion equal the domain prior run on the completion as a SceneGraph."""
    from prophec_planner.priors import (
        DomainPrior,  # the real prior whose logits depend on room contents
    )

    model = link_model()
    prior = DomainPrior(model)
    graph = partially_observed()
    frontier = ["b0", "b1"]
    candidates = list(graph.candidate_leaves())
    tables = HallucinationTables(model)
    scorer = ContextScorer(prior)
    from prophec_planner.leaf_scoring import leaf_key

    known = scorer.known(graph, candidates, [leaf_key(graph, c) for c in candidates], "laptop")
    vocabulary = scorer.vocabulary(tables, ("house",), "laptop")
    frontier_idx = np.array([candidates.index(f) for f in frontier])
    rows = np.array([tables.row("bedroom")] * 2)
    positions = np.array([graph.node(f).position for f in frontier])
    for seed in range(8):
        completion = hallucinate(tables, rows, positions, 3, PlannerConfig(), np.random.default_rng(seed))
        mine = _completion_logits(known, frontier_idx, completion, vocabulary)
        full = to_scene_graph(graph, frontier, completion, tables)
        from prophec_planner.completion_graph import hallucinated_ids

        reference = prior.logits(full, candidates + hallucinated_ids(completion), "laptop")
        np.testing.assert_allclose(mine, reference)


def test_make_planner_maps_methods() -> None:
    config = PlannerConfig(hallucinations=2, trajectories=10)
    model = link_model()
    assert isinstance(make_planner(Method.RANDOM, config), RandomPlanner)
    greedy = make_planner("greedy_domain", config, model)
    assert isinstance(greedy, GreedyPlanner) and greedy.method is Method.GREEDY_DOMAIN
    planner = make_planner(Method.PROPHEC_DOMAIN, config, model)
    assert isinstance(planner, ProphecPlanner)
    decision = planner.decide(state(partially_observed(), robot="k"))
    assert decision.method is Method.PROPHEC_DOMAIN and decision.leaf in partially_observed().candidate_leaves()


# -- the paper's leaves ---------------------------------------------------------------------------


def furnished_rooms_graph() -> SceneGraph:
    """``fully_known`` with room b unexplored: under the paper's rule b is no action (its desk is)."""
    from dataclasses import replace

    graph = fully_known()
    return SceneGraph([replace(n, explored=False) if n.id == "b" else n for n in graph.nodes.values()], graph.edges)


@pytest.mark.parametrize("method", [Method.RANDOM, Method.GREEDY_DOMAIN, Method.PROPHEC_DOMAIN])
def test_no_method_picks_a_furnished_room_under_the_paper_rule(method: Method) -> None:
    graph = furnished_rooms_graph()
    for seed in range(5):
        paper = make_planner(method, PlannerConfig(seed=seed), link_model()).decide(state(graph))
        assert paper.leaf != "b" and set(paper.belief) == {"c1", "c2", "c3", "desk"}
    old = make_planner(method, PlannerConfig(leaf_rule=LeafRule.CONTAINERS), link_model()).decide(state(graph))
    assert set(old.belief) == {"b", "c1", "c2", "c3", "desk"}


def test_paper_leaf_belief_empties_rooms_that_received_furniture() -> None:
    # 3 known leaves (0: a plain furniture piece, 1 and 2: frontier rooms of slots 0 and 1), then a
    # completion of 3 nodes: a hallucinated room (slot 2) and two furniture pieces, in slots 0 and 2.
    # Rooms 1 (slot 0) and the hallucinated room (slot 2) hold furniture now: their mass goes; room 2
    # (slot 1) got none and keeps its share. By hand: (0.1, 0, 0.2, 0, 0.3, 0.2) / 0.8.
    belief = np.array([0.1, 0.1, 0.2, 0.1, 0.3, 0.2])
    completion = Completion(
        is_room=np.array([True, False, False]), room_row=np.zeros(3, dtype=int), furniture_col=np.array([-1, 0, 0]),
        anchor=np.array([0, 0, 1]), offset=np.zeros(3), slot=np.array([2, 0, 2]), positions=np.zeros((3, 2)),
        slot_parent=np.array([-1, -1, 0]), slot_row=np.zeros(3, dtype=int), slot_shared=np.zeros((4, 4)),
    )
    out = paper_leaf_belief(belief, 3, np.array([1, 2]), completion)
    assert out == pytest.approx(np.array([0.1, 0.0, 0.2, 0.0, 0.3, 0.2]) / 0.8)
    assert belief[1] == 0.1  # the input is not modified
    no_furniture = Completion(
        is_room=np.array([True]), room_row=np.zeros(1, dtype=int), furniture_col=np.array([-1]),
        anchor=np.array([0]), offset=np.zeros(1), slot=np.array([2]), positions=np.zeros((1, 2)),
        slot_parent=np.array([-1, -1, 0]), slot_row=np.zeros(3, dtype=int), slot_shared=np.zeros((4, 4)),
    )
    assert paper_leaf_belief(belief[:4] / belief[:4].sum(), 3, np.array([1, 2]), no_furniture) == pytest.approx(
        belief[:4] / belief[:4].sum()
    )


def test_leaf_rule_is_validated_and_read_from_text() -> None:
    assert PlannerConfig().leaf_rule is LeafRule.PAPER
    assert PlannerConfig(leaf_rule="containers").leaf_rule is LeafRule.CONTAINERS  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="leaf_rule"):
        PlannerConfig(leaf_rule="rooms")  # type: ignore[arg-type]


def test_frontier_rooms_without_hallucinated_furniture_or_extra_rooms() -> None:
    """Frontier rooms whose type the link model gives no furniture (a stair hall, a hallway), and no
    room left to imagine: every completion is empty, and deciding still works (it once indexed the
    frontier's slots into a 1 x 1 shared-distance matrix)."""
    nodes = [
        Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)),
        Node("kitchen0", NodeClass.ROOM, "kitchen", (0.0, 0.0), explored=True),
        Node("stair_hall0", NodeClass.ROOM, "stair_hall", (4.0, 0.0)),
        Node("hallway0", NodeClass.ROOM, "hallway", (0.0, 4.0)),
    ]
    edges = [Edge("house", r.id, Relation.CONTAINS) for r in nodes[1:]]
    edges += [Edge("kitchen0", "stair_hall0", Relation.ADJACENT), Edge("kitchen0", "hallway0", Relation.ADJACENT)]
    graph = SceneGraph(nodes, edges)
    planner = make_planner(Method.PROPHEC_DOMAIN, PlannerConfig(max_rooms=3))
    decision = planner.decide(SearchState(graph, "kitchen0", "laptop", frozenset(), 0))
    assert decision.leaf in ("stair_hall0", "hallway0")
    assert sum(decision.belief.values()) == pytest.approx(1.0)
