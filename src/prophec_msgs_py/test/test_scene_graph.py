"""The shared scene-graph type: validation, hierarchy, search leaves and graph distances."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from prophec_msgs_py.scene_graph import Edge, LeafRule, Node, NodeClass, Relation, SceneGraph, SceneGraphError

B, R, F, O = NodeClass.BUILDING, NodeClass.ROOM, NodeClass.FURNITURE, NodeClass.OBJECT
C, A, N = Relation.CONTAINS, Relation.ADJACENT, Relation.NEAR


def small_house() -> SceneGraph:
    """house > kitchen (fridge > milk, sink) -- living_room (couch), rooms 4 m apart."""
    nodes = [
        Node("house", B, "house", (2.0, 0.0)),
        Node("kitchen0", R, "kitchen", (0.0, 0.0), explored=True),
        Node("living_room0", R, "living_room", (4.0, 0.0)),
        Node("fridge0", F, "fridge", (0.0, 3.0)),
        Node("sink0", F, "sink", (0.0, -1.0), explored=True),
        Node("couch0", F, "couch", (4.0, 1.0)),
        Node("milk0", O, "milk", (0.0, 3.5)),
    ]
    edges = [
        Edge("house", "kitchen0", C),
        Edge("house", "living_room0", C),
        Edge("kitchen0", "living_room0", A),
        Edge("kitchen0", "fridge0", C),
        Edge("kitchen0", "sink0", C),
        Edge("fridge0", "sink0", N),
        Edge("living_room0", "couch0", C),
        Edge("fridge0", "milk0", C),
    ]
    return SceneGraph(nodes, edges)


def test_hierarchy_and_context() -> None:
    g = small_house()
    assert g.root == "house"
    assert g.parent("milk0") == "fridge0"
    assert g.children("kitchen0") == ("fridge0", "sink0")
    assert g.context("milk0") == ("milk", "fridge", "kitchen", "house")
    assert g.context("living_room0") == ("living_room", "house")
    assert g.room_of("milk0") == "kitchen0"
    assert set(g.lateral("kitchen0")) == {"living_room0"}
    assert set(g.leaves()) == {"sink0", "couch0", "milk0"}


def test_candidate_leaves_are_unexplored_containers() -> None:
    g = small_house()
    assert g.candidate_leaves() == ("living_room0", "fridge0", "couch0")
    assert g.with_explored("fridge0").candidate_leaves() == ("living_room0", "couch0")
    assert g.candidate_leaves() == ("living_room0", "fridge0", "couch0"), "graphs are immutable values"


def test_paper_leaves_leave_out_rooms_whose_furniture_is_known() -> None:
    # living_room0 is unexplored but its couch is known: the robot enters it on the way to the couch
    g = small_house()
    assert g.candidate_leaves(LeafRule.PAPER) == ("fridge0", "couch0")
    assert g.candidate_leaves(LeafRule.CONTAINERS) == g.candidate_leaves()
    # an unexplored room with no known furniture (a room behind a doorway, or an empty one) is a leaf
    bare = SceneGraph(
        [*small_house().nodes.values(), Node("hall0", R, "hall", (8.0, 0.0))],
        [*small_house().edges, Edge("house", "hall0", C), Edge("living_room0", "hall0", A)],
    )
    assert bare.candidate_leaves(LeafRule.PAPER) == ("fridge0", "couch0", "hall0")
    # every paper leaf is an executable container (the sim and executor accept the wider set)
    assert set(bare.candidate_leaves(LeafRule.PAPER)) <= set(bare.candidate_leaves(LeafRule.CONTAINERS))
    assert bare.candidate_leaves("paper") == bare.candidate_leaves(LeafRule.PAPER)


def test_distances_follow_edges_not_the_building() -> None:
    g = small_house()
    # milk -> fridge (0.5) -> kitchen (3) -> living room (4) -> couch (1)
    assert g.distance("milk0", "couch0") == pytest.approx(0.5 + 3.0 + 4.0 + 1.0)
    # fridge -> sink through the near edge (4 m) rather than through the kitchen (3 + 1 = 4): equal
    assert g.distance("fridge0", "sink0") == pytest.approx(4.0)
    assert math.isinf(g.distance("house", "kitchen0")), "the building is not a place to drive through"
    ids, matrix = g.distance_matrix()
    assert matrix.shape == (len(ids), len(ids)) and not matrix.flags.writeable


@pytest.mark.parametrize(
    ("nodes", "edges", "message"),
    [
        ([Node("a", R, "kitchen", (0, 0)), Node("a", R, "kitchen", (1, 0))], [], "duplicate node id 'a'"),
        ([Node("a", R, "kitchen", (0, 0))], [Edge("a", "b", A)], "unknown node 'b'"),
        (
            [Node("a", R, "kitchen", (0, 0)), Node("f", F, "sink", (0, 0))],
            [Edge("f", "a", C)],
            "a furniture cannot contain a room",
        ),
        (
            [Node("a", R, "kitchen", (0, 0)), Node("f", F, "sink", (0, 0))],
            [Edge("a", "f", A)],
            "both ends must be room nodes",
        ),
        (
            [Node("a", R, "kitchen", (0, 0)), Node("b", R, "pantry", (0, 0)), Node("f", F, "sink", (0, 0))],
            [Edge("a", "f", C), Edge("b", "f", C)],
            "two parents",
        ),
        ([Node("h", B, "house", (0, 0)), Node("g", B, "house", (0, 0))], [], "more than one building"),
    ],
)
def test_invalid_graphs_are_rejected_with_the_culprit_named(nodes, edges, message) -> None:
    with pytest.raises(SceneGraphError, match=message):
        SceneGraph(nodes, edges)


def test_invalid_nodes_and_edges() -> None:
    with pytest.raises(SceneGraphError, match="not two finite numbers"):
        Node("a", R, "kitchen", (math.nan, 0.0))
    with pytest.raises(SceneGraphError, match="only rooms carry"):
        Node("f", F, "sink", (0.0, 0.0), doorways=((1.0, 1.0),))
    with pytest.raises(SceneGraphError, match="self-loops"):
        Edge("a", "a", A)
    with pytest.raises(SceneGraphError, match="unknown node 'zzz'"):
        small_house().node("zzz")


def test_with_changes_validates_and_leaves_the_original_alone() -> None:
    g = small_house()
    with pytest.raises(SceneGraphError, match="unknown node 'ghost'"):
        g.with_changes(edges=[Edge("kitchen0", "ghost", C)])
    bigger = g.with_changes([Node("cup0", O, "cup", (0, -1))], [Edge("sink0", "cup0", C)])
    assert "cup0" in bigger and "cup0" not in g
    assert bigger.context("cup0") == ("cup", "sink", "kitchen", "house")
    # Lateral edges are undirected: adding the reverse edge changes nothing.
    assert len(g.with_changes(edges=[Edge("living_room0", "kitchen0", A)]).edges) == len(g.edges)


def test_core_modules_do_not_import_rclpy() -> None:
    code = (
        "import sys, prophec_msgs_py.scene_graph, prophec_msgs_py.link_model, prophec_msgs_py.search, "
        "prophec_msgs_py.occupancy_grid, prophec_msgs_py.house; "
        "assert 'rclpy' not in sys.modules, 'rclpy imported'; assert 'spacy' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_an_explicit_furnished_flag_overrides_the_sim_convention() -> None:
    """Without the flag a room's furniture counts as known by its contour or furniture children and a
    frontier room is one without doorways; with it (Hydra graphs carry neither) the flag decides."""
    bare = Node("r", NodeClass.ROOM, "kitchen", (0.0, 0.0))
    with_contour = Node("r", NodeClass.ROOM, "kitchen", (0.0, 0.0), contour=((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)),
                        doorways=((1.0, 0.5),))
    cases = [  # node, furniture_known, is_frontier_room
        (bare, False, True),
        (with_contour, True, False),
        (Node("r", NodeClass.ROOM, "kitchen", (0.0, 0.0), furnished=True), True, False),
        (Node("r", NodeClass.ROOM, "kitchen", (0.0, 0.0), furnished=False, contour=with_contour.contour,
              doorways=with_contour.doorways), False, True),
    ]
    for node, known, frontier in cases:
        graph = SceneGraph([node])
        assert (graph.furniture_known("r"), graph.is_frontier_room("r")) == (known, frontier), node
    seen = SceneGraph([bare, Node("f", NodeClass.FURNITURE, "fridge", (0.5, 0.5))], [Edge("r", "f", Relation.CONTAINS)])
    assert seen.furniture_known("r") and not seen.is_frontier_room("r")
    with pytest.raises(SceneGraphError, match="furnished"):
        Node("f", NodeClass.FURNITURE, "fridge", (0.0, 0.0), furnished=True)
