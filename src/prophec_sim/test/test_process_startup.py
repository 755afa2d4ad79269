"""A started node is ``starting`` until its log holds its start-up lines (``processes.group.READY_LINES``),
and the waits of ``SuiteMonitor`` do not count that time. No ROS here: a stand-in process and its log."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

from prophec_msgs_py import topics
from prophec_sim.processes import group as process_group
from prophec_sim.processes.node_specs import EXECUTOR, PLANNER

#: How long the stand-in process lives unless ended (s): far longer than the test.
STAND_IN_LIFE_S = 120


def _stand_in(tmp_path: Path, ready_lines: tuple[str, ...]) -> process_group.NodeProcess:
    """A ``NodeProcess`` whose process is ``sleep`` (alive, silent) and whose log the test writes."""
    node = process_group.NodeProcess("stand_in", tmp_path / "stand_in.log", ready_lines=ready_lines)
    node.log_path.write_text("")
    node.process = subprocess.Popen(["sleep", str(STAND_IN_LIFE_S)])
    return node


def _log(node: process_group.NodeProcess, line: str) -> None:
    with node.log_path.open("a", encoding="utf-8") as log:
        log.write(line + "\n")


def test_a_planner_is_starting_until_active_and_ready_to_decide(tmp_path: Path) -> None:
    node = _stand_in(tmp_path, process_group.READY_LINES[PLANNER.module])
    try:
        assert node.starting
        _log(node, "[INFO] [1.0] [robot1.planner]: configured")
        _log(node, "[INFO] [1.1] [robot1.planner]: active")
        assert node.starting, "its start-up loads are not done yet"
        _log(node, f"[INFO] [9.0] [robot1.planner]: {topics.PLANNER_READY_TEXT} (preloaded: minilm)")
        assert not node.starting
    finally:
        node.kill()


def test_a_node_that_exited_or_has_no_start_up_lines_is_not_starting(tmp_path: Path) -> None:
    node = _stand_in(tmp_path, process_group.READY_LINES[EXECUTOR.module])
    assert node.starting
    node.process.send_signal(signal.SIGTERM)  # type: ignore[union-attr]
    node.process.wait()  # type: ignore[union-attr]
    assert not node.starting, "an exited node never becomes ready: its wait must run out"
    silent = _stand_in(tmp_path, ())
    try:
        assert not silent.starting
    finally:
        silent.kill()


def test_starting_nodes_lists_the_nodes_of_open_groups_only(tmp_path: Path) -> None:
    processes = process_group.ProcessGroup(tmp_path / "logs")
    node = _stand_in(tmp_path, process_group.READY_LINES[EXECUTOR.module])
    processes.nodes.append(node)
    try:
        assert node in process_group.starting_nodes()
        _log(node, "[INFO] [2.0] [executor]: active")
        assert node not in process_group.starting_nodes()
    finally:
        processes.close()
    other = _stand_in(tmp_path, process_group.READY_LINES[EXECUTOR.module])
    closed = process_group.ProcessGroup(tmp_path / "closed")
    closed.nodes.append(other)
    closed.close()  # ends the stand-in too
    assert other not in process_group.starting_nodes()
