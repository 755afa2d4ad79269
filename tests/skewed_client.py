"""A search client for the clock-skew tests, run in its own process under libfaketime (its wall
clock, and so its DDS source timestamps, is off by the caller's ``FAKETIME``).

Protocol on stdio: prints "ready" once the sim, planner and executor subscribe to the request (or
after ``argv[2]`` seconds), publishes the request in ``argv[1]`` (contract JSON) when a line comes on
stdin, prints "published", and lives, its latched sample with it, until stdin closes.
"""

from __future__ import annotations

import sys
import time

import rclpy

from prophec_msgs_py import messages, topics
from prophec_msgs_py.ros.adapter import make_publisher, string_msg

#: Nodes that subscribe to the request in a full suite.
SUITE_SUBSCRIBERS = 3
#: Spin granularity while waiting for them (s).
SPIN_STEP_S = 0.05


def main(argv: list[str]) -> int:
    request = messages.decode(argv[1], messages.SearchRequest)
    rclpy.init()
    node = rclpy.create_node("skewed_client", namespace=topics.ROOT_NAMESPACE)
    try:
        pub = make_publisher(node, topics.SEARCH_REQUEST)
        end = time.monotonic() + float(argv[2])  # monotonic: libfaketime leaves it alone (DONT_FAKE_MONOTONIC)
        while pub.get_subscription_count() < SUITE_SUBSCRIBERS and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=SPIN_STEP_S)
        sys.stdout.write("ready\n")
        sys.stdout.flush()
        sys.stdin.readline()
        pub.publish(string_msg(request))
        sys.stdout.write("published\n")
        sys.stdout.flush()
        sys.stdin.read()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
