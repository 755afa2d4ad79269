"""The map space a partially observed house has not shown yet, and which frontier room leads to it.

Why: the ``fitted`` completion (``fitted_hallucination``) must put an imagined room behind the
doorway that leads to it, in free space nobody has seen, not inside a wall, outside the house or on
top of an explored room. The occupancy grid says where free space is; the observed graph says which
rooms are known. Every free cell is given to the known room it is geodesically nearest to (a
geodesic Voronoi partition from the rooms' stand points, 8-connected moves without corner cutting,
as ``geodesic_fields``): a cell of an explored (or otherwise furnished) room's region is *seen*, a
cell of a frontier room's region is *unseen* and reached through that frontier room. The distance
of a cell is its geodesic metres from its room's stand point: the path through the doorway.

The grid is first merged to cells of about ``UNSEEN_CELL_M`` (``geodesic_fields.coarsen``: a merged
cell is free only if all its cells are, so a position on a free merged cell is on free floor). The
partition is computed once per (grid digest, known rooms with their stand points and seen flags) and
cached (``unseen_space``): a decision that sees the same rooms on the same map costs a look-up. The
partition itself depends only on the stand points (the seen flags only say which regions are
unseen), and the distance field of each stand point is the one geodesic field provider's
(``geodesic_fields``: the graph, the snapping rule ``snap_cell`` and the fields of every grid and
merged cell), so exploring a room reuses the partition and learning a room costs one Dijkstra over
the merged cells.
``unseen_space_reference`` is the slow twin (a plain heapq Dijkstra per room, explicit loops) that
``test_unseen_space`` compares with it. Pure Python, no rclpy.
"""

from __future__ import annotations

import heapq
import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import NodeClass, Point, SceneGraph

from prophec_planner.geodesic_fields import FieldGrid, coarsen, digest_of, field_grid, snap_cell

__all__ = ["FrontierSpace", "KnownRoom", "Region", "UnseenSpace", "frontier_space", "known_rooms", "merge_factor",
           "forget_spaces", "merged_free", "prepare_unseen_space", "snap_cell", "unseen_space", "unseen_space_reference"]

#: Size (metres) of the merged cells imagined rooms and furniture are placed on: fine enough that
#: every doorway of the data set stays open (the thin wall slivers beside some doorways close a few
#: at 0.2 m: 1 room in 100 tuning houses cut off), coarse enough that a 16 m plan has 160 x 160 cells.
UNSEEN_CELL_M = 0.1
#: Slack on the cell-size ratio so that 0.1 / 0.02 merges 5 cells, not 6 (rounding).
_RATIO_TOLERANCE = 1e-9
#: How many partitions (distinct known-room sets) are kept (the fields they are made of are the
#: provider's, ``geodesic_fields``).
MAX_CACHED_SPACES = 16
_SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class KnownRoom:
    """A known room as the partition needs it: its stand point and whether its region is seen."""

    stand_point: Point
    seen: bool


@dataclass(frozen=True, eq=False)
class Region:
    """The free cells of one room's region, sorted by distance (ties: flat cell index)."""

    cells: np.ndarray  # flat indices in the merged grid
    x_m: np.ndarray  # cell centres, map frame
    y_m: np.ndarray
    distance_m: np.ndarray  # geodesic metres from the room's stand point, ascending

    @property
    def farthest_m(self) -> float:
        return float(self.distance_m[-1]) if self.distance_m.size else -math.inf


@dataclass(frozen=True, eq=False)
class UnseenSpace:
    """The partition of one grid's free space among the known rooms (module doc).

    ``owner[row, col]``: index (in ``rooms``) of the room whose region holds the merged cell, -1
    for an occupied cell or free space no known room reaches; ``distance_m``: geodesic metres from
    that room's stand point (inf where ``owner`` is -1)."""

    rooms: tuple[KnownRoom, ...]
    resolution_m: float
    origin: Point
    free: np.ndarray
    owner: np.ndarray
    distance_m: np.ndarray
    seed_cells: tuple[int | None, ...]  # flat merged cell of each room's stand point (None: none)
    #: Regions computed so far, shared by every space of the same partition (same stand points).
    regions: dict[int, Region] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        for array in (self.free, self.owner, self.distance_m):
            array.setflags(write=False)

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.free.shape[0]), int(self.free.shape[1]))

    @property
    def unseen(self) -> np.ndarray:
        """(rows, cols) True on the free cells of a not-seen room's region."""
        seen = np.array([room.seen for room in self.rooms] + [True], dtype=bool)
        return ~seen[self.owner]  # owner -1 indexes the trailing True: not unseen

    def cell_of(self, point: Point) -> tuple[int, int] | None:
        """The merged (row, col) holding ``point``, None outside the grid."""
        col = math.floor((point[0] - self.origin[0]) / self.resolution_m)
        row = math.floor((point[1] - self.origin[1]) / self.resolution_m)
        height, width = self.shape
        if 0 <= row < height and 0 <= col < width:
            return (row, col)
        return None

    def owner_of(self, point: Point) -> int:
        """The room index whose region holds ``point`` (-1: a wall, outside, or unreached)."""
        cell = self.cell_of(point)
        return -1 if cell is None else int(self.owner[cell])

    def region(self, room: int) -> Region:
        """The region of ``rooms[room]`` (computed once)."""
        regions = self.regions
        found = regions.get(room)
        if found is None:
            flat = np.flatnonzero(self.owner.ravel() == room)
            distance = self.distance_m.ravel()[flat]
            order = np.lexsort((flat, distance))
            flat, distance = flat[order], distance[order]
            width = self.shape[1]
            x_m = self.origin[0] + (flat % width + 0.5) * self.resolution_m
            y_m = self.origin[1] + (flat // width + 0.5) * self.resolution_m
            found = regions[room] = Region(flat, x_m, y_m, distance)
        return found


def merge_factor(grid: OccupancyGrid) -> int:
    """Cells merged per side so that a merged cell is about ``UNSEEN_CELL_M`` (at least 1)."""
    return max(1, round(UNSEEN_CELL_M / grid.resolution_m + _RATIO_TOLERANCE))


def merged_free(grid: OccupancyGrid) -> tuple[np.ndarray, float]:
    """(free merged cells, merged cell size in metres) of ``grid``."""
    factor = merge_factor(grid)
    return ~coarsen(grid.occupied, factor), grid.resolution_m * factor


_SPACES: OrderedDict[tuple[str, tuple[KnownRoom, ...]], UnseenSpace] = OrderedDict()


@dataclass(frozen=True, eq=False)
class _Partition:
    owner: np.ndarray
    distance_m: np.ndarray
    seeds: tuple[int | None, ...]
    regions: dict[int, Region]


_PARTITIONS: OrderedDict[tuple[str, tuple[Point, ...]], _Partition] = OrderedDict()


def _partition(merged: FieldGrid, digest: str, stand_points: tuple[Point, ...]) -> _Partition:
    """Owner and distance of every merged cell among ``stand_points`` (cached: the seen flags of
    the rooms do not change it, so exploring a room reuses it)."""
    key = (digest, stand_points)
    found = _PARTITIONS.get(key)
    if found is not None:
        _PARTITIONS.move_to_end(key)
        return found
    free = merged.free
    seeds = tuple(merged.snap(point) for point in stand_points)
    owner = np.full(free.size, -1, dtype=np.int32)
    distance = np.full(free.size, math.inf)
    for i, seed in enumerate(seeds):
        if seed is None:
            continue
        metres = merged.field(seed)
        nearer = metres < distance  # strict: ties stay with the room listed first
        owner[nearer] = i
        distance[nearer] = metres[nearer]
    found = _PARTITIONS[key] = _Partition(owner.reshape(free.shape), distance.reshape(free.shape), seeds, {})
    found.owner.setflags(write=False)
    found.distance_m.setflags(write=False)
    while len(_PARTITIONS) > MAX_CACHED_SPACES:
        _PARTITIONS.popitem(last=False)
    return found


def unseen_space(grid: OccupancyGrid, rooms: Sequence[KnownRoom]) -> UnseenSpace:
    """The partition of ``grid`` among ``rooms`` (module doc), cached per (digest, rooms)."""
    digest = digest_of(grid)
    key = (digest, tuple(rooms))
    found = _SPACES.get(key)
    if found is not None:
        _SPACES.move_to_end(key)
        return found
    merged = field_grid(grid, merge_factor(grid))
    part = _partition(merged, digest, tuple(room.stand_point for room in rooms))
    found = UnseenSpace(tuple(rooms), merged.resolution_m, merged.origin, merged.free, part.owner, part.distance_m,
                        part.seeds, part.regions)
    _SPACES[key] = found
    while len(_SPACES) > MAX_CACHED_SPACES:
        _SPACES.popitem(last=False)
    return found


def unseen_space_reference(grid: OccupancyGrid, rooms: Sequence[KnownRoom]) -> UnseenSpace:
    """The slow twin of ``unseen_space``: one heapq Dijkstra per room over the merged cells, then
    each cell to the nearest room (ties: the room listed first), all in explicit loops."""
    free, resolution_m = merged_free(grid)
    height, width = free.shape
    moves = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]
    seeds = tuple(snap_cell(free, resolution_m, grid.origin, room.stand_point) for room in rooms)
    per_room: list[dict[int, float]] = []
    for seed in seeds:
        metres: dict[int, float] = {}
        if seed is not None:
            queue = [(0.0, seed)]
            while queue:
                d, cell = heapq.heappop(queue)
                if cell in metres:
                    continue
                metres[cell] = d
                row, col = divmod(cell, width)
                for dr, dc in moves:
                    r, c = row + dr, col + dc
                    if not (0 <= r < height and 0 <= c < width and free[r, c]):
                        continue
                    if dr and dc and not (free[row + dr, col] and free[row, col + dc]):
                        continue  # no corner cutting
                    step = resolution_m * (_SQRT2 if dr and dc else 1.0)
                    if r * width + c not in metres:
                        heapq.heappush(queue, (d + step, r * width + c))
        per_room.append(metres)
    owner = np.full((height, width), -1, dtype=int)
    distance = np.full((height, width), math.inf)
    for cell in range(height * width):
        for i, metres in enumerate(per_room):
            if cell in metres and metres[cell] < distance.flat[cell]:
                distance.flat[cell] = metres[cell]
                owner.flat[cell] = i
    return UnseenSpace(tuple(rooms), resolution_m, grid.origin, free, owner, distance, seeds)


@dataclass(frozen=True, eq=False)
class FrontierSpace:
    """What the ``fitted`` sampler needs of one decision's map: the partition and, per frontier slot
    (the frontier rooms in the order the sampler gets them), its room index in ``space.rooms``."""

    space: UnseenSpace
    frontier_rooms: tuple[int, ...]


def known_rooms(graph: SceneGraph) -> tuple[tuple[str, ...], tuple[KnownRoom, ...]]:
    """(ids, ``KnownRoom``s) of the rooms of ``graph``: seen unless a frontier room."""
    rooms = graph.of_class(NodeClass.ROOM)
    return (tuple(room.id for room in rooms),
            tuple(KnownRoom(room.stand_point, not graph.is_frontier_room(room.id)) for room in rooms))


def forget_spaces() -> None:
    """Forget every partition (a process that never saw a map: benchmarks and tests; the fields
    are the provider's, ``geodesic_fields.forget_fields``)."""
    _SPACES.clear()
    _PARTITIONS.clear()


def prepare_unseen_space(grid: OccupancyGrid, graph: SceneGraph) -> bool:
    """Compute ahead the partition a ``fitted`` decision on ``graph`` reads (``frontier_space``: by
    the known rooms, cached), so that the decision finds it (the planner node's table worker, when
    a reveal arrives); False where a decision would compute none (no frontier room)."""
    _, rooms = known_rooms(graph)
    if all(room.seen for room in rooms):
        return False
    unseen_space(grid, rooms)
    return True


def frontier_space(grid: OccupancyGrid, graph: SceneGraph, frontier: Sequence[str]) -> FrontierSpace:
    """The ``FrontierSpace`` of ``graph`` on ``grid`` for the frontier rooms ``frontier`` (ids)."""
    ids, rooms = known_rooms(graph)
    index = {room_id: i for i, room_id in enumerate(ids)}
    return FrontierSpace(unseen_space(grid, rooms), tuple(index[room_id] for room_id in frontier))
