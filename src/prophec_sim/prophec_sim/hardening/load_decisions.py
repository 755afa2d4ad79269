"""Decisions under load: the first goal of a default request, from a fresh planner process on a
machine whose cores are busy, against the episode runner's first leaf.

Why: a decision runs within ``max_planning_s`` (PROPHE-C samples completions anytime), so anything
that eats into that budget other than planning (loading and self-checking a language model, a cold
process) makes a loaded machine decide on fewer completions than the runner and pick another leaf.
The planner loads the default request's language model when it configures and starts a decision's
clock only after any load, so the same request gives the same first goal here as in the runner.

Each run: a fresh planner process (the node's default ``preload_priors``) joins the sim and the
executor that stay up, gets one default request (the default method, ``PlannerConfig()`` with the
default 10 completions), and its goal 0 is compared with the runner's first leaf; the episode is then
cancelled and the planner stopped. ``--burners`` CPU burner processes (busy loops, default one per
core of this 2-core machine) run for the whole check and are killed at the end.

Run: ``python -m prophec_sim.hardening.load_decisions --runs 10`` (prints each run's goal, the
completions it used and the seconds from the request; then ``N/N first goals equal the runner's``
or the mismatches; exit 0 only when all match).
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import PlannerConfig, Scenario

#: Default runs (one fresh planner process each).
DEFAULT_RUNS = 10
#: Default CPU burners: one per core of the project's 2-core machine.
DEFAULT_BURNERS = 2
#: Object type of the default request (present in the hardening house, ``long_run.HOUSE_SEED``).
TARGET = "book"
#: Hang guard of one run's first goal, planner start-up included (s).
GOAL_TIMEOUT_S = 180.0
#: Hang guard of the cancelled episode's terminal status (s).
END_TIMEOUT_S = 60.0
#: Seconds a burner process gets to exit after SIGTERM before it is killed.
BURNER_STOP_S = 5.0
#: Requester named in the cancels this check sends.
REQUESTER = "load_decisions"
#: Node name of the check's monitor (a run's own monitor adds the run index).
MONITOR_NAME = "prophec_load_decisions"

LOG = logging.getLogger(__name__)


def _burn() -> None:
    """Keep one core busy until terminated (a CPU burner)."""
    value = 1.0
    while True:
        value = value * 1.000001 % 7.0


def start_burners(count: int) -> list[multiprocessing.Process]:
    """``count`` busy-loop processes (forked before rclpy starts in this process)."""
    context = multiprocessing.get_context("fork")
    burners = [context.Process(target=_burn, name=f"cpu-burner-{i}", daemon=True) for i in range(count)]
    for burner in burners:
        burner.start()
    return burners


def stop_burners(burners: Sequence[multiprocessing.Process]) -> None:
    """Terminate every burner (killed when it does not exit) and reap it."""
    for burner in burners:
        burner.terminate()
    for burner in burners:
        burner.join(BURNER_STOP_S)
        if burner.is_alive():
            burner.kill()
            burner.join(BURNER_STOP_S)


@dataclass(frozen=True)
class RunResult:
    """One run's goal 0 against the runner's first leaf."""

    index: int
    expected: str
    goal: messages.LeafGoal | None
    goal_s: float | None

    @property
    def equal(self) -> bool:
        return self.goal is not None and self.goal.node_id == self.expected

    def line(self) -> str:
        if self.goal is None:
            return f"run {self.index}: NO GOAL within {GOAL_TIMEOUT_S:g} s (runner: {self.expected})"
        verdict = "equal" if self.equal else f"MISMATCH, runner {self.expected}"
        return (f"run {self.index}: goal 0 {self.goal.node_id} ({len(self.goal.first_actions)} completions) "
                f"{self.goal_s:.2f} s after the request: {verdict}")


def default_request(episode_id: str, start_room: str) -> messages.SearchRequest:
    """A default request (the search client's defaults: the default method, ``PlannerConfig()``), with
    the start room named: after a cancelled episode the sim would otherwise start where the robot
    stopped, and the runner at the house's first room."""
    from prophec_planner.methods import DEFAULT_METHOD

    return messages.SearchRequest(episode_id=episode_id, target=TARGET, method=DEFAULT_METHOD,
                                  scenario=Scenario.PARTIALLY_OBSERVED, start_room=start_room,
                                  planner=PlannerConfig())


def one_run(session: object, index: int, expected: str, prefix: str) -> RunResult:
    """Start a fresh planner, send a default request, take goal 0, cancel, stop the planner.

    A fresh monitor per run: the latched requests and cancels of earlier runs leave with the old
    monitor's writers, so the fresh planner hears only this run's request."""
    from prophec_planner.nodes.config import DEFAULT_PRELOAD_PRIORS

    from prophec_sim.hardening.long_run import SuiteSession
    from prophec_sim.nodes.suite import SuiteMonitor

    assert isinstance(session, SuiteSession)
    session.monitor.close()
    session.monitor = monitor = SuiteMonitor(f"{MONITOR_NAME}_{index}")
    session.planner_params = {"preload_priors": DEFAULT_PRELOAD_PRIORS}
    session.start(("planner",))
    planner = session.processes[topics.PLANNER_NODE]
    try:
        if not session.wait_ready():
            return RunResult(index, expected, None, None)
        episode_id = f"{prefix}-{index:02d}"
        started = time.monotonic()
        monitor.publish(topics.SEARCH_REQUEST, default_request(episode_id, session.house.rooms()[0]))
        goals = monitor.spin_until(
            lambda: [g for g in monitor.of(topics.LEAF_GOAL, messages.LeafGoal, episode_id) if g.decision_index == 0],
            GOAL_TIMEOUT_S)
        goal_s = time.monotonic() - started if goals else None
        monitor.publish(topics.CANCEL_REQUEST, messages.CancelRequest(episode_id=episode_id, requester=REQUESTER,
                                                                      reason="first goal taken"))
        monitor.spin_until(lambda: monitor.terminal_status(episode_id), END_TIMEOUT_S)
        return RunResult(index, expected, goals[0] if goals else None, goal_s)
    finally:
        planner.stop()
        session.forget()


def check(session: object, runs: int, prefix: str) -> list[RunResult]:
    """``runs`` runs of ``one_run``; the runner's first leaf is computed once (it is deterministic)."""
    from prophec_sim.hardening.long_run import SuiteSession, runner_result

    assert isinstance(session, SuiteSession)
    result = runner_result(session.house, default_request(f"{prefix}-runner", session.house.rooms()[0]))
    assert result.leaves_visited, "the default request needs at least one decision"
    expected = result.leaves_visited[0]
    out = []
    for index in range(runs):
        out.append(one_run(session, index, expected, prefix))
        LOG.warning(out[-1].line())
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=DEFAULT_RUNS, help="fresh planner processes, one request each")
    parser.add_argument("--burners", type=int, default=DEFAULT_BURNERS, help="CPU burner processes (0 = none)")
    parser.add_argument("--out", type=Path, default=None, help="folder for node logs (default: a temp folder)")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.burners < 0:
        parser.error(f"--runs must be >= 1 and --burners >= 0, got {args.runs} and {args.burners}")
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    burners = start_burners(args.burners)  # before rclpy starts in this process (fork)
    try:
        from prophec_sim.hardening.long_run import SuiteSession
        from prophec_sim.nodes.ros_env import claim_domain, private_ros_environment

        out = args.out or Path(tempfile.mkdtemp(prefix="prophec-load-decisions-"))
        domain, _lock = claim_domain()
        private_ros_environment(domain, out / "ros_log")
        session = SuiteSession(out / "node_logs", monitor_name=MONITOR_NAME)
        try:
            session.start(("sim", "executor"))
            if not session.wait_ready(subscribers=2):
                LOG.error("sim and executor did not come up\n%s", session.logs())
                return 1
            load = os.getloadavg()[0]
            results = check(session, args.runs, f"load-{os.getpid()}")
        finally:
            session.close()
    finally:
        stop_burners(burners)
    equal = sum(r.equal for r in results)
    lines = [r.line() for r in results]
    lines.append(f"{equal}/{len(results)} first goals equal the runner's ({args.burners} CPU burners, "
                 f"load average {load:.1f} when the runs began)")
    if equal < len(results):
        lines.append("mismatches: " + "; ".join(r.line() for r in results if not r.equal))
    sys.stdout.write("\n".join(lines) + "\n")
    return 0 if equal == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
