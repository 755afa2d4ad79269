"""World: initial observed graphs per scenario, revealing rules, deltas, errors, full sweeps."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from prophec_msgs_py.house import House
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import Scenario
from prophec_sim.world.household import Reveal, World, WorldError, apply_reveals

B, R, F, O = NodeClass.BUILDING, NodeClass.ROOM, NodeClass.FURNITURE, NodeClass.OBJECT
CONTAINS, ADJACENT, NEAR = Relation.CONTAINS, Relation.ADJACENT, Relation.NEAR
ROOM_M = 4.0  # each room is a 4 m square; rooms in a row along x


def room(rid: str, label: str, index: int) -> Node:
    x0 = index * ROOM_M
    contour = ((x0, 0.0), (x0 + ROOM_M, 0.0), (x0 + ROOM_M, ROOM_M), (x0, ROOM_M))
    doorways = tuple((x, ROOM_M / 2) for x in (x0, x0 + ROOM_M) if 0 < x < 3 * ROOM_M)
    return Node(rid, R, label, (x0 + ROOM_M / 2, ROOM_M / 2), contour=contour, doorways=doorways)


def tiny_house() -> House:
    """kitchen0 | living_room0 | bedroom0; laptop on the bedroom nightstand, broom lying in the bedroom,
    a painting lying in the kitchen (visible from the start room)."""
    nodes = [
        Node("house", B, "house", (6.0, 2.0)),
        room("kitchen0", "kitchen", 0),
        room("living_room0", "living_room", 1),
        room("bedroom0", "bedroom", 2),
        Node("fridge0", F, "fridge", (1.0, 1.0)),
        Node("counter_top0", F, "counter_top", (3.0, 1.0)),
        Node("couch0", F, "couch", (5.0, 1.0)),
        Node("tv_set0", F, "tv_set", (7.0, 1.0)),
        Node("bed0", F, "bed", (9.0, 1.0)),
        Node("nightstand0", F, "nightstand", (11.0, 1.0), approach=(11.0, 1.5)),
        Node("milk0", O, "milk", (1.2, 1.0)),
        Node("painting0", O, "painting", (2.0, 3.5)),
        Node("tv_remote0", O, "tv_remote", (5.2, 1.0)),
        Node("book0", O, "book", (9.2, 1.0)),
        Node("laptop0", O, "laptop", (11.2, 1.0)),
        Node("broom0", O, "broom", (10.0, 3.0)),
    ]
    edges = [
        Edge("house", "kitchen0", CONTAINS),
        Edge("house", "living_room0", CONTAINS),
        Edge("house", "bedroom0", CONTAINS),
        Edge("kitchen0", "living_room0", ADJACENT),
        Edge("living_room0", "bedroom0", ADJACENT),
        Edge("kitchen0", "fridge0", CONTAINS),
        Edge("kitchen0", "counter_top0", CONTAINS),
        Edge("living_room0", "couch0", CONTAINS),
        Edge("living_room0", "tv_set0", CONTAINS),
        Edge("bedroom0", "bed0", CONTAINS),
        Edge("bedroom0", "nightstand0", CONTAINS),
        Edge("fridge0", "counter_top0", NEAR),
        Edge("couch0", "tv_set0", NEAR),
        Edge("bed0", "nightstand0", NEAR),
        Edge("fridge0", "milk0", CONTAINS),
        Edge("couch0", "tv_remote0", CONTAINS),
        Edge("bed0", "book0", CONTAINS),
        Edge("nightstand0", "laptop0", CONTAINS),
        Edge("kitchen0", "painting0", CONTAINS),
        Edge("bedroom0", "broom0", CONTAINS),
    ]
    grid = OccupancyGrid(np.zeros((40, 120), dtype=bool), 0.1)
    return House("tiny", SceneGraph(nodes, edges), grid, "test:tiny")


@pytest.fixture()
def house() -> House:
    return tiny_house()


def keys(graph: SceneGraph) -> set[tuple[str, str, Relation]]:
    return {edge.key for edge in graph.edges}


def ekey(a: str, b: str, relation: Relation) -> tuple[str, str, Relation]:
    return Edge(a, b, relation).key


def sweep(world: World) -> list[Reveal]:
    """Check the first candidate leaf until none remain, asserting the delta property each time."""
    reveals = []
    while world.observed.candidate_leaves():
        before = world.observed
        reveal = world.check(before.candidate_leaves()[0])
        assert before.with_changes(reveal.nodes, reveal.edges) == world.observed
        reveals.append(reveal)
    return reveals


# -- initial observed graphs -----------------------------------------------------------------------


def test_partially_observed_initial_graph(house: House) -> None:
    world = World(house, Scenario.PARTIALLY_OBSERVED, "kitchen0", "laptop")
    g = world.observed
    assert set(g.nodes) == {"house", "kitchen0", "fridge0", "counter_top0", "living_room0", "painting0"}
    assert keys(g) == {
        ekey("house", "kitchen0", CONTAINS),
        ekey("house", "living_room0", CONTAINS),
        ekey("kitchen0", "living_room0", ADJACENT),
        ekey("kitchen0", "fridge0", CONTAINS),
        ekey("kitchen0", "counter_top0", CONTAINS),
        ekey("fridge0", "counter_top0", NEAR),
        ekey("kitchen0", "painting0", CONTAINS),
    }
    kitchen, living = g.node("kitchen0"), g.node("living_room0")
    assert kitchen.explored and kitchen.contour and kitchen.doorways
    assert not living.explored and living.contour == () and living.doorways == ()
    assert living.position == house.graph.node("living_room0").position
    assert set(g.candidate_leaves()) == {"fridge0", "counter_top0", "living_room0"}
    assert world.robot_node == "kitchen0" and world.checked == () and not world.found


def test_fully_known_initial_graph(house: House) -> None:
    world = World(house, Scenario.FULLY_KNOWN, "kitchen0", "laptop")
    g = world.observed
    rooms_and_furniture = {n.id for n in house.graph if n.node_class in (B, R, F)}
    assert set(g.nodes) == rooms_and_furniture | {"painting0"}
    object_edges = {e.key for e in house.graph.edges if house.graph.node(e.target).node_class is O}
    assert keys(g) == (keys(house.graph) - object_edges) | {ekey("kitchen0", "painting0", CONTAINS)}
    assert g.node("bedroom0").contour == house.graph.node("bedroom0").contour  # geometry known
    assert g.node("kitchen0").explored and not g.node("bedroom0").explored
    assert set(g.candidate_leaves()) == {
        "living_room0", "bedroom0", "fridge0", "counter_top0", "couch0", "tv_set0", "bed0", "nightstand0"
    }


def test_observed_reuses_ground_truth_nodes(house: House) -> None:
    world = World(house, Scenario.FULLY_KNOWN, "kitchen0", "laptop")
    truth = house.graph
    assert world.observed.node("painting0") is truth.node("painting0")
    assert world.observed.node("house") is truth.node("house")
    assert world.observed.node("fridge0") is truth.node("fridge0")  # explored=False in both
    assert world.observed.node("kitchen0") == replace(truth.node("kitchen0"), explored=True, furnished=True)


def test_initial_reveal_is_a_snapshot(house: House) -> None:
    for scenario in Scenario:
        world = World(house, scenario, "kitchen0", "painting")
        initial = world.initial_reveal()
        assert SceneGraph(initial.nodes, initial.edges) == world.observed
        assert initial.checked == "kitchen0"
        assert len(initial.edges) == len({e.key for e in initial.edges})  # no duplicates in the delta
        assert initial.found and world.found  # the painting lies in the start room


# -- revealing rules -------------------------------------------------------------------------------


def test_entering_a_room_reveals_furniture_doorways_and_in_room_objects(house: House) -> None:
    world = World(house, Scenario.PARTIALLY_OBSERVED, "kitchen0", "broom")
    reveal = world.check("living_room0")
    assert reveal.checked == "living_room0" and not reveal.found
    assert set(reveal.revealed_ids) == {"living_room0", "couch0", "tv_set0", "bedroom0"}
    assert {e.key for e in reveal.edges} == {
        ekey("living_room0", "couch0", CONTAINS),
        ekey("living_room0", "tv_set0", CONTAINS),
        ekey("couch0", "tv_set0", NEAR),
        ekey("living_room0", "bedroom0", ADJACENT),
        ekey("house", "bedroom0", CONTAINS),
    }
    g = world.observed
    assert g.node("living_room0").explored and g.node("living_room0").contour  # seen from inside
    assert not g.node("bedroom0").explored and g.node("bedroom0").doorways == ()
    assert "tv_remote0" not in g  # objects on furniture need a furniture check
    assert world.robot_node == "living_room0"

    reveal = world.check("bedroom0")
    assert reveal.found and world.found
    assert set(reveal.revealed_ids) == {"bedroom0", "bed0", "nightstand0", "broom0"}
    assert "laptop0" not in world.observed and "book0" not in world.observed


def test_checking_furniture_reveals_its_objects(house: House) -> None:
    world = World(house, Scenario.PARTIALLY_OBSERVED, "kitchen0", "laptop")
    reveal = world.check("fridge0")
    assert not reveal.found
    assert set(reveal.revealed_ids) == {"fridge0", "milk0"}
    assert [e.key for e in reveal.edges] == [ekey("fridge0", "milk0", CONTAINS)]
    assert world.observed.node("fridge0").explored
    assert world.observed.node("milk0") is house.graph.node("milk0")


def test_furniture_in_a_never_entered_room_enters_it(house: House) -> None:
    world = World(house, Scenario.FULLY_KNOWN, "kitchen0", "laptop")
    reveal = world.check("nightstand0")
    assert reveal.found and world.found and world.robot_node == "nightstand0"
    assert set(reveal.revealed_ids) == {"bedroom0", "nightstand0", "laptop0", "broom0"}
    assert world.observed.node("bedroom0").explored
    assert "bedroom0" not in world.observed.candidate_leaves()
    assert "book0" not in world.observed  # the bed is not checked yet
    assert world.check("bed0").revealed_ids == ("bed0", "book0")  # room already entered: objects only


def test_in_room_target_found_by_entering_via_furniture(house: House) -> None:
    world = World(house, Scenario.FULLY_KNOWN, "kitchen0", "broom")
    assert not world.check("couch0").found
    assert world.check("bed0").found  # entering the bedroom reveals the broom lying in it


def test_found_only_when_revealed(house: House) -> None:
    world = World(house, Scenario.PARTIALLY_OBSERVED, "kitchen0", "laptop")
    order = ("fridge0", "counter_top0", "living_room0", "couch0", "tv_set0", "bedroom0", "bed0")
    results = [world.check(leaf).found for leaf in order]
    assert results == [False] * 7 and not world.found
    assert world.check("nightstand0").found and world.found
    assert world.target_containers() == ("nightstand0",)


def test_checked_containers_never_candidates_again(house: House) -> None:
    world = World(house, Scenario.PARTIALLY_OBSERVED, "kitchen0", "laptop")
    for leaf in ("fridge0", "living_room0", "couch0"):
        world.check(leaf)
        assert leaf not in world.observed.candidate_leaves()
        with pytest.raises(WorldError, match="already explored"):
            world.check(leaf)
    assert world.checked == ("fridge0", "living_room0", "couch0")
    with pytest.raises(WorldError, match="already explored"):
        world.check("kitchen0")  # the start room is explored at the start


def test_bad_check_ids(house: House) -> None:
    world = World(house, Scenario.PARTIALLY_OBSERVED, "kitchen0", "laptop")
    with pytest.raises(WorldError, match="not a node of the observed graph"):
        world.check("bedroom0")  # exists in ground truth, not yet observed
    with pytest.raises(WorldError, match="not a node of the observed graph"):
        world.check("hallucinated_room_3")
    with pytest.raises(WorldError, match="not a container"):
        world.check("painting0")
    with pytest.raises(WorldError, match="not a container"):
        world.check("house")
    with pytest.raises(WorldError):
        world.check(None)  # type: ignore[arg-type]
    assert world.checked == () and world.robot_node == "kitchen0"


def test_bad_world_setup(house: House) -> None:
    with pytest.raises(WorldError, match="not a room"):
        World(house, Scenario.FULLY_KNOWN, "fridge0", "laptop")
    with pytest.raises(WorldError, match="not a room"):
        World(house, Scenario.FULLY_KNOWN, "garage0", "laptop")
    with pytest.raises(WorldError, match="non-empty"):
        World(house, Scenario.FULLY_KNOWN, "kitchen0", "  ")
    with pytest.raises(WorldError, match="unknown scenario"):
        World(house, "half_known", "kitchen0", "laptop")
    assert World(house, "fully_known", "kitchen0", "laptop").scenario is Scenario.FULLY_KNOWN


@pytest.mark.parametrize("scenario", list(Scenario))
def test_absent_target_sweep_explores_everything_and_never_finds(house: House, scenario: Scenario) -> None:
    world = World(house, scenario, "bedroom0", "skis")
    assert world.target_containers() == ()
    reveals = sweep(world)
    assert not world.found and not any(r.found for r in reveals) and world.exhausted
    containers = {n.id for n in house.graph if n.is_container}
    assert set(world.checked) == containers - {"bedroom0"} and len(world.checked) == len(set(world.checked))
    assert all(world.observed.node(c).explored for c in containers)
    assert set(world.observed.nodes) == set(house.graph.nodes) and keys(world.observed) == keys(house.graph)
    for node in world.observed:  # every node is the ground-truth node (explored and furnished flags aside)
        truth = house.graph.node(node.id)
        assert replace(node, explored=False, furnished=truth.furnished) == replace(truth, explored=False)
        assert node.furnished is (True if node.node_class is NodeClass.ROOM else None)
    replayed = apply_reveals(SceneGraph(world.initial_reveal().nodes, world.initial_reveal().edges), reveals)
    assert replayed == world.observed


# -- data-set house --------------------------------------------------------------------------------


def test_dataset_house_full_sweep(dataset_dir) -> None:
    dataset = pytest.importorskip("prophec_msgs_py.dataset")
    house = dataset.load_dataset_house(dataset_dir, 0)
    truth = house.graph
    target = next(t for t in house.object_types() if any(
        n.label == t and truth.parent(n.id) != house.rooms()[0] for n in truth.of_class(O)))
    for scenario in Scenario:
        world = World(house, scenario, house.rooms()[0], target)
        assert not world.found
        reveals = sweep(world)
        assert world.found and sum(r.found for r in reveals) >= 1
        for reveal in reveals:  # found exactly when a target object was among the revealed nodes
            targets = [n for n in reveal.nodes if n.node_class is O and n.label == target]
            assert reveal.found == bool(targets)
            assert all(truth.parent(n.id) in world.target_containers() for n in targets)
        assert set(world.observed.nodes) == set(truth.nodes)
        assert keys(world.observed) == keys(truth)
        assert all(world.observed.node(n.id).explored for n in truth if n.is_container)
