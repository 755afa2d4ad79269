"""Procedural multi-floor buildings: seeded homes (2-3 floors, 8-20 rooms) and offices (any room
count over 1-5 floors; presets of 36, 100 and 200 rooms), one occupancy grid per floor.

Built from the house generator's pieces (``prophec_sim.world.generator``: guillotine split, doorway
neighbours, room-type growth, plan carving, furnishing, the reachability check), so a floor of a
building is laid out, typed and furnished exactly like a house; what is new is the floor plan's
*core band* and the floors:

1. Every floor of a building shares one footprint and one core band, a strip of structural rooms
   drawn once per building so that they lie at the same place on every floor: offices
   ``corridor | stair_hall | corridor | lift_lobby | corridor`` across the middle (a wing of rooms
   on each side), homes ``stair_hall | hallway`` along the bottom (one wing above it).
2. Each wing is split into rooms (``_split_footprint`` within the wing) whose types grow over the
   doorway neighbours (``_assign_types``) from the floor's tables: office wings from the office
   tables (``prophec_msgs_py.building_tables``), a home's ground floor from the household tables,
   its upper floors from the household tables restricted to the home rules' upper-floor types.
3. Doorways: the wing's type tree plus the house generator's extra doorways, the band's segments in
   a chain, and every wing room touching a corridor (hallway) opens onto it (its longest shared wall).
4. Stair halls of consecutive floors are joined by ``stairs`` edges, the lift lobbies of all floors
   pairwise by ``lift`` edges (a ride between any two floors; costs in ``scene_graph``).

Validity, as for houses: per floor, every approach point lies in one free component of that floor's
grid; over the building, every room is reachable from every other along doorways, stairs and lifts.
A floor that breaks a layout rule is redrawn from its next derived seed ``(seed, 1 + floor,
attempt)``; the building-level draws (floor and room counts, band) come from ``(seed, 0)``, so a
building is a pure function of its seed and config.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field, replace
from enum import Enum
from collections.abc import Iterable
from typing import Any

import numpy as np

from prophec_msgs_py.building_tables import (
    OFFICE_BUILDING_LABEL,
    link_model_for_graph,
    load_building_tables,
)
from prophec_msgs_py.house import House
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.household_tables import HouseholdTables, load_household_tables
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import FLOOR_LABELS, Edge, Node, NodeClass, Relation, SceneGraph

from prophec_sim.world.generator import (
    room_statistics,
    GenerationFailed,
    GeneratorConfig,
    GeneratorError,
    _assign_types,
    _box_m,
    _Cells,
    _carve_plan,
    _check_reachable,
    _connected,
    _floor,
    _furnish_room,
    _room_nodes,
    _IdMaker,
    _neighbours,
    _Neighbours,
    _point,
    _Rect,
    _Retry,
    _split_footprint,
)

LOG = logging.getLogger(__name__)

#: Labels of the structural rooms of the core band.
CORRIDOR = "corridor"
HALLWAY = "hallway"
STAIR_HALL = "stair_hall"
LIFT_LOBBY = "lift_lobby"
#: Band rooms a wing room may open onto.
PASSAGE_LABELS = frozenset({CORRIDOR, HALLWAY})

MAX_FLOORS = len(FLOOR_LABELS)

#: Core band rooms per office floor (three corridor segments, the stair hall, the lift lobby).
OFFICE_CORE_ROOMS = 5
#: Core band rooms per home floor (stair hall, hallway).
HOME_CORE_ROOMS = 2
#: Least wing rooms per office floor (one per wing).
OFFICE_MIN_WING_ROOMS = 2
#: Corridor segments of an office band (west of the stair hall, between stair hall and lift lobby, east).
OFFICE_CORRIDORS = 3
#: Floor counts a home draws from (weights: ``BuildingConfig.home_floor_weights``).
HOME_FLOOR_CHOICES = (2, 3)
#: Chance that a home's stair hall sits at the west end of its band (else the east end).
HOME_STAIRS_WEST_PROBABILITY = 0.5

BUILDING_IDS = {"home": "house", "office": "building"}
BUILDING_LABELS = {"home": "house", "office": OFFICE_BUILDING_LABEL}


class BuildingKind(str, Enum):
    HOME = "home"
    OFFICE = "office"


@dataclass(frozen=True)
class BuildingConfig:
    """Building parameters (lengths in metres, areas in square metres).

    Attributes:
        kind: home or office.
        rooms: total rooms of an office (core band included); homes draw their count (``None``).
        floors: floors of an office (1..5); homes draw 2 or 3 (``None``).
        layout: the house generator's geometry (resolution, walls, doorways, clearances, attempts);
            its footprint and ``max_rooms`` are replaced by the building's.
        band_depth_m: depth of the core band (corridor width).
        stair_hall_width_m, lift_lobby_width_m: widths of the stair hall and the lift lobby along the band.
        wing_depth_m: depth of a wing (offices: each side of the corridor; homes: above the band).
        office_room_area_m2: mean floor area wanted per office wing room (sets the footprint width).
        home_width_m: footprint width of a home.
        home_floor_weights: P(2 floors), P(3 floors) of a home (``HOME_FLOOR_CHOICES``).
        home_max_wing_rooms: most wing rooms per home floor, for 2 and for 3 floors (keeps 8-20 rooms).
    """

    kind: BuildingKind = BuildingKind.OFFICE
    rooms: int | None = 36
    floors: int | None = 3
    layout: GeneratorConfig = field(default_factory=GeneratorConfig)
    band_depth_m: float = 2.4
    stair_hall_width_m: float = 4.0
    lift_lobby_width_m: float = 3.0
    wing_depth_m: float = 8.0
    office_room_area_m2: float = 24.0
    home_width_m: float = 12.0
    home_floor_weights: tuple[float, float] = (0.6, 0.4)
    home_max_wing_rooms: tuple[int, int] = (6, 4)

    def validate(self) -> BuildingConfig:
        try:
            kind = BuildingKind(self.kind)
        except ValueError:
            raise GeneratorError(f"kind: {self.kind!r} is not one of {[k.value for k in BuildingKind]}") from None
        object.__setattr__(self, "kind", kind)
        self.layout.validate()
        for name in ("band_depth_m", "stair_hall_width_m", "lift_lobby_width_m", "wing_depth_m",
                     "office_room_area_m2", "home_width_m"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value <= 0:
                raise GeneratorError(f"{name}: {value!r} must be a finite number > 0")
        if self.wing_depth_m < self.layout.min_room_side_m:
            raise GeneratorError(f"wing_depth_m: {self.wing_depth_m!r} is below layout.min_room_side_m")
        door_wall = self.layout.door_width_m + 2 * self.layout.door_corner_clearance_m + self.layout.wall_thickness_m
        if self.band_depth_m < max(door_wall, 2 * self.layout.furniture_clearance_m + self.layout.wall_thickness_m):
            raise GeneratorError(f"band_depth_m: {self.band_depth_m!r} cannot hold a doorway between band rooms")
        if kind is BuildingKind.OFFICE:
            floors, rooms = self.floors, self.rooms
            if not isinstance(floors, int) or isinstance(floors, bool) or not 1 <= floors <= MAX_FLOORS:
                raise GeneratorError(f"floors: {floors!r} must be a whole number in 1..{MAX_FLOORS} for an office")
            least = floors * (OFFICE_CORE_ROOMS + OFFICE_MIN_WING_ROOMS)
            if not isinstance(rooms, int) or isinstance(rooms, bool) or rooms < least:
                raise GeneratorError(f"rooms: {rooms!r} must be a whole number >= {least} for {floors} office floors")
        elif self.rooms is not None or self.floors is not None:
            raise GeneratorError("rooms, floors: a home draws its own (leave them None)")
        weights = self.home_floor_weights
        if (len(weights) != len(HOME_FLOOR_CHOICES) or not all(math.isfinite(w) and w >= 0 for w in weights)
                or sum(weights) <= 0):
            raise GeneratorError(f"home_floor_weights: {weights!r} must be {len(HOME_FLOOR_CHOICES)} weights >= 0, not all 0")
        least = load_household_tables().room_count.min
        most = self.home_max_wing_rooms
        if len(most) != len(HOME_FLOOR_CHOICES) or not all(isinstance(n, int) and n >= least for n in most):
            raise GeneratorError(f"home_max_wing_rooms: {most!r} must be {len(HOME_FLOOR_CHOICES)} whole numbers >= {least}")
        return self

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["kind"] = BuildingKind(self.kind).value
        return data


#: Named buildings (``--building NAME``): a home and three office sizes (36, 100, 200 rooms).
PRESETS: dict[str, BuildingConfig] = {
    "home": BuildingConfig(kind=BuildingKind.HOME, rooms=None, floors=None),
    "office36": BuildingConfig(rooms=36, floors=3),
    "office100": BuildingConfig(rooms=100, floors=4),
    "office200": BuildingConfig(rooms=200, floors=5),
}


@dataclass(frozen=True)
class _Plan:
    """The building-level draws shared by every floor."""

    floors: int
    wing_rooms: tuple[tuple[int, ...], ...]  # per floor, rooms per wing
    cells: _Cells
    band: tuple[tuple[_Rect, str], ...]  # core band rectangles and labels, west to east
    wings: tuple[_Rect, ...]


def _office_plan(rng: np.random.Generator, config: BuildingConfig) -> _Plan:
    assert config.rooms is not None and config.floors is not None
    per_floor = [config.rooms // config.floors + (1 if f < config.rooms % config.floors else 0)
                 for f in range(config.floors)]
    wing_rooms = tuple((n - OFFICE_CORE_ROOMS) // 2 for n in per_floor)
    wing_rooms_2 = tuple((a, n - OFFICE_CORE_ROOMS - a) for a, n in zip(wing_rooms, per_floor))
    most = max(max(w) for w in wing_rooms_2)
    core_width = config.stair_hall_width_m + config.lift_lobby_width_m + OFFICE_CORRIDORS * config.layout.min_room_side_m
    width_m = max(core_width, most * config.office_room_area_m2 / config.wing_depth_m)
    height_m = 2 * config.wing_depth_m + config.band_depth_m
    cells = _cells(config, width_m, height_m)
    res = config.layout.resolution_m
    b0 = round(config.wing_depth_m / res)
    b1 = b0 + round(config.band_depth_m / res)
    stair_w, lift_w = round(config.stair_hall_width_m / res), round(config.lift_lobby_width_m / res)
    free = cells.width - stair_w - lift_w - OFFICE_CORRIDORS * cells.min_side  # slack shared by the corridors
    cuts = np.sort(rng.uniform(0.0, free, OFFICE_CORRIDORS - 1)).round().astype(int)
    s0 = cells.min_side + int(cuts[0])
    l0 = s0 + stair_w + cells.min_side + int(cuts[1] - cuts[0])
    band = (
        (_Rect(b0, b1, 0, s0), CORRIDOR),
        (_Rect(b0, b1, s0, s0 + stair_w), STAIR_HALL),
        (_Rect(b0, b1, s0 + stair_w, l0), CORRIDOR),
        (_Rect(b0, b1, l0, l0 + lift_w), LIFT_LOBBY),
        (_Rect(b0, b1, l0 + lift_w, cells.width), CORRIDOR),
    )
    wings = (_Rect(0, b0, 0, cells.width), _Rect(b1, cells.height, 0, cells.width))
    return _Plan(config.floors, wing_rooms_2, cells, band, wings)


def _home_plan(rng: np.random.Generator, config: BuildingConfig, tables: HouseholdTables) -> _Plan:
    weights = np.asarray(config.home_floor_weights, dtype=float)
    choice = int(rng.choice(len(HOME_FLOOR_CHOICES), p=weights / weights.sum()))
    floors = HOME_FLOOR_CHOICES[choice]
    counts = tables.room_count.truncated(config.home_max_wing_rooms[choice])
    wing_rooms = tuple((counts.sample(rng),) for _ in range(floors))
    height_m = config.wing_depth_m + config.band_depth_m
    cells = _cells(config, config.home_width_m, height_m)
    res = config.layout.resolution_m
    b1 = round(config.band_depth_m / res)
    stair_w = round(config.stair_hall_width_m / res)
    if rng.random() < HOME_STAIRS_WEST_PROBABILITY:
        band = ((_Rect(0, b1, 0, stair_w), STAIR_HALL), (_Rect(0, b1, stair_w, cells.width), HALLWAY))
    else:
        band = ((_Rect(0, b1, 0, cells.width - stair_w), HALLWAY), (_Rect(0, b1, cells.width - stair_w, cells.width), STAIR_HALL))
    return _Plan(floors, wing_rooms, cells, band, (_Rect(b1, cells.height, 0, cells.width),))


def _cells(config: BuildingConfig, width_m: float, height_m: float) -> _Cells:
    res = config.layout.resolution_m
    layout = replace(config.layout, footprint_width_m=math.ceil(width_m / res) * res, footprint_height_m=height_m)
    return _Cells.of(layout)


def _upper_floor_tables(tables: HouseholdTables) -> HouseholdTables:
    """The household tables as a home's upper floor draws them (home rules of the building tables)."""
    rules = load_building_tables().home
    allowed = [t in rules.upper_floor_room_types for t in tables.first_room_type.outcomes]
    first = tables.first_room_type.restricted(allowed)
    if first is None:
        raise GeneratorError("building tables: no upper-floor room type can start a floor")
    caps = {t: (cap if t in rules.upper_floor_room_types else 0) for t, cap in tables.room_type_cap.items()}
    return replace(tables, first_room_type=first, room_type_cap=caps,
                   house_requires_any_of=rules.upper_floor_requires_any_of)


@dataclass
class _FloorParts:
    """One floor's nodes and edges (room ids in plan order) and its grid."""

    rooms: list[Node]
    furniture: list[Node]
    objects: list[Node]
    edges: list[Edge]
    grid: OccupancyGrid
    band_ids: dict[str, str]  # structural label -> room id (the first one of the label)
    doors: int


def _floor_attempt(
    rng: np.random.Generator, plan: _Plan, level: int, tables: HouseholdTables, config: BuildingConfig,
    new_id: _IdMaker, floor_id: str,
) -> _FloorParts:
    cells, layout = plan.cells, config.layout
    res = layout.resolution_m
    rects = [r for r, _ in plan.band]
    labels: list[str] = [label for _, label in plan.band]
    wing_of: list[int] = [-1] * len(rects)
    for w, (wing, n) in enumerate(zip(plan.wings, plan.wing_rooms[level])):
        pieces = _split_footprint(rng, n, cells, layout, wing)
        rects.extend(pieces)
        wing_of.extend([w] * len(pieces))
        labels.extend([""] * len(pieces))  # typed below
    floors = [_floor(r, cells) for r in rects]
    pairs = _neighbours(rects, floors, cells)
    doors: list[_Neighbours] = []
    tree_doors = 0
    for w in range(len(plan.wings)):
        members = [i for i in range(len(rects)) if wing_of[i] == w]
        local = {g: k for k, g in enumerate(members)}
        wing_pairs = [p for p in pairs if p.a in local and p.b in local]
        local_pairs = [replace(p, a=local[p.a], b=local[p.b]) for p in wing_pairs]
        if not _connected(len(members), local_pairs):
            raise _Retry(f"floor {level} wing {w}: rooms are not all joined by walls that fit a doorway")
        types, tree = _assign_types(rng, [floors[g] for g in members], local_pairs, tables)
        for g, t in zip(members, types):
            labels[g] = t
        in_tree = {k for k, _, _ in tree}
        tree_doors += len(tree)
        extra_draws = rng.random(len(wing_pairs))
        for k, p in enumerate(wing_pairs):
            ta, tb = labels[p.a], labels[p.b]
            plausible = tables.room_adjacency[ta].probability(tb) > 0 and tables.room_adjacency[tb].probability(ta) > 0
            if k in in_tree or (plausible and extra_draws[k] < layout.extra_door_probability):
                doors.append(p)
    band_count = len(plan.band)
    doors.extend(p for p in pairs if p.a < band_count and p.b < band_count)
    best: dict[int, _Neighbours] = {}
    for p in pairs:
        for room, other in ((p.a, p.b), (p.b, p.a)):
            if wing_of[room] >= 0 and other < band_count and labels[other] in PASSAGE_LABELS:
                if room not in best or p.hi - p.lo > best[room].hi - best[room].lo:
                    best[room] = p
    if {wing_of[room] for room in best} != set(range(len(plan.wings))):
        raise _Retry(f"floor {level}: a wing has no room opening onto the core band")
    doors.extend(best[room] for room in sorted(best))
    occupied, door_points = _carve_plan(rng, floors, doors, cells, res)

    room_ids = [new_id(label) for label in labels]
    rooms, adjacent = _room_nodes(room_ids, labels, floors, doors, door_points, cells, res)
    edges: list[Edge] = [Edge(floor_id, rid, Relation.CONTAINS) for rid in room_ids] + adjacent

    furniture: list[Node] = []
    objects: list[Node] = []
    structural = load_building_tables().home.structural_objects
    for rid, label, f in zip(room_ids, labels, floors):
        if label in tables.furniture:
            _furnish_room(rng, rid, label, f, cells, layout, tables, new_id, furniture, objects, edges)
        elif label in structural:
            box = _box_m(f, cells, res, layout.furniture_clearance_m)
            for obj in structural[label].sample(rng):
                oid = new_id(obj)
                opos = _point(rng.uniform(box[0], box[1]), rng.uniform(box[2], box[3]))
                objects.append(Node(oid, NodeClass.OBJECT, obj, opos, opos))
                edges.append(Edge(rid, oid, Relation.CONTAINS))
    grid = OccupancyGrid(occupied, res, (0.0, 0.0))
    _check_reachable(grid, [*rooms, *furniture, *objects])
    band_ids: dict[str, str] = {}
    for rid, label in zip(room_ids[:band_count], labels[:band_count]):
        band_ids.setdefault(label, rid)
    LOG.debug("floor %d: %d rooms, %d doorways (%d in wing trees)", level, len(rooms), len(doors), tree_doors)
    return _FloorParts(rooms, furniture, objects, edges, grid, band_ids, len(doors))


def _rooms_connected(graph: SceneGraph) -> bool:
    """Every room reachable from the first along doorways, stairs and lifts (breadth-first)."""
    rooms = [n.id for n in graph.of_class(NodeClass.ROOM)]
    if not rooms:
        return False
    links: dict[str, list[str]] = {r: [] for r in rooms}
    for edge in graph.edges:
        if edge.relation in (Relation.ADJACENT, Relation.STAIRS, Relation.LIFT):
            links[edge.source].append(edge.target)
            links[edge.target].append(edge.source)
    seen, stack = {rooms[0]}, [rooms[0]]
    while stack:
        for nxt in links[stack.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return len(seen) == len(rooms)


def generate_building(seed: int, config: BuildingConfig = PRESETS["office36"]) -> House:
    """A valid multi-floor building for ``seed``: same seed and config, identical building."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise GeneratorError(f"seed: {seed!r} must be a whole number >= 0")
    seed = int(seed)
    config.validate()
    household = load_household_tables()
    kind = BuildingKind(config.kind)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0]))
    if kind is BuildingKind.OFFICE:
        plan = _office_plan(rng, config)
        floor_tables = [load_building_tables().office] * plan.floors
    else:
        plan = _home_plan(rng, config, household)
        floor_tables = [household] + [_upper_floor_tables(household)] * (plan.floors - 1)
    res = config.layout.resolution_m
    m = plan.cells.margin
    centre = _point(m * res + plan.cells.width * res / 2, m * res + plan.cells.height * res / 2)
    building_id = BUILDING_IDS[kind.value]
    nodes: list[Node] = [Node(building_id, NodeClass.BUILDING, BUILDING_LABELS[kind.value], centre)]
    edges: list[Edge] = []
    grids: dict[str, OccupancyGrid] = {}
    parts: list[_FloorParts] = []
    attempts: list[int] = []
    new_id = _IdMaker()
    for level in range(plan.floors):
        floor_id = f"floor{level}"
        nodes.append(Node(floor_id, NodeClass.FLOOR, FLOOR_LABELS[level], centre))
        edges.append(Edge(building_id, floor_id, Relation.CONTAINS))
        reasons: list[str] = []
        for attempt in range(config.layout.max_attempts):
            floor_rng = np.random.default_rng(np.random.SeedSequence([seed, 1 + level, attempt]))
            ids = new_id.fork()
            try:
                floor = _floor_attempt(floor_rng, plan, level, floor_tables[level], config, ids, floor_id)
            except _Retry as why:
                LOG.debug("seed %d floor %d attempt %d rejected: %s", seed, level, attempt, why)
                reasons.append(str(why))
                continue
            new_id = ids
            break
        else:
            raise GenerationFailed(
                f"seed {seed}: floor {level}: no valid plan in {config.layout.max_attempts} attempts (last: {reasons[-1]})"
            )
        parts.append(floor)
        attempts.append(attempt)
        grids[floor_id] = floor.grid
    for floor in parts:
        nodes.extend(floor.rooms)
    for floor in parts:
        nodes.extend(floor.furniture)
    for floor in parts:
        nodes.extend(floor.objects)
    for floor in parts:
        edges.extend(floor.edges)
    stair_halls = [f.band_ids[STAIR_HALL] for f in parts]
    edges.extend(Edge(a, b, Relation.STAIRS) for a, b in zip(stair_halls, stair_halls[1:]))
    lobbies = [f.band_ids[LIFT_LOBBY] for f in parts if LIFT_LOBBY in f.band_ids]
    edges.extend(Edge(a, b, Relation.LIFT) for i, a in enumerate(lobbies) for b in lobbies[i + 1 :])
    graph = SceneGraph(nodes, edges)
    if not _rooms_connected(graph):
        raise GenerationFailed(f"seed {seed}: the floors' rooms are not all joined")  # cannot happen by construction
    meta = {
        "seed": seed,
        "kind": kind.value,
        "floors": plan.floors,
        "rooms": sum(len(f.rooms) for f in parts),
        "rooms_per_floor": [len(f.rooms) for f in parts],
        "doors": sum(f.doors for f in parts),
        "floor_attempts": attempts,
        "stair_halls": stair_halls,
        "lift_lobbies": lobbies,
        "tables": [t.name for t in floor_tables],
        "building_config": config.to_dict(),
    }
    name = f"{kind.value}{meta['rooms']}"
    return House(id=f"gen-{name}-{seed}", graph=graph, grid=grids["floor0"],
                 source=f"building_generator:{name}:seed={seed}", meta=meta, floor_grids=grids)


def generate_preset(name: str, seed: int) -> House:
    """``generate_building`` with one of ``PRESETS`` (``home``, ``office36``, ``office100``, ``office200``)."""
    try:
        config = PRESETS[name]
    except KeyError:
        raise GeneratorError(f"building: {name!r} is not one of {sorted(PRESETS)}") from None
    return generate_building(seed, config)


def measure_office_statistics(seeds: Iterable[int], config: BuildingConfig = PRESETS["office36"]) -> dict[str, Any]:
    """Room-type and doorway counts over generated offices (the office tables' ``measured`` section,
    which the office link model's ``room_type`` and ``room_adjacency`` are read from).

    ``doorway_counts[T][U]`` counts, over every doorway of every room of type T, the rooms of type U
    on the other side (each adjacent pair counted once from each end; stairs and lifts are not doorways).
    """
    graphs = (generate_building(seed, config).graph for seed in seeds)
    return room_statistics(graphs, load_building_tables().office.room_types)


#: Presets whose floors the floor statistics are measured over, per building kind.
FLOOR_STATISTICS_PRESETS = {"office": ("office36", "office100", "office200"), "home": ("home",)}


def measure_floor_statistics(seeds: Iterable[int], kind: str) -> dict[str, Any]:
    """Floor counts and rooms per floor (by floor label) over the generated buildings of ``kind``'s
    presets (``FLOOR_STATISTICS_PRESETS``), every seed of each: the ``floors`` section of the
    building tables, which the link models' ``floor_count`` and ``floor_room_count`` are read from."""
    try:
        presets = FLOOR_STATISTICS_PRESETS[kind]
    except KeyError:
        raise GeneratorError(f"kind: {kind!r} is not one of {sorted(FLOOR_STATISTICS_PRESETS)}") from None
    floor_counts: dict[str, int] = {}
    room_counts: dict[str, dict[str, int]] = {}
    buildings = 0
    seed_list = list(seeds)
    for preset in presets:
        for seed in seed_list:
            house = generate_preset(preset, seed)
            buildings += 1
            per_floor = house.meta["rooms_per_floor"]
            key = str(len(per_floor))
            floor_counts[key] = floor_counts.get(key, 0) + 1
            for level, rooms in enumerate(per_floor):
                row = room_counts.setdefault(FLOOR_LABELS[level], {})
                row[str(rooms)] = row.get(str(rooms), 0) + 1
    return {
        "buildings": buildings,
        "presets": list(presets),
        "floor_labels": [label for label in FLOOR_LABELS if label in room_counts],
        "floor_counts": dict(sorted(floor_counts.items(), key=lambda kv: int(kv[0]))),
        "floor_room_counts": {
            label: dict(sorted(row.items(), key=lambda kv: int(kv[0]))) for label, row in room_counts.items()
        },
    }


#: Floor groups of the fitted building completion tables per kind: floor label -> group. Every office
#: floor is drawn from the office tables; a home's ground floor from the household tables, its upper
#: floors from the upper-floor rules (``_upper_floor_tables``).
FLOOR_COMPLETION_GROUPS = {
    "office": {label: "office_floor" for label in FLOOR_LABELS},
    "home": {label: "ground_floor" if label == FLOOR_LABELS[0] else "upper_floors" for label in FLOOR_LABELS},
}


def fit_building_completion(seeds: Iterable[int]) -> dict[str, Any]:
    """The ``building_completion_tables.json`` document (``prophec_msgs_py.building_completion``) over
    the generated buildings of every kind's presets (``FLOOR_STATISTICS_PRESETS``) and ``seeds``: per
    floor group, ``statistics.fit_completion_tables`` with each floor counted as one house."""
    from prophec_msgs_py.building_completion import BUILDING_COMPLETION_FORMAT
    from prophec_msgs_py.statistics import fit_completion_tables

    seed_list = list(seeds)
    kinds: dict[str, Any] = {}
    for kind, presets in FLOOR_STATISTICS_PRESETS.items():
        groups = FLOOR_COMPLETION_GROUPS[kind]
        members: dict[str, list[tuple[SceneGraph, list[str]]]] = {}
        for preset in presets:
            for seed in seed_list:
                graph = generate_preset(preset, seed).graph
                by_floor: dict[str, list[str]] = {}
                for room in graph.of_class(NodeClass.ROOM):
                    by_floor.setdefault(graph.floor_of(room.id) or "", []).append(room.id)
                for floor in graph.of_class(NodeClass.FLOOR):
                    members.setdefault(groups[floor.label], []).append((graph, by_floor.get(floor.id, [])))
        fitted: dict[str, Any] = {}
        for group in sorted(members):
            tables = fit_completion_tables(members[group])
            if tables is not None:
                fitted[group] = {"floors": len(members[group]), "tables": tables.to_dict()}
        used = {label: group for label, group in groups.items() if group in fitted}
        kinds[kind] = {"presets": list(presets), "floor_groups": used, "groups": fitted}
    first, last = (seed_list[0], seed_list[-1]) if seed_list else (0, -1)
    return {"format": BUILDING_COMPLETION_FORMAT, "seeds": f"{first}..{last}", "kinds": kinds}


def link_model_for(house: House) -> LinkModel | None:
    """The link model a planner should use on ``house``: the office one for generated offices, the
    household one with the homes' floor tables for generated homes, else None (the planner's
    default). The rule lives in ``building_tables.link_model_for_graph``, shared with the planner
    node and bag verification."""
    return link_model_for_graph(house.graph)
