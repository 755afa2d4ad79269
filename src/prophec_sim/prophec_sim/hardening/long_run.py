"""Long run: many consecutive episodes through one sim / executor / planner trio, never restarted.

Why: the nodes keep per-episode state (trackers, buffered history, DDS writer histories of depth
``EPISODE_HISTORY_DEPTH`` on latched topics), so a leak or a state carried over from one episode to
the next only shows after many episodes. Every episode gets a new episode id and its own target,
start room, scenario, method (fast ones) and seed, and is compared decision by decision with the
pure-Python runner (``prophec_sim.episode.runner.run_episode``). Resident memory, open file descriptors
and threads of every node process are sampled after each episode (psutil).

This module also holds the pieces the other hardening scripts share: ``SuiteSession`` (nodes +
monitor of one run), ``compare_with_runner`` and process sampling.

Run: ``python -m prophec_sim.hardening.long_run --episodes 100`` (prints the figures).
"""

from __future__ import annotations

import logging
import math
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from prophec_msgs_py import messages, topics
from prophec_msgs_py.cli_errors import CliParser, bad_input_guard, positive_int
from prophec_msgs_py.house import House
from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

log = logging.getLogger(__name__)

#: Generated house of every hardening run (5 rooms, 45 nodes, 300 x 300 cells of 0.05 m).
HOUSE_SEED = 7
#: Methods fast enough for long runs (no language model to load).
FAST_METHODS = (Method.GREEDY_DOMAIN, Method.PROPHEC_DOMAIN, Method.RANDOM)
#: The planner's ``preload_priors`` in hardening runs: the fast methods need no language model, so
#: none is loaded (memory figures are those of the nodes these runs exercise).
FAST_PRELOAD_PRIORS = ""
#: Object types that do not occur in the generated houses: episodes that end EXHAUSTED.
ABSENT_TARGETS = ("laptop", "toaster")
#: Share of episodes that look for an absent target (they visit every leaf: the longest episodes).
ABSENT_SHARE = 0.15
#: Module paths of the three node executables.
SIM_MODULE = "prophec_sim.nodes.sim_node"
EXECUTOR_MODULE = "prophec_sim.nodes.executor_node"
PLANNER_MODULE = "prophec_planner.nodes.planner_node"
#: Node start-up + DDS discovery bound (s).
STARTUP_TIMEOUT_S = 60.0
#: Bound for one episode over DDS once the nodes run (s).
EPISODE_TIMEOUT_S = 120.0
#: Wait for observations that trail the terminal status (s).
LATE_MESSAGE_TIMEOUT_S = 10.0
#: Relative tolerance of path lengths compared with the runner (float32 map resolution recovered).
PATH_LENGTH_REL_TOL = 1e-6
#: Memory growth above this share from the reference episode to the last is flagged (script only).
RSS_GROWTH_LIMIT = 0.10
#: Episode after which memory is taken as the reference (warm-up: imports, caches, DDS pools).
REFERENCE_EPISODE = 10


# -- process figures ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ProcessSample:
    """What one node process holds right now; ``hwm_bytes`` is its peak resident memory so far."""

    rss_bytes: int
    hwm_bytes: int
    num_fds: int
    num_threads: int

    def to_dict(self) -> dict[str, int]:
        return {"rss_bytes": self.rss_bytes, "hwm_bytes": self.hwm_bytes, "num_fds": self.num_fds,
                "num_threads": self.num_threads}


def peak_rss_bytes(pid: int) -> int:
    """VmHWM of ``pid`` (peak resident set since exec), 0 when /proc does not say."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text(encoding="ascii", errors="replace").splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def sample_process(pid: int) -> ProcessSample:
    import psutil

    proc = psutil.Process(pid)
    with proc.oneshot():
        return ProcessSample(proc.memory_info().rss, peak_rss_bytes(pid), proc.num_fds(), proc.num_threads())


def mib(n_bytes: float) -> float:
    return n_bytes / (1024 * 1024)


# -- runner comparison --------------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeOutcome:
    """What one episode did over DDS, and how it compares with the runner."""

    episode_id: str
    request: messages.SearchRequest
    state: EpisodeState | None
    decisions: int
    elapsed_s: float
    mismatches: tuple[str, ...]
    #: Seconds from the request to the planner's status on its first goal (None: no goal came).
    first_goal_s: float | None = None

    @property
    def correct(self) -> bool:
        return not self.mismatches


def runner_result(house: House, request: messages.SearchRequest) -> Any:
    """The episode runner's result for ``request`` on ``house`` (start room: the sim's default)."""
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode

    problem = Problem(request.start_room or house.rooms()[0], request.target, request.scenario)
    return run_episode(house, problem, request.method, request.planner)


def compare_with_runner(
    result: Any,
    status: messages.EpisodeStatus | None,
    goals: Mapping[int, messages.LeafGoal],
    observations: Mapping[int, messages.Observation],
) -> list[str]:
    """Differences between an episode over DDS and the runner's ``EpisodeResult`` (empty: identical)."""
    problems: list[str] = []
    if status is None:
        return ["no terminal status"]
    if status.state is not result.outcome:
        problems.append(f"outcome {status.state.value}, runner {result.outcome.value}")
    if status.decisions != result.leaf_steps:
        problems.append(f"{status.decisions} decisions, runner {result.leaf_steps}")
    visited = [goals[i].node_id for i in sorted(goals)]
    if visited != list(result.leaves_visited):
        problems.append(f"goals {visited}, runner {list(result.leaves_visited)}")
    for step in result.steps:
        obs = observations.get(step.index)
        if obs is None:
            problems.append(f"observation {step.index} missing")
            continue
        if (obs.node_reached, obs.reached, obs.found) != (step.leaf, step.reached, step.found):
            problems.append(f"observation {step.index}: {(obs.node_reached, obs.reached, obs.found)}, "
                            f"runner {(step.leaf, step.reached, step.found)}")
        if set(obs.revealed_node_ids) != set(step.revealed):
            problems.append(f"observation {step.index}: revealed ids differ from the runner's")
        if step.reached and not math.isclose(obs.path_length_m, step.astar_m, rel_tol=PATH_LENGTH_REL_TOL):
            problems.append(f"observation {step.index}: path {obs.path_length_m} m, runner {step.astar_m} m")
    return problems


# -- one run of the suite -----------------------------------------------------------------------


@dataclass
class SuiteSession:
    """Sim, executor and planner processes plus a monitor, for one hardening run.

    The caller sets up the ROS environment (domain, discovery range) before creating it.
    """

    log_dir: Path
    house_seed: int = HOUSE_SEED
    executor_params: Mapping[str, Any] = field(default_factory=dict)
    planner_params: Mapping[str, Any] = field(default_factory=dict)
    monitor_name: str = "prophec_hardening"

    def __post_init__(self) -> None:
        from prophec_sim.world.generator import generate_house
        from prophec_sim.nodes.suite import SuiteMonitor
        from prophec_sim.processes.group import ProcessGroup

        self.house = generate_house(self.house_seed)
        self.group = ProcessGroup(self.log_dir)
        self.monitor = SuiteMonitor(self.monitor_name)
        self.processes: dict[str, Any] = {}

    def start(self, which: Sequence[str] = ("sim", "executor", "planner")) -> None:
        if "sim" in which:
            self.processes[topics.SIM_NODE] = self.group.start(SIM_MODULE, "sim", params={"house_seed": self.house_seed})
        if "executor" in which:
            params = {"speed_mps": 0.0, **self.executor_params}
            self.processes[topics.EXECUTOR_NODE] = self.group.start(EXECUTOR_MODULE, "executor", params=params)
        if "planner" in which:
            params = {"preload_priors": FAST_PRELOAD_PRIORS, **self.planner_params}
            self.processes[topics.PLANNER_NODE] = self.group.start(PLANNER_MODULE, "planner", params=params)

    def wait_ready(self, subscribers: int = 3, timeout_s: float = STARTUP_TIMEOUT_S) -> bool:
        """True once ``subscribers`` nodes listen to the search request topic."""
        return self.monitor.wait_for_subscribers(topics.SEARCH_REQUEST, subscribers, timeout_s)

    def pids(self) -> dict[str, int]:
        return {name: p.process.pid for name, p in self.processes.items() if p.process is not None}

    def running(self) -> dict[str, bool]:
        return {name: p.running for name, p in self.processes.items()}

    def samples(self) -> dict[str, ProcessSample]:
        """Figures of every node process still running (a dead one is left out, not an error)."""
        import psutil

        out = {}
        for name, pid in self.pids().items():
            try:
                out[name] = sample_process(pid)
            except psutil.NoSuchProcess:
                continue
        return out

    def run_episode(self, request: messages.SearchRequest, timeout_s: float = EPISODE_TIMEOUT_S) -> EpisodeOutcome:
        """Publish ``request``, wait for its terminal status and compare with the runner."""
        from prophec_sim.nodes.suite import distinct_by_index

        monitor = self.monitor
        episode = request.episode_id
        started = time.monotonic()
        first_goal: list[float] = []

        def ended() -> Any:
            # The planner's status after goal 0 (SEARCHING, one decision) marks the first goal: statuses
            # are served before goals by this monitor, so the goal itself may still be queued here.
            if not first_goal and any(s.decisions >= 1 or s.state is EpisodeState.SEARCHING
                                      for s in monitor.of(topics.EPISODE_STATUS, messages.EpisodeStatus, episode)):
                first_goal.append(time.monotonic() - started)
            return monitor.terminal_status(episode)

        monitor.publish(topics.SEARCH_REQUEST, request)
        status = monitor.spin_until(ended, timeout_s)
        elapsed = time.monotonic() - started

        def observations() -> dict[int, messages.Observation]:
            return distinct_by_index(monitor.of(topics.OBSERVATION, messages.Observation, episode))

        if status is not None:
            monitor.spin_until(lambda: len(observations()) >= status.decisions, LATE_MESSAGE_TIMEOUT_S)
        goals = distinct_by_index(monitor.of(topics.LEAF_GOAL, messages.LeafGoal, episode))
        mismatches = compare_with_runner(runner_result(self.house, request), status, goals, observations())
        return EpisodeOutcome(episode, request, status.state if status else None,
                              status.decisions if status else -1, elapsed, tuple(mismatches),
                              first_goal[0] if first_goal else None)

    def forget(self) -> None:
        """Drop what the monitor collected (a long run would otherwise keep every message)."""
        for items in (*self.monitor.received.values(), *self.monitor.raw.values()):
            items.clear()

    def logs(self) -> str:
        return self.group.logs()

    def close(self) -> dict[str, int | None]:
        try:
            return self.group.close()
        finally:
            self.monitor.close()


# -- problems -----------------------------------------------------------------------------------


def make_requests(house: House, count: int, seed: int, prefix: str = "long") -> list[messages.SearchRequest]:
    """``count`` seeded, varied requests: targets, start rooms, scenarios, fast methods, planner seeds."""
    rng = np.random.default_rng(seed)
    present = sorted({n.label for n in house.graph.of_class(NodeClass.OBJECT)})
    rooms = list(house.rooms())
    requests = []
    for i in range(count):
        absent = rng.random() < ABSENT_SHARE
        target = str(rng.choice(ABSENT_TARGETS if absent else present))
        requests.append(messages.SearchRequest(
            episode_id=f"{prefix}-{i:04d}",
            target=target,
            method=FAST_METHODS[i % len(FAST_METHODS)],
            scenario=Scenario.PARTIALLY_OBSERVED if rng.random() < 0.5 else Scenario.FULLY_KNOWN,
            start_room=str(rng.choice(rooms)),
            planner=PlannerConfig(seed=int(rng.integers(0, 2**31))),
        ))
    return requests


# -- the long run -------------------------------------------------------------------------------


@dataclass
class LongRunReport:
    outcomes: list[EpisodeOutcome]
    samples: list[dict[str, ProcessSample]]  # after each episode, by node name
    running: dict[str, bool]

    @property
    def correct(self) -> int:
        return sum(1 for o in self.outcomes if o.correct)

    def growth(self, reference: int) -> dict[str, dict[str, float]]:
        """Per node: RSS growth share and fd / thread change from episode ``reference`` (1-based) to the last."""
        if not self.samples:
            return {}
        ref = self.samples[min(reference, len(self.samples)) - 1]
        last = self.samples[-1]
        return {
            name: {
                "rss_ref_mib": mib(ref[name].rss_bytes),
                "rss_last_mib": mib(last[name].rss_bytes),
                "rss_growth": (last[name].rss_bytes - ref[name].rss_bytes) / ref[name].rss_bytes,
                "hwm_mib": mib(last[name].hwm_bytes),
                "fds_ref": ref[name].num_fds, "fds_last": last[name].num_fds,
                "threads_ref": ref[name].num_threads, "threads_last": last[name].num_threads,
            }
            for name in last if name in ref
        }

    def lines(self, reference: int) -> list[str]:
        out = []
        by_state: dict[str, int] = {}
        for o in self.outcomes:
            key = o.state.value if o.state else "none"
            by_state[key] = by_state.get(key, 0) + 1
        times = np.array([o.elapsed_s for o in self.outcomes]) if self.outcomes else np.zeros(1)
        decisions = sum(max(o.decisions, 0) for o in self.outcomes)
        out.append(f"episodes: {len(self.outcomes)}, identical to the runner: {self.correct}, outcomes {by_state}, "
                   f"{decisions} decisions")
        out.append(f"episode time over DDS: median {np.median(times):.2f} s, max {times.max():.2f} s, "
                   f"total {times.sum():.1f} s")
        for o in self.outcomes:
            if not o.correct:
                out.append(f"  MISMATCH {o.episode_id} ({o.request.summary()}): {'; '.join(o.mismatches)}")
        checkpoints = sorted({1, reference, len(self.samples) // 2, len(self.samples)} - {0})
        for name in (self.samples[-1] if self.samples else {}):
            series = ", ".join(
                f"ep{k}: {mib(self.samples[k - 1][name].rss_bytes):.1f} MiB/{self.samples[k - 1][name].num_fds} fds/"
                f"{self.samples[k - 1][name].num_threads} thr" for k in checkpoints if k <= len(self.samples) and name in self.samples[k - 1]
            )
            out.append(f"{name}: {series}")
        for name, g in self.growth(reference).items():
            flag = "OK" if g["rss_growth"] < RSS_GROWTH_LIMIT else "OVER LIMIT"
            out.append(
                f"{name}: RSS ep{reference} {g['rss_ref_mib']:.1f} MiB -> ep{len(self.samples)} {g['rss_last_mib']:.1f} MiB "
                f"({100 * g['rss_growth']:+.1f} %, limit {100 * RSS_GROWTH_LIMIT:.0f} %: {flag}); peak {g['hwm_mib']:.1f} MiB; "
                f"fds {g['fds_ref']} -> {g['fds_last']}; threads {g['threads_ref']} -> {g['threads_last']}"
            )
        out.append(f"nodes still running: {self.running}")
        return out


def long_run(session: SuiteSession, requests: Sequence[messages.SearchRequest],
             on_episode: Any = None) -> LongRunReport:
    """Run ``requests`` one after the other through ``session`` (already started and ready)."""
    outcomes: list[EpisodeOutcome] = []
    samples: list[dict[str, ProcessSample]] = []
    for request in requests:
        outcome = session.run_episode(request)
        outcomes.append(outcome)
        samples.append(session.samples())
        session.forget()
        if on_episode is not None:
            on_episode(len(outcomes), outcome, samples[-1])
        if outcome.state is None:
            break  # the suite is stuck: stop instead of waiting out every remaining episode
    return LongRunReport(outcomes, samples, session.running())


@bad_input_guard("prophec_long_run")
def main(argv: Sequence[str] | None = None) -> int:
    parser = CliParser(prog="prophec_long_run", description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=positive_int, default=100)
    parser.add_argument("--seed", type=int, default=2024, help="seed of the episode problems")
    parser.add_argument("--reference", type=int, default=REFERENCE_EPISODE,
                        help="episode whose memory is the baseline of the growth figure")
    parser.add_argument("--out", type=Path, default=None, help="folder for node logs (default: a temp folder)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from prophec_sim.nodes.ros_env import claim_domain, private_ros_environment

    out = args.out or Path(tempfile.mkdtemp(prefix="prophec-long-run-"))
    domain, _lock = claim_domain()
    private_ros_environment(domain, out / "ros_log")
    session = SuiteSession(out / "node_logs")
    try:
        session.start()
        if not session.wait_ready():
            print("nodes did not come up\n" + session.logs())
            return 1
        requests = make_requests(session.house, args.episodes, args.seed)

        def progress(k: int, outcome: EpisodeOutcome, sample: dict[str, ProcessSample]) -> None:
            rss = " ".join(f"{n}={mib(s.rss_bytes):.1f}MiB/{s.num_fds}fd/{s.num_threads}thr" for n, s in sample.items())
            mark = "ok" if outcome.correct else "MISMATCH"
            print(f"[{k:3d}] {outcome.episode_id} {outcome.request.method.value:14s} {outcome.request.target:18s} "
                  f"{outcome.state.value if outcome.state else 'TIMEOUT':9s} {outcome.decisions:3d} dec "
                  f"{outcome.elapsed_s:5.2f} s {mark}  {rss}", flush=True)

        started = time.monotonic()
        report = long_run(session, requests, progress)
        print(f"\nlong run on domain {domain}, house gen-{HOUSE_SEED}, {time.monotonic() - started:.1f} s wall")
        for line in report.lines(args.reference):
            print(line)
        return 0 if report.correct == len(requests) and all(report.running.values()) else 1
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())
