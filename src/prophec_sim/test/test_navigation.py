"""A* on hand-made occupancy grids: exact lengths, no corner cutting, snapping and clear failures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prophec_msgs_py.occupancy_grid import GridError, OccupancyGrid
from prophec_sim.world.navigation import (
    CORRECT_BACKENDS,
    DEFAULT_BACKEND,
    NavigationError,
    PathMemo,
    nearest_free_point,
    path_length_m,
    path_violations,
    plan_path,
    plan_paths_from,
)

RES = 0.1


def grid_from(rows: list[str], resolution_m: float = RES, origin: tuple[float, float] = (0.0, 0.0)) -> OccupancyGrid:
    """'#' = occupied. rows[0] is grid row 0 (lowest y): no image flip, so cells read as written."""
    return OccupancyGrid(np.array([[ch == "#" for ch in row] for row in rows]), resolution_m, origin)


def centre(grid: OccupancyGrid, row: int, col: int) -> tuple[float, float]:
    return grid.centre_of((row, col))


@pytest.fixture(params=CORRECT_BACKENDS)
def backend(request: pytest.FixtureRequest) -> str:
    return request.param


def test_default_backend_is_a_correct_one() -> None:
    assert DEFAULT_BACKEND in CORRECT_BACKENDS


def test_straight_line_length(backend: str) -> None:
    grid = grid_from(["." * 10])
    result = plan_path(grid, centre(grid, 0, 0), centre(grid, 0, 9), backend=backend)
    assert result.ok and result.reason == ""
    assert result.length_m == pytest.approx(9 * RES)
    assert result.cells.tolist() == [[0, c] for c in range(10)]
    assert result.points[0] == centre(grid, 0, 0) and result.points[-1] == centre(grid, 0, 9)
    assert path_length_m(result.points) == pytest.approx(result.length_m)


def test_diagonal_length(backend: str) -> None:
    grid = grid_from(["." * 10] * 10)
    result = plan_path(grid, centre(grid, 0, 0), centre(grid, 9, 9), backend=backend)
    assert result.ok
    assert result.length_m == pytest.approx(9 * math.sqrt(2) * RES)
    assert len(result.cells) == 10


def test_mixed_octile_length(backend: str) -> None:
    grid = grid_from(["." * 12] * 5)
    result = plan_path(grid, centre(grid, 0, 0), centre(grid, 4, 11), backend=backend)
    assert result.length_m == pytest.approx((4 * math.sqrt(2) + 7) * RES)


DETOUR = [
    "..#..",
    "..#..",
    "..#..",
    "..#..",
    ".....",
]


def test_wall_forces_detour_without_cutting_corners(backend: str) -> None:
    # The only gap is cell (4, 2); it can be entered only from (4, 1) and left only to (4, 3): the
    # diagonals into/out of it would cut the corner of wall cell (3, 2).
    grid = grid_from(DETOUR)
    result = plan_path(grid, centre(grid, 0, 0), centre(grid, 0, 4), backend=backend)
    assert result.ok
    assert result.length_m == pytest.approx((8 + 2 * math.sqrt(2)) * RES)
    cells = [tuple(c) for c in result.cells.tolist()]
    assert (4, 1) in cells and (4, 2) in cells and (4, 3) in cells
    assert path_violations(grid, result.cells) == []


def test_touching_wall_corners_block_diagonal(backend: str) -> None:
    grid = grid_from([".#.", "#..", "..."])
    # (0, 0) is sealed: its only exits are the two walls and the corner-cutting diagonal to (1, 1).
    result = plan_path(grid, centre(grid, 0, 0), centre(grid, 1, 1), snap_radius_m=0.0, backend=backend)
    assert not result.ok
    assert result.reason.startswith("no path")
    assert math.isinf(result.length_m) and result.cells is None and result.points == ()


def test_start_equals_goal(backend: str) -> None:
    grid = grid_from(["..", ".."])
    point = centre(grid, 1, 1)
    result = plan_path(grid, point, point, backend=backend)
    assert result.ok and result.length_m == 0.0
    assert result.cells.tolist() == [[1, 1]] and result.points == (point,)


def test_walled_in_goal_is_unreachable(backend: str) -> None:
    grid = grid_from([
        ".......",
        "..###..",
        "..#.#..",
        "..###..",
        ".......",
    ])
    result = plan_path(grid, centre(grid, 0, 0), centre(grid, 2, 3), backend=backend)
    assert not result.ok
    assert "no path" in result.reason
    assert math.isinf(result.length_m)


def test_goal_on_wall_snaps_to_nearest_free_cell(backend: str) -> None:
    grid = grid_from(["....#", "....#", "....#"])
    goal = centre(grid, 1, 4)  # on the wall column
    result = plan_path(grid, centre(grid, 1, 0), goal, backend=backend)
    assert result.ok
    assert result.goal == centre(grid, 1, 3)
    assert result.length_m == pytest.approx(3 * RES)


def test_goal_deep_in_a_wall_fails_with_reason(backend: str) -> None:
    grid = grid_from(["." + "#" * 20])
    result = plan_path(grid, centre(grid, 0, 0), centre(grid, 0, 15), snap_radius_m=0.5, backend=backend)
    assert not result.ok
    assert "goal" in result.reason and "occupied cell (0, 15)" in result.reason and "0.50 m" in result.reason
    assert result.goal is None and result.start == centre(grid, 0, 0)


def test_points_outside_the_grid(backend: str) -> None:
    grid = grid_from(["....", "...."])
    far = plan_path(grid, (-5.0, -5.0), centre(grid, 1, 3), backend=backend)
    assert not far.ok and "start" in far.reason and "outside" in far.reason
    near = plan_path(grid, (-0.05, 0.05), centre(grid, 0, 3), backend=backend)  # half a cell off the edge
    assert near.ok and near.start == centre(grid, 0, 0)
    assert near.length_m == pytest.approx(3 * RES)


def test_grid_origin_is_respected(backend: str) -> None:
    grid = grid_from(["....."], origin=(-1.0, 2.0))
    result = plan_path(grid, (-0.95, 2.05), (-0.55, 2.05), backend=backend)
    assert result.ok and result.length_m == pytest.approx(4 * RES)
    assert result.points[0] == pytest.approx((-0.95, 2.05))


def test_malformed_input_raises() -> None:
    grid = grid_from(["..."])
    with pytest.raises(NavigationError, match="not finite"):
        plan_path(grid, (math.nan, 0.0), (0.05, 0.05))
    with pytest.raises(NavigationError, match="pair of numbers"):
        plan_path(grid, (0.05,), (0.05, 0.05))  # type: ignore[arg-type]
    with pytest.raises(NavigationError, match="unknown navigation backend"):
        plan_path(grid, (0.05, 0.05), (0.15, 0.05), backend="dijkstra9000")
    with pytest.raises(NavigationError, match="snap_radius_m"):
        plan_path(grid, (0.05, 0.05), (0.15, 0.05), snap_radius_m=-1.0)
    with pytest.raises(NavigationError, match="OccupancyGrid"):
        plan_path(np.zeros((3, 3), bool), (0.05, 0.05), (0.15, 0.05))  # type: ignore[arg-type]
    assert issubclass(NavigationError, GridError)


def test_nearest_free_point() -> None:
    grid = grid_from(["...##", "...##"])
    assert nearest_free_point(grid, (0.12, 0.07), 0.5) == (0.12, 0.07)  # free: the point itself
    assert nearest_free_point(grid, centre(grid, 0, 4), 0.5) == pytest.approx(centre(grid, 0, 2))
    assert nearest_free_point(grid, centre(grid, 0, 4), 0.15) is None
    assert nearest_free_point(grid, (50.0, 50.0), 1.0) is None
    with pytest.raises(NavigationError):
        nearest_free_point(grid, (0.0, 0.0), math.inf)


def test_path_length_m() -> None:
    assert path_length_m([]) == 0.0
    assert path_length_m([(1.0, 1.0)]) == 0.0
    assert path_length_m([(0.0, 0.0), (3.0, 4.0), (3.0, 5.0)]) == pytest.approx(6.0)


def random_grid(rng: np.random.Generator, shape: tuple[int, int] = (30, 40), density: float = 0.3) -> OccupancyGrid:
    return OccupancyGrid(rng.random(shape) < density, 0.05)


def test_backends_agree_on_random_grids() -> None:
    rng = np.random.default_rng(1234)
    reachable = unreachable = 0
    for _ in range(25):
        grid = random_grid(rng)
        free = np.argwhere(~grid.occupied)
        a, b = free[rng.choice(len(free), size=2, replace=False)]
        start, goal = centre(grid, *a), centre(grid, *b)
        results = [plan_path(grid, start, goal, backend=name) for name in CORRECT_BACKENDS]
        oks = {r.ok for r in results}
        assert len(oks) == 1, [r.reason for r in results]
        if results[0].ok:
            reachable += 1
            for result in results:
                assert result.length_m == pytest.approx(results[0].length_m, rel=1e-6)
                assert path_violations(grid, result.cells) == []
                assert tuple(result.cells[0]) == tuple(a) and tuple(result.cells[-1]) == tuple(b)
        else:
            unreachable += 1
    assert reachable >= 5 and unreachable >= 1  # both cases exercised


def test_many_goals_from_one_start_match_single_paths() -> None:
    rng = np.random.default_rng(99)
    grid = random_grid(rng, (40, 40), 0.25)
    free = np.argwhere(~grid.occupied)
    picks = free[rng.choice(len(free), size=9, replace=False)]
    start, goals = centre(grid, *picks[0]), [centre(grid, *p) for p in picks[1:]]
    together = plan_paths_from(grid, start, goals)
    for goal, result in zip(goals, together):
        alone = plan_path(grid, start, goal, backend="python")
        assert result.ok == alone.ok
        assert result.length_m == pytest.approx(alone.length_m, rel=1e-6) or math.isinf(alone.length_m)


def test_path_memo_returns_the_plain_results_and_computes_each_query_once() -> None:
    rng = np.random.default_rng(5)
    grid = random_grid(rng, (40, 40), 0.25)
    free = np.argwhere(~grid.occupied)
    points = [centre(grid, *p) for p in free[rng.choice(len(free), size=6, replace=False)]]
    memo = PathMemo(grid)
    for a in points:
        for b in points:
            plain, memoised = plan_path(grid, a, b), memo.plan_path(a, b)
            assert (memoised.ok, memoised.reason) == (plain.ok, plain.reason)
            assert memoised.length_m == plain.length_m or (math.isinf(plain.length_m) and math.isinf(memoised.length_m))
            assert memo.plan_path(a, b) is memoised  # the second query is the stored result
        together = memo.plan_paths_from(a, points)
        assert [r.length_m for r in together] == [r.length_m for r in plan_paths_from(grid, a, points)]
        assert memo.plan_paths_from(a, points) is together
    assert len(memo) == 6 * 6 + 6
    with pytest.raises(NavigationError, match="OccupancyGrid"):
        PathMemo("not a grid")  # type: ignore[arg-type]


def test_path_violations_reports_cut_corners_and_jumps() -> None:
    grid = grid_from([".#.", "...", "..."])
    assert path_violations(grid, np.array([[0, 0], [1, 1]])) == ["step (0, 0) -> (1, 1) cuts a corner"]
    assert "not a single 8-connected move" in path_violations(grid, np.array([[1, 0], [1, 2]]))[0]
    assert "not free" in path_violations(grid, np.array([[0, 1]]))[0]
