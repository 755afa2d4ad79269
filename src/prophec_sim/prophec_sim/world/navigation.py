"""A* paths on the occupancy grid: how far the robot really drives between two points.

Moves are 8-connected (cardinal step = 1 cell, diagonal step = sqrt(2) cells) and a diagonal step
never cuts a corner: both orthogonal cells beside it must be free, so a path never squeezes through
the touching corners of two wall cells. Path lengths are the sum of the steps between cell centres,
in metres, i.e. the optimal 8-connected (octile) length.

Several back ends compute the same optimal length (``navigation_benchmark`` times them):

* ``tcod`` (default, the fastest measured): python-tcod's C ``Pathfinder`` on a ``CustomGraph`` with
  one edge rule per direction; the no-corner-cutting rule is a per-direction ``condition`` array.
  tcod costs are integers, so steps cost ``TCOD_CARDINAL_COST`` / ``TCOD_DIAGONAL_COST`` (985/1393,
  a Pell approximation of sqrt(2) with a relative error of 2.6e-7, well below any float tolerance
  that matters in metres; the reported length is recomputed exactly from the cells).
* ``python``: a pure-Python heapq A* with exact float costs and the octile heuristic: the reference
  implementation the tests compare against, and the fallback when tcod is missing.
* ``pyastar2d``: benchmarked only. Its C++ A* charges a diagonal step like a cardinal one (cost =
  weight of the entered cell) and cuts corners, so its paths are Chebyshev-optimal, not
  octile-optimal: it is not a correct back end for our metric (kept for the comparison figures).

Start and goal points off the free space (on a wall, outside the grid) snap to the nearest free cell
within ``SNAP_RADIUS_M``; beyond that, and for unreachable goals, the result is ``ok=False`` with a
reason, never an exception. ``GridError`` is raised only for malformed input (NaN, wrong shapes).
"""

from __future__ import annotations

import heapq
import logging
import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from prophec_msgs_py.occupancy_grid import Cell, GridError, OccupancyGrid
from prophec_msgs_py.scene_graph import Point

LOG = logging.getLogger(__name__)

#: Start/goal points on occupied or outside cells snap to a free cell centre at most this far away (m).
SNAP_RADIUS_M = 0.5

SQRT2 = math.sqrt(2.0)

#: Integer step costs for tcod (985 * sqrt(2) = 1392.9997): relative error 2.6e-7 on diagonal steps.
#: Small enough that the longest possible path in a 1000 x 1000 grid stays below int32's limit.
TCOD_CARDINAL_COST = 985
TCOD_DIAGONAL_COST = 1393

#: Grids narrower than this (cells) bypass tcod (see ``_tcod_usable``).
_TCOD_MIN_SIDE_CELLS = 2

#: The eight moves as (d_row, d_col); the first four are cardinal.
_CARDINAL_MOVES: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))
_DIAGONAL_MOVES: tuple[Cell, ...] = ((-1, -1), (-1, 1), (1, -1), (1, 1))

BACKENDS = ("tcod", "python", "pyastar2d")
#: Back ends whose paths are octile-optimal without corner cutting (what ``plan_path`` promises).
CORRECT_BACKENDS = ("tcod", "python")
#: Chosen by ``navigation_benchmark`` (fastest correct back end on 800 x 800 data-set grids).
DEFAULT_BACKEND = "tcod"


class NavigationError(GridError):
    """Malformed navigation input (non-finite coordinates, unknown back end, bad radius)."""


@dataclass(frozen=True)
class PathResult:
    """An A* result. ``points`` are cell centres in map metres, from the start cell to the goal cell.

    ``start``/``goal`` are the points actually used (after snapping off walls); ``None`` when the
    corresponding input could not be placed on the free space.
    """

    ok: bool
    cells: np.ndarray | None
    points: tuple[Point, ...]
    length_m: float
    reason: str
    start: Point | None = None
    goal: Point | None = None
    backend: str = field(default=DEFAULT_BACKEND, compare=False)

    @classmethod
    def failure(
        cls, reason: str, start: Point | None = None, goal: Point | None = None, backend: str = DEFAULT_BACKEND
    ) -> PathResult:
        return cls(False, None, (), math.inf, reason, start, goal, backend)


# -- geometry helpers -------------------------------------------------------------------------------


def _check_point(point: object, what: str) -> Point:
    try:
        x, y = point  # type: ignore[misc]
        x, y = float(x), float(y)
    except (TypeError, ValueError):
        raise NavigationError(f"{what} {point!r} is not a pair of numbers (x, y) in metres") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise NavigationError(f"{what} ({x}, {y}) is not finite")
    return (x, y)


def path_length_m(points: Sequence[Point]) -> float:
    """Length in metres of the polyline through ``points`` (0 for fewer than two points)."""
    if len(points) < 2:
        return 0.0
    array = np.asarray(points, dtype=float)
    return float(np.hypot(*np.diff(array, axis=0).T).sum())


def _cells_length_m(cells: np.ndarray, resolution_m: float) -> float:
    """Exact octile length of a cell path: cardinal steps count 1, diagonal steps sqrt(2) cells."""
    if len(cells) < 2:
        return 0.0
    steps = np.abs(np.diff(cells, axis=0))
    diagonal = int(np.count_nonzero((steps[:, 0] == 1) & (steps[:, 1] == 1)))
    cardinal = len(steps) - diagonal
    return (cardinal + SQRT2 * diagonal) * resolution_m


def _nearest_free_cell(grid: OccupancyGrid, point: Point, max_radius_m: float) -> Cell | None:
    """The free cell whose centre is nearest to ``point`` (within ``max_radius_m``), vectorised over a window."""
    res = grid.resolution_m
    fx = (point[0] - grid.origin[0]) / res  # fractional column coordinate
    fy = (point[1] - grid.origin[1]) / res
    reach = max_radius_m / res
    col_lo, col_hi = max(0, math.floor(fx - reach)), min(grid.width - 1, math.ceil(fx + reach))
    row_lo, row_hi = max(0, math.floor(fy - reach)), min(grid.height - 1, math.ceil(fy + reach))
    if col_lo > col_hi or row_lo > row_hi:
        return None
    rows = np.arange(row_lo, row_hi + 1)
    cols = np.arange(col_lo, col_hi + 1)
    d2 = ((rows[:, None] + 0.5 - fy) ** 2 + (cols[None, :] + 0.5 - fx) ** 2) * res * res
    window_free = ~grid.occupied[row_lo : row_hi + 1, col_lo : col_hi + 1]
    d2 = np.where(window_free & (d2 <= max_radius_m * max_radius_m), d2, np.inf)
    flat = int(np.argmin(d2))
    r, c = divmod(flat, d2.shape[1])
    if not math.isfinite(d2[r, c]):
        return None
    return (row_lo + r, col_lo + c)


def nearest_free_point(grid: OccupancyGrid, point: Point, max_radius_m: float) -> Point | None:
    """``point`` itself when its cell is free, else the centre of the nearest free cell within
    ``max_radius_m`` metres, else None. Points outside the grid are handled like occupied ones."""
    point = _check_point(point, "point")
    if not (math.isfinite(max_radius_m) and max_radius_m >= 0):
        raise NavigationError(f"max_radius_m must be a finite number >= 0, got {max_radius_m!r}")
    cell = _cell_or_none(grid, point)
    if cell is not None and grid.is_free(cell):
        return point
    found = _nearest_free_cell(grid, point, max_radius_m)
    return None if found is None else grid.centre_of(found)


def _cell_or_none(grid: OccupancyGrid, point: Point) -> Cell | None:
    try:
        return grid.cell_of(point)
    except GridError:
        return None


def _place(grid: OccupancyGrid, point: Point, what: str, snap_radius_m: float) -> tuple[Cell | None, str]:
    """The free cell to use for ``point`` and "" , or None and the reason it cannot be placed."""
    cell = _cell_or_none(grid, point)
    if cell is not None and grid.is_free(cell):
        return cell, ""
    snapped = _nearest_free_cell(grid, point, snap_radius_m)
    if snapped is not None:
        LOG.debug("%s (%.3f, %.3f) m snapped to free cell %s", what, point[0], point[1], snapped)
        return snapped, ""
    where = (
        f"lies outside the {grid.width}x{grid.height} grid"
        if cell is None
        else f"is on occupied cell ({cell[0]}, {cell[1]})"
    )
    return None, f"{what} ({point[0]:.3f}, {point[1]:.3f}) m {where} and no free cell lies within {snap_radius_m:.2f} m"


# -- back ends: free array + start/goal cells -> (k, 2) cells or None when unreachable ------------------


def _diagonal_condition(free: np.ndarray, move: Cell) -> np.ndarray:
    """Cells from which the diagonal ``move`` is allowed: both orthogonal neighbours free (no corner cutting)."""
    dr, dc = move
    height, width = free.shape
    vertical = np.zeros_like(free)  # free[r + dr, c]
    horizontal = np.zeros_like(free)  # free[r, c + dc]
    rows_src = slice(max(0, -dr), height - max(0, dr))
    rows_dst = slice(max(0, dr), height - max(0, -dr))
    cols_src = slice(max(0, -dc), width - max(0, dc))
    cols_dst = slice(max(0, dc), width - max(0, -dc))
    vertical[rows_src, :] = free[rows_dst, :]
    horizontal[:, cols_src] = free[:, cols_dst]
    return vertical & horizontal & free


#: One tcod graph per grid (grids are immutable; keyed weakly so dropped grids free their graph).
_TCOD_GRAPHS: weakref.WeakKeyDictionary[OccupancyGrid, object] = weakref.WeakKeyDictionary()


def _tcod_graph(grid: OccupancyGrid) -> object:
    graph = _TCOD_GRAPHS.get(grid)
    if graph is None:
        import tcod.path

        free = ~grid.occupied
        cost = free.astype(np.int8)  # 0 = blocked in tcod
        graph = tcod.path.CustomGraph(free.shape)
        for move in _CARDINAL_MOVES:
            graph.add_edge(move, TCOD_CARDINAL_COST, cost=cost)
        for move in _DIAGONAL_MOVES:
            graph.add_edge(move, TCOD_DIAGONAL_COST, cost=cost, condition=_diagonal_condition(free, move))
        graph.set_heuristic(cardinal=TCOD_CARDINAL_COST, diagonal=TCOD_DIAGONAL_COST)
        _TCOD_GRAPHS[grid] = graph
    return graph


def _tcod_pathfinder(grid: OccupancyGrid, start: Cell) -> object:
    import tcod.path

    pathfinder = tcod.path.Pathfinder(_tcod_graph(grid))
    pathfinder.add_root(start)
    return pathfinder


def _tcod_path_to(pathfinder: object, goal: Cell) -> np.ndarray | None:
    """Resolve (incrementally: earlier goals' work is kept) and read the path to ``goal``."""
    cells = pathfinder.path_to(goal)  # type: ignore[attr-defined]
    distance = pathfinder.distance  # type: ignore[attr-defined]
    if distance[goal] == np.iinfo(distance.dtype).max:
        return None
    return np.asarray(cells, dtype=np.int64)


def _tcod_usable(grid: OccupancyGrid) -> bool:
    """tcod 21.2 raises "Possible cyclic loop detected" when a path visits every cell of the array,
    which only happens on grids one cell wide: those (tiny) grids use the Python search instead."""
    return min(grid.height, grid.width) >= _TCOD_MIN_SIDE_CELLS


def _astar_tcod(grid: OccupancyGrid, start: Cell, goal: Cell) -> np.ndarray | None:
    if not _tcod_usable(grid):
        return _astar_python(grid, start, goal)
    return _tcod_path_to(_tcod_pathfinder(grid, start), goal)


def _astar_python(grid: OccupancyGrid, start: Cell, goal: Cell) -> np.ndarray | None:
    """Reference A*: exact float costs, octile heuristic (admissible and consistent), closed set."""
    height, width = grid.height, grid.width
    free = (~grid.occupied).ravel().tolist()
    start_idx, goal_idx = start[0] * width + start[1], goal[0] * width + goal[1]
    goal_row, goal_col = goal

    def heuristic(row: int, col: int) -> float:
        dr, dc = abs(row - goal_row), abs(col - goal_col)
        return (SQRT2 - 1.0) * min(dr, dc) + max(dr, dc)

    best = {start_idx: 0.0}
    parent = {start_idx: -1}
    closed = bytearray(height * width)
    heap = [(heuristic(*start), 0.0, start_idx)]
    moves = [(dr, dc, 1.0) for dr, dc in _CARDINAL_MOVES] + [(dr, dc, SQRT2) for dr, dc in _DIAGONAL_MOVES]
    while heap:
        _, g, idx = heapq.heappop(heap)
        if closed[idx]:
            continue
        if idx == goal_idx:
            break
        closed[idx] = 1
        row, col = divmod(idx, width)
        for dr, dc, step in moves:
            nr, nc = row + dr, col + dc
            if not (0 <= nr < height and 0 <= nc < width):
                continue
            nidx = nr * width + nc
            if not free[nidx] or closed[nidx]:
                continue
            if dr and dc and not (free[nr * width + col] and free[row * width + nc]):
                continue  # no corner cutting
            ng = g + step
            if ng < best.get(nidx, math.inf):
                best[nidx] = ng
                parent[nidx] = idx
                heapq.heappush(heap, (ng + heuristic(nr, nc), ng, nidx))
    if goal_idx not in parent:
        return None
    chain = [goal_idx]
    while parent[chain[-1]] != -1:
        chain.append(parent[chain[-1]])
    chain.reverse()
    return np.array([divmod(i, width) for i in chain], dtype=np.int64).reshape(-1, 2)


_PYASTAR_WEIGHTS: weakref.WeakKeyDictionary[OccupancyGrid, np.ndarray] = weakref.WeakKeyDictionary()


def _astar_pyastar2d(grid: OccupancyGrid, start: Cell, goal: Cell) -> np.ndarray | None:
    """pyastar2d (benchmark only): diagonal steps cost like cardinal ones and may cut corners."""
    import pyastar2d

    weights = _PYASTAR_WEIGHTS.get(grid)
    if weights is None:
        weights = np.where(grid.occupied, np.inf, 1.0).astype(np.float32)
        _PYASTAR_WEIGHTS[grid] = weights
    path = pyastar2d.astar_path(weights, start, goal, allow_diagonal=True)
    return None if path is None else np.asarray(path, dtype=np.int64)


_BACKEND_FUNCTIONS: dict[str, Callable[[OccupancyGrid, Cell, Cell], np.ndarray | None]] = {
    "tcod": _astar_tcod,
    "python": _astar_python,
    "pyastar2d": _astar_pyastar2d,
}


# -- public entry point -----------------------------------------------------------------------------


def plan_path(
    grid: OccupancyGrid,
    start: Point,
    goal: Point,
    *,
    snap_radius_m: float = SNAP_RADIUS_M,
    backend: str = DEFAULT_BACKEND,
) -> PathResult:
    """Shortest 8-connected path (no corner cutting) from ``start`` to ``goal`` (map metres).

    Never raises for unplaceable or unreachable points: the result says ``ok=False`` and why.
    """
    if not isinstance(grid, OccupancyGrid):
        raise NavigationError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    return plan_paths_from(grid, start, (goal,), snap_radius_m=snap_radius_m, backend=backend)[0]


def plan_paths_from(
    grid: OccupancyGrid,
    start: Point,
    goals: Sequence[Point],
    *,
    snap_radius_m: float = SNAP_RADIUS_M,
    backend: str = DEFAULT_BACKEND,
) -> tuple[PathResult, ...]:
    """``plan_path`` from one start to several goals (one result per goal, same order).

    With the tcod back end one search tree is grown incrementally across the goals (tcod keeps the
    resolved distances and re-orders its frontier for each new goal), so e.g. the distance from the
    start room to every target container costs little more than the farthest one alone.
    """
    if not isinstance(grid, OccupancyGrid):
        raise NavigationError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    start = _check_point(start, "start")
    goals = [_check_point(goal, "goal") for goal in goals]
    if not (math.isfinite(snap_radius_m) and snap_radius_m >= 0):
        raise NavigationError(f"snap_radius_m must be a finite number >= 0, got {snap_radius_m!r}")
    try:
        search = _BACKEND_FUNCTIONS[backend]
    except KeyError:
        raise NavigationError(f"unknown navigation backend {backend!r}; known: {', '.join(BACKENDS)}") from None

    start_cell, start_reason = _place(grid, start, "start", snap_radius_m)
    used_start = None if start_cell is None else grid.centre_of(start_cell)
    pathfinder = None
    results: list[PathResult] = []
    for goal in goals:
        goal_cell, goal_reason = _place(grid, goal, "goal", snap_radius_m)
        used_goal = None if goal_cell is None else grid.centre_of(goal_cell)
        if start_cell is None or goal_cell is None:
            reason = "; ".join(r for r in (start_reason, goal_reason) if r)
            results.append(PathResult.failure(reason, used_start, used_goal, backend))
            continue
        if backend == "tcod" and _tcod_usable(grid):
            if pathfinder is None:
                pathfinder = _tcod_pathfinder(grid, start_cell)
            cells = _tcod_path_to(pathfinder, goal_cell)
        else:
            cells = search(grid, start_cell, goal_cell)
        if cells is None:
            results.append(
                PathResult.failure(
                    f"no path from cell {start_cell} to cell {goal_cell}", used_start, used_goal, backend
                )
            )
            continue
        cells.setflags(write=False)
        points = tuple(grid.centre_of((int(r), int(c))) for r, c in cells)
        length = _cells_length_m(cells, grid.resolution_m)
        results.append(PathResult(True, cells, points, length, "", used_start, used_goal, backend))
    return tuple(results)


def path_violations(grid: OccupancyGrid, cells: np.ndarray) -> list[str]:
    """Why a cell path is not a valid 8-connected, corner-free path over free cells (empty when valid).

    Used by the tests and the benchmark to check every back end's output the same way.
    """
    problems: list[str] = []
    for r, c in cells:
        if not grid.is_free((int(r), int(c))):
            problems.append(f"cell ({r}, {c}) is not free")
    for (r0, c0), (r1, c1) in zip(cells[:-1], cells[1:]):
        dr, dc = int(r1 - r0), int(c1 - c0)
        if max(abs(dr), abs(dc)) != 1:
            problems.append(f"step ({r0}, {c0}) -> ({r1}, {c1}) is not a single 8-connected move")
        elif dr and dc and not (grid.is_free((int(r0) + dr, int(c0))) and grid.is_free((int(r0), int(c0) + dc))):
            problems.append(f"step ({r0}, {c0}) -> ({r1}, {c1}) cuts a corner")
    return problems


class PathMemo:
    """``plan_path`` / ``plan_paths_from`` on one grid, each distinct query computed once.

    The evaluation runs every method and scenario of a problem back to back in one house: the same
    stand-point pairs (start -> container, container -> container) recur, and A* is 90 % of an
    episode's time. Results are immutable ``PathResult`` values, so sharing them is safe; the plain
    functions are the reference the memo is tested against.
    """

    def __init__(self, grid: OccupancyGrid) -> None:
        if not isinstance(grid, OccupancyGrid):
            raise NavigationError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        self.grid = grid
        self._single: dict[tuple[Point, Point], PathResult] = {}
        self._many: dict[tuple[Point, tuple[Point, ...]], tuple[PathResult, ...]] = {}

    def plan_path(self, start: Point, goal: Point) -> PathResult:
        key = (tuple(start), tuple(goal))
        result = self._single.get(key)
        if result is None:
            result = self._single[key] = plan_path(self.grid, start, goal)
        return result

    def plan_paths_from(self, start: Point, goals: Sequence[Point]) -> tuple[PathResult, ...]:
        key = (tuple(start), tuple(tuple(g) for g in goals))
        results = self._many.get(key)
        if results is None:
            results = self._many[key] = plan_paths_from(self.grid, start, goals)
        return results

    def __len__(self) -> int:
        return len(self._single) + len(self._many)
