"""Search requests on every node: the newest-issued one wins, judged the same way by the sim, the
planner, the executor and the Hydra bridge.

Why one module: the order of requests is the sample's DDS source timestamp (ties broken by episode
id), and every node must classify a request (new, repeat, conflicting repeat, superseded, or stamped
too far ahead of its clock) by the same rule (``episode_ids.RequestLedger``), or two nodes would run
different episodes.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node

from prophec_msgs_py import messages
from prophec_msgs_py.episode_ids import (
    DEFAULT_MAX_CLOCK_SKEW_S,
    RequestLedger,
    RequestOrder,
    Verdict,
    clock_skew_reason,
)
from prophec_msgs_py.ros.adapter import ErrorReporter
from prophec_msgs_py.topics import SEARCH_REQUEST


#: Key of the publisher's DDS source timestamp (ns) in the MessageInfo rclpy hands a subscription
#: callback that takes two arguments ``(msg, msg_info)``.
SOURCE_TIMESTAMP_KEY = "source_timestamp"


def request_order(request: messages.SearchRequest, msg_info: Any) -> RequestOrder:
    """When ``request`` was issued: its sample's DDS source timestamp, ties broken by episode id.

    Raises ``ValueError`` when the MessageInfo carries no usable source timestamp."""
    try:
        source_ns = int(msg_info[SOURCE_TIMESTAMP_KEY])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"request {request.episode_id!r}: no DDS source timestamp in its message info "
                         f"({exc!r})") from None
    return RequestOrder(source_ns, request.episode_id)


def wall_clock_ns() -> int:
    """The receiver's clock for judging a source timestamp: the system clock, the clock DDS stamps
    samples with (not the node clock, which is ``/clock`` under ``use_sim_time``)."""
    return time.time_ns()


def classify_request(errors: ErrorReporter, ledger: RequestLedger, text: str, msg_info: Any,
                     max_clock_skew_s: float = DEFAULT_MAX_CLOCK_SKEW_S,
                     ) -> tuple[messages.SearchRequest, RequestOrder, Verdict, str] | None:
    """Decode a search request and judge it by the ledger's rule (``episode_ids``): the request, its
    order, the verdict and its reason; None when it is malformed or stamped more than
    ``max_clock_skew_s`` ahead of this node's clock (reported; not recorded, so it supersedes nothing).
    A NEW request's order is recorded at once (``RequestLedger.saw``), so an older request is
    superseded by it on every node even when this node goes on to reject the newer one's contents."""
    request = errors.decode(SEARCH_REQUEST.name, text, messages.SearchRequest)
    if request is None:
        return None
    try:
        order = request_order(request, msg_info)
    except ValueError as exc:
        errors.report(SEARCH_REQUEST.name, str(exc), text)
        return None
    skewed = clock_skew_reason(request.episode_id, order.source_ns, wall_clock_ns(), max_clock_skew_s)
    if skewed:
        errors.report(SEARCH_REQUEST.name, skewed, text)
        return None
    verdict, why = ledger.classify(request, order)
    if verdict is Verdict.NEW:
        ledger.saw(order)
    return request, order, verdict, why


def new_request(node: Node, errors: ErrorReporter, ledger: RequestLedger, text: str, msg_info: Any,
                max_clock_skew_s: float = DEFAULT_MAX_CLOCK_SKEW_S,
                ) -> tuple[messages.SearchRequest, RequestOrder] | None:
    """The search request in ``text`` and its order when it starts a new episode on this node, else
    None. A malformed request is reported; a repeat, a conflicting repeat or a superseded request is
    only logged here (the planner reports those, once for the suite: errors, or the superseded
    request's PREEMPTED status). The caller ``ledger.accept``s the request once it starts it."""
    judged = classify_request(errors, ledger, text, msg_info, max_clock_skew_s)
    if judged is None:
        return None
    request, order, verdict, why = judged
    if verdict is Verdict.SUPERSEDED:
        ledger.supersede(request)
    if verdict is not Verdict.NEW:
        if why:
            node.get_logger().warning(why)
        return None
    return request, order
