"""Episode ids run once, and the newest-issued request wins: how a node classifies a search request.

Why: the request topic is latched and anyone may publish on it, so the same id comes back (a
re-publishing client, a restarted node's latched sample, a user re-sending an old request). An id
names one episode: the same request again is a repeat (ignored; reported when its episode already
ended), and the same id with other contents (target, method, scenario, start room, planner
parameters) is a conflict, rejected with the fields that differ.

Which request preempts which: DDS orders samples per writer only, so two clients' requests published
back to back can reach the sim, planner and executor in different orders. A node that let the latest
*arrival* preempt could disagree with the others about the current episode (the planner's goals then
rejected by the executor forever). So every node orders requests by when they were *issued*: the
publisher's DDS source timestamp, ties broken by episode id (``RequestOrder``). A request issued
before the newest one this node has seen is SUPERSEDED, whatever its arrival time and whether that
newer episode still runs or already ended: the verdict depends only on the set of requests, so every
node reaches the same one. Pure Python, no rclpy.

Clocks: ordering by source timestamp trusts the publisher's clock. A request stamped far ahead of the
receiver's clock (``clock_skew_reason``: more than ``max_clock_skew_s``) is rejected before it is
ordered, so it never becomes the newest request and never supersedes the requests that follow it; a
superseded request stamped far behind is reported naming the skew (a host whose clock lags), not only
ended PREEMPTED. A request far in the past is otherwise admitted: a latched request re-delivered to a
restarted node is legitimately old.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, fields
from enum import Enum

from prophec_msgs_py.messages import SearchRequest

#: Ids a node remembers (oldest forgotten first): far more than a client keeps waiting on.
REMEMBERED_IDS = 1000
#: Nanoseconds per millisecond (a superseded request's reason says how much earlier it was issued).
NS_PER_MS = 1_000_000
#: Nanoseconds per second.
NS_PER_S = 1_000_000_000
#: Default largest distance (s) between a request's source timestamp and the receiver's clock that
#: is put down to clock disagreement between hosts: NTP keeps hosts within milliseconds, so 5 s is
#: a clock that is wrong, not a slow network (DDS delivers on loopback in under 0.1 s).
DEFAULT_MAX_CLOCK_SKEW_S = 5.0
#: Longest ``max_clock_skew_s`` accepted (s): one day.
MAX_CLOCK_SKEW_LIMIT_S = 86_400.0


@dataclass(frozen=True, order=True)
class RequestOrder:
    """When a request was issued: ``source_ns`` (the publisher's DDS source timestamp, ns since the
    epoch on the publisher's clock), ties broken by ``episode_id`` (the greater id is the newer).

    Why the source timestamp: it is stamped once by the writer and every reader (and a latched
    re-delivery after a restart) sees the same value, unlike the arrival time. Requests from two hosts
    are ordered correctly only as far as their clocks agree (NTP)."""

    source_ns: int
    episode_id: str

    def __post_init__(self) -> None:
        if self.source_ns < 0:
            raise ValueError(f"request {self.episode_id!r}: source timestamp {self.source_ns} ns is negative")


class Verdict(str, Enum):
    """What a request means to the node that receives it."""

    NEW = "new"  # an id not seen before, issued after every other request seen: start its episode
    CURRENT = "current"  # the running episode's request again (latched re-delivery): nothing to do
    REPEAT = "repeat"  # an earlier episode's request again: it ran once, ignore (and say so)
    CONFLICT = "conflict"  # a known id with other contents: reject with the differences
    SUPERSEDED = "superseded"  # a new id issued before the newest request seen: never runs


def differences(a: SearchRequest, b: SearchRequest) -> list[str]:
    """Names of the request fields whose values differ (``episode_id`` excluded)."""
    return [f.name for f in fields(SearchRequest) if f.name != "episode_id" and getattr(a, f.name) != getattr(b, f.name)]


def superseded_reason(episode_id: str, newer_id: str) -> str:
    """The terminal status reason of a superseded request (the same words as a preemption's)."""
    return f"preempted by request {newer_id!r} (issued later; {episode_id!r} never ran)"


def clock_skew_reason(episode_id: str, source_ns: int, now_ns: int, max_skew_s: float) -> str:
    """Why a request stamped ``source_ns`` may not be ordered by a receiver whose clock reads ``now_ns``
    ('' = acceptable): its stamp is more than ``max_skew_s`` ahead. Why only ahead: a request stamped
    in the future would be the newest one for as long as the receiver's clock trails it, superseding
    every legitimate request meanwhile; an old stamp harms nobody but its own request."""
    ahead_s = (source_ns - now_ns) / NS_PER_S
    if ahead_s <= max_skew_s:
        return ""
    return (f"request {episode_id!r} rejected: its source timestamp is {ahead_s:.3f} s ahead of this node's clock "
            f"(more than max_clock_skew_s = {max_skew_s:g} s; is the publisher's clock wrong?); it is not ordered "
            "against other requests, so it supersedes none")


def lagging_clock_reason(episode_id: str, source_ns: int, now_ns: int, max_skew_s: float) -> str:
    """For a SUPERSEDED request: why it looks issued by a host whose clock lags ('' = it does not):
    its stamp is more than ``max_skew_s`` behind the receiver's clock when it arrives live."""
    behind_s = (now_ns - source_ns) / NS_PER_S
    if behind_s <= max_skew_s:
        return ""
    return (f"request {episode_id!r}: its source timestamp is {behind_s:.3f} s behind this node's clock (more than "
            f"max_clock_skew_s = {max_skew_s:g} s), so an earlier request superseded it; is the publisher's clock "
            "behind? (requests are ordered by the publishers' clocks)")


class RequestLedger:
    """The requests this node accepted or superseded, by id, bounded to ``REMEMBERED_IDS``, and the
    newest request order seen (``newest``): the one place the preemption rule lives."""

    def __init__(self, max_ids: int = REMEMBERED_IDS) -> None:
        self._seen: OrderedDict[str, SearchRequest] = OrderedDict()
        self._superseded_by: OrderedDict[str, str] = OrderedDict()  # superseded id -> the newer id
        #: Ids that ended in an earlier process (``finish``: a durable record) -> how they ended.
        self._finished: OrderedDict[str, str] = OrderedDict()
        self._max_ids = max_ids
        self.current: str | None = None
        self.newest: RequestOrder | None = None

    def classify(self, request: SearchRequest, order: RequestOrder) -> tuple[Verdict, str]:
        """The verdict and, for REPEAT, CONFLICT and SUPERSEDED, a reason naming the id (and the
        differing fields, or the newer request). Changes nothing; ``accept`` or ``supersede`` records."""
        if order.episode_id != request.episode_id:
            raise ValueError(f"order names episode {order.episode_id!r}, the request {request.episode_id!r}")
        known = self._seen.get(request.episode_id)
        ended = self._finished.get(request.episode_id)
        if known is None and ended is not None:
            return Verdict.REPEAT, (f"request {request.episode_id!r} ignored: that episode already ended ({ended}; "
                                    "recorded before this process started; an id runs once, use a new id)")
        if known is None:
            if self.newest is not None and order < self.newest:
                return Verdict.SUPERSEDED, (
                    f"request {request.episode_id!r} superseded: request {self.newest.episode_id!r} was issued "
                    f"after it ({(self.newest.source_ns - order.source_ns) / NS_PER_MS:.3f} ms later by source "
                    "timestamp), so it never runs")
            return Verdict.NEW, ""
        changed = differences(known, request)
        if changed:
            return Verdict.CONFLICT, (
                f"request {request.episode_id!r} rejected: that id already names an episode with other "
                f"{', '.join(changed)} (an id runs once; use a new id)")
        if request.episode_id == self.current:
            return Verdict.CURRENT, ""
        newer = self._superseded_by.get(request.episode_id)
        if newer is not None:
            return Verdict.REPEAT, (f"request {request.episode_id!r} ignored: it was superseded by request "
                                    f"{newer!r} (an id runs once; use a new id to search again)")
        return Verdict.REPEAT, (f"request {request.episode_id!r} ignored: that episode already ran "
                                "(an id runs once; use a new id to search again)")

    def finish(self, episode_id: str, how: str) -> None:
        """Record that ``episode_id`` ended (``how``: its terminal status) in an earlier process."""
        self._finished[episode_id] = how
        self._finished.move_to_end(episode_id)
        while len(self._finished) > self._max_ids:
            self._finished.popitem(last=False)

    def saw(self, order: RequestOrder) -> None:
        """Record that a request of ``order`` was issued (a NEW one, even if the node then rejects its
        contents): older requests are superseded by it on every node alike."""
        if self.newest is None or order > self.newest:
            self.newest = order

    def accept(self, request: SearchRequest, order: RequestOrder) -> None:
        """Record ``request`` (classified NEW) as the running episode."""
        self.saw(order)
        self._remember(request)
        self.current = request.episode_id

    def supersede(self, request: SearchRequest) -> str:
        """Record ``request`` (classified SUPERSEDED) so a re-delivery is a repeat; returns the newer id."""
        assert self.newest is not None, "a request is superseded only by a newer one"
        self._remember(request)
        self._superseded_by[request.episode_id] = self.newest.episode_id
        while len(self._superseded_by) > self._max_ids:
            self._superseded_by.popitem(last=False)
        return self.newest.episode_id

    def _remember(self, request: SearchRequest) -> None:
        self._seen[request.episode_id] = request
        self._seen.move_to_end(request.episode_id)
        while len(self._seen) > self._max_ids:
            self._seen.popitem(last=False)
