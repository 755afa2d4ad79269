"""Grid metres on one completion, for every planner that measures on the map: each point is reached
through its anchor (a known leaf is its own, a hallucinated node its frontier room's, the robot its
node), and the metres between two anchors are the geodesic table's (``geodesic_tables``).

Why one function for PROPHE-C+ and the paper's rule: both score sequences over the same completion
points; only what they fall back to differs (straight lines for PROPHE-C+, the scene-graph metric
for the paper's rule), where the grid gives no finite length (a point off the free space, no path)
or two points share an anchor (a hallucinated room's nodes: no grid knowledge inside it).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from prophec_msgs_py.scene_graph import SceneGraph

from prophec_planner.geodesic_tables import tables_for
from prophec_planner.planner_maps import PlannerMaps
from prophec_planner.rollout import DistanceFn



class AnchoredView(Protocol):
    """What the grid distance reads of a completion (``planner.CompletionView`` fits; a protocol, so
    this module sits below the planners that import it)."""

    points: Any  # rollout.PointSet: ``positions`` (L + 1, 2)
    executable: np.ndarray  # (L,) the candidate each point is executed through

    @property
    def robot(self) -> int: ...


def candidate_anchors(maps: PlannerMaps, graph: SceneGraph, candidates: tuple[str, ...], robot_node: str) -> np.ndarray:
    """(C + 1, C + 1) geodesic metres between the candidates' stand points and the robot's node
    (last), each on its node's floor; nan where a point has no free cell, inf where no path joins."""
    nodes = graph.nodes
    ids = (*candidates, robot_node)
    return tables_for(maps).matrix([(graph.floor_of(n), nodes[n].stand_point) for n in ids])


def anchored_grid_distance(view: AnchoredView, anchors: np.ndarray, fallback: DistanceFn) -> DistanceFn:
    """The grid distance of ``view``'s points: straight line from a point to its anchor, ``anchors``
    between the two anchors, straight line to the other point; ``fallback`` where two points share
    an anchor or that sum is not finite, and wherever ``fallback`` itself is inf (no way at all)."""
    positions = view.points.positions
    count = anchors.shape[0] - 1
    anchor = np.concatenate([view.executable, [count]])  # (L + 1,) rows of ``anchors``
    # known leaves are points 0..C-1 in candidate order, the robot is point L
    anchor_point = np.concatenate([view.executable, [view.robot]])
    offset = np.hypot(*(positions - positions[anchor_point]).T)  # 0 for known leaves and the robot

    def geodesic(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        other = fallback(u, v)
        grid = offset[u] + anchors[anchor[u], anchor[v]] + offset[v]
        usable = np.isfinite(grid) & np.isfinite(other) & (anchor[u] != anchor[v])
        return np.where(usable, grid, other)

    return geodesic
