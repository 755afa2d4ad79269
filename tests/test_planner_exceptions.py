"""A planner that raises ends its episode FAILED, never the planner node.

The sim and the executor run as real processes over DDS; the planner node runs in this process, in
its own rclpy Context and executor thread, so the test can swap the node's planner factory
(``planner_node.make_planner``) for one that hands out a raising planner for one request. The node
must publish FAILED with the exception's message, report it on ``/prophec/errors``, and then serve
the next request with the real planner.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from ros_harness import Probe, ProcessGroup

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

#: Generated house and an object type in it (as tests/test_ros_nodes.py).
HOUSE_SEED = 7
TARGET = "book"
#: Requests with this planner seed get the raising planner.
RAISING_SEED = 13
INJECTED = "injected planner failure: index 1 is out of bounds"
EPISODE_TIMEOUT_S = 60.0
STARTUP_TIMEOUT_S = 30.0
THREAD_JOIN_S = 5.0
#: The error report travels on its own topic and may trail the status (s).
REPORT_TIMEOUT_S = 5.0


class RaisingPlanner:
    """Stands in for a planner with a bug: every decision raises."""

    def __init__(self, method: Method) -> None:
        self.method = method
        self.calls = 0

    def decide(self, state: Any) -> Any:
        self.calls += 1
        raise IndexError(INJECTED)


class InProcessPlanner:
    """The planner node in a private Context, spun by an executor thread."""

    def __init__(self) -> None:
        from prophec_planner.nodes.planner_node import PlannerNode

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = PlannerNode(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.failure: BaseException | None = None
        self.thread = threading.Thread(target=self._spin, name="planner-node", daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except BaseException as exc:  # noqa: BLE001 (recorded: the test asserts the node never died)
            if self.context.ok():
                self.failure = exc

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.thread.join(THREAD_JOIN_S)


@pytest.fixture
def raising_factory(monkeypatch: pytest.MonkeyPatch) -> list[RaisingPlanner]:
    """Swap the node's factory: the raising planner for ``RAISING_SEED``, the real one otherwise."""
    import prophec_planner.nodes.planner_node as planner_node

    real = planner_node.make_planner
    handed_out: list[RaisingPlanner] = []

    def factory(method: Method | str, config: PlannerConfig, link_model: Any = None, **options: Any) -> Any:
        if config.seed == RAISING_SEED:
            handed_out.append(RaisingPlanner(Method(method)))
            return handed_out[-1]
        return real(method, config, link_model, **options)

    monkeypatch.setattr(planner_node, "make_planner", factory)
    return handed_out


@pytest.fixture
def nodes(tmp_path: Path, raising_factory: list[RaisingPlanner]) -> Iterator[tuple[Probe, InProcessPlanner, ProcessGroup]]:
    group = ProcessGroup(tmp_path / "logs")
    probe = Probe()
    planner: InProcessPlanner | None = None
    try:
        group.start("prophec_sim.nodes.sim_node", "sim", params={"house_seed": HOUSE_SEED})
        group.start("prophec_sim.nodes.executor_node", "executor", params={"speed_mps": 0.0})
        planner = InProcessPlanner()
        yield probe, planner, group
    finally:
        if planner is not None:
            planner.close()
        group.close()
        probe.close()


def _request(probe: Probe, group: ProcessGroup, episode_id: str, seed: int,
             method: Method = Method.PROPHEC_DOMAIN) -> None:
    request = messages.SearchRequest(
        episode_id=episode_id, target=TARGET, method=method, scenario=Scenario.PARTIALLY_OBSERVED,
        start_room="living_room0", planner=PlannerConfig(seed=seed),
    )
    assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()
    probe.publish(topics.SEARCH_REQUEST, request)


@pytest.mark.ros
def test_a_raising_planner_fails_its_episode_and_the_node_serves_the_next(
    nodes: tuple[Probe, InProcessPlanner, ProcessGroup], raising_factory: list[RaisingPlanner]
) -> None:
    probe, planner, group = nodes
    _request(probe, group, "raises", RAISING_SEED)
    status = probe.wait_for_episode("raises", EPISODE_TIMEOUT_S)
    assert status is not None, group.logs()
    assert status.state is EpisodeState.FAILED, status.summary()
    assert status.reason == f"decision 0: IndexError: {INJECTED}", status.reason
    assert raising_factory and raising_factory[0].calls == 1, "the raising planner decided once"

    def reported() -> bool:
        reports = [r for r in probe.of(topics.ERRORS, messages.ErrorReport) if r.node == topics.PLANNER_NODE]
        return any(INJECTED in r.reason for r in reports)

    assert probe.spin_until(reported, REPORT_TIMEOUT_S), probe.of(topics.ERRORS)

    _request(probe, group, "after", 3, Method.PROPHEC_PLUS_DOMAIN)  # PROPHE-C+ over the nodes too
    status = probe.wait_for_episode("after", EPISODE_TIMEOUT_S)
    assert status is not None, group.logs()
    assert status.state is EpisodeState.FOUND, status.summary()
    goals = probe.of(topics.LEAF_GOAL, messages.LeafGoal, "after")
    assert goals, "the real planner made the decisions of the next episode"
    assert planner.thread.is_alive() and planner.failure is None, planner.failure
    for node in group.nodes:
        assert node.running, node.output()[-2000:]
