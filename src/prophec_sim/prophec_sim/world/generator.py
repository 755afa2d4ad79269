"""Procedural households: a floor plan (occupancy grid) and its ground-truth scene graph.

Why a generator of our own: the data set is fixed at 700 houses with pixel-only geometry; the
generator gives any number of metric houses drawn from the project's household tables
(``prophec_msgs_py.household_tables``), the same tables the planner's default link model is built
from, so the planner's hallucinations imagine the kind of house it searches.

A house is built in one pass from a ``numpy.random.Generator`` seeded by ``(seed, attempt)``:

1. the footprint (about 14 m x 14 m inside) is split recursively into axis-aligned rectangles, one
   per room (at most ``GeneratorConfig.max_rooms``);
2. rectangles sharing a wall long enough for a doorway are *geometric neighbours*; a room tree grows
   over them from the largest room, sampling each new room's type from P(neighbour | room) of the
   room it is entered from, so every doorway of the tree respects the adjacency table; a few extra
   doorways join other neighbours whose types list each other;
3. walls (``wall_thickness_m``) are everything that is not room floor or a doorway gap
   (``door_width_m``), drawn with numpy slicing;
4. furniture, objects on furniture and objects lying in rooms are sampled from the tables and placed
   on free floor inside their room (furniture with wall clearance and spacing, objects near their
   furniture).

Every house is checked before it is returned: all approach points lie in one 4-connected free
component (one ``scipy.ndimage.label``). An attempt that cannot satisfy the layout rules is retried
with the next derived seed ``(seed, attempt + 1)``, so the result is still a pure function of
``seed`` and the config.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, fields
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from scipy import ndimage

from prophec_msgs_py.house import House
from prophec_msgs_py.household_tables import HouseholdTables, load_household_tables
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Point, Relation, SceneGraph

LOG = logging.getLogger(__name__)

#: Grid resolution of generated houses, metres per cell.
#: Seed of the embedded default household (6 rooms, a laptop on the living-room coffee table).
DEFAULT_HOUSE_SEED = 4

GENERATOR_RESOLUTION_M = 0.05

#: Id and label of the building node (as in the data set).
BUILDING_ID = "house"
BUILDING_LABEL = "house"

#: Decimals kept in node coordinates (millimetres): readable JSON, identical floats on every run.
COORDINATE_DECIMALS = 3

#: Candidate points drawn per furniture piece when spreading furniture over a room.
FURNITURE_CANDIDATES_PER_PIECE = 24

#: Type assignments tried on one floor plan before a new plan is drawn.
TYPE_ASSIGNMENT_TRIES = 8


class GeneratorError(ValueError):
    """Bad generator input (config or seed); the message names the parameter."""


class GenerationFailed(GeneratorError):
    """No valid house was found for a seed within ``GeneratorConfig.max_attempts``."""


class _Retry(Exception):
    """Internal: this attempt cannot give a valid house; try the next derived seed."""


@dataclass(frozen=True)
class GeneratorConfig:
    """Generator parameters (lengths in metres).

    Attributes:
        max_rooms: rooms per house at most; the room-count table is truncated to it.
        resolution_m: occupancy-grid cell size, metres per cell.
        footprint_width_m, footprint_height_m: inside size of the house (outer walls lie beyond it).
        margin_m: occupied border around the footprint (outer walls and outside), metres.
        wall_thickness_m: thickness of inner walls.
        door_width_m: width of a doorway gap.
        door_corner_clearance_m: least distance between a doorway and the end of its wall.
        min_room_side_m: least side of a room rectangle (wall centre to wall centre).
        split_fraction_low, split_fraction_high: where a rectangle is split, as a fraction of its side.
        furniture_clearance_m: least distance from a furniture position to a wall.
        furniture_spacing_m: wanted distance between furniture positions of a room (kept when room allows).
        object_offset_m: distance of an object on furniture from the furniture position.
        object_clearance_m: least distance from an object position to a wall.
        extra_door_probability: chance that a non-tree pair of plausible neighbours gets a doorway.
        max_attempts: derived seeds tried before ``GenerationFailed``.
    """

    max_rooms: int = 6
    resolution_m: float = GENERATOR_RESOLUTION_M
    footprint_width_m: float = 14.0
    footprint_height_m: float = 14.0
    margin_m: float = 0.5
    wall_thickness_m: float = 0.2
    door_width_m: float = 1.0
    door_corner_clearance_m: float = 0.2
    min_room_side_m: float = 2.6
    split_fraction_low: float = 0.35
    split_fraction_high: float = 0.65
    furniture_clearance_m: float = 0.35
    furniture_spacing_m: float = 0.6
    object_offset_m: float = 0.3
    object_clearance_m: float = 0.15
    extra_door_probability: float = 0.35
    max_attempts: int = 32

    def validate(self) -> GeneratorConfig:
        for name in ("max_rooms", "max_attempts"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise GeneratorError(f"{name}: {value!r} must be a whole number >= 1")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("max_rooms", "max_attempts"):
                continue
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise GeneratorError(f"{f.name}: {value!r} must be a finite number")
        positive = (
            "resolution_m", "footprint_width_m", "footprint_height_m", "wall_thickness_m", "door_width_m",
            "min_room_side_m", "furniture_clearance_m", "object_clearance_m",
        )
        for name in positive:
            if getattr(self, name) <= 0:
                raise GeneratorError(f"{name}: {getattr(self, name)!r} must be > 0")
        for name in ("margin_m", "door_corner_clearance_m", "furniture_spacing_m", "object_offset_m"):
            if getattr(self, name) < 0:
                raise GeneratorError(f"{name}: {getattr(self, name)!r} must be >= 0")
        if self.margin_m < self.wall_thickness_m:
            raise GeneratorError(f"margin_m: {self.margin_m!r} must hold the outer wall ({self.wall_thickness_m} m)")
        if not 0.0 < self.split_fraction_low <= self.split_fraction_high < 1.0:
            raise GeneratorError("split_fraction_low/high: need 0 < low <= high < 1")
        if not 0.0 <= self.extra_door_probability <= 1.0:
            raise GeneratorError(f"extra_door_probability: {self.extra_door_probability!r} is not a probability")
        floor_side = self.min_room_side_m - self.wall_thickness_m
        if floor_side - 2 * self.furniture_clearance_m <= self.resolution_m:
            raise GeneratorError("min_room_side_m: too small for the wall thickness and the furniture clearance")
        if floor_side < self.door_width_m + 2 * self.door_corner_clearance_m:
            raise GeneratorError("min_room_side_m: a room wall cannot hold a doorway of door_width_m")
        if min(self.footprint_width_m, self.footprint_height_m) < self.min_room_side_m:
            raise GeneratorError("footprint: smaller than one room of min_room_side_m")
        if round(self.wall_thickness_m / self.resolution_m) < 1 or round(self.door_width_m / self.resolution_m) < 1:
            raise GeneratorError("resolution_m: walls and doorways must be at least one cell")
        return self

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# -- geometry in cells ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Rect:
    """Half-open cell ranges [r0, r1) x [c0, c1) in footprint cells (row 0 = lowest y)."""

    r0: int
    r1: int
    c0: int
    c1: int

    @property
    def height(self) -> int:
        return self.r1 - self.r0

    @property
    def width(self) -> int:
        return self.c1 - self.c0

    @property
    def area(self) -> int:
        return self.height * self.width


@dataclass(frozen=True)
class _Neighbours:
    """Two rooms sharing a wall; the doorway may lie anywhere in [lo, hi) along the wall."""

    a: int
    b: int
    vertical: bool  # True: wall runs along y at column ``at`` (b is right of a); False: along x at row ``at``
    at: int
    lo: int
    hi: int


@dataclass(frozen=True)
class _Cells:
    """The config in whole cells."""

    width: int
    height: int
    margin: int
    wall: int
    wall_low: int  # cells of a wall band below/left of its split line
    door: int
    corner: int
    min_side: int

    @classmethod
    def of(cls, config: GeneratorConfig) -> _Cells:
        res = config.resolution_m
        wall = max(1, round(config.wall_thickness_m / res))
        return cls(
            width=round(config.footprint_width_m / res),
            height=round(config.footprint_height_m / res),
            margin=math.ceil(config.margin_m / res - 1e-9),
            wall=wall,
            wall_low=wall // 2,
            door=max(1, round(config.door_width_m / res)),
            corner=math.ceil(config.door_corner_clearance_m / res - 1e-9),
            min_side=math.ceil(config.min_room_side_m / res - 1e-9),
        )


def _split_footprint(
    rng: np.random.Generator, n_rooms: int, cells: _Cells, config: GeneratorConfig, bounds: _Rect | None = None
) -> list[_Rect]:
    """Recursive guillotine split of ``bounds`` (default: the whole footprint): the area-weighted
    choice keeps room sizes even-ish."""
    rects = [bounds if bounds is not None else _Rect(0, cells.height, 0, cells.width)]
    while len(rects) < n_rooms:
        longest = np.array([max(r.height, r.width) for r in rects])
        splittable = longest >= 2 * cells.min_side
        if not splittable.any():
            raise _Retry(f"cannot split the footprint into {n_rooms} rooms")
        weights = np.where(splittable, [r.area for r in rects], 0).astype(float)
        i = int(rng.choice(len(rects), p=weights / weights.sum()))
        rect = rects.pop(i)
        along_cols = rect.width > rect.height or (rect.width == rect.height and rng.random() < 0.5)
        side = rect.width if along_cols else rect.height
        frac = rng.uniform(config.split_fraction_low, config.split_fraction_high)
        cut = int(np.clip(round(frac * side), cells.min_side, side - cells.min_side))
        if along_cols:
            rects[i:i] = [
                _Rect(rect.r0, rect.r1, rect.c0, rect.c0 + cut),
                _Rect(rect.r0, rect.r1, rect.c0 + cut, rect.c1),
            ]
        else:
            rects[i:i] = [
                _Rect(rect.r0, rect.r0 + cut, rect.c0, rect.c1),
                _Rect(rect.r0 + cut, rect.r1, rect.c0, rect.c1),
            ]
    return rects


def _floor(rect: _Rect, cells: _Cells) -> _Rect:
    """Free floor of a room: its rectangle minus half an inner wall on every inner side."""
    high = cells.wall - cells.wall_low
    return _Rect(
        rect.r0 + (high if rect.r0 > 0 else 0),
        rect.r1 - (cells.wall_low if rect.r1 < cells.height else 0),
        rect.c0 + (high if rect.c0 > 0 else 0),
        rect.c1 - (cells.wall_low if rect.c1 < cells.width else 0),
    )


def _neighbours(rects: list[_Rect], floors: list[_Rect], cells: _Cells) -> list[_Neighbours]:
    """Pairs of rooms whose shared wall can hold a doorway with corner clearance."""
    need = cells.door + 2 * cells.corner
    pairs = []
    for a in range(len(rects)):
        for b in range(a + 1, len(rects)):
            for first, second in ((a, b), (b, a)):
                fl, fs = floors[first], floors[second]
                r_first, r_second = rects[first], rects[second]
                if r_first.c1 == r_second.c0:  # second is right of first: wall along y
                    lo, hi = max(fl.r0, fs.r0), min(fl.r1, fs.r1)
                    if hi - lo >= need:
                        pairs.append(_Neighbours(first, second, True, r_first.c1, lo, hi))
                if r_first.r1 == r_second.r0:  # second is above first: wall along x
                    lo, hi = max(fl.c0, fs.c0), min(fl.c1, fs.c1)
                    if hi - lo >= need:
                        pairs.append(_Neighbours(first, second, False, r_first.r1, lo, hi))
    return pairs


def _connected(n: int, pairs: list[_Neighbours]) -> bool:
    seen, stack = {0}, [0]
    links: dict[int, list[int]] = {i: [] for i in range(n)}
    for p in pairs:
        links[p.a].append(p.b)
        links[p.b].append(p.a)
    while stack:
        for j in links[stack.pop()]:
            if j not in seen:
                seen.add(j)
                stack.append(j)
    return len(seen) == n


# -- room types ----------------------------------------------------------------------------------


def _assign_types(
    rng: np.random.Generator, floors: list[_Rect], pairs: list[_Neighbours], tables: HouseholdTables
) -> tuple[list[str], list[tuple[int, int, int]]]:
    """Room types grown along a random tree from the largest room.

    Returns the types and the tree as (pair index, parent room, child room), in growth order.
    """
    room_types = tables.room_types
    caps = np.array([tables.room_type_cap[t] for t in room_types])
    root = int(np.argmax([f.area for f in floors]))
    for _ in range(TYPE_ASSIGNMENT_TRIES):
        counts = np.zeros(len(room_types), dtype=int)
        types: list[str | None] = [None] * len(floors)
        types[root] = tables.first_room_type.sample(rng)
        counts[room_types.index(types[root])] += 1
        tree: list[tuple[int, int, int]] = []
        stuck = False
        while any(t is None for t in types):
            frontier = [
                (k, p.a if types[p.a] is not None else p.b, p.b if types[p.a] is not None else p.a)
                for k, p in enumerate(pairs)
                if (types[p.a] is None) != (types[p.b] is None)
            ]
            weights = np.array([tables.hub_weight[types[parent]] for _, parent, _ in frontier])  # type: ignore[index]
            k, parent, child = frontier[int(rng.choice(len(frontier), p=weights / weights.sum()))]
            dist = tables.room_adjacency[types[parent]].restricted(counts < caps)  # type: ignore[index]
            if dist is None:
                stuck = True
                break
            types[child] = dist.sample(rng)
            counts[room_types.index(types[child])] += 1
            tree.append((k, parent, child))
        if stuck or not tables.house_requires_any_of & set(types):  # type: ignore[arg-type]
            continue
        return [t for t in types if t is not None], tree
    raise _Retry("no room-type assignment respects the adjacency table and the caps")


# -- placement -----------------------------------------------------------------------------------


def _box_m(floor: _Rect, cells: _Cells, res: float, clearance_m: float) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) in map metres of a floor rectangle shrunk by ``clearance_m``."""
    x0 = (cells.margin + floor.c0) * res + clearance_m
    x1 = (cells.margin + floor.c1) * res - clearance_m
    y0 = (cells.margin + floor.r0) * res + clearance_m
    y1 = (cells.margin + floor.r1) * res - clearance_m
    return x0, x1, y0, y1


def _spread_points(
    rng: np.random.Generator, box: tuple[float, float, float, float], k: int, spacing_m: float
) -> np.ndarray:
    """``k`` points in ``box``: random ones at least ``spacing_m`` apart, then farthest-point fill."""
    x0, x1, y0, y1 = box
    n = max(k * FURNITURE_CANDIDATES_PER_PIECE, 1)
    cand = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
    chosen: list[int] = []
    best = np.full(n, np.inf)  # distance of every candidate to the nearest chosen point
    for i in range(n):
        if len(chosen) == k:
            break
        if best[i] >= spacing_m:
            chosen.append(i)
            best = np.minimum(best, np.hypot(*(cand - cand[i]).T))
    while len(chosen) < k:  # the room is too small for the spacing: keep the points as spread as it allows
        i = int(np.argmax(best))
        chosen.append(i)
        best = np.minimum(best, np.hypot(*(cand - cand[i]).T))
    return cand[chosen]


def _point(x: float, y: float) -> Point:
    return (round(float(x), COORDINATE_DECIMALS), round(float(y), COORDINATE_DECIMALS))


# -- the house -----------------------------------------------------------------------------------


def _room_nodes(
    room_ids: Sequence[str], labels: Sequence[str], floors: Sequence[Any], doors: Sequence[Any],
    door_points: Sequence[Point], cells: Any, res: float,
) -> tuple[list[Node], list[Edge]]:
    """Room nodes (box centre as position and stand point, box contour, own doorway points) and one
    ``adjacent`` edge per doorway, in room and door order (houses and buildings alike)."""
    rooms: list[Node] = []
    for i, (rid, label, f) in enumerate(zip(room_ids, labels, floors)):
        x0, x1, y0, y1 = _box_m(f, cells, res, 0.0)
        centre = _point((x0 + x1) / 2, (y0 + y1) / 2)
        contour = (_point(x0, y0), _point(x1, y0), _point(x1, y1), _point(x0, y1))
        doorways = tuple(pt for d, pt in zip(doors, door_points) if i in (d.a, d.b))
        rooms.append(Node(rid, NodeClass.ROOM, label, centre, centre, contour=contour, doorways=doorways))
    edges = []
    for d in doors:
        a, b = sorted((d.a, d.b))
        edges.append(Edge(room_ids[a], room_ids[b], Relation.ADJACENT))
    return rooms, edges


def _attempt(
    rng: np.random.Generator, config: GeneratorConfig, tables: HouseholdTables, cells: _Cells
) -> tuple[SceneGraph, OccupancyGrid, dict[str, Any]]:
    """One try at a house; raises ``_Retry`` when this draw breaks a layout rule."""
    res = config.resolution_m
    n_rooms = tables.room_count.truncated(config.max_rooms).sample(rng)
    rects = _split_footprint(rng, n_rooms, cells, config)
    floors = [_floor(r, cells) for r in rects]
    pairs = _neighbours(rects, floors, cells)
    if not _connected(len(rects), pairs):
        raise _Retry("the floor plan's rooms are not all joined by walls that fit a doorway")
    types, tree = _assign_types(rng, floors, pairs, tables)

    in_tree = {k for k, _, _ in tree}
    extra_draws = rng.random(len(pairs))
    doors = []
    for k, p in enumerate(pairs):
        ta, tb = types[p.a], types[p.b]
        plausible = tables.room_adjacency[ta].probability(tb) > 0 and tables.room_adjacency[tb].probability(ta) > 0
        if k in in_tree or (plausible and extra_draws[k] < config.extra_door_probability):
            doors.append(p)

    occupied, door_points = _carve_plan(rng, floors, doors, cells, res)

    # Nodes and edges.
    new_id = _IdMaker()
    room_ids = [new_id(t) for t in types]
    m = cells.margin
    width_m, height_m = cells.width * res, cells.height * res
    # The building is no place to stand: no approach point (consumers skip it when navigating).
    building_centre = _point(m * res + width_m / 2, m * res + height_m / 2)
    nodes: list[Node] = [Node(BUILDING_ID, NodeClass.BUILDING, BUILDING_LABEL, building_centre)]
    edges: list[Edge] = [Edge(BUILDING_ID, rid, Relation.CONTAINS) for rid in room_ids]
    rooms, adjacent = _room_nodes(room_ids, types, floors, doors, door_points, cells, res)
    nodes += rooms
    edges += adjacent

    furniture_nodes: list[Node] = []
    object_nodes: list[Node] = []
    for rid, label, f in zip(room_ids, types, floors):
        _furnish_room(rng, rid, label, f, cells, config, tables, new_id, furniture_nodes, object_nodes, edges)
    nodes.extend(furniture_nodes)
    nodes.extend(object_nodes)

    grid = OccupancyGrid(occupied, res, (0.0, 0.0))
    _check_reachable(grid, nodes)
    graph = SceneGraph(nodes, edges)
    meta = {
        "rooms": len(rects),
        "doors": len(doors),
        "extra_doors": len(doors) - len(tree),
        # The room tree in growth order: the child's type was drawn from P(neighbour | parent type).
        "room_tree": [[room_ids[parent], room_ids[child]] for _, parent, child in tree],
    }
    return graph, grid, meta


class _IdMaker:
    """Node ids ``<label><n>``, numbered per label in creation order."""

    def __init__(self) -> None:
        self._instance: dict[str, int] = {}

    def fork(self) -> _IdMaker:
        """A copy that numbers on from here (a failed attempt's ids are dropped with its copy)."""
        copy = _IdMaker()
        copy._instance = dict(self._instance)
        return copy

    def __call__(self, label: str) -> str:
        n = self._instance.get(label, 0)
        self._instance[label] = n + 1
        return f"{label}{n}"


def _carve_plan(
    rng: np.random.Generator, floors: list[_Rect], doors: list[_Neighbours], cells: _Cells, res: float
) -> tuple[np.ndarray, list[Point]]:
    """The occupancy array (everything occupied, then floors and doorway gaps carved out with numpy
    slicing) and each doorway's centre point, in ``doors`` order (one position draw per door)."""
    m = cells.margin
    occupied = np.ones((cells.height + 2 * m, cells.width + 2 * m), dtype=bool)
    for f in floors:
        occupied[m + f.r0 : m + f.r1, m + f.c0 : m + f.c1] = False
    door_points: list[Point] = []
    band0 = -cells.wall_low
    for d in doors:
        start = int(rng.integers(d.lo + cells.corner, d.hi - cells.corner - cells.door + 1))
        w0, w1 = d.at + band0, d.at + band0 + cells.wall
        if d.vertical:
            occupied[m + start : m + start + cells.door, m + w0 : m + w1] = False
            door_points.append(_point((m + (w0 + w1) / 2) * res, (m + start + cells.door / 2) * res))
        else:
            occupied[m + w0 : m + w1, m + start : m + start + cells.door] = False
            door_points.append(_point((m + start + cells.door / 2) * res, (m + (w0 + w1) / 2) * res))
    return occupied, door_points


def _furnish_room(
    rng: np.random.Generator,
    rid: str,
    label: str,
    f: _Rect,
    cells: _Cells,
    config: GeneratorConfig,
    tables: HouseholdTables,
    new_id: _IdMaker,
    furniture_nodes: list[Node],
    object_nodes: list[Node],
    edges: list[Edge],
) -> None:
    """Furniture, objects on it and objects lying in room ``rid`` (floor rectangle ``f``), sampled
    from ``tables`` and appended to the given lists."""
    res = config.resolution_m
    kinds = tables.furniture[label].sample(rng)
    furniture_box = _box_m(f, cells, res, config.furniture_clearance_m)
    spots = _spread_points(rng, furniture_box, len(kinds), config.furniture_spacing_m)
    ox0, ox1, oy0, oy1 = _box_m(f, cells, res, config.object_clearance_m)
    fids = []
    for kind, (fx, fy) in zip(kinds, spots):
        fid = new_id(kind)
        fids.append(fid)
        pos = _point(fx, fy)
        furniture_nodes.append(Node(fid, NodeClass.FURNITURE, kind, pos, pos))
        edges.append(Edge(rid, fid, Relation.CONTAINS))
        objects = tables.objects_on_furniture[kind].sample(rng)
        if objects:
            angle = rng.uniform(0.0, 2 * math.pi, len(objects))
            xs = np.clip(fx + config.object_offset_m * np.cos(angle), ox0, ox1)
            ys = np.clip(fy + config.object_offset_m * np.sin(angle), oy0, oy1)
            for obj, x, y in zip(objects, xs, ys):
                oid = new_id(obj)
                opos = _point(x, y)
                object_nodes.append(Node(oid, NodeClass.OBJECT, obj, opos, opos))
                edges.append(Edge(fid, oid, Relation.CONTAINS))
    edges.extend(Edge(fids[i], fids[j], Relation.NEAR) for i in range(len(fids)) for j in range(i + 1, len(fids)))
    lying = tables.objects_in_room[label].sample(rng)
    if lying:
        bx0, bx1, by0, by1 = furniture_box
        xs, ys = rng.uniform(bx0, bx1, len(lying)), rng.uniform(by0, by1, len(lying))
        for obj, x, y in zip(lying, xs, ys):
            oid = new_id(obj)
            opos = _point(x, y)
            object_nodes.append(Node(oid, NodeClass.OBJECT, obj, opos, opos))
            edges.append(Edge(rid, oid, Relation.CONTAINS))


def _check_reachable(grid: OccupancyGrid, nodes: list[Node]) -> None:
    """All approach points on free cells of one 4-connected component (one ndimage.label)."""
    labels, _ = ndimage.label(~grid.occupied)
    pts = np.array([n.approach for n in nodes if n.approach is not None])
    cols = np.floor((pts[:, 0] - grid.origin[0]) / grid.resolution_m).astype(int)
    rows = np.floor((pts[:, 1] - grid.origin[1]) / grid.resolution_m).astype(int)
    inside = (rows >= 0) & (rows < grid.height) & (cols >= 0) & (cols < grid.width)
    if not inside.all():
        raise _Retry("an approach point lies outside the grid")
    found = labels[rows, cols]
    if found.min() == 0 or found.max() != found.min():
        raise _Retry("approach points are not all free and mutually reachable")


def generate_house(seed: int, config: GeneratorConfig = GeneratorConfig()) -> House:
    """A valid household for ``seed``: same seed and config, identical house (graph and grid)."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise GeneratorError(f"seed: {seed!r} must be a whole number >= 0")
    seed = int(seed)
    config.validate()
    tables = load_household_tables()
    if config.max_rooms < tables.room_count.min:
        raise GeneratorError(
            f"max_rooms: {config.max_rooms} is below the smallest room count of the tables ({tables.room_count.min})"
        )
    cells = _Cells.of(config)
    reasons = []
    for attempt in range(config.max_attempts):
        rng = np.random.default_rng(np.random.SeedSequence([seed, attempt]))
        try:
            graph, grid, meta = _attempt(rng, config, tables, cells)
        except _Retry as why:
            LOG.debug("seed %d attempt %d rejected: %s", seed, attempt, why)
            reasons.append(str(why))
            continue
        meta = {"seed": seed, "attempt": attempt, "tables": tables.name, "generator_config": config.to_dict(), **meta}
        return House(id=f"gen-{seed}", graph=graph, grid=grid, source=f"generator:seed={seed}", meta=meta)
    raise GenerationFailed(f"seed {seed}: no valid house in {config.max_attempts} attempts (last: {reasons[-1]})")


def measure_room_statistics(seeds: Iterable[int], config: GeneratorConfig = GeneratorConfig()) -> dict[str, Any]:
    """Room-type and doorway counts over generated houses (the tables' ``measured`` section).

    ``doorway_counts[T][U]`` counts, over every doorway of every room of type T, the rooms of type U
    on the other side (each adjacent pair counted once from each end).
    """
    return room_statistics((generate_house(seed, config).graph for seed in seeds), load_household_tables().room_types)


def room_statistics(graphs: Iterable[SceneGraph], room_types: Sequence[str]) -> dict[str, Any]:
    """Room-type counts and doorway counts (``adjacent`` edges, from each end) over ``graphs``."""
    room_counts = {t: 0 for t in room_types}
    doorways = {t: {u: 0 for u in room_types} for t in room_types}
    houses = 0
    for graph in graphs:
        houses += 1
        for room in graph.of_class(NodeClass.ROOM):
            room_counts[room.label] += 1
        for edge in graph.edges:
            if edge.relation is Relation.ADJACENT:
                a, b = graph.node(edge.source).label, graph.node(edge.target).label
                doorways[a][b] += 1
                doorways[b][a] += 1
    return {
        "houses": houses,
        "room_type_counts": {t: n for t, n in room_counts.items() if n},
        "doorway_counts": {t: {u: n for u, n in row.items() if n} for t, row in doorways.items()},
    }
