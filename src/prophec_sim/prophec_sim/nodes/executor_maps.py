"""The executor's floor plans: which grids its episode drives on, and a building's floors.

A grid is used only when a ``MapInfo`` of the episode's sim instance (the instance of its first scene
graph) announces its digest (``prophec_msgs_py.sim_identity``); a grid no MapInfo announces is
rejected and reported. A building's sim announces one MapInfo per floor and publishes each floor's
grid on ``map/<floor_id>``: the executor subscribes to each announced floor's topic and routes only
once every floor of its episode's sim instance is announced and received, on one ``House`` built
from them and the observed graph (``floor_maps.navigation_house``). A mixin of ``ExecutorNode``.

Within an episode an instance's floor plan only grows: a MapInfo naming an instance (and floor)
whose announced grid the executor already holds, with another digest, is held until its grid
arrives and applied only when that grid keeps every free cell of the held one
(``sim_identity.blocks_held_plan``: a bridge's all-free map widens as the robot explores); else it
is rejected and reported naming both digests. Why: MapInfo carries no signature, so anyone can copy
the real sim's instance id with the digest of a forged grid; without this rule the next drive would
route on the forgery (a wall through the house).
"""

from __future__ import annotations

from typing import Any

from prophec_msgs_py import messages, topics
from prophec_msgs_py.floor_maps import FloorMapError, navigation_house
from prophec_msgs_py.house import House
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.ros.adapter import clock_s, grid_from_msg, make_subscription
from prophec_msgs_py.sim_identity import MapBook, Source, blocks_held_plan
from prophec_sim.nodes.executor_config import MAP_CLAIM_WAIT_S, MAX_FLOOR_SUBSCRIPTIONS

#: MapInfos held back until their grid comes (each would replace a held floor plan; oldest dropped).
MAX_PENDING_REPLACEMENTS = 64


class FloorPlans:
    """Floor-plan intake and routing readiness for ``ExecutorNode`` (see the module doc)."""

    maps: MapBook
    floor_subs: dict[str, object]
    map_wait: str
    nav_house: House | None
    tracker: Any
    errors: Any
    ends: Any
    cancels: Any
    #: digest -> (MapInfo announcing it, digest of the held grid it would replace), until its grid comes.
    replacements: dict[str, tuple[messages.MapInfo, str]]

    def _on_map(self, msg: object, topic: str = topics.MAP.name) -> None:
        try:
            digest = self.maps.add_grid(grid_from_msg(msg), clock_s(self))  # type: ignore[arg-type]
        except ValueError as exc:
            self.errors.report(topic, f"bad map: {exc}")
            return
        if digest in self.replacements:
            self._judge_replacement(digest)

    def _episode_running(self) -> bool:
        request = self.request  # type: ignore[attr-defined]
        return request is not None and not self.ends.ended(request.episode_id) and (  # type: ignore[attr-defined]
            self.cancels.cancelled(request.episode_id) is None)  # type: ignore[attr-defined]

    def _replaces_held_map(self, info: messages.MapInfo) -> bool:
        """True when ``info`` would replace a floor plan the running episode holds: it is then judged
        once its grid is here (``_judge_replacement``), and applied only if that grid only grows the plan."""
        floor_id = info.floor.floor_id if info.floor is not None else None
        held = self.maps.held_digest(info.sim_instance, floor_id)
        if held is None or held == info.digest or not self._episode_running():
            return False
        if len(self.replacements) >= MAX_PENDING_REPLACEMENTS:
            self.replacements.pop(next(iter(self.replacements)))
        self.replacements[info.digest] = (info, held)
        if self.maps.grid_of(info.digest) is not None:
            self._judge_replacement(info.digest)
        return True

    def _judge_replacement(self, digest: str) -> None:
        """Apply or reject (reported, naming both digests) the held-back MapInfo announcing ``digest``."""
        info, held = self.replacements.pop(digest)
        grid, held_grid = self.maps.grid_of(digest), self.maps.grid_of(held)
        assert grid is not None
        why = blocks_held_plan(held_grid, grid) if held_grid is not None else ""
        if not why:
            self.maps.add_info(info.sim_instance, info.house_id, info.digest, info.floor)
            return
        where = "" if info.floor is None else f" floor {info.floor.floor_id!r}"
        self.errors.report(
            topics.MAP_INFO.name,
            f"MapInfo of sim instance {info.sim_instance}{where} rejected: its grid (digest {digest[:12]}) would replace "
            f"the held grid (digest {held[:12]}) that episode {self.request.episode_id!r} runs on, "  # type: ignore[attr-defined]
            f"and {why} (within an episode a floor plan may only grow)", messages.encode(info))

    def _on_map_info(self, info: messages.MapInfo) -> None:
        if self._replaces_held_map(info):
            return
        self.maps.add_info(info.sim_instance, info.house_id, info.digest, info.floor)
        if info.floor is not None:
            spec = topics.floor_map_topic(info.floor.floor_id)
            if spec.name not in self.floor_subs and len(self.floor_subs) < MAX_FLOOR_SUBSCRIPTIONS:
                self.floor_subs[spec.name] = make_subscription(
                    self, spec, lambda msg, name=spec.name: self._on_map(msg, name))
            elif spec.name not in self.floor_subs:
                self.errors.report(topics.MAP_INFO.name, f"floor {info.floor.floor_id!r} ignored: the executor "
                                   f"follows at most {MAX_FLOOR_SUBSCRIPTIONS} floor map topics")
        self.tracker.reject_foreign(topics.MAP_INFO.name, Source(info.sim_instance, info.house_id),
                                    "map", messages.encode(info))

    def _report_unclaimed_maps(self) -> None:
        """A grid no sim's MapInfo announced within ``MAP_CLAIM_WAIT_S``: not a sim's floor plan (reported once)."""
        for digest, grid in self.maps.unclaimed(clock_s(self), MAP_CLAIM_WAIT_S):  # type: ignore[arg-type]
            self.errors.report(
                topics.MAP.name,
                f"map rejected: a {grid.width} x {grid.height} grid of {grid.resolution_m:g} m (digest {digest[:12]}) "
                f"that no household_sim's MapInfo on {topics.MAP_INFO.name} announces; the executor drives only on "
                "the floor plan its episode's sim instance announces")

    def _map_instance(self) -> str | None:
        """The sim instance whose floor plans serve the episode: its scene graph's (graphs that name no
        instance, older recordings: the newest instance with an announced map)."""
        source = self.tracker.source
        if source is not None:
            return source.instance
        return next((i for i in reversed(self.tracker.presence.infos) if self.maps.grid_for(i) is not None), None)

    @property
    def grid(self) -> OccupancyGrid | None:
        """The episode's floor plan (a building's ground floor): the one its sim instance announced.
        None until it arrived."""
        instance = self._map_instance()
        return None if instance is None else self.maps.grid_for(instance)

    def _building_ready(self) -> bool:
        """For a building's episode: every floor announced and received, and the routing house built
        from them and the current graph (``nav_house``); else False with ``map_wait`` saying why. True
        at once for a floor-less house."""
        instance = self._map_instance()
        self.nav_house = None
        if instance is None or not self.maps.is_building(instance):
            return True
        floors, why = self.maps.floors_for(instance)
        if why:
            self.map_wait = f"floor plans of sim instance {instance}: {why}"
            return False
        graph = self.tracker.graph
        assert graph is not None
        try:
            self.nav_house = navigation_house(self.maps.house_of(instance) or instance, graph, floors)
        except FloorMapError as exc:
            if self.map_wait != str(exc):
                self.errors.report(topics.MAP_INFO.name, f"cannot route across floors: {exc}")
            self.map_wait = str(exc)
            return False
        self.map_wait = ""
        return True
