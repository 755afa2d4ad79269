"""A building's floors on the wire (``prophec_msgs_py.floor_maps``, ``MapInfo.floor``, ``MapBook``) and
the one link-model rule: without ROS."""

from __future__ import annotations

import dataclasses
import math

import pytest

from prophec_msgs_py import messages
from prophec_msgs_py.building_tables import home_link_model, link_model_for_graph, office_link_model
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.floor_maps import FloorMapError, map_floors, navigation_house
from prophec_msgs_py.messages import MessageError
from prophec_msgs_py.search import Scenario
from prophec_msgs_py.sim_identity import MapBook, grid_digest
from prophec_sim.world.building_generator import generate_preset, link_model_for
from prophec_sim.world.building_navigation import plan_route
from prophec_sim.world.generator import generate_house
from prophec_sim.world.household import World

#: Routes of the rebuilt house and the ground truth agree to this (m).
TOLERANCE_M = 1e-9
#: Checks walked through the partially observed office before comparing routes.
CHECKS = 6


def _announced(house):  # noqa: ANN001, ANN202 (House -> list of (MapFloor, grid))
    return [(f, house.floor_grids[f.floor_id]) for f in map_floors(house)]


def test_every_floor_is_announced_bottom_to_top_with_its_stairs_and_lift_rooms() -> None:
    house = generate_preset("office36", 0)
    floors = map_floors(house)
    assert [(f.floor_id, f.index, f.count) for f in floors] == [(fid, k, 3) for k, fid in enumerate(house.floors())]
    for floor in floors:
        portal_rooms = {n.id for n in floor.nodes if n.node_class.value == "room"}
        assert portal_rooms == {r for r in portal_rooms if house.graph.floor_of(r) == floor.floor_id}
        assert {house.graph.node(r).label for r in portal_rooms} == {"stair_hall", "lift_lobby"}
    assert map_floors(generate_house(4)) == ()


def test_the_rebuilt_house_routes_exactly_as_the_ground_truth() -> None:
    house = generate_preset("office36", 0)
    world = World(house, Scenario.PARTIALLY_OBSERVED, "lift_lobby0", "plant")
    announced = _announced(house)
    robot = "lift_lobby0"
    compared = 0
    robot_floors = set()
    for _ in range(CHECKS):
        rebuilt = navigation_house(house.id, world.observed, announced)
        leaves = world.observed.candidate_leaves()
        for leaf in leaves:
            truth, got = plan_route(house, robot, leaf), plan_route(rebuilt, robot, leaf)
            assert got.ok is truth.ok
            assert math.isclose(got.cost_m, truth.cost_m, rel_tol=0.0, abs_tol=TOLERANCE_M), (robot, leaf)
            compared += 1
        # Walk to a leaf on another floor when there is one, so later routes start upstairs.
        other = [leaf for leaf in leaves if house.graph.floor_of(leaf) != house.graph.floor_of(robot)]
        robot = (other or list(leaves))[0]
        robot_floors.add(house.graph.floor_of(robot))
        world.check(robot)
    assert compared > CHECKS
    assert len(robot_floors) > 1  # routes were compared from more than one floor


def test_a_missing_floor_or_a_skeleton_that_does_not_fit_is_named() -> None:
    house = generate_preset("office36", 0)
    world = World(house, Scenario.PARTIALLY_OBSERVED, "lift_lobby0", "plant")
    announced = _announced(house)
    with pytest.raises(FloorMapError, match=r"floor indices \[2\] of 3 not announced"):
        navigation_house(house.id, world.observed, announced[:2])
    floor, grid = announced[1]
    broken = dataclasses.replace(floor, nodes=tuple(n for n in floor.nodes if n.id != "stair_hall1"))
    with pytest.raises(FloorMapError, match="do not fit"):
        navigation_house(house.id, world.observed, [announced[0], (broken, grid), announced[2]])


def test_map_book_hands_out_floors_only_when_every_floor_and_grid_arrived() -> None:
    house = generate_preset("office36", 0)
    book = MapBook()
    announced = _announced(house)
    for floor, grid in announced[:2]:
        book.add_info("sim-a", house.id, grid_digest(grid), floor)
    assert book.is_building("sim-a") and not book.is_building("sim-b")
    assert book.floors_for("sim-a") == ([], "floor indices [2] of 3 not announced")
    floor, grid = announced[2]
    book.add_info("sim-a", house.id, grid_digest(grid), floor)
    floors, why = book.floors_for("sim-a")
    assert floors == [] and why == "grids of floors ['floor0', 'floor1', 'floor2'] announced but not received"
    for _, grid in announced:
        book.add_grid(grid, 0.0)
    floors, why = book.floors_for("sim-a")
    assert why == "" and [f.floor_id for f, _ in floors] == list(house.floors())
    assert book.grid_for("sim-a") is announced[0][1]  # the ground floor is the instance's one map


def _info(floor: messages.MapFloor) -> str:
    info = messages.MapInfo(sim_instance="s", house_id="h", digest="0" * 64, width=1, height=1, resolution_m=0.05,
                            floor=floor)
    return messages.encode(info, validate=False)


@pytest.mark.parametrize("change, fragment", [
    ({"index": 3}, "map_info.floor.index: index 3 of 3 floors"),
    ({"count": 0, "index": 0}, "map_info.floor.count: 0 floors"),
    ({"floor_id": "floor-1"}, "map_info.floor.floor_id: 'floor-1' is not a ROS topic name token"),
    ({"nodes": ()}, "map_info.floor.nodes: the skeleton lacks the floor node 'floor1'"),
])
def test_bad_floor_announcements_are_rejected_naming_the_field(change: dict, fragment: str) -> None:
    floor = map_floors(generate_preset("office36", 0))[1]
    with pytest.raises(MessageError) as err:
        messages.decode(_info(dataclasses.replace(floor, **change)), messages.MapInfo)
    assert fragment in str(err.value)


def test_an_older_map_info_without_a_floor_still_decodes() -> None:
    text = ('{"schema":"prophec/map_info/1","sim_instance":"s","house_id":"h","digest":"' + "0" * 64
            + '","width":1,"height":1,"resolution_m":0.05,"frame_id":"map"}')
    assert messages.decode(text, messages.MapInfo).floor is None


def test_one_link_model_rule_for_generator_planner_and_bags() -> None:
    office, home = generate_preset("office36", 0), generate_preset("home", 0)
    assert link_model_for_graph(office.graph) is office_link_model() is link_model_for(office)
    assert link_model_for_graph(home.graph) is home_link_model() is link_model_for(home)
    assert home_link_model().floor_count and not default_link_model().floor_count
    assert link_model_for_graph(generate_house(4).graph) is None  # floor-less: the caller's default


def test_houses_rebuilt_over_one_building_share_its_portal_graph() -> None:
    """The executor rebuilds its routing house per goal: the portal graph (an A* tree per portal) is
    reused by structure, and not for other grids even when they are equal."""
    from prophec_sim.world.building_navigation import _portal_graph

    house = generate_preset("office36", 0)
    world = World(house, Scenario.PARTIALLY_OBSERVED, "lift_lobby0", "plant")
    announced = _announced(house)
    first = navigation_house(house.id, world.observed, announced)
    world.check(world.observed.candidate_leaves()[0])
    second = navigation_house(house.id, world.observed, announced)
    assert first is not second and _portal_graph(first) is _portal_graph(second)
    copied = [(f, dataclasses.replace(g, occupied=g.occupied.copy())) for f, g in announced]
    third = navigation_house(house.id, world.observed, copied)
    assert _portal_graph(third) is not _portal_graph(first)
    assert _portal_graph(third) == _portal_graph(first)  # equal grids, equal portal graph
