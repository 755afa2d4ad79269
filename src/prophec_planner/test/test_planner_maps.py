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


class _Clock:
    def __init__(self) -> None:
        self.s = 100.0

    def now(self) -> object:
        from types import SimpleNamespace

        return SimpleNamespace(nanoseconds=int(self.s * 1e9))


def _intake_host(instance: str):  # noqa: ANN202 (a MapIntake without a node: its decisions only)
    from types import SimpleNamespace

    from prophec_msgs_py.sim_identity import Source
    from prophec_planner.nodes.map_intake import MapIntake

    clock = _Clock()
    said: list[str] = []

    class Host(MapIntake):
        def get_clock(self) -> _Clock:
            return clock

        def get_logger(self) -> object:
            return SimpleNamespace(info=said.append)

    host = Host()
    host.map_book, host.floor_subs, host._maps = MapBook(), {}, None
    host._mapless_said, host._unannounced_since = set(), {}
    host.tracker = SimpleNamespace(source=Source(instance, "h"), presence=SimpleNamespace(infos={}))
    host.config = SimpleNamespace(map_announce_wait_s=2.0)
    host.errors = SimpleNamespace(report=lambda topic, text: said.append(text))
    return host, clock, said


def test_the_node_waits_for_a_mapinfo_then_plans_map_less_and_says_so_once() -> None:
    host, clock, said = _intake_host("sim-x")
    ready, maps, missing = host.episode_maps()
    assert (ready, maps) == (False, None) and "MapInfo of sim instance sim-x" in missing
    clock.s += 2.5
    assert host.episode_maps() == (True, None, "")
    assert host.episode_maps() == (True, None, "")
    assert said == ["sim instance sim-x announces no floor plan on prophec/map_info: decisions measure on the scene graph"]


def test_the_node_waits_for_an_announced_grid_and_then_decides_on_it() -> None:
    from types import SimpleNamespace

    from prophec_sim.world.generator import generate_house

    house = generate_house(2)
    host, clock, _ = _intake_host("sim-y")
    digest = grid_digest(house.grid)
    host.tracker.presence.infos["sim-y"] = SimpleNamespace(digest=digest)
    host.map_book.add_info("sim-y", house.id, digest)
    ready, maps, missing = host.episode_maps()
    assert not ready and "sim-y" in missing and "not been received" in missing
    host.map_book.add_grid(house.grid, 0.0)
    ready, maps, missing = host.episode_maps()
    expected = PlannerMaps.from_house(house)
    assert ready and maps is not None and expected is not None and maps.digest == expected.digest
    assert host.episode_maps()[1] is maps
