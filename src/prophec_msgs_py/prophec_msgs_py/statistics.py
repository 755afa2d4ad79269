"""Fit a ``LinkModel`` (how rooms, furniture and objects go together) from a set of houses.

Works on any ``House`` values (data-set or generated), so the generator can be checked against the
data set by fitting both and comparing tables.

Counting rules:

- ``room_count``: number of room nodes per house.
- ``room_type``: over all rooms of all houses.
- ``room_adjacency``: every ``adjacent`` edge counts in both directions (a doorway seen from each of
  its rooms); two rooms sharing several doorways count once, as the edge is listed once.
- ``furniture_count``: per room type, the number of furniture pieces in each such room (0 included).
- ``furniture_given_room``: every furniture piece, by the type of its room.
- ``object_given_furniture``: every object on a furniture piece, by the furniture type.
- ``object_given_room``: every object in a room, on its furniture or directly in it.
- ``direct_in_room``: per object type, the share of its objects that hang directly from a room.
- ``completion`` (``completion_model.CompletionTables``): per house the multiset of its room types;
  per (house, room) pair, the rooms not adjacent to that room, by the number that are (itself and
  its neighbours: what the partially observed start knows), each house's rooms weighing 1 in all
  (a problem draws a house, then a start room in it);
  per room the multiset of its furniture types (by room type); per furniture piece its distance to
  its room's position (by room type); per ``adjacent`` edge the distance between its two rooms; per
  ordered pair of two rooms of one house, by their types, whether they share a doorway.
  The furniture sets are not smoothed (a room never holds two pieces of one type in the data, and
  the ``fitted`` hallucination draws only furniture sets the data holds). ``room_sets`` is smoothed
  toward a base measure, ``ROOM_SET_PSEUDO_HOUSES`` pseudo-houses of it (Dirichlet smoothing):
  ``p(C) = (n(C) + a b(C)) / (N + a)``, with ``b(C) = P(|C| rooms) * multinomial(C | |C|, room-type
  shares)`` over every multiset of the observed room types whose size the houses hold (the type
  shares and size shares of the same houses). Why: 500 houses hold a few hundred distinct room sets,
  so a house whose set the fit never saw would get probability 0 and its rare types (a basement) too
  little; the strength is the one with the best held-out log-likelihood on the tuning split
  (``prophec_sim.evaluation.room_set_smoothing``), so the data decide how far to trust the counts.

Smoothing (decided here, documented once): the data come from a procedural generator whose zeros
are structural (milk is only ever put in a fridge), so maximum-likelihood tables are already the
"sensible" support. A tiny add-k pseudo-count, ``DEFAULT_PSEUDO_COUNT`` = 0.01 of one observation,
is added to the five categorical *type* tables (``room_type``, ``room_adjacency``,
``furniture_given_room``, ``object_given_furniture``, ``object_given_room``) over the vocabulary
of that layer *observed anywhere in the fitted houses* (so garage, wrench, drill, toolbox, which never
occur, get no entry at all). That keeps every log finite for the domain prior while an unseen pair
stays below about 1e-4 (0.01 / a row total in the hundreds), so the hallucination practically never
samples one. Count distributions and ``direct_in_room`` are not smoothed: they are pmfs over
observed counts and Bernoulli shares, where a pseudo-count would only invent values.
A given type with no observations at all gets no row (chairs hold no objects in this data set, so
``object_given_furniture`` has no ``chair`` row): consumers read a missing row as "holds nothing".
Pass ``smoothing=0`` for the plain maximum-likelihood tables.
"""

from __future__ import annotations

import functools
import itertools
import logging
import math
import sys
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from importlib import resources
from pathlib import Path

from prophec_msgs_py.cli_errors import CliParser, bad_input_guard, report_bad_input
from prophec_msgs_py.completion_model import CompletionTables, quantiles, set_key
from prophec_msgs_py.house import House
from prophec_msgs_py.link_model import LinkModel, load_resource_json
from prophec_msgs_py.scene_graph import Node, NodeClass, Relation, SceneGraph

LOG = logging.getLogger(__name__)

#: Add-k pseudo-count (in observations) for the categorical type tables; see the module docstring.
DEFAULT_PSEUDO_COUNT = 0.01
#: Dirichlet pseudo-count (in houses) of ``room_sets`` toward its base measure (module doc); chosen by
#: held-out log-likelihood on the tuning split: ``python -m prophec_sim.evaluation.room_set_smoothing``.
ROOM_SET_PSEUDO_HOUSES = 30.0
#: Pseudo-pairs of the Jeffreys Beta(1/2, 1/2) prior on each ``adjacent_given_types`` share.
ADJACENT_PRIOR_PAIRS = 1.0


class StatisticsError(ValueError):
    """Fitting is impossible (no houses, a negative pseudo-count)."""


def fit_link_model(
    houses: Iterable[House], smoothing: float = DEFAULT_PSEUDO_COUNT, source: str = "fitted",
    room_set_smoothing: float = ROOM_SET_PSEUDO_HOUSES,
) -> LinkModel:
    """Count the houses' structure and return a validated ``LinkModel`` (``room_set_smoothing``:
    pseudo-houses of the ``room_sets`` base measure, module doc)."""
    for name, value in (("smoothing", smoothing), ("room_set_smoothing", room_set_smoothing)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise StatisticsError(f"{name}: {value!r} must be a finite number >= 0")
    room_count: Counter[str] = Counter()
    room_type: Counter[str] = Counter()
    adjacency: defaultdict[str, Counter[str]] = defaultdict(Counter)
    furniture_count: defaultdict[str, Counter[str]] = defaultdict(Counter)
    furniture_given_room: defaultdict[str, Counter[str]] = defaultdict(Counter)
    object_given_furniture: defaultdict[str, Counter[str]] = defaultdict(Counter)
    object_given_room: defaultdict[str, Counter[str]] = defaultdict(Counter)
    objects_total: Counter[str] = Counter()
    objects_direct: Counter[str] = Counter()
    room_sets: Counter[str] = Counter()
    unseen_room_count: defaultdict[str, defaultdict[str, float]] = defaultdict(lambda: defaultdict(float))
    furniture_sets: defaultdict[str, Counter[str]] = defaultdict(Counter)
    furniture_distance: defaultdict[str, list[float]] = defaultdict(list)
    room_distance: list[float] = []
    pairs_together: defaultdict[str, Counter[str]] = defaultdict(Counter)
    pairs_adjacent: defaultdict[str, Counter[str]] = defaultdict(Counter)
    houses_seen = 0

    for house in houses:
        houses_seen += 1
        graph = house.graph
        nodes = graph.nodes
        rooms = graph.of_class(NodeClass.ROOM)
        room_count[str(len(rooms))] += 1
        room_sets[set_key(room.label for room in rooms)] += 1
        neighbours: defaultdict[str, set[str]] = defaultdict(set)
        for edge in graph.edges:
            if edge.relation is Relation.ADJACENT and edge.source != edge.target:
                neighbours[edge.source].add(edge.target)
                neighbours[edge.target].add(edge.source)
        _count_type_pairs(rooms, neighbours, pairs_together, pairs_adjacent)
        for room in rooms:  # each house weighs 1 in all: a random house, then a random start room
            known = 1 + len(neighbours[room.id])
            unseen_room_count[str(known)][str(len(rooms) - known)] += 1.0 / len(rooms)
        for room in rooms:
            room_type[room.label] += 1
            pieces: list[str] = []
            for child in graph.children(room.id):
                node = nodes[child]
                if node.node_class is NodeClass.FURNITURE:
                    pieces.append(node.label)
                    furniture_given_room[room.label][node.label] += 1
                    furniture_distance[room.label].append(math.dist(node.position, room.position))
            furniture_count[room.label][str(len(pieces))] += 1
            furniture_sets[room.label][set_key(pieces)] += 1
        for edge in graph.edges:
            if edge.relation is Relation.ADJACENT:
                a, b = nodes[edge.source].label, nodes[edge.target].label
                adjacency[a][b] += 1
                adjacency[b][a] += 1
                room_distance.append(math.dist(nodes[edge.source].position, nodes[edge.target].position))
        for obj in graph.of_class(NodeClass.OBJECT):
            parent_id = graph.parent(obj.id)
            objects_total[obj.label] += 1
            if parent_id is None:
                LOG.warning("%s: object %s has no parent; ignored in the room tables", house.id, obj.id)
                continue
            parent = nodes[parent_id]
            if parent.node_class is NodeClass.FURNITURE:
                object_given_furniture[parent.label][obj.label] += 1
            elif parent.node_class is NodeClass.ROOM:
                objects_direct[obj.label] += 1
            room_id = graph.room_of(obj.id)
            if room_id is not None:
                object_given_room[nodes[room_id].label][obj.label] += 1

    if houses_seen == 0:
        raise StatisticsError("no houses to fit a link model from")

    room_vocabulary = sorted(room_type)
    furniture_vocabulary = sorted({f for row in furniture_given_room.values() for f in row})
    object_vocabulary = sorted(objects_total)
    model = LinkModel(
        room_count=_normalise(room_count, sorted(room_count, key=int), 0.0),
        room_type=_normalise(room_type, room_vocabulary, smoothing),
        room_adjacency=_table(adjacency, room_vocabulary, smoothing),
        furniture_count={k: _normalise(v, sorted(v, key=int), 0.0) for k, v in sorted(furniture_count.items())},
        furniture_given_room=_table(furniture_given_room, furniture_vocabulary, smoothing),
        object_given_furniture=_table(object_given_furniture, object_vocabulary, smoothing),
        object_given_room=_table(object_given_room, object_vocabulary, smoothing),
        direct_in_room={o: objects_direct[o] / objects_total[o] for o in object_vocabulary},
        source=source,
        completion=_completion_tables(smoothed_room_sets(room_sets, room_count, room_type, room_set_smoothing),
                                      unseen_room_count, furniture_sets, furniture_distance, room_distance,
                                      _adjacent_shares(pairs_together, pairs_adjacent)),
    )
    LOG.info("fitted link model from %d houses (pseudo-count %g): %s", houses_seen, smoothing, source)
    return model.validate()


def smoothed_room_sets(room_sets: Mapping[str, int], room_count: Mapping[str, int], room_type: Mapping[str, int],
                       pseudo_houses: float) -> dict[str, float]:
    """``room_sets`` counts smoothed toward the base measure (module doc), as probabilities; keys
    sorted. ``room_count``: houses per room count; ``room_type``: rooms per type (same houses)."""
    houses = sum(room_sets.values())
    if houses == 0:
        return {}
    if pseudo_houses <= 0:
        return {key: room_sets[key] / houses for key in sorted(room_sets)}
    rooms = sum(room_type.values())
    shares = {name: count / rooms for name, count in sorted(room_type.items())}
    weights = {key: float(count) for key, count in room_sets.items()}
    for size_key, size_houses in room_count.items():
        size = int(size_key)
        for labels in itertools.combinations_with_replacement(sorted(shares), size):
            ways = math.factorial(size)
            p = size_houses / houses
            for name, count in Counter(labels).items():
                ways //= math.factorial(count)
                p *= shares[name] ** count
            key = set_key(labels)
            weights[key] = weights.get(key, 0.0) + pseudo_houses * p * ways
    total = houses + pseudo_houses
    return {key: weights[key] / total for key in sorted(weights)}


def _count_type_pairs(rooms: Sequence[Node], neighbours: Mapping[str, set[str]], together: defaultdict[str, Counter[str]],
                      adjacent: defaultdict[str, Counter[str]]) -> None:
    """Add one house's ordered (room, other room) pairs by type, and those sharing a doorway."""
    for room in rooms:
        for other in rooms:
            if other.id != room.id:
                together[room.label][other.label] += 1
                if other.id in neighbours.get(room.id, ()):
                    adjacent[room.label][other.label] += 1


def _adjacent_shares(together: Mapping[str, Mapping[str, int]], adjacent: Mapping[str, Mapping[str, int]]
                     ) -> dict[str, dict[str, float]]:
    """``adjacent_given_types`` (``completion_model``) per type pair seen together: the posterior mean
    share under a Jeffreys prior, (adjacent pairs + 1/2) / (pairs + 1). Why not the plain share: a
    pair always adjacent in the fitted houses (share 1) would make that type impossible to be unseen
    wherever the other is explored, and a held-out house then holds what the tables call impossible."""
    return {room: {other: (adjacent.get(room, {}).get(other, 0) + ADJACENT_PRIOR_PAIRS / 2) / (count + ADJACENT_PRIOR_PAIRS)
                   for other, count in sorted(row.items())}
            for room, row in sorted(together.items())}


def _completion_tables(
    room_sets: Mapping[str, float], unseen_room_count: Mapping[str, Mapping[str, float]], furniture_sets: Mapping[str, Mapping[str, int]],
    furniture_distance: Mapping[str, Sequence[float]], room_distance: Sequence[float],
    adjacent_given_types: Mapping[str, Mapping[str, float]] | None = None,
) -> CompletionTables | None:
    """The joint tables of the module doc (None when the houses hold no adjacent rooms: no distances)."""
    if not room_distance:
        LOG.info("no adjacent rooms in the fitted houses: no completion tables")
        return None
    return CompletionTables(
        room_sets=_normalise(room_sets, sorted(room_sets), 0.0),  # already probabilities (renormalised)
        unseen_room_count={k: _normalise(v, sorted(v, key=int), 0.0) for k, v in sorted(unseen_room_count.items(), key=lambda kv: int(kv[0]))},
        furniture_sets={room: _normalise(row, sorted(row), 0.0) for room, row in sorted(furniture_sets.items())},
        furniture_distance_m={room: quantiles(values) for room, values in sorted(furniture_distance.items())},
        room_distance_m=quantiles(room_distance),
        adjacent_given_types=dict(adjacent_given_types or {}),
    )


def fit_completion_tables(groups: Iterable[tuple[SceneGraph, Sequence[str]]]) -> CompletionTables | None:
    """``CompletionTables`` over groups of rooms, each counted as one house by the ``completion``
    rules of the module doc: a group is (graph, ids of its rooms), e.g. one floor of a building.

    Only ``adjacent`` edges between two rooms of the group count (stairs and lifts are not doorways,
    a room on another floor is not a neighbour); furniture are the rooms' furniture children. None
    when no group holds two adjacent rooms (no distances)."""
    room_sets: Counter[str] = Counter()
    unseen_room_count: defaultdict[str, defaultdict[str, float]] = defaultdict(lambda: defaultdict(float))
    furniture_sets: defaultdict[str, Counter[str]] = defaultdict(Counter)
    furniture_distance: defaultdict[str, list[float]] = defaultdict(list)
    room_distance: list[float] = []
    for graph, room_ids in groups:
        members = set(room_ids)
        if not members:
            continue
        nodes = graph.nodes
        room_sets[set_key(nodes[r].label for r in members)] += 1
        neighbours: defaultdict[str, set[str]] = defaultdict(set)
        for edge in graph.edges:
            if (edge.relation is Relation.ADJACENT and edge.source != edge.target
                    and edge.source in members and edge.target in members):
                neighbours[edge.source].add(edge.target)
                neighbours[edge.target].add(edge.source)
                room_distance.append(math.dist(nodes[edge.source].position, nodes[edge.target].position))
        for room_id in sorted(members):
            known = 1 + len(neighbours[room_id])
            unseen_room_count[str(known)][str(len(members) - known)] += 1.0 / len(members)
            room = nodes[room_id]
            pieces: list[str] = []
            for child in graph.children(room_id):
                node = nodes[child]
                if node.node_class is NodeClass.FURNITURE:
                    pieces.append(node.label)
                    furniture_distance[room.label].append(math.dist(node.position, room.position))
            furniture_sets[room.label][set_key(pieces)] += 1
    # Floors are not smoothed: their tables come from the building generator's own tables, with no
    # held-out houses to choose a strength on.
    return _completion_tables(smoothed_room_sets(room_sets, {}, {}, 0.0), unseen_room_count, furniture_sets,
                              furniture_distance, room_distance)


def _normalise(counts: Mapping[str, int], vocabulary: Sequence[str], smoothing: float) -> dict[str, float]:
    """Add-``smoothing`` normalisation of one row over ``vocabulary`` (keys in vocabulary order)."""
    total = sum(counts.get(v, 0) for v in vocabulary) + smoothing * len(vocabulary)
    return {v: (counts.get(v, 0) + smoothing) / total for v in vocabulary}


def _table(
    rows: Mapping[str, Mapping[str, int]], vocabulary: Sequence[str], smoothing: float
) -> dict[str, dict[str, float]]:
    """Rows with at least one observation, each normalised over the layer vocabulary.

    With no smoothing a row keeps only its observed outcomes (no explicit zeros).
    """
    table: dict[str, dict[str, float]] = {}
    for given in sorted(rows):
        row = rows[given]
        if sum(row.values()) == 0:
            continue
        outcomes = vocabulary if smoothing > 0 else sorted(row)
        table[given] = _normalise(row, outcomes, smoothing)
    return table


def fit_link_model_from_dir(dataset_dir: str | Path, smoothing: float = DEFAULT_PSEUDO_COUNT) -> LinkModel:
    """Fit from every house of a data-set directory (``prophec_msgs_py.dataset`` format)."""
    from prophec_msgs_py.dataset import iter_houses, list_houses

    count = len(list_houses(dataset_dir))
    source = f"fitted:{Path(dataset_dir).resolve().name} ({count} houses, pseudo-count {smoothing:g})"
    return fit_link_model(iter_houses(dataset_dir), smoothing=smoothing, source=source)


def save_fitted_model(dataset_dir: str | Path, out_path: str | Path, smoothing: float = DEFAULT_PSEUDO_COUNT) -> LinkModel:
    """Fit from a data-set directory and write the model JSON (``LinkModel.save`` format)."""
    model = fit_link_model_from_dir(dataset_dir, smoothing=smoothing)
    model.save(out_path)
    LOG.info("wrote %s", out_path)
    return model


#: The link model fitted on the data set's TUNING split, shipped in this package (regenerate with
#: ``prophec_fit_link_model --dataset DIR``): the domain prior and the hallucination tables on data-set
#: houses. Generated houses keep the hand-written tables (``household_tables.default_link_model``).
DATASET_MODEL_RESOURCE = "dataset_link_model.json"


def fit_split_link_model(dataset_dir: str | Path, split: str = "tuning", smoothing: float = DEFAULT_PSEUDO_COUNT) -> LinkModel:
    """Fit from the houses of one split only (``prophec_msgs_py.dataset.SPLIT_HOUSE_NUMBERS``)."""
    from prophec_msgs_py.dataset import Split, describe_split, load_house, split_houses

    files = split_houses(dataset_dir, Split(split))
    source = (f"fitted: data set {describe_split(Split(split))}, {len(files)} houses, pseudo-count {smoothing:g}, "
              f"room sets {ROOM_SET_PSEUDO_HOUSES:g} pseudo-houses")
    houses = (load_house(path, dataset_dir=dataset_dir) for path in files)
    return fit_link_model(houses, smoothing=smoothing, source=source)


def dataset_link_model_path() -> Path:
    """Where the shipped fitted model is on disk (a planner node reads it as ``link_model_file``)."""
    return Path(str(resources.files("prophec_msgs_py").joinpath(DATASET_MODEL_RESOURCE)))


@functools.cache
def dataset_link_model() -> LinkModel:
    """The shipped link model fitted on the tuning split (parsed once per process)."""
    return LinkModel.from_dict(load_resource_json(DATASET_MODEL_RESOURCE))


@bad_input_guard("prophec_fit_link_model")
def main(argv: Sequence[str] | None = None) -> int:
    """``prophec_fit_link_model --dataset DIR [--split tuning] [--out FILE]``: fit one split and save.

    Without ``--out`` it rewrites the model shipped in this package (run from a source checkout)."""
    from prophec_msgs_py.dataset import DatasetError, Split

    parser = CliParser(prog="prophec_fit_link_model", description="Fit the household link model from one split of the data set.")
    parser.add_argument("--dataset", required=True, help="data-set directory (house_NNNN.json + PNG)")
    parser.add_argument("--split", choices=[s.value for s in Split], default=Split.TUNING.value,
                        help="houses to fit on (default tuning: the test split must stay unseen)")
    parser.add_argument("--out", default=None, help=f"where to write the JSON (default: this package's {DATASET_MODEL_RESOURCE})")
    parser.add_argument("--smoothing", type=float, default=DEFAULT_PSEUDO_COUNT, help="add-k pseudo-count")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        model = fit_split_link_model(args.dataset, args.split, smoothing=args.smoothing)
        out = Path(args.out) if args.out else dataset_link_model_path()
        model.save(out)
        sys.stdout.write(f"wrote {out}: {model.source}\n")
    except (DatasetError, StatisticsError, OSError) as err:
        return report_bad_input("prophec_fit_link_model", err)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
