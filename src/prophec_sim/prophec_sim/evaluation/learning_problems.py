"""The seeded problems of the learning evaluation: visiting orders across homes, search sequences
within a home, and the objects that move between searches.

Every draw uses ``problems.draw_in_house`` (the evaluation's draw: a start room, a target type held
by furniture, not visible at the start, its nearest container reachable by A*), from streams keyed
by the master seed, so a run reproduces and its parts do not depend on each other's sizes:

* **Across homes.** House ``h`` (its data-set number) gets ONE problem, from
  ``SeedSequence([seed, ACROSS_STREAM, h])``: the same problem in every visiting order, so orders
  differ only in the experience gathered before it. Order ``o`` is the permutation of the houses
  drawn from ``SeedSequence([seed, ORDER_STREAM, o])``.
* **Within a home.** The homes are a seeded sample (``SeedSequence([seed, WITHIN_STREAM])``) of the
  split's houses with at least ``searches`` object types held by furniture (distinct targets must
  exist: the larger homes); home ``h`` gets ``searches`` problems with DISTINCT
  targets, drawn on its initial layout from ``SeedSequence([seed, WITHIN_STREAM, h])`` (the same
  problems for every move probability).
* **Moves.** Before search ``k >= 1`` each object held by furniture moves with probability ``p``:
  two uniforms per object from ``SeedSequence([seed, MOVE_STREAM, h, k])`` (the same uniforms for
  every ``p``, so the objects moved at p = 0.1 are among those moved at p = 0.3). A moving object
  goes to another furniture piece of the house, drawn with probability proportional to the fitted
  domain prior's furniture score ``P(o | F) * P(o | R) * (1 - d)`` (``priors.domain_probabilities``,
  link tables counted on the tuning split): a place the data set's statistics give the object type.
  An object with no other such place stays.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from prophec_msgs_py.house import House
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import Edge, NodeClass, Relation, SceneGraph

from prophec_sim.evaluation.problems import (
    MAX_PROBLEM_DRAWS,
    EvaluationError,
    HouseSource,
    ProblemSpec,
    TargetPlacement,
    draw_in_house,
)

#: Extra stream keys of the learning draws (the paper's problems use ``[seed, i]`` and ``[seed, 1, i]``).
ACROSS_STREAM = 24
ORDER_STREAM = 25
WITHIN_STREAM = 26
MOVE_STREAM = 27

#: Problem id prefixes: across homes ``a<house number>``, within a home ``w<house number>-<search>``.
ACROSS_PREFIX = "a"
WITHIN_PREFIX = "w"


def house_key(ref: str) -> int:
    """The stream key of a house reference: its data-set number (or its generator seed)."""
    from prophec_msgs_py.dataset import DatasetError, house_number

    try:
        return house_number(ref)
    except DatasetError:
        tail = ref.rpartition(":")[2]
        if tail.isdigit():
            return int(tail)
        raise EvaluationError(f"house reference {ref!r}: no house number to key its draws by") from None


def _planner_seed(stream: np.random.SeedSequence) -> int:
    """The planner seed of a problem, as ``sample_problems`` derives it (< 2^63)."""
    return int(stream.generate_state(1, np.uint64)[0] >> np.uint64(1))


def _draw(house: House, rng: np.random.Generator, exclude: frozenset[str], what: str) -> tuple[str, str]:
    for _ in range(MAX_PROBLEM_DRAWS):
        drawn = draw_in_house(house, rng, TargetPlacement.FURNITURE, exclude)
        if drawn is not None:
            return drawn
    raise EvaluationError(f"{what}: no valid problem in {MAX_PROBLEM_DRAWS} draws in house {house.id}")


def house_problem(house: House, ref: str, seed: int) -> ProblemSpec:
    """The across-homes problem of one house (the same in every order)."""
    key = house_key(ref)
    draw_stream, seed_stream = np.random.SeedSequence([seed, ACROSS_STREAM, key]).spawn(2)
    start, target = _draw(house, np.random.default_rng(draw_stream), frozenset(), f"house {ref}")
    return ProblemSpec(f"{ACROSS_PREFIX}{key:04d}", key, ref, house.id, start, target, _planner_seed(seed_stream))


def visit_orders(refs: Sequence[str], orders: int, seed: int) -> list[tuple[str, ...]]:
    """``orders`` seeded permutations of ``refs`` (order ``o`` depends on (seed, o) only)."""
    if not isinstance(orders, int) or orders < 1:
        raise EvaluationError(f"orders: {orders!r} must be a whole number >= 1")
    out = []
    for o in range(orders):
        rng = np.random.default_rng(np.random.SeedSequence([seed, ORDER_STREAM, o]))
        out.append(tuple(refs[i] for i in rng.permutation(len(refs))))
    return out


def eligible_homes(source: HouseSource, refs: Sequence[str], searches: int, seed: int) -> tuple[str, ...]:
    """The houses where ``searches`` problems with distinct targets can be drawn (``home_problems``
    succeeds): at least that many object types held by furniture, each with a reachable container."""
    from prophec_sim.evaluation.problems import placed_types

    out = []
    for ref in refs:
        house = source.load(ref)
        if len(placed_types(house, TargetPlacement.FURNITURE)) < searches:
            continue
        try:
            home_problems(house, ref, searches, seed)
        except EvaluationError:
            continue
        out.append(ref)
    return tuple(out)


def within_homes(refs: Sequence[str], homes: int, seed: int) -> tuple[str, ...]:
    """A seeded sample of ``homes`` of the eligible houses ``refs`` (in their order) for the within-home runs."""
    if not isinstance(homes, int) or not 1 <= homes <= len(refs):
        raise EvaluationError(f"homes: {homes!r} must be a whole number in 1..{len(refs)} (the houses with "
                              "enough object types for distinct targets)")
    rng = np.random.default_rng(np.random.SeedSequence([seed, WITHIN_STREAM]))
    return tuple(refs[i] for i in sorted(rng.choice(len(refs), size=homes, replace=False)))


def home_problems(house: House, ref: str, searches: int, seed: int) -> list[ProblemSpec]:
    """``searches`` problems in one home with distinct targets, drawn on its initial layout."""
    if not isinstance(searches, int) or searches < 1:
        raise EvaluationError(f"searches: {searches!r} must be a whole number >= 1")
    key = house_key(ref)
    streams = np.random.SeedSequence([seed, WITHIN_STREAM, key]).spawn(searches + 1)
    rng = np.random.default_rng(streams[0])
    out: list[ProblemSpec] = []
    for k in range(searches):
        searched = frozenset(p.target for p in out)
        start, target = _draw(house, rng, searched, f"house {ref} search {k + 1}")
        out.append(ProblemSpec(f"{WITHIN_PREFIX}{key:04d}-{k + 1:02d}", k, ref, house.id, start, target,
                               _planner_seed(streams[k + 1])))
    return out


@dataclass(frozen=True)
class Move:
    """One object moved between searches."""

    object_id: str
    label: str
    source: str
    destination: str


def move_objects(house: House, link_model: LinkModel, p: float, seed: int, ref: str, search: int) -> tuple[House, list[Move]]:
    """The house before search ``search`` (0-based, >= 1) with each object held by furniture moved
    with probability ``p`` (module docstring); the moves made."""
    if not 0.0 <= p <= 1.0:
        raise EvaluationError(f"move probability: {p!r} must be in [0, 1]")
    from prophec_planner.priors import domain_probabilities

    graph = house.graph
    furniture = [n.id for n in graph.of_class(NodeClass.FURNITURE)]
    held = [n for n in graph.of_class(NodeClass.OBJECT)
            if (parent := graph.parent(n.id)) is not None and graph.node(parent).node_class is NodeClass.FURNITURE]
    rng = np.random.default_rng(np.random.SeedSequence([seed, MOVE_STREAM, house_key(ref), search]))
    uniforms = rng.random((len(held), 2))  # drawn whatever p is: the moves of a smaller p are a subset
    moves: list[Move] = []
    for node, (u_move, u_where) in zip(held, uniforms):
        if u_move >= p:
            continue
        source = graph.parent(node.id)
        assert source is not None
        places = [f for f in furniture if f != source]
        if not places:
            continue
        weight = np.asarray(domain_probabilities(graph, places, node.label, link_model), dtype=float)
        total = float(weight.sum())
        if not total > 0.0:
            continue
        pick = int(np.searchsorted(np.cumsum(weight) / total, u_where, side="right"))
        moves.append(Move(node.id, node.label, source, places[min(pick, len(places) - 1)]))
    return (relocated(house, moves) if moves else house), moves


def relocated(house: House, moves: Sequence[Move]) -> House:
    """``house`` with each moved object held by its destination (its position: the destination's)."""
    graph = house.graph
    moved = {m.object_id: m for m in moves}
    nodes = [dataclasses.replace(n, position=graph.node(moved[n.id].destination).position) if n.id in moved else n
             for n in graph.nodes.values()]
    edges = [e for e in graph.edges if not (e.relation is Relation.CONTAINS and e.target in moved)]
    edges += [Edge(m.destination, m.object_id, Relation.CONTAINS) for m in moves]
    return dataclasses.replace(house, graph=SceneGraph(nodes, edges))


def split_refs(source: HouseSource) -> tuple[str, ...]:
    """The houses of the source, in its order (a clear error when it has none)."""
    refs = source.refs()
    if not refs:
        raise EvaluationError(f"{source.split_label}: no house")
    return refs
