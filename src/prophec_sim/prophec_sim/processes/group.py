"""Node processes: start one executable as ``python -m <module> --ros-args ...``, stop it by signal
(killed on timeout), and a group that starts the whole suite and stops what survives.

Why here, below ``nodes`` and ``bags``: the demo, the topic-level tests, the evaluation's
``--via-ros``, the hardening tools and the bag recorder all start processes the same way, and none of
this needs rclpy. ``fastdds shm clean`` runs after kills (killed Fast DDS participants leave
/dev/shm files).

Start-up as an event: a suite node is up once its log holds its ``READY_LINES`` (a lifecycle node's
``active``; the planner's end of its start-up loads, which its decisions queue behind). Until then it
is ``starting``; ``starting_nodes`` lists such nodes of every open group, so a wait on the nodes'
traffic (``prophec_sim.nodes.suite.SuiteMonitor.spin_until``) does not count the time a loaded host
spends importing and configuring them against a discovery deadline.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from prophec_msgs_py import topics
from prophec_sim.processes.node_specs import EXECUTOR, PLANNER, SIM, SUITE_NODES

FASTDDS = Path(sys.executable).with_name("fastdds")
#: ``src/`` of the checkout this module runs from (where the shipped parameter files are).
SRC_ROOT = Path(__file__).resolve().parents[3]


def shm_clean() -> None:
    """Remove shared-memory files left by killed Fast DDS participants."""
    if FASTDDS.exists():
        subprocess.run([str(FASTDDS), "shm", "clean"], capture_output=True, timeout=30, check=False)


#: Seconds a node gets to exit after SIGINT/SIGTERM before it is killed.
STOP_TIMEOUT_S = 10.0
#: Log line of a lifecycle node (``ManagedNode``) once it is configured and active.
ACTIVE_LINE = r"\]: active$"
#: Log lines (regular expressions, each must match a line) that end a node's start-up, by module.
READY_LINES: dict[str, tuple[str, ...]] = {
    SIM.module: (ACTIVE_LINE,),
    EXECUTOR.module: (ACTIVE_LINE,),
    PLANNER.module: (ACTIVE_LINE, rf"\]: {topics.PLANNER_READY_TEXT}"),
}
#: Parameter that keeps a lifecycle node unconfigured at start (it then logs no start-up lines).
AUTOSTART_PARAMETER = "autostart"


def _param_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


@dataclass
class NodeProcess:
    """One node started as ``python -m <module> --ros-args ...``; output goes to a log file."""

    module: str
    log_path: Path
    params: Mapping[str, Any] = field(default_factory=dict)
    remaps: Mapping[str, str] = field(default_factory=dict)
    params_file: Path | None = None
    #: ROS namespace of the node (``-r __ns:=...``); its relative ``prophec/...`` topics resolve under it.
    namespace: str = topics.ROOT_NAMESPACE
    process: subprocess.Popen | None = None
    #: Log lines that end this node's start-up (``READY_LINES``; empty: up once started).
    ready_lines: tuple[str, ...] = ()
    _log: Any = None
    _ready: bool = False

    def start(self) -> NodeProcess:
        args = [sys.executable, "-m", self.module, "--ros-args"]
        namespace = topics.validate_namespace(self.namespace)
        if namespace != topics.ROOT_NAMESPACE:
            args += ["-r", f"__ns:={namespace}"]
        if self.params_file is not None:
            args += ["--params-file", str(self.params_file)]
        for name, value in self.params.items():
            args += ["-p", f"{name}:={_param_text(value)}"]
        for old, new in self.remaps.items():
            args += ["-r", f"{old}:={new}"]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "ab")  # noqa: SIM115 (closed in stop)
        self.process = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT, env=env)
        return self

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    @property
    def starting(self) -> bool:
        """Whether the node is alive and its log lacks one of its ``ready_lines`` (an exited node is
        not starting: the wait on its traffic then runs out and the test shows its log)."""
        if self._ready or not self.ready_lines or not self.running:
            return False
        text = self.output()
        self._ready = all(re.search(line, text, re.MULTILINE) for line in self.ready_lines)
        return not self._ready

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = STOP_TIMEOUT_S) -> int | None:
        """Signal the node and wait; kill it on timeout. Returns the exit code (None if never started)."""
        if self.process is None:
            return None
        code = self.process.poll()
        if code is None:
            self.process.send_signal(sig)
            try:
                code = self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()
                code = None
        self._close_log()
        return code

    def kill(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=STOP_TIMEOUT_S)
        self._close_log()

    def wait(self, timeout_s: float) -> int | None:
        if self.process is None:
            return None
        try:
            return self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def output(self) -> str:
        if self._log is not None:
            self._log.flush()
        return self.log_path.read_text(encoding="utf-8", errors="replace") if self.log_path.exists() else ""

    def _close_log(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None


class ProcessGroup:
    """All node processes of one test; ``close`` stops the survivors (kill on timeout) and cleans shm."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.nodes: list[NodeProcess] = []
        self.killed = False
        _open_groups.add(self)

    def start(self, module: str, name: str, **kwargs: Any) -> NodeProcess:
        index = sum(1 for n in self.nodes if n.log_path.stem.startswith(name))
        if kwargs.get("params", {}).get(AUTOSTART_PARAMETER, True) is not False:
            kwargs.setdefault("ready_lines", READY_LINES.get(module, ()))
        node = NodeProcess(module, self.log_dir / f"{name}-{index}.log", **kwargs).start()
        self.nodes.append(node)
        return node

    def kill(self, node: NodeProcess) -> None:
        node.kill()
        self.killed = True

    def start_suite(self, namespace: str = topics.ROOT_NAMESPACE, with_files: bool = True,
                    params: Mapping[str, Mapping[str, Any]] | None = None) -> list[NodeProcess]:
        """Start every node of ``node_specs.SUITE_NODES`` (what ``launch/search.launch.py`` starts) in
        ``namespace``: each with its shipped parameter file (``with_files``) and ``params[node_name]``
        on top."""
        started = []
        for spec in SUITE_NODES:
            label = spec.node_name if namespace == topics.ROOT_NAMESPACE else f"{namespace.strip('/')}-{spec.node_name}"
            started.append(self.start(
                spec.module, label.replace("/", "-"), namespace=namespace,
                params_file=spec.source_params_file(SRC_ROOT) if with_files else None,
                params=dict((params or {}).get(spec.node_name, {})),
            ))
        return started

    def close(self) -> dict[str, int | None]:
        """Stop every node still running (signal, then kill on timeout); exit codes by log name."""
        _open_groups.discard(self)
        codes: dict[str, int | None] = {}
        for node in self.nodes:
            code = node.stop() if node.running else (node.process.returncode if node.process else None)
            if code is None:
                self.killed = True
            codes[node.log_path.stem] = code
        if self.killed:
            shm_clean()
        return codes

    def logs(self) -> str:
        return "\n".join(f"===== {n.log_path.name} =====\n{n.output()[-4000:]}" for n in self.nodes)


#: The groups not closed yet (weakly held: a group dropped without ``close`` is forgotten).
_open_groups: weakref.WeakSet[ProcessGroup] = weakref.WeakSet()


def starting_nodes() -> list[NodeProcess]:
    """The nodes of every open group that are still starting (``NodeProcess.starting``)."""
    return [node for group in list(_open_groups) for node in group.nodes if node.starting]
