"""Which household_sim instance and house a message comes from, and which floor plan is whose.

Why: anyone can publish on the map and scene-graph topics, and a second sim on the domain answers
the same requests. Every message a sim sends names its instance (``sim_instance``: a fresh id per
process) and its house; the floor plan, a ``nav_msgs/OccupancyGrid`` that cannot carry them, gets a
latched ``MapInfo`` companion naming instance, house and the SHA-256 digest of the grid. A receiver
binds an episode to the instance of its first scene graph and uses only that instance's map; a
grid no ``MapInfo`` names, or a map or graph of another house, is rejected and reported naming both.
A sim restarted with the same house is a new instance of the same house: accepted (its republished
history is then compared version by version). A multi-floor building's sim announces one MapInfo per
floor (``MapInfo.floor``, ``prophec_msgs_py.floor_maps``); ``MapBook.floors_for`` hands the floors out
only once every floor of the instance is announced and its grid arrived. Pure Python, no rclpy.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from prophec_msgs_py.floor_maps import missing_floors
from prophec_msgs_py.messages.types import MAX_FLOORS, MapFloor
from prophec_msgs_py.occupancy_grid import OccupancyGrid

#: Significant digits of the resolution hashed (what survives nav_msgs' float32, as in ``grid_from_msg``).
DIGEST_RESOLUTION_DIGITS = 7
#: Digests of announced floor plans an executor remembers.
MAX_ANNOUNCED_DIGESTS = 64
#: Floor plans and map infos an executor keeps (sims seen on the domain; oldest forgotten first).
MAX_KNOWN_MAPS = 8
#: MapInfos naming a kept floor plan an executor keeps beyond ``MAX_KNOWN_MAPS`` (instance, house,
#: digest: a few hundred bytes each). Why: announcements whose grid never arrived are forgotten first,
#: but valid foreign claims of the real map's digest (a fuzz sent them) must not push the episode's
#: sim out of the book either, and its latched MapInfo never comes again.
MAX_MAP_CLAIMS = 4096


def new_instance_id(house_id: str) -> str:
    """A process-unique sim instance id: house, pid and start time (ns), readable in a report."""
    return f"{house_id}@{os.getpid()}-{time.time_ns():x}"


def grid_digest(grid: OccupancyGrid) -> str:
    """SHA-256 (hex) of a grid's size, resolution, origin and cells: equal exactly for the same map."""
    digest = hashlib.sha256()
    digest.update(f"{grid.width}x{grid.height}@{grid.resolution_m:.{DIGEST_RESOLUTION_DIGITS}g}"
                  f"+{float(grid.origin[0])!r},{float(grid.origin[1])!r}".encode())
    digest.update(np.packbits(np.ascontiguousarray(grid.occupied, dtype=bool)).tobytes())
    return digest.hexdigest()


@dataclass(frozen=True)
class Source:
    """Where a message comes from: sim instance and house ('' = not said, e.g. an older recording)."""

    instance: str
    house_id: str

    def describe(self) -> str:
        return f"sim instance {self.instance or '?'} (house {self.house_id or '?'})"


def foreign_reason(bound: Source | None, got: Source, what: str, second_sim: bool) -> str:
    """Why ``got`` may not serve an episode bound to ``bound`` ('' = acceptable).

    Acceptable: nothing bound yet, an unnamed source, the same instance, or a new instance of the same
    house (a restarted sim). ``second_sim``: whether more than one sim is on the domain now, which
    tells a second sim from a restart with other house parameters.
    """
    if bound is None or not got.instance or got.instance == bound.instance:
        return ""
    if not got.house_id or not bound.house_id or got.house_id == bound.house_id:
        return ""
    if second_sim:
        return (f"{what} from a second household_sim on this domain rejected: {got.describe()}; the episode's is "
                f"{bound.describe()}")
    return f"{what} from {got.describe()} rejected: the episode's is {bound.describe()} (a sim restarted with another house?)"


def blocks_held_plan(held: OccupancyGrid, new: OccupancyGrid) -> str:
    """Why ``new`` may not replace ``held`` within an episode ('' = it only grows the map): a floor
    plan may grow (a scene-graph bridge's all-free map widens as the robot explores) but never lose a
    free cell of the plan the episode drives on (a forged wall, a shrunk map). Every free cell centre
    of ``held`` must fall on a free cell of ``new``, at the same resolution."""
    if not np.isclose(held.resolution_m, new.resolution_m):
        return f"its resolution {new.resolution_m:g} m differs from the held plan's {held.resolution_m:g} m"
    rows, cols = np.nonzero(~held.occupied)
    xs = held.origin[0] + (cols + 0.5) * held.resolution_m
    ys = held.origin[1] + (rows + 0.5) * held.resolution_m
    c = np.floor((xs - new.origin[0]) / new.resolution_m).astype(np.int64)
    r = np.floor((ys - new.origin[1]) / new.resolution_m).astype(np.int64)
    outside = (c < 0) | (c >= new.width) | (r < 0) | (r >= new.height)
    if outside.any():
        return f"{int(outside.sum())} free cells of the held plan fall outside it"
    blocked = int(new.occupied[r, c].sum())
    return f"{blocked} cells free in the held plan are blocked in it" if blocked else ""


class MapBook:
    """Floor plans received, matched to the ``MapInfo`` of the sim instance that published them."""

    def __init__(self, max_maps: int = MAX_KNOWN_MAPS) -> None:
        self._grids: OrderedDict[str, tuple[OccupancyGrid, float]] = OrderedDict()  # digest -> grid, received s
        self._infos: OrderedDict[str, tuple[str, str]] = OrderedDict()  # instance -> (house id, digest)
        #: instance -> floor id -> (floor, digest), for the sims of multi-floor buildings.
        self._floors: dict[str, dict[str, tuple[MapFloor, str]]] = {}
        self._reported: set[str] = set()  # digests already reported as unannounced
        #: Every digest a MapInfo named (a sim whose map grew announced several; oldest forgotten first).
        self._announced: OrderedDict[str, None] = OrderedDict()
        self._max = max_maps

    def add_grid(self, grid: OccupancyGrid, now_s: float) -> str:
        digest = grid_digest(grid)
        self._grids[digest] = (grid, now_s)
        self._grids.move_to_end(digest)
        while len(self._grids) > self._max + MAX_FLOORS:  # room for one building's floors beside the others
            self._reported.discard(self._grids.popitem(last=False)[0])
        return digest

    def add_info(self, instance: str, house_id: str, digest: str, floor: MapFloor | None = None) -> None:
        """Record an announcement; a building's floors (``floor``) each announce their own grid, and
        its ground floor (index 0) is also the instance's one map (``grid_for``)."""
        self._announced[digest] = None
        while len(self._announced) > MAX_ANNOUNCED_DIGESTS:
            self._announced.popitem(last=False)
        if floor is not None:
            floors = self._floors.setdefault(instance, {})
            if len(floors) < MAX_FLOORS or floor.floor_id in floors:
                floors[floor.floor_id] = (floor, digest)
            if floor.index != 0 and instance in self._infos:
                return
        self._infos[instance] = (house_id, digest)
        self._infos.move_to_end(instance)
        while len(self._infos) > self._max:
            unbacked = next((i for i, (_, d) in self._infos.items() if d not in self._grids), None)
            if unbacked is None and len(self._infos) <= MAX_MAP_CLAIMS:
                break
            evicted = unbacked if unbacked is not None else next(iter(self._infos))
            self._infos.pop(evicted)
            self._floors.pop(evicted, None)

    def held_digest(self, instance: str, floor_id: str | None = None) -> str | None:
        """The digest ``instance`` announced (for ``floor_id``, a building's floor; None = its one map)
        when its grid arrived too, else None: the floor plan a receiver already drives on."""
        if floor_id is None:
            info = self._infos.get(instance)
            digest = info[1] if info is not None else None
        else:
            entry = self._floors.get(instance, {}).get(floor_id)
            digest = entry[1] if entry is not None else None
        return digest if digest is not None and digest in self._grids else None

    def grid_of(self, digest: str) -> OccupancyGrid | None:
        """The received grid of ``digest`` (announced or not), None when it has not arrived."""
        entry = self._grids.get(digest)
        return entry[0] if entry is not None else None

    def is_building(self, instance: str) -> bool:
        """Whether ``instance`` announced floors (a multi-floor building)."""
        return bool(self._floors.get(instance))

    def floors_for(self, instance: str) -> tuple[list[tuple[MapFloor, OccupancyGrid]], str]:
        """Every floor of ``instance`` with its grid, and '' once all are announced and received; else
        ([], what is missing: floors not announced, grids announced but not received yet)."""
        announced = self._floors.get(instance, {})
        why = missing_floors([f for f, _ in announced.values()])
        if why:
            return [], why
        have, lacking = [], []
        for floor, digest in sorted(announced.values(), key=lambda item: item[0].index):
            entry = self._grids.get(digest)
            if entry is None:
                lacking.append(floor.floor_id)
            else:
                have.append((floor, entry[0]))
        if lacking:
            return [], f"grids of floors {lacking} announced but not received"
        return have, ""

    def grid_for(self, instance: str) -> OccupancyGrid | None:
        """The floor plan ``instance`` announced, once both its MapInfo and its grid arrived."""
        info = self._infos.get(instance)
        entry = self._grids.get(info[1]) if info is not None else None
        return entry[0] if entry is not None else None

    def house_of(self, instance: str) -> str:
        info = self._infos.get(instance)
        return info[0] if info is not None else ""

    def unclaimed(self, now_s: float, wait_s: float) -> list[tuple[str, OccupancyGrid]]:
        """Grids no MapInfo ever named within ``wait_s`` of their arrival, each returned once (to
        report). They stay in the bounded book, never used unless a MapInfo names them later."""
        claimed = {d for _, d in self._infos.values()}
        stale = [d for d, (_, at) in self._grids.items()
                 if d not in self._announced and d not in claimed and d not in self._reported and now_s - at > wait_s]
        self._reported.update(stale)
        return [(d, self._grids[d][0]) for d in stale]
