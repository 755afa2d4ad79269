"""The floor plans a bag's planner decided on, rebuilt from the recorded map messages.

Why: ``verify`` must give the replayed planner the maps the planner node had (``SearchState.maps``),
assembled by the same rule (``prophec_planner.planner_maps.maps_from_book``: a grid counts only when
the episode's sim instance announced its digest on ``map_info``; a building's maps need every floor).
The recorded ``nav_msgs/OccupancyGrid`` messages are read as the nodes read them
(``occupancy_grid.grid_of_map_message``), so the digests are the same.
"""

from __future__ import annotations

import logging

from prophec_msgs_py.occupancy_grid import grid_of_map_message
from prophec_msgs_py.sim_identity import MapBook
from prophec_planner.planner_maps import PlannerMaps, maps_from_book

from prophec_msgs_py import messages, topics
from prophec_sim.bags.episodes import UNREADABLE, EpisodeRecord
from prophec_sim.bags.storage import BagContents, floor_id_of, typestore

log = logging.getLogger(__name__)

#: ROS type of the map topics.
GRID_TYPE = topics.MAP.ros_type


def recorded_map_book(contents: BagContents) -> tuple[MapBook, set[str]]:
    """Every recorded grid and announcement, in record order (a ``MapBook`` as a node fills it), and
    the sim instances that announced a map. Undecodable map messages are skipped and logged."""
    book = MapBook()
    announced: set[str] = set()
    store = typestore()
    map_topic = topics.MAP.resolved()
    info_topic = topics.MAP_INFO.resolved()
    for item in contents.messages:
        if item.topic == info_topic:
            try:
                info = messages.decode(item.text(), messages.MapInfo)
            except UNREADABLE:
                continue
            book.add_info(info.sim_instance, info.house_id, info.digest, info.floor)
            announced.add(info.sim_instance)
        elif item.topic == map_topic or floor_id_of(item.topic) is not None:
            try:
                grid = grid_of_map_message(store.deserialize_cdr(item.data, GRID_TYPE))
            except (ValueError, KeyError, TypeError, AssertionError) as exc:
                log.info("recorded map on %s skipped: %s", item.topic, exc)
                continue
            book.add_grid(grid, item.log_time_ns / 1e9)
    return book, announced


def episode_maps(book: MapBook, announced: set[str], record: EpisodeRecord) -> tuple[PlannerMaps | None, str]:
    """The maps of ``record``'s decisions (None: map-less) and, when the bag lacks grids its sim
    announced, what is missing ('' otherwise)."""
    instance = next((u.sim_instance for u in record.updates if u.sim_instance), None)
    if instance is None:
        return None, ""
    ready, maps, missing = maps_from_book(book, instance, instance in announced)
    return (maps, "") if ready else (None, missing)
