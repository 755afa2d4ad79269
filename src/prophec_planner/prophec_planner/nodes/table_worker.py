"""The planner node's geodesic-table worker: grid geodesics computed when the map (or a reveal)
arrives, not when a decision needs them.

Why a second thread beside the decision worker: a field takes tens of milliseconds on a data-set
plan, a map's fields a second; computed here while the robot drives or waits for a request, the
decision reads finished tables (``geodesic_tables``: every known cell a hub, so a revealed leaf's
metres are look-ups). For planners whose completions are placed on the map (``fitted``), the
unseen-space partition of the graph's known rooms is computed here too (``unseen_space``). A
decision that comes first computes what it lacks itself, so the result never depends on the
worker's timing. Fields are computed one source per call so that the executor and decision threads
keep running between them.
"""

from __future__ import annotations

import logging
from concurrent.futures import Future, ThreadPoolExecutor

from prophec_msgs_py.scene_graph import LeafRule, NodeClass, SceneGraph

from prophec_planner.geodesic_tables import stand_points, tables_for
from prophec_planner.planner_maps import SINGLE_FLOOR, PlannerMaps
from prophec_planner.unseen_space import prepare_unseen_space

LOG = logging.getLogger(__name__)

#: Sources per Dijkstra call in the worker (one: the interpreter is released between fields).
WORKER_BATCH = 1


class TableWorker:
    """Fills the geodesic table of the current maps with the stand points of the current graph."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="prophec_geodesics")
        self._last: tuple[str, int] | None = None  # (map digest, graph identity) last submitted
        self._pending: Future[int] | None = None

    def prepare(self, maps: PlannerMaps, graph: SceneGraph | None, robot_node: str | None, rule: LeafRule,
                geodesics: bool = True, unseen: bool = False) -> None:
        """Submit the fields of ``graph``'s candidate leaves, doorways and ``robot_node`` on ``maps``
        (the table's portals alone without a graph; ``geodesics`` False: none) and, with ``unseen``,
        the unseen-space partition of a floor-less graph; once per (maps, graph)."""
        key = (maps.digest, id(graph))
        if key == self._last:
            return
        self._last = key
        points = [] if graph is None else stand_points(
            graph, robot_node if robot_node in graph else None, graph.candidate_leaves(rule))
        placed = unseen and graph is not None and not graph.of_class(NodeClass.FLOOR)
        self._pending = self._pool.submit(self._fill, maps, points if geodesics else None, graph if placed else None)

    @staticmethod
    def _fill(maps: PlannerMaps, points: list | None, graph: SceneGraph | None) -> int:
        added = 0
        try:
            if graph is not None and (grid := maps.grid(SINGLE_FLOOR)) is not None:
                prepare_unseen_space(grid, graph)
            if points is not None:
                added = tables_for(maps).add_points(points, batch=WORKER_BATCH)
        except Exception:  # noqa: BLE001 (a worker failure must not end the node; decisions compute themselves)
            LOG.exception("geodesic table of map %s: worker failed", maps.digest[:12])
            return 0
        LOG.debug("geodesic table of map %s: %d fields added", maps.digest[:12], added)
        return added

    def wait(self) -> None:
        """Block until the last submitted batch is done (tests and benchmarks)."""
        if self._pending is not None:
            self._pending.result()

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
