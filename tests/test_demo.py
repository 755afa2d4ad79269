"""The main job (`make demo`): one episode through the three node processes, result files written."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

#: The demo's own limit is 120 s; the subprocess gets a little more.
DEMO_TIMEOUT_S = 180


@pytest.mark.ros
def test_demo_runs_an_episode_through_the_nodes(tmp_path) -> None:
    out = tmp_path / "demo"
    result = subprocess.run(
        [sys.executable, "-m", "prophec_sim.nodes.demo", "--method", "greedy_domain", "--out-dir", str(out)],
        capture_output=True, text=True, timeout=DEMO_TIMEOUT_S,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    log = result.stderr + result.stdout
    assert "decision 0: go to" in log and "observation 0:" in log
    record = json.loads((out / "result.json").read_text())
    assert record["outcome"] == "found" and record["transport"] == "ros2"
    assert set(record["node_exit_codes"].values()) == {0}
    assert record["leaf_steps"] == len(record["steps"]) >= 1
    assert (out / "episode.png").read_bytes()[:4] == b"\x89PNG"


def test_demo_rejects_a_bad_start_room(tmp_path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "prophec_sim.nodes.demo", "--start-room", "attic9", "--out-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=DEMO_TIMEOUT_S,
    )
    assert result.returncode == 2 and "attic9" in result.stderr
