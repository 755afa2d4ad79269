"""The planner node's floor plans: the ``PlannerMaps`` a decision of its episode gets.

The same rule as the executor's (``prophec_sim.nodes.executor_maps``): a grid counts only when a
``MapInfo`` of the episode's sim instance (the instance of its scene graph) announces its digest
(``prophec_msgs_py.sim_identity.MapBook``); a building's sim announces one MapInfo per floor and
publishes each floor's grid on ``map/<floor_id>``, and the maps are whole only once every floor is
announced and received. The result is what the episode runner gives from the ``House``
(``PlannerMaps.from_house``): one grid keyed ``SINGLE_FLOOR``, or one per floor id, so the two decide
on maps of the same digest.

A sim that announced no MapInfo (a Hydra graph without occupancy) gives map-less decisions, said
once per sim instance, once ``map_announce_wait_s`` passed since the decision first looked for one:
the scene graph and the latched MapInfo come on different topics, whose publishers are matched one
by one, so a graph can arrive a moment before its sim's MapInfo. A sim that announced a map whose
grids are missing makes the decision wait (``map_wait_s``, then the episode fails naming what is
missing). A mixin of ``PlannerNode``.
"""

from __future__ import annotations

from typing import Any

from prophec_msgs_py import messages, topics
from prophec_msgs_py.ros.adapter import clock_s, grid_from_msg, make_subscription
from prophec_msgs_py.sim_identity import MapBook

from prophec_planner.nodes.config import MAX_FLOOR_SUBSCRIPTIONS
from prophec_planner.planner_maps import PlannerMaps, maps_from_book


class MapIntake:
    """Floor-plan intake of ``PlannerNode`` (see the module doc)."""

    map_book: MapBook
    floor_subs: dict[str, object]
    tracker: Any
    errors: Any

    def _start_map_intake(self) -> None:
        """State and the ``map`` subscription (floor topics are subscribed as MapInfos name them)."""
        self.map_book = MapBook()
        self.floor_subs = {}
        self._maps: PlannerMaps | None = None
        self._mapless_said: set[str] = set()
        self._unannounced_since: dict[str, float] = {}  # instance -> when a decision first found no MapInfo (s)
        make_subscription(self, topics.MAP, self._on_map)

    def _on_map(self, msg: object, topic: str = topics.MAP.name) -> None:
        try:
            self.map_book.add_grid(grid_from_msg(msg), clock_s(self))  # type: ignore[arg-type]
        except ValueError as exc:
            self.errors.report(topic, f"bad map: {exc}")

    def _on_map_info(self, info: messages.MapInfo) -> None:
        self.map_book.add_info(info.sim_instance, info.house_id, info.digest, info.floor)
        if info.floor is None:
            return
        spec = topics.floor_map_topic(info.floor.floor_id)
        if spec.name in self.floor_subs:
            return
        if len(self.floor_subs) >= MAX_FLOOR_SUBSCRIPTIONS:
            self.errors.report(topics.MAP_INFO.name, f"floor {info.floor.floor_id!r} ignored: the planner follows "
                               f"at most {MAX_FLOOR_SUBSCRIPTIONS} floor map topics")
            return
        self.floor_subs[spec.name] = make_subscription(self, spec, lambda msg, name=spec.name: self._on_map(msg, name))
        self.get_logger().info(  # type: ignore[attr-defined]
            f"following floor map {spec.name} (floor {info.floor.index + 1} of {info.floor.count} announced by sim "
            f"instance {info.sim_instance})")

    def _map_instance(self) -> str | None:
        """The sim instance whose floor plans serve the episode: its scene graph's (graphs that name no
        instance, older recordings: the newest instance with an announced map, as the executor)."""
        source = self.tracker.source
        if source is not None:
            return source.instance
        infos = self.tracker.presence.infos
        return next((i for i in reversed(infos) if self.map_book.grid_for(i) is not None), None)

    def episode_maps(self) -> tuple[bool, PlannerMaps | None, str]:
        """(ready, the maps of the episode's next decision, what is missing when not ready).

        Ready with None: the episode's sim announced no floor plan (map-less, logged once per instance)."""
        instance = self._map_instance()
        book = self.map_book
        if instance is None or (instance not in self.tracker.presence.infos and not book.is_building(instance)):
            said = instance or "(unnamed)"
            now = clock_s(self)
            since = self._unannounced_since.setdefault(said, now)
            if len(self._unannounced_since) > MAX_FLOOR_SUBSCRIPTIONS:  # bounded: forget the oldest instance
                self._unannounced_since.pop(next(iter(self._unannounced_since)))
            if now - since < self.config.map_announce_wait_s:  # type: ignore[attr-defined]
                return False, None, f"a MapInfo of sim instance {said} (none within map_announce_wait_s yet)"
            if said not in self._mapless_said:
                self._mapless_said.add(said)
                self.get_logger().info(  # type: ignore[attr-defined]
                    f"sim instance {said} announces no floor plan on {topics.MAP_INFO.name}: decisions measure on "
                    "the scene graph")
            return True, None, ""
        ready, maps, missing = maps_from_book(book, instance, announced=True, previous=self._maps)
        if not ready:
            return False, None, missing
        self._maps = maps
        return True, self._maps, ""
