"""Episode ids run once: how a node classifies a search request against the ids it has seen.

Why: the request topic is latched and anyone may publish on it, so the same id comes back (a
re-publishing client, a restarted node's latched sample, a user re-sending an old request). An id
names one episode: the same request again is a repeat (ignored; reported when its episode already
ended), and the same id with other contents (target, method, scenario, start room, planner
parameters) is a conflict, rejected with the fields that differ. Pure Python, no rclpy.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import fields
from enum import Enum

from prophec_msgs_py.messages import SearchRequest

#: Ids a node remembers (oldest forgotten first): far more than a client keeps waiting on.
REMEMBERED_IDS = 1000


class Verdict(str, Enum):
    """What a request means to the node that receives it."""

    NEW = "new"  # an id not seen before: start its episode
    CURRENT = "current"  # the running episode's request again (latched re-delivery): nothing to do
    REPEAT = "repeat"  # an earlier episode's request again: it ran once, ignore (and say so)
    CONFLICT = "conflict"  # a known id with other contents: reject with the differences


def differences(a: SearchRequest, b: SearchRequest) -> list[str]:
    """Names of the request fields whose values differ (``episode_id`` excluded)."""
    return [f.name for f in fields(SearchRequest) if f.name != "episode_id" and getattr(a, f.name) != getattr(b, f.name)]


class RequestLedger:
    """The requests this node accepted, by id, bounded to ``REMEMBERED_IDS``."""

    def __init__(self, max_ids: int = REMEMBERED_IDS) -> None:
        self._seen: OrderedDict[str, SearchRequest] = OrderedDict()
        self._max_ids = max_ids
        self.current: str | None = None

    def classify(self, request: SearchRequest) -> tuple[Verdict, str]:
        """The verdict and, for REPEAT and CONFLICT, a reason naming the id (and the differing fields)."""
        known = self._seen.get(request.episode_id)
        if known is None:
            return Verdict.NEW, ""
        changed = differences(known, request)
        if changed:
            return Verdict.CONFLICT, (
                f"request {request.episode_id!r} rejected: that id already names an episode with other "
                f"{', '.join(changed)} (an id runs once; use a new id)")
        if request.episode_id == self.current:
            return Verdict.CURRENT, ""
        return Verdict.REPEAT, (f"request {request.episode_id!r} ignored: that episode already ran "
                                "(an id runs once; use a new id to search again)")

    def accept(self, request: SearchRequest) -> None:
        """Record ``request`` as the running episode."""
        self._seen[request.episode_id] = request
        self._seen.move_to_end(request.episode_id)
        while len(self._seen) > self._max_ids:
            self._seen.popitem(last=False)
        self.current = request.episode_id
