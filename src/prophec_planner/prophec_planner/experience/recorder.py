"""From observed scene graphs to experience records: what the runner and the planner node call.

API: ``ExperienceRecorder(store, home_id)``; per episode ``begin(episode_id, target, time_s)``, then
``observe(graph, time_s)`` after every observation (idempotent: each explored container is recorded
once per episode, however often it is called), then ``finish(outcome, time_s)``.

Why from the graph and not from the world: the planner node only has the observed graph, the runner
has the same graph (``World.observed``), so both record the same rows for the same episode. An
explored room yields a ``RoomEntry`` (its furniture classes) and a ``ContainerCheck`` of its own
contents (furniture class ``ROOM_ITSELF``: the objects lying directly in it); an explored furniture
piece yields a ``ContainerCheck`` of the objects on it.
"""

from __future__ import annotations

import logging

from prophec_msgs_py.scene_graph import NodeClass, SceneGraph

from prophec_planner.experience.store import (
    ROOM_ITSELF,
    ContainerCheck,
    ExperienceStore,
    ExperienceStoreError,
    RoomEntry,
)

__all__ = ["ExperienceRecorder", "checks_of_graph"]

LOGGER = logging.getLogger(__name__)


def checks_of_graph(graph: SceneGraph, container_id: str, time_s: float) -> tuple[RoomEntry | None, ContainerCheck]:
    """The records of one explored container of ``graph`` (a room: its entry and its own contents)."""
    node = graph.node(container_id)
    children = [graph.nodes[c] for c in graph.children(container_id)]
    objects = tuple((c.label, c.id) for c in children if c.node_class is NodeClass.OBJECT)
    if node.node_class is NodeClass.ROOM:
        furniture = tuple(c.label for c in children if c.node_class is NodeClass.FURNITURE)
        entry = RoomEntry(container_id, node.label, furniture, time_s)
        return entry, ContainerCheck(container_id, node.label, ROOM_ITSELF, objects, time_s)
    if node.node_class is NodeClass.FURNITURE:
        room_id = graph.room_of(container_id)
        if room_id is None:
            raise ExperienceStoreError(f"furniture {container_id!r} is in no room of the graph")
        return None, ContainerCheck(container_id, graph.nodes[room_id].label, node.label, objects, time_s)
    raise ExperienceStoreError(f"{container_id!r} ({node.node_class.value}) is not a container")


class ExperienceRecorder:
    """Records one home's episodes into a store (module docstring)."""

    def __init__(self, store: ExperienceStore, home_id: str) -> None:
        if not isinstance(home_id, str) or not home_id:
            raise ExperienceStoreError(f"home_id: {home_id!r} must be a non-empty string")
        self.store = store
        self.home_id = home_id
        self.episode_seq: int | None = None
        self._recorded: set[str] = set()

    def begin(self, episode_id: str, target: str, time_s: float) -> int:
        if self.episode_seq is not None:
            raise ExperienceStoreError(f"episode {self.episode_seq} is still open; finish it first")
        self.episode_seq = self.store.begin_episode(episode_id, self.home_id, target, time_s)
        self._recorded = set()
        return self.episode_seq

    def observe(self, graph: SceneGraph, time_s: float) -> int:
        """Record every explored container not recorded yet in this episode; returns how many."""
        if self.episode_seq is None:
            raise ExperienceStoreError("observe: no episode open (call begin first)")
        added = 0
        for node in graph.nodes.values():
            if not (node.is_container and node.explored) or node.id in self._recorded:
                continue
            entry, check = checks_of_graph(graph, node.id, time_s)
            if entry is not None:
                self.store.record_room(self.episode_seq, entry)
            self.store.record_check(self.episode_seq, check)
            self._recorded.add(node.id)
            added += 1
        return added

    def finish(self, outcome: str, time_s: float) -> None:
        if self.episode_seq is None:
            raise ExperienceStoreError("finish: no episode open")
        self.store.finish_episode(self.episode_seq, outcome, time_s)
        LOGGER.debug("experience: episode %d in %s finished (%s), %d containers", self.episode_seq,
                     self.home_id, outcome, len(self._recorded))
        self.episode_seq = None
        self._recorded = set()
