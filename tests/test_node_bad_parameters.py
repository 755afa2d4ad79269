"""Every node executable started with one bad parameter: one line on stderr naming the parameter, and
exit code 2 (a lifecycle node that autostarts reports its failed configure once, not twice)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from prophec_msgs_py.cli_errors import EXIT_BAD_INPUT

#: Start-up of one node process on a loaded machine, with a generous margin (s).
NODE_EXIT_TIMEOUT_S = 120

#: (node module, bad parameter, words the error line must hold).
CASES = [
    ("prophec_sim.nodes.sim_node", "dataset_file:=/nonexistent/house.json", ("household_sim", "dataset_file")),
    ("prophec_planner.nodes.planner_node", "link_model_file:=/nonexistent/model.json", ("planner", "link_model_file")),
    ("prophec_planner.nodes.planner_node", "experience_store:=/nonexistent/dir/experience.sqlite",
     ("planner", "experience_store", "/nonexistent/dir/experience.sqlite")),
    ("prophec_sim.nodes.executor_node", "speed_mps:=-1.0", ("speed_mps",)),
    ("prophec_sim.nodes.dsg_bridge_node", "dsg_file:=/nonexistent/graph.json", ("dsg_bridge", "dsg_file")),
    ("prophec_sim.hardening.lossy_relay", "drop_share:=2.0", ("lossy_relay", "drop_share")),
]


@pytest.mark.ros
@pytest.mark.parametrize(("module", "parameter", "words"), CASES,
                         ids=[f"{c[0].rsplit('.', 1)[1]}-{c[1].split(':=')[0]}" for c in CASES])
def test_a_bad_parameter_is_one_line_and_exit_2(module: str, parameter: str, words: tuple[str, ...],
                                                 ros_environment: None) -> None:
    result = subprocess.run([sys.executable, "-m", module, "--ros-args", "-p", parameter],
                            capture_output=True, text=True, timeout=NODE_EXIT_TIMEOUT_S)
    assert result.returncode == EXIT_BAD_INPUT, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for word in words:
        assert word in lines[0], (word, result.stderr)


#: (node module, its name) of a lifecycle node and of the plain dsg_bridge node: both configure their
#: message security from the same parameters.
SECURE_NODES = [("prophec_planner.nodes.planner_node", "planner"), ("prophec_sim.nodes.dsg_bridge_node", "dsg_bridge")]


@pytest.mark.ros
@pytest.mark.parametrize(("module", "node"), SECURE_NODES, ids=[n for _, n in SECURE_NODES])
def test_secure_without_a_usable_keystore_is_one_line_and_exit_2(module: str, node: str, tmp_path: Path,
                                                                  ros_environment: None) -> None:
    env = {k: v for k, v in os.environ.items() if k != "ROS_SECURITY_KEYSTORE"}
    for extra, words in (([], ("secure is on", "keystore", "ROS_SECURITY_KEYSTORE")),
                         (["-p", f"keystore:={tmp_path}/nowhere"], ("message security of", node, "nowhere"))):
        result = subprocess.run([sys.executable, "-m", module, "--ros-args", "-p", "secure:=true", *extra],
                                capture_output=True, text=True, timeout=NODE_EXIT_TIMEOUT_S, env=env)
        assert result.returncode == EXIT_BAD_INPUT, result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
        for word in words:
            assert word in lines[0], (word, result.stderr)
