"""The planner's maps as the runner and the receivers (planner node, bag verify) assemble them: the
same digest from the House and from the announced grids, and what is missing when they are not whole."""

from __future__ import annotations

from prophec_msgs_py.floor_maps import map_floors
from prophec_msgs_py.sim_identity import MapBook, grid_digest
from prophec_planner.planner_maps import SINGLE_FLOOR, PlannerMaps, maps_from_book, portals_of


def test_a_house_grid_announced_and_received_gives_the_runner_s_digest() -> None:
    from prophec_sim.world.generator import generate_house

    house = generate_house(2)
    expected = PlannerMaps.from_house(house)
    assert expected is not None and expected.portals == ()
    book = MapBook()
    assert maps_from_book(book, "sim-a", announced=False) == (True, None, "")  # no MapInfo: map-less
    book.add_info("sim-a", house.id, grid_digest(house.grid))
    ready, maps, missing = maps_from_book(book, "sim-a", announced=True)
    assert (ready, maps) == (False, None) and "sim-a" in missing and "not been received" in missing
    book.add_grid(house.grid, 0.0)
    ready, maps, missing = maps_from_book(book, "sim-a", announced=True)
    assert ready and maps is not None and maps.digest == expected.digest and missing == ""
    assert maps.grid(SINGLE_FLOOR) is house.grid
    assert maps_from_book(book, "sim-a", announced=True, previous=maps)[1] is maps  # no re-hashing


def test_a_building_needs_every_floor_and_its_portals_match_the_ground_truth() -> None:
    from prophec_sim.world.building_generator import generate_preset

    house = generate_preset("office36", 0)
    expected = PlannerMaps.from_house(house)
    assert expected is not None and expected.portals
    assert {p.floor_a for p in expected.portals} | {p.floor_b for p in expected.portals} <= set(house.floors())
    book = MapBook()
    floors = map_floors(house)
    for floor in floors:
        book.add_info("sim-b", house.id, grid_digest(house.floor_grids[floor.floor_id]), floor)
    for floor in floors[:-1]:
        book.add_grid(house.floor_grids[floor.floor_id], 0.0)
    ready, maps, missing = maps_from_book(book, "sim-b", announced=True)
    assert not ready and floors[-1].floor_id in missing
    book.add_grid(house.floor_grids[floors[-1].floor_id], 0.0)
    ready, maps, missing = maps_from_book(book, "sim-b", announced=True)
    assert ready and maps is not None and missing == ""
    assert maps.portals == expected.portals == portals_of(house.graph)
    assert maps.digest == expected.digest


def test_the_digest_covers_the_portals() -> None:
    from prophec_sim.world.building_generator import generate_preset

    house = generate_preset("office36", 0)
    maps = PlannerMaps.from_house(house)
    assert maps is not None
    without = PlannerMaps(dict(maps.grids))
    assert without.digest != maps.digest
