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
  its room's position (by room type); per ``adjacent`` edge the distance between its two rooms.
  These joint tables are not smoothed: the ``fitted`` hallucination draws only sets the data holds.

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
from prophec_msgs_py.scene_graph import NodeClass, Relation, SceneGraph

LOG = logging.getLogger(__name__)

#: Add-k pseudo-count (in observations) for the categorical type tables; see the module docstring.
DEFAULT_PSEUDO_COUNT = 0.01


class StatisticsError(ValueError):
    """Fitting is impossible (no houses, a negative pseudo-count)."""


def fit_link_model(
    houses: Iterable[House], smoothing: float = DEFAULT_PSEUDO_COUNT, source: str = "fitted"
) -> LinkModel:
    """Count the houses' structure and return a validated ``LinkModel``."""
    if not (isinstance(smoothing, (int, float)) and math.isfinite(smoothing) and smoothing >= 0):
        raise StatisticsError(f"smoothing: {smoothing!r} must be a finite number >= 0")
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
        completion=_completion_tables(room_sets, unseen_room_count, furniture_sets, furniture_distance, room_distance),
    )
    LOG.info("fitted link model from %d houses (pseudo-count %g): %s", houses_seen, smoothing, source)
    return model.validate()


def _completion_tables(
    room_sets: Mapping[str, int], unseen_room_count: Mapping[str, Mapping[str, float]], furniture_sets: Mapping[str, Mapping[str, int]],
    furniture_distance: Mapping[str, Sequence[float]], room_distance: Sequence[float],
) -> CompletionTables | None:
    """The joint tables of the module doc (None when the houses hold no adjacent rooms: no distances)."""
    if not room_distance:
        LOG.info("no adjacent rooms in the fitted houses: no completion tables")
        return None
    return CompletionTables(
        room_sets=_normalise(room_sets, sorted(room_sets), 0.0),
        unseen_room_count={k: _normalise(v, sorted(v, key=int), 0.0) for k, v in sorted(unseen_room_count.items(), key=lambda kv: int(kv[0]))},
        furniture_sets={room: _normalise(row, sorted(row), 0.0) for room, row in sorted(furniture_sets.items())},
        furniture_distance_m={room: quantiles(values) for room, values in sorted(furniture_distance.items())},
        room_distance_m=quantiles(room_distance),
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
    return _completion_tables(room_sets, unseen_room_count, furniture_sets, furniture_distance, room_distance)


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
    source = f"fitted: data set {describe_split(Split(split))}, {len(files)} houses, pseudo-count {smoothing:g}"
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
