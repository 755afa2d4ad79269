"""The unseen space of a map: the geodesic partition among the known rooms against its slow twin,
walls and closed rooms, and the cache per (map, known rooms)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from prophec_msgs_py.dataset import load_dataset_house
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import NodeClass
from prophec_planner.unseen_space import KnownRoom, frontier_space, known_rooms, unseen_space, unseen_space_reference

#: Map metres per fine cell of the synthetic plans (2 x 2 merge into one 0.1 m cell).
RESOLUTION_M = 0.05


def plan(width_m: float, height_m: float, walls: list[tuple[float, float, float, float]],
         origin: tuple[float, float] = (-3.0, -9.0)) -> OccupancyGrid:
    """A rectangle of free floor with a border, and ``walls`` (x0, y0, x1, y1 in metres) occupied."""
    cols, rows = round(width_m / RESOLUTION_M), round(height_m / RESOLUTION_M)
    occupied = np.zeros((rows, cols), dtype=bool)
    occupied[0, :] = occupied[-1, :] = occupied[:, 0] = occupied[:, -1] = True
    for x0, y0, x1, y1 in walls:
        c0, c1 = math.floor((x0 - origin[0]) / RESOLUTION_M), math.ceil((x1 - origin[0]) / RESOLUTION_M)
        r0, r1 = math.floor((y0 - origin[1]) / RESOLUTION_M), math.ceil((y1 - origin[1]) / RESOLUTION_M)
        occupied[max(r0, 0):r1, max(c0, 0):c1] = True
    return OccupancyGrid(occupied, RESOLUTION_M, origin)


def two_rooms_and_a_closet() -> OccupancyGrid:
    """Floor from x -3..9, y -9..3: a wall at y -3.2..-3 (a doorway at x 7..8), and around
    (0, -6) a closed box (x -2..2, y -8..-3.2, no doorway) below it."""
    return plan(12.0, 12.0, [(-3.0, -3.2, 7.0, -3.0), (8.0, -3.2, 9.0, -3.0),  # wall with a doorway
                             (-2.2, -8.2, 2.2, -8.0), (-2.2, -8.2, -2.0, -3.0), (2.0, -8.2, 2.2, -3.0)])


ROOMS = (KnownRoom((0.0, 0.0), True), KnownRoom((6.0, 0.0), False), KnownRoom((0.0, -6.0), False))


def test_the_partition_equals_its_slow_twin() -> None:
    grid = two_rooms_and_a_closet()
    fast, slow = unseen_space(grid, ROOMS), unseen_space_reference(grid, ROOMS)
    assert fast.seed_cells == slow.seed_cells
    np.testing.assert_allclose(fast.distance_m, slow.distance_m, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(fast.owner, slow.owner)


@pytest.mark.dataset
def test_the_partition_equals_its_slow_twin_on_a_dataset_house(dataset_dir: Path) -> None:
    house = load_dataset_house(dataset_dir, 3)
    graph = house.graph
    rooms = tuple(KnownRoom(r.stand_point, i % 2 == 0) for i, r in enumerate(graph.of_class(NodeClass.ROOM)))
    fast, slow = unseen_space(house.grid, rooms), unseen_space_reference(house.grid, rooms)
    np.testing.assert_allclose(fast.distance_m, slow.distance_m, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(fast.owner, slow.owner)
    # Every room of the house gets a region holding its own stand point.
    assert all(fast.owner_of(r.stand_point) == i for i, r in enumerate(rooms))


def test_walls_belong_to_nobody_and_the_closed_box_to_its_room() -> None:
    grid = two_rooms_and_a_closet()
    space = unseen_space(grid, ROOMS)
    assert space.owner_of((-2.1, -6.0)) == -1  # the box's wall
    assert space.owner_of((5.0, -3.1)) == -1  # the long wall
    assert space.owner_of((1.0, -7.0)) == 2  # inside the box
    assert space.owner_of((6.0, -6.0)) == 1  # beyond the doorway: the bedroom's side is nearer
    closet = space.region(2)
    assert closet.farthest_m < 2.0 + 2.8  # octile metres to the box's farthest corner (2 m, 2.8 m away)
    assert space.unseen[space.cell_of((6.0, -6.0))] and not space.unseen[space.cell_of((0.5, 0.5))]
    # Distances run through the doorway: from the bedroom to below the wall is longer than straight.
    below = space.cell_of((6.0, -5.0))
    assert space.distance_m[below] > 5.5  # 5 m straight; about 5.9 m through the doorway


def test_the_partition_is_computed_once_per_map_and_known_rooms() -> None:
    grid = two_rooms_and_a_closet()
    first = unseen_space(grid, ROOMS)
    assert unseen_space(grid, ROOMS) is first
    same_map = OccupancyGrid(grid.occupied.copy(), grid.resolution_m, grid.origin)  # equal cells: one digest
    assert unseen_space(same_map, ROOMS) is first
    explored = (ROOMS[0], KnownRoom(ROOMS[1].stand_point, True), ROOMS[2])
    other = unseen_space(grid, explored)
    assert other is not first and not other.unseen[other.cell_of((6.0, -6.0))]


@pytest.mark.dataset
def test_frontier_space_follows_the_observed_graph(dataset_dir: Path) -> None:
    from prophec_msgs_py.search import Scenario
    from prophec_sim.world.household import World

    house = load_dataset_house(dataset_dir, 3)
    start = house.rooms()[0]
    world = World(house, Scenario.PARTIALLY_OBSERVED, start, "laptop")
    graph = world.observed
    frontier = [r.id for r in graph.of_class(NodeClass.ROOM) if graph.is_frontier_room(r.id)]
    ids, rooms = known_rooms(graph)
    found = frontier_space(house.grid, graph, frontier)
    assert [ids[i] for i in found.frontier_rooms] == frontier
    assert [r.seen for r in rooms] == [not graph.is_frontier_room(i) for i in ids]
    start_cell = found.space.cell_of(graph.node(start).stand_point)
    assert not found.space.unseen[start_cell]
