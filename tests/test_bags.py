"""Episode bags end to end: record a real episode through the three nodes, then info, verify, play, recover.

One episode is recorded once per module (recorder process + sim + executor + planner, zero-delay
executor, PROPHE-C with the domain prior) and reused by the offline checks. A second episode with a
driving robot is recorded by a recorder that gets SIGKILLed mid-episode (recovery test).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from ros_harness import EXECUTOR, NODE_TOPICS, PLANNER, SIM, Probe, ProcessGroup, configure_ros_environment, distinct_by_index

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario
from prophec_sim.bags import cli as bag_cli
from prophec_sim.bags import episodes, playback, rosbag2_mcap, storage

HOUSE_SEED = 7
TARGET = "book"
START_ROOM = "living_room0"
METHOD = Method.PROPHEC_DOMAIN
SEED = 3
#: Node start-up + discovery bound, and one episode's bound (s).
STARTUP_TIMEOUT_S = 30.0
EPISODE_TIMEOUT_S = 60.0
LATE_MESSAGE_TIMEOUT_S = 5.0
#: Robot speed of the SIGKILL episode (m/s): slow enough that the recorder dies mid-episode.
KILL_SPEED_MPS = 3.0
#: Subscribers of the search request before it is sent: sim, planner, executor, recorder.
REQUEST_SUBSCRIBERS = 4
PLAYER_TIMEOUT_S = 90.0
#: The planner's inputs: an observation counts once the executor's arrival of its decision explains it.
PLAYED_INPUTS = [topics.SEARCH_REQUEST.resolved(), topics.SCENE_GRAPH.resolved(), topics.OBSERVATION.resolved(),
                 topics.ARRIVAL.resolved()]


@dataclass
class Recorded:
    bag: Path
    request: messages.SearchRequest
    goals: dict[int, messages.LeafGoal]
    observations: dict[int, messages.Observation]
    status: messages.EpisodeStatus
    recorder_output: str
    seen: dict[str, int]


def run_cli(*argv: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = bag_cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def record_episode(base: Path, episode_id: str, speed_mps: float, kill_after_goal: int | None = None,
                   namespace: str = topics.ROOT_NAMESPACE, planner_params: dict[str, object] | None = None) -> Recorded:
    """Recorder first, then the three nodes (all in ``namespace``; the planner with ``planner_params``);
    the request goes out once the recorder hears every node."""
    from prophec_sim.bags.readiness import wait_recorder
    from prophec_sim.bags.ros_nodes import start_recorder

    configure_ros_environment()
    group = ProcessGroup(base / f"logs-{episode_id}")
    probe = Probe(f"probe_{episode_id.replace('-', '_')}", namespace=namespace)
    bag = base / episode_id
    try:
        recorder = start_recorder(group, bag, namespace=namespace)
        group.start(SIM, "sim", params={"house_seed": HOUSE_SEED}, namespace=namespace)
        group.start(EXECUTOR, "executor", params={"speed_mps": speed_mps}, namespace=namespace)
        group.start(PLANNER, "planner", params=planner_params or {}, namespace=namespace)
        wait_recorder(recorder, [storage.in_namespace(name, namespace) for name in NODE_TOPICS])
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, REQUEST_SUBSCRIBERS, STARTUP_TIMEOUT_S), group.logs()
        request = messages.SearchRequest(
            episode_id=episode_id, target=TARGET, method=METHOD, scenario=Scenario.PARTIALLY_OBSERVED,
            start_room=START_ROOM, planner=PlannerConfig(seed=SEED),
        )
        probe.publish(topics.SEARCH_REQUEST, request)

        def goals() -> dict[int, messages.LeafGoal]:
            return distinct_by_index(probe.of(topics.LEAF_GOAL, messages.LeafGoal, episode_id))

        if kill_after_goal is not None:
            assert probe.spin_until(lambda: kill_after_goal in goals(), EPISODE_TIMEOUT_S), group.logs()
            assert probe.terminal_status(episode_id) is None, "episode ended before the kill: lower KILL_SPEED_MPS"
            group.kill(recorder)
        status = probe.wait_for_episode(episode_id, EPISODE_TIMEOUT_S, LATE_MESSAGE_TIMEOUT_S)
        assert status is not None, group.logs()
        if kill_after_goal is None:
            assert episodes.wait_until_recorded(bag, episode_id, LATE_MESSAGE_TIMEOUT_S), recorder.output()
            assert recorder.stop(signal.SIGINT) == 0, recorder.output()
        seen = {name: len(items) for name, items in {**probe.received, **probe.raw}.items()}
        return Recorded(bag, request, goals(), distinct_by_index(probe.of(topics.OBSERVATION, messages.Observation, episode_id)), status, recorder.output(), seen)
    finally:
        probe.close()
        group.close()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Recorded:
    return record_episode(tmp_path_factory.mktemp("bags"), "bag-1", speed_mps=0.0)


# -- (1) record -> info -> verify ----------------------------------------------------------------------


@pytest.mark.ros
def test_recorded_bag_is_a_standard_rosbag2_mcap_bag(recorded: Recorded) -> None:
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    from std_msgs.msg import String

    assert recorded.status.state is EpisodeState.FOUND, recorded.status.summary()
    assert (recorded.bag / "metadata.yaml").is_file() and (recorded.bag / "bag-1_0.mcap").is_file()
    with Reader(recorded.bag) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert set(by_topic) == {t.resolved() for t in topics.ALL_TOPICS}
        leaf = by_topic[topics.LEAF_GOAL.resolved()]
        assert leaf.msgtype == "std_msgs/msg/String" and leaf.msgdef.data.strip() == "string data"
        assert leaf.digest.startswith("RIHS01_")
        qos = leaf.ext.offered_qos_profiles[0]
        assert (qos.durability.name, qos.reliability.name, qos.depth) == ("TRANSIENT_LOCAL", "RELIABLE", 1)
        assert by_topic[topics.ROBOT_POSE.resolved()].ext.offered_qos_profiles[0].durability.name == "VOLATILE"
        raw = next(raw for conn, _, raw in reader.messages(connections=[leaf]))
        count = reader.message_count
    decoded = messages.decode(deserialize_message(raw, String).data, messages.LeafGoal)  # rclpy reads our CDR
    assert decoded == recorded.goals[0]
    # An independent reader (the mcap library, seeking: summary, chunk indexes, CRCs; ROS 2 decoders).
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with (recorded.bag / "bag-1_0.mcap").open("rb") as handle:
        reader2 = make_reader(handle, decoder_factories=[DecoderFactory()], validate_crcs=True)
        summary = reader2.get_summary()
        assert summary is not None and summary.statistics.message_count == count
        assert len(summary.chunk_indexes) > 1  # small chunks, flushed as the episode went
        decoded_count = sum(1 for _ in reader2.iter_decoded_messages())
    assert decoded_count == count
    size = sum(p.stat().st_size for p in recorded.bag.iterdir())
    print(f"\nrecorded bag: {size / 1024:.1f} KiB, {count} messages")


@pytest.mark.ros
def test_info_reports_the_episode(recorded: Recorded, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli("info", recorded.bag, "--json", capsys=capsys)
    assert code == 0, err
    summary = json.loads(out)
    assert summary["complete"] and summary["recovery_note"] == ""
    (episode,) = summary["episodes"]
    assert episode["episode_id"] == "bag-1"
    assert (episode["target"], episode["method"], episode["scenario"]) == (TARGET, METHOD.value, "partially_observed")
    assert episode["decisions"] == len(recorded.goals) == recorded.status.decisions
    assert episode["goals"] == [recorded.goals[i].node_id for i in sorted(recorded.goals)]
    assert episode["outcome"] == "found" and episode["found_at"] == recorded.status.found_at
    counts = {name: entry["count"] for name, entry in summary["topics"].items()}
    assert counts[topics.SEARCH_REQUEST.resolved()] == 1
    assert counts[topics.OBSERVATION.resolved()] == len(recorded.observations)
    assert counts[topics.SCENE_GRAPH.resolved()] == 1 + len(recorded.observations)  # snapshot + one delta per check
    assert counts[topics.MAP.resolved()] == 1
    for spec in (topics.LEAF_GOAL, topics.ARRIVAL, topics.OBSERVATION, topics.SCENE_GRAPH):
        assert counts[spec.resolved()] == recorded.seen[spec.name], spec.name  # the recorder got what the probe got
    assert summary["duration_s"] > 0 and episode["duration_s"] > 0
    code, text, _ = run_cli("info", recorded.bag, capsys=capsys)
    assert code == 0
    assert "bag-1: find 'book' with prophec_domain" in text and f"{len(recorded.goals)} decisions, found" in text
    print("\n" + text)


@pytest.mark.ros
def test_verify_passes_on_the_recorded_episode(recorded: Recorded, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli("verify", recorded.bag, capsys=capsys)
    assert code == 0, out + err
    assert f"{len(recorded.goals)} decisions match the bag; outcome found matches" in out
    code, out, _ = run_cli("verify", recorded.bag, "--json", capsys=capsys)
    (result,) = json.loads(out)["results"]
    assert result["ok"] and result["decisions"] == len(recorded.goals) and result["outcome_matched"]
    assert result["max_belief_diff"] < 1e-9


# -- (1a) a decision the planning budget cut short ---------------------------------------------------

#: A planning budget every PROPHE-C decision overruns after its first completion (s).
TINY_BUDGET_S = 1e-9


@pytest.fixture(scope="module")
def recorded_on_a_tiny_budget(tmp_path_factory: pytest.TempPathFactory) -> Recorded:
    return record_episode(tmp_path_factory.mktemp("budget_bags"), "budget-1", speed_mps=0.0,
                          planner_params={"max_planning_s": TINY_BUDGET_S, "preload_priors": ""})


@pytest.mark.ros
def test_a_budget_cut_episode_verifies_with_the_completions_it_used(
        recorded_on_a_tiny_budget: Recorded, capsys: pytest.CaptureFixture[str]) -> None:
    """Each goal records one first action per completion it used (1 here, of the request's
    ``hallucinations``); verify replays with that count and finds no divergence, where a replay with
    every completion (what the request alone says) decides on other evidence."""
    from prophec_planner.decision import SearchState
    from prophec_planner.factory import make_planner
    from prophec_planner.link_model_choice import choose_link_model

    run = recorded_on_a_tiny_budget
    hallucinations = run.request.planner.hallucinations
    assert run.status.state is EpisodeState.FOUND, run.status.summary()
    assert run.goals and all(len(goal.first_actions) == 1 < hallucinations for goal in run.goals.values())
    code, out, err = run_cli("verify", run.bag, capsys=capsys)
    assert code == 0, out + err
    assert f"{len(run.goals)} decisions match the bag; outcome found matches" in out
    # The full decision 0 (every completion) is another decision: a replay that ignored the recorded
    # count would report a DIVERGENCE here.
    (record,) = episodes.episodes_of(storage.read_bag(run.bag)).episodes
    graph = record.updates[0].to_graph()
    planner = make_planner(run.request.method, run.request.planner,
                           choose_link_model(graph, record.updates[0].house_id))
    full = planner.decide(SearchState(graph, START_ROOM, TARGET, frozenset(), 0))
    assert len(full.first_actions) == hallucinations
    assert tuple(full.first_actions) != tuple(run.goals[0].first_actions)


# -- (1b) a suite in a namespace ------------------------------------------------------------------------

ROBOT_NAMESPACE = "/robot1"


@pytest.fixture(scope="module")
def recorded_in_namespace(tmp_path_factory: pytest.TempPathFactory) -> Recorded:
    return record_episode(tmp_path_factory.mktemp("ns_bags"), "ns-1", speed_mps=0.0, namespace=ROBOT_NAMESPACE)


@pytest.mark.ros
def test_a_namespaced_suite_is_recorded_under_its_resolved_names(recorded_in_namespace: Recorded,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from rosbags.rosbag2 import Reader

    run = recorded_in_namespace
    assert run.status.state is EpisodeState.FOUND, run.status.summary()
    with Reader(run.bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert set(counts) == {t.resolved(ROBOT_NAMESPACE) for t in topics.ALL_TOPICS}
    for spec in (topics.LEAF_GOAL, topics.ARRIVAL, topics.OBSERVATION, topics.SCENE_GRAPH):
        assert counts[spec.resolved(ROBOT_NAMESPACE)] == run.seen[spec.name], spec.name
    contents = storage.read_bag(run.bag)
    assert contents.namespace == ROBOT_NAMESPACE and set(contents.topic_types) == {t.resolved() for t in topics.ALL_TOPICS}
    code, out, err = run_cli("info", run.bag, "--json", capsys=capsys)
    assert code == 0, err
    summary = json.loads(out)
    assert summary["namespace"] == ROBOT_NAMESPACE and set(summary["topics"]) == set(counts)
    (episode,) = summary["episodes"]
    assert episode["goals"] == [run.goals[i].node_id for i in sorted(run.goals)] and episode["outcome"] == "found"
    code, text, _ = run_cli("info", run.bag, capsys=capsys)
    assert code == 0 and f"namespace: {ROBOT_NAMESPACE}" in text
    code, out, err = run_cli("verify", run.bag, capsys=capsys)
    assert code == 0 and f"{len(run.goals)} decisions match the bag; outcome found matches" in out, out + err


@pytest.mark.ros
def test_a_namespaced_bag_replays_into_a_planner_in_that_namespace(recorded_in_namespace: Recorded,
                                                                   tmp_path: Path) -> None:
    print("\n" + _play_into_live_planner(recorded_in_namespace, tmp_path, namespace=ROBOT_NAMESPACE))


def test_record_refuses_a_bad_namespace(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _one_line_error(*run_cli("record", tmp_path / "bag", "--namespace", "/robot 1", capsys=capsys)[::2],
                    "--namespace '/robot 1'", "not a ROS name token")
    _one_line_error(*run_cli("play", tmp_path / "bag", "--namespace", "/1robot", capsys=capsys)[::2],
                    "--namespace '/1robot'")
    assert not (tmp_path / "bag").exists()


# -- (2) divergence ------------------------------------------------------------------------------------


@pytest.mark.ros
def test_verify_detects_a_changed_planner_parameter(recorded: Recorded, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli("verify", recorded.bag, "--set", "seed=4", "--json", capsys=capsys)
    assert code == 1
    divergence = json.loads(out)["results"][0]["divergence"]
    assert divergence["decision_index"] == 0
    assert divergence["expected"] == divergence["got"] == recorded.goals[0].node_id  # same leaf ...
    assert divergence["expected_first_actions"] == list(recorded.goals[0].first_actions)
    assert divergence["got_first_actions"] != divergence["expected_first_actions"]  # ... other evidence
    code, out, _ = run_cli("verify", recorded.bag, "--method", "greedy_domain", capsys=capsys)
    assert code == 1 and "DIVERGENCE at decision 0" in out and "recorded belief:" in out and "replayed belief:" in out
    _, as_json, _ = run_cli("verify", recorded.bag, "--method", "greedy_domain", "--json", capsys=capsys)
    greedy = json.loads(as_json)["results"][0]["divergence"]
    goal = recorded.goals[0]
    if greedy["got"] == goal.node_id:  # the same leaf: say what differs, never "expected X ..., got X"
        assert f"the same goal {goal.node_id}, other first actions: recorded {', '.join(goal.first_actions)}, " \
               "replayed none (the method samples no rollouts)" in out, out
    else:
        assert f"expected {goal.node_id}" in out and f"got {greedy['got']}" in out, out


def test_a_divergence_at_the_same_goal_says_what_differs() -> None:
    """Greedy re-deciding a PROPHE-C bag often picks the same leaf: the report names the first actions
    that differ, never "expected chair0 ..., got chair0"."""
    from prophec_sim.bags.verify import Divergence

    same = Divergence(0, "chair0", "chair0", ("chair0", "sofa0"), (), {"chair0": 0.6, "sofa0": 0.4}, {"chair0": 0.7})
    text = same.describe()
    assert text.startswith("decision 0: the same goal chair0, other first actions: recorded chair0, sofa0, "
                           "replayed none (the method samples no rollouts)"), text
    assert "got chair0" not in text
    other = Divergence(2, "sofa0", "chair0", ("sofa0",), ("chair0",)).describe()
    assert other.startswith("decision 2: expected sofa0 (first actions sofa0), got chair0 (first actions chair0)")


@pytest.mark.ros
def test_verify_detects_a_doctored_goal(recorded: Recorded, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    contents = storage.read_bag(recorded.bag)
    real = recorded.goals[2]
    fake_leaf = sorted(set(real.belief) - {real.node_id})[0]
    fake = replace(real, node_id=fake_leaf)

    def doctor(item: storage.BagMessage) -> storage.BagMessage:
        if item.topic == topics.LEAF_GOAL.resolved() and messages.decode(item.text()) == real:
            return item.with_text(messages.encode(fake))
        return item

    doctored = storage.write_bag(tmp_path / "doctored", [doctor(m) for m in contents.messages])
    code, out, _ = run_cli("verify", doctored, capsys=capsys)
    assert code == 1, out
    assert f"DIVERGENCE at decision 2: expected {fake_leaf}" in out and f"got {real.node_id}" in out
    code, out, _ = run_cli("verify", doctored, "--json", capsys=capsys)
    divergence = json.loads(out)["results"][0]["divergence"]
    assert (divergence["decision_index"], divergence["expected"], divergence["got"]) == (2, fake_leaf, real.node_id)
    assert divergence["expected_belief"] == pytest.approx(dict(real.belief))
    assert divergence["got_belief"] == pytest.approx(dict(real.belief))


@pytest.mark.ros
def test_verify_rebuilds_the_maps_from_the_recorded_grids_and_detects_other_maps(
        recorded: Recorded, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Every recorded goal names the digest of the maps its decision used; verify rebuilds them from the
    recorded map messages (same digest: the bag verifies), and a goal naming other maps diverges."""
    digests = {g.map_digest for g in recorded.goals.values()}
    assert len(digests) == 1 and None not in digests
    contents = storage.read_bag(recorded.bag)
    real = recorded.goals[1]
    fake = replace(real, map_digest="0" * 64)

    def doctor(item: storage.BagMessage) -> storage.BagMessage:
        if item.topic == topics.LEAF_GOAL.resolved() and messages.decode(item.text()) == real:
            return item.with_text(messages.encode(fake))
        return item

    doctored = storage.write_bag(tmp_path / "other_maps", [doctor(m) for m in contents.messages])
    code, out, _ = run_cli("verify", doctored, capsys=capsys)
    assert code == 1, out
    assert "DIVERGENCE at decision 1" in out and "<map 000000000000>" in out and f"<map {real.map_digest[:12]}>" in out


# -- (3) play into a live planner ----------------------------------------------------------------------


def _player_bound_s(recorded: Recorded) -> float:
    """Longest a lock-step player of ``recorded`` may take (s): start-up and discovery, the recorded
    span at rate 1, the request's delivery, and a full lock-step wait for its acknowledgement and for
    each goal."""
    from prophec_sim.bags.ros_nodes import DEFAULT_DELIVERY_TIMEOUT_S, DEFAULT_LOCKSTEP_TIMEOUT_S

    pauses = len(recorded.goals) + 1
    return (PLAYER_TIMEOUT_S + storage.read_bag(recorded.bag).duration_s + DEFAULT_DELIVERY_TIMEOUT_S
            + pauses * DEFAULT_LOCKSTEP_TIMEOUT_S)


def _play_into_live_planner(recorded: Recorded, tmp_path: Path, *play_args: str,
                            namespace: str = topics.ROOT_NAMESPACE) -> str:
    """Play the recorded inputs lock-step into a live planner (in ``namespace``); the player's output
    once it matched."""
    configure_ros_environment()
    group = ProcessGroup(tmp_path / "logs")
    probe = Probe("probe_play", namespace=namespace)
    episode_id = recorded.request.episode_id
    try:
        planner = group.start(PLANNER, "planner", namespace=namespace)
        request_topic = topics.SEARCH_REQUEST.resolved(namespace)
        # Up (active, start-up loads done: a decision queued behind a model load would outlast the
        # player's lock-step wait) and subscribed to the requests.
        assert probe.spin_until(lambda: probe.node.count_subscribers(request_topic) >= 1 and not planner.starting,
                                STARTUP_TIMEOUT_S), planner.output()
        argv = [sys.executable, "-m", "prophec_sim.bags.cli", "play", str(recorded.bag), "--topics", *PLAYED_INPUTS,
                "--lockstep", "--wait-subscribers", "1", "--linger", "0.5", *play_args]
        player = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            # The player's exit, then the status its last input causes: the player keeps the recorded
            # spacing (a bag recorded on a loaded host spans long) and pauses for each live goal.
            assert probe.spin_until(lambda: player.poll() is not None, _player_bound_s(recorded)), planner.output()
            output, _ = player.communicate(timeout=PLAYER_TIMEOUT_S)
            status = probe.wait_for_episode(episode_id, EPISODE_TIMEOUT_S)
        finally:
            if player.poll() is None:
                player.kill()
                player.wait()
        assert player.returncode == 0, output + planner.output()[-3000:]
        assert status is not None and status.state is EpisodeState.FOUND, output + planner.output()[-3000:]
        live = distinct_by_index(probe.of(topics.LEAF_GOAL, messages.LeafGoal, episode_id))
        assert [live[i].node_id for i in sorted(live)] == [recorded.goals[i].node_id for i in sorted(recorded.goals)]
        differing = {i: (live[i].first_actions, recorded.goals[i].first_actions) for i in live
                     if live[i].first_actions != recorded.goals[i].first_actions}
        assert not differing, f"first actions (live, recorded) differ: {differing}\n{output}"
        assert f"{len(recorded.goals)} of {len(recorded.goals)} recorded goals matched" in output
        assert "playing on with the recorded timing" not in output, output  # lock-step held to the end
        assert status.decisions == recorded.status.decisions
        return output
    finally:
        probe.close()
        group.close()


@pytest.mark.ros
def test_played_inputs_drive_a_live_planner_to_the_same_decisions(recorded: Recorded, tmp_path: Path) -> None:
    print("\n" + _play_into_live_planner(recorded, tmp_path))


#: Playback speed-up that makes every recorded scene-graph delta due before the live planner's goal
#: that caused it (the recorded episode ran with a zero-delay executor, a few ms per decision).
RACE_RATE = 200.0


@pytest.mark.ros
def test_lockstep_holds_every_input_a_recorded_goal_caused(recorded: Recorded, tmp_path: Path) -> None:
    """The fresh-clone race made certain: at a high rate each delta is due before its live goal. Lock-step
    must hold the delta (not only the observation) until the live planner published that goal. The
    player's default lock-step limit: one decision may take the planner's ``map_announce_wait_s`` (a
    replay plays no MapInfo) plus ``max_planning_s``, 7 s by default before any load."""
    _play_into_live_planner(recorded, tmp_path, "--rate", str(RACE_RATE))


def test_lockstep_gates_follow_the_recorded_causal_order() -> None:
    """Every played message waits for the last recorded goal before it (the goal that caused it).
    Bags hold resolved names (``/prophec/...``)."""
    def goal(k: int) -> str:
        return messages.encode(messages.LeafGoal(
            episode_id="e", decision_index=k, node_id=f"leaf{k}", position=(0.0, 0.0), method=METHOD,
            belief={f"leaf{k}": 1.0}))

    timeline = [(topics.SEARCH_REQUEST.resolved(), "request"), (topics.SCENE_GRAPH.resolved(), "snapshot"),
                (topics.LEAF_GOAL.resolved(), goal(0)), (topics.SCENE_GRAPH.resolved(), "delta 1"),
                (topics.OBSERVATION.resolved(), "obs 0"), (topics.LEAF_GOAL.resolved(), goal(1)),
                (topics.LEAF_GOAL.resolved(), goal(1)), (topics.SCENE_GRAPH.resolved(), "delta 2")]
    items = [storage.BagMessage(name, topics.STRING, 1_000 * (i + 1), storage.string_cdr(text)) for i, (name, text) in
             enumerate(timeline)]
    played = [m for m in items if m.topic != topics.LEAF_GOAL.resolved()]
    gates = playback.lockstep_gates(playback.play_schedule(played), items)
    assert gates == [None, None, ("e", 0), ("e", 0), ("e", 1)]


def test_lockstep_gates_follow_what_a_message_names_when_the_recorder_stamped_a_burst_out_of_order() -> None:
    """A recorder that fell behind stamped goal 1 and its observation before the delta and observation
    of check 0 (which goal 1 needs). Each message that names its cause waits for that goal, and the
    played order never puts a message held for goal 1 before one that goal 1 needs."""
    def encoded(message: messages.Message) -> str:
        return messages.encode(message)

    def goal(k: int) -> str:
        return encoded(messages.LeafGoal(episode_id="e", decision_index=k, node_id=f"leaf{k}", position=(0.0, 0.0),
                                         method=METHOD, belief={f"leaf{k}": 1.0}))

    def delta(seq: int) -> str:
        return encoded(messages.SceneGraphUpdate(kind=messages.UpdateKind.DELTA, seq=seq, house_id="h", episode_id="e"))

    def observation(k: int, seq: int, reached: bool = True) -> str:
        return encoded(messages.Observation(episode_id="e", decision_index=k, node_reached=f"leaf{k}", reached=reached, found=False,
                                            graph_seq=seq, reason="" if reached else "unreachable: wall"))

    timeline = [(topics.SEARCH_REQUEST.resolved(), "request"), (topics.SCENE_GRAPH.resolved(), "snapshot"),
                (topics.LEAF_GOAL.resolved(), goal(0)), (topics.LEAF_GOAL.resolved(), goal(1)),
                (topics.OBSERVATION.resolved(), observation(1, 1, reached=False)),  # goal 1 unreachable: version 1
                (topics.SCENE_GRAPH.resolved(), delta(1)), (topics.OBSERVATION.resolved(), observation(0, 1)),
                (topics.LEAF_GOAL.resolved(), goal(2)), (topics.SCENE_GRAPH.resolved(), delta(2)),
                (topics.OBSERVATION.resolved(), observation(2, 2))]
    items = [storage.BagMessage(name, topics.STRING, 1_000 * (i + 1), storage.string_cdr(text)) for i, (name, text) in
             enumerate(timeline)]
    played = [m for m in items if m.topic != topics.LEAF_GOAL.resolved()]
    schedule = playback.play_schedule(played)
    gates = playback.lockstep_gates(schedule, items)
    # delta 1 was produced by check 0 (the unreached goal 1 only repeats its version), not by goal 1
    assert gates == [None, None, ("e", 1), ("e", 0), ("e", 0), ("e", 2), ("e", 2)]
    plan = playback.lockstep_plan(schedule, items)
    order = [(item.message.text(), gate) for item, gate in plan]
    assert order == [("request", None), ("snapshot", None), (delta(1), ("e", 0)), (observation(0, 1), ("e", 0)),
                     (observation(1, 1, reached=False), ("e", 1)), (delta(2), ("e", 2)), (observation(2, 2), ("e", 2))]


def test_play_schedule_keeps_spacing_rate_and_offset() -> None:
    items = [storage.BagMessage("/t", topics.STRING, t, b"") for t in (5_000_000_000, 5_500_000_000, 7_000_000_000)]
    assert [s.at_s for s in playback.play_schedule(items)] == pytest.approx([0.0, 0.5, 2.0])
    assert [s.at_s for s in playback.play_schedule(items, rate=2.0)] == pytest.approx([0.0, 0.25, 1.0])
    assert [s.at_s for s in playback.play_schedule(items, start_offset_s=0.4)] == pytest.approx([0.0, 1.5])
    assert playback.play_schedule(items, start_offset_s=3.0) == []
    with pytest.raises(storage.BagError, match="--rate"):
        playback.play_schedule(items, rate=0.0)


# -- (4) bad input ---------------------------------------------------------------------------------------


def _one_line_error(code: int, err: str, *words: str) -> None:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for word in words:
        assert word in lines[0], lines[0]


def test_missing_and_non_bag_paths_are_rejected(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("hello\n", encoding="utf-8")
    fake = tmp_path / "fake.mcap"
    fake.write_text("not really", encoding="utf-8")
    empty = tmp_path / "empty"
    empty.mkdir()
    other = tmp_path / "other"
    other.mkdir()
    (other / "readme.md").write_text("x", encoding="utf-8")
    for command in ("info", "verify", "play"):
        _one_line_error(*run_cli(command, tmp_path / "nope", capsys=capsys)[::2], "no such file or folder")
        _one_line_error(*run_cli(command, text, capsys=capsys)[::2], "notes.txt", "not a rosbag2 bag")
        _one_line_error(*run_cli(command, fake, capsys=capsys)[::2], "no MCAP magic")
        _one_line_error(*run_cli(command, empty, capsys=capsys)[::2], "empty folder")
        _one_line_error(*run_cli(command, other, capsys=capsys)[::2], "no metadata.yaml and no .mcap file")
    with pytest.raises(storage.NotABag):
        storage.read_bag(empty)
    assert issubclass(storage.TruncatedBag, storage.BagError) and issubclass(storage.MissingTopics, storage.BagError)


def test_bag_without_the_expected_topics(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    chatter = storage.write_bag(tmp_path / "chatter", [storage.BagMessage("/chatter", topics.STRING, 1, storage.string_cdr("hi"))])
    _one_line_error(*run_cli("info", chatter, capsys=capsys)[::2], "none of the prophec topics", "/chatter")
    _one_line_error(*run_cli("verify", chatter, capsys=capsys)[::2], "no messages on /prophec/search_request")
    garbage = storage.write_bag(tmp_path / "garbage", [
        storage.BagMessage(topics.SEARCH_REQUEST.resolved(), topics.STRING, 1, storage.string_cdr("{not json")),
        storage.BagMessage(topics.SCENE_GRAPH.resolved(), topics.STRING, 2, storage.string_cdr("[]")),
        storage.BagMessage(topics.LEAF_GOAL.resolved(), topics.STRING, 3, storage.string_cdr("{}")),
    ])
    _one_line_error(*run_cli("verify", garbage, capsys=capsys)[::2], "no decodable search request")
    code, out, _ = run_cli("info", garbage, "--json", capsys=capsys)
    assert code == 0 and json.loads(out)["undecodable"] == {t: 1 for t in (topics.SEARCH_REQUEST.resolved(),
                                                                            topics.SCENE_GRAPH.resolved(),
                                                                            topics.LEAF_GOAL.resolved())}
    _one_line_error(*run_cli("play", chatter, "--topics", "/prophec/leaf_goal", capsys=capsys)[::2], "not in the bag")
    _one_line_error(*run_cli("verify", chatter, "--set", "bogus=1", capsys=capsys)[::2], "--set 'bogus=1'")
    _one_line_error(*run_cli("record", chatter, capsys=capsys)[::2], "exists already")
    _one_line_error(*run_cli("record", tmp_path / "new", "--topics", "/nope", capsys=capsys)[::2], "unknown topic")


def _run_into_closed_pipe(*argv: str) -> subprocess.CompletedProcess[str]:
    """Run ``prophec_bag argv`` with a stdout whose reader closed before the first line (``| head -0``)."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone: every write to the pipe fails with EPIPE
    try:
        return subprocess.run([sys.executable, "-m", "prophec_sim.bags.cli", *argv], stdout=write_end,
                              stderr=subprocess.PIPE, text=True, timeout=PLAYER_TIMEOUT_S, check=False)
    finally:
        os.close(write_end)


def _status_bag(path: Path) -> Path:
    status = messages.EpisodeStatus(episode_id="e0", state=EpisodeState.SEARCHING)
    return storage.write_bag(path, [storage.BagMessage(topics.EPISODE_STATUS.resolved(), topics.STRING, 1,
                                                       storage.string_cdr(messages.encode(status)))])


@pytest.mark.parametrize("json_flag", [(), ("--json",)], ids=["text", "json"])
def test_info_into_a_closed_pipe_stops_quietly(tmp_path: Path, json_flag: tuple[str, ...]) -> None:
    result = _run_into_closed_pipe("info", str(_status_bag(tmp_path / "bag")), *json_flag)
    assert (result.returncode, result.stderr) == (bag_cli.EXIT_BROKEN_PIPE, ""), result.stderr


def test_info_into_a_reader_that_closes_early_stops_quietly(tmp_path: Path) -> None:
    """``prophec_bag info BAG | head -n 1`` through a real shell pipeline: no traceback either way."""
    bag = _status_bag(tmp_path / "bag")
    info = subprocess.Popen([sys.executable, "-m", "prophec_sim.bags.cli", "info", str(bag)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    head = subprocess.Popen(["head", "-n", "1"], stdin=info.stdout, stdout=subprocess.PIPE, text=True)
    assert info.stdout is not None
    info.stdout.close()  # as a shell does: only head holds the pipe's read end
    try:
        out, _ = head.communicate(timeout=PLAYER_TIMEOUT_S)
        _, err = info.communicate(timeout=PLAYER_TIMEOUT_S)
    finally:
        for process in (info, head):
            if process.poll() is None:
                process.kill()
                process.wait()
    assert head.returncode == 0 and info.returncode in (0, bag_cli.EXIT_BROKEN_PIPE) and err == b"", err
    assert out.count("\n") == 1


@pytest.mark.ros
def test_verify_into_a_closed_pipe_stops_quietly(recorded: Recorded) -> None:
    for argv in (("verify", str(recorded.bag)), ("verify", str(recorded.bag), "--json")):
        result = _run_into_closed_pipe(*argv)
        assert (result.returncode, result.stderr) == (bag_cli.EXIT_BROKEN_PIPE, ""), result.stderr


@pytest.mark.ros
def test_record_into_a_closed_pipe_stops_quietly(tmp_path: Path) -> None:
    """The recorder's first line already fails: it ends quietly before creating the bag."""
    result = _run_into_closed_pipe("record", str(tmp_path / "bag"), "--duration", "1")
    assert (result.returncode, result.stderr) == (bag_cli.EXIT_BROKEN_PIPE, ""), result.stderr
    assert not (tmp_path / "bag").exists()


@pytest.mark.ros
def test_truncated_bags(recorded: Recorded, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    half = tmp_path / "half"
    shutil.copytree(recorded.bag, half)
    mcap = half / "bag-1_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 3 // 5])
    contents = storage.read_bag(half)
    total = len(storage.read_bag(recorded.bag).messages)
    assert not contents.complete and 0 < len(contents.messages) < total
    assert f"recovered {len(contents.messages)} messages up to t=" in contents.recovery_note
    assert "truncated chunk" in contents.recovery_note
    code, out, _ = run_cli("info", half, capsys=capsys)
    assert code == 0 and "RECOVERED" in out and "recovery:" in out
    print(f"\n60% of the bag: {contents.recovery_note} (the whole bag has {total})")
    mcap.write_bytes(data[:20])
    _one_line_error(*run_cli("info", half, capsys=capsys)[::2], "no complete chunk", "nothing to recover")
    mcap.write_bytes(data[:5])
    _one_line_error(*run_cli("verify", half, capsys=capsys)[::2], "too short to be an MCAP file")


# -- recorder stop paths and the demo's --record ---------------------------------------------------------


@pytest.mark.ros
def test_recorder_stops_cleanly_on_sigterm_and_after_its_duration(tmp_path: Path) -> None:
    from prophec_sim.bags.readiness import wait_recorder
    from prophec_sim.bags.ros_nodes import recorder_process

    configure_ros_environment()
    group = ProcessGroup(tmp_path / "logs")
    try:
        by_signal = recorder_process(tmp_path / "sigterm", tmp_path / "logs" / "sigterm.log").start()
        timed = recorder_process(tmp_path / "timed", tmp_path / "logs" / "timed.log", ["map", "leaf_goal"],
                                 duration_s=1.0).start()
        group.nodes += [by_signal, timed]
        state = wait_recorder(by_signal, [])
        assert state.pid == by_signal.process.pid and state.bag == str(tmp_path / "sigterm")
        assert set(state.matched) == {t.resolved() for t in topics.ALL_TOPICS}
        assert by_signal.stop(signal.SIGTERM) == 0, by_signal.output()
        assert timed.wait(STARTUP_TIMEOUT_S) == 0, timed.output()
    finally:
        group.close()
    assert "stopped by signal SIGTERM" in by_signal.output() and "stopped by duration reached" in timed.output()
    for bag, count in (("sigterm", len(topics.ALL_TOPICS)), ("timed", 2)):
        contents = storage.read_bag(tmp_path / bag)
        assert contents.complete and len(contents.topic_types) == count and contents.messages == ()


@pytest.mark.ros
def test_recorder_ready_file_follows_the_publishers_it_hears(tmp_path: Path) -> None:
    """The ready file counts the publishers the recorder matched: 0 before a node publishes, 1 after."""
    from prophec_sim.bags.readiness import RecorderNotReady, read_ready, wait_recorder
    from prophec_sim.bags.ros_nodes import recorder_process

    configure_ros_environment()
    group = ProcessGroup(tmp_path / "logs")
    probe = Probe("probe_ready")
    goal = topics.LEAF_GOAL.resolved()
    try:
        recorder = recorder_process(tmp_path / "bag", tmp_path / "logs" / "rec.log", ["leaf_goal", "map"]).start()
        group.nodes.append(recorder)
        assert wait_recorder(recorder, []).matched == {goal: 0, topics.MAP.resolved(): 0}
        with pytest.raises(RecorderNotReady, match=f"^no node publishes {goal} yet"):
            wait_recorder(recorder, [goal], match_timeout_s=NO_PUBLISHER_WAIT_S)
        with pytest.raises(RecorderNotReady, match="^the bag recorder does not record /prophec/arrival"):
            wait_recorder(recorder, [topics.ARRIVAL.resolved()])
        probe.publisher(topics.LEAF_GOAL)
        assert wait_recorder(recorder, [goal]).matched[goal] == 1
        assert read_ready(recorder.ready_file).matched[goal] == 1
    finally:
        probe.close()
        group.close()


#: How long a failure-path wait lasts (s): nothing can arrive, so any short bound gives the same answer.
NO_PUBLISHER_WAIT_S = 1.0


def test_recorder_that_never_starts_or_exits_early_is_named_plainly(tmp_path: Path) -> None:
    from prophec_sim.bags.readiness import RecorderNotReady, wait_recorder
    from prophec_sim.bags.ros_nodes import CommandProcess, recorder_process

    (tmp_path / "exists").mkdir()
    failing = recorder_process(tmp_path / "exists", tmp_path / "failing.log").start()
    try:
        with pytest.raises(RecorderNotReady, match="^the bag recorder exited with code 2 before it was ready$"):
            wait_recorder(failing, [])
    finally:
        failing.kill()
    silent = CommandProcess("silent", tmp_path / "silent.log", ready_file=tmp_path / "never.json",
                            argv=["sleep", "infinity"])  # runs, never writes its ready file
    silent.start()
    try:
        with pytest.raises(RecorderNotReady, match=f"^the bag recorder did not start within {NO_PUBLISHER_WAIT_S:.0f} s$"):
            wait_recorder(silent, [], start_timeout_s=NO_PUBLISHER_WAIT_S)
    finally:
        silent.kill()


@pytest.mark.ros
def test_demo_records_its_episode(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "demo.bag"
    result = subprocess.run(
        [sys.executable, "-m", "prophec_sim.nodes.demo", "--method", "greedy_domain", "--out-dir", str(tmp_path / "demo"),
         "--record", str(bag)], capture_output=True, text=True, timeout=PLAYER_TIMEOUT_S,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    record = json.loads((tmp_path / "demo" / "result.json").read_text())
    assert record["node_exit_codes"]["bag_recorder-0"] == 0
    code, out, err = run_cli("info", bag, "--json", capsys=capsys)
    assert code == 0, err
    (episode,) = json.loads(out)["episodes"]
    assert episode["episode_id"] == record["episode_id"] and episode["outcome"] == record["outcome"] == "found"
    assert episode["goals"] == [step["leaf"] for step in record["steps"]]
    code, out, err = run_cli("verify", bag, capsys=capsys)
    assert code == 0 and "outcome found matches" in out, out + err


# -- (5) SIGKILLed recorder --------------------------------------------------------------------------------


@pytest.mark.ros
def test_sigkilled_recorder_bag_is_recovered(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = record_episode(tmp_path, "killed-1", speed_mps=KILL_SPEED_MPS, kill_after_goal=2)
    assert run.status.state is EpisodeState.FOUND
    assert not (run.bag / "metadata.yaml").exists()  # the recorder never closed the bag
    # What `ros2 bag reindex` does first: find the storage files by rosbag2's name pattern; the file a
    # kill left still names its distro (metadata record written at open) and its channels' type hashes.
    (storage_file,) = rosbag2_mcap.reindex_files(run.bag)
    records, channels = rosbag2_mcap.storage_facts(storage_file)
    assert records and "ros_distro: jazzy" in records[0].splitlines()
    assert channels[topics.LEAF_GOAL.resolved()]["topic_type_hash"].startswith("RIHS01_")
    contents = storage.read_bag(run.bag)
    assert not contents.complete
    assert f"recovered {len(contents.messages)} messages up to t=" in contents.recovery_note
    grouped = episodes.episodes_of(contents)
    (episode,) = grouped.episodes
    assert episode.request == run.request and episode.terminal is None
    assert 2 <= episode.decisions < len(run.goals) + 1
    assert all(episode.goals[i] == run.goals[i] for i in episode.goals)
    code, out, _ = run_cli("info", run.bag, capsys=capsys)
    assert code == 0 and "RECOVERED" in out and "unfinished" in out
    code, out, err = run_cli("verify", run.bag, capsys=capsys)
    assert code == 0, out + err
    assert f"{episode.decisions - 1} decisions match the bag; outcome unfinished" in out or \
        f"{episode.decisions} decisions match the bag; outcome unfinished" in out, out
    print(f"\nSIGKILL after goal 2: {contents.recovery_note}; {episode.decisions} of {len(run.goals)} goals, "
          f"{len(contents.messages)} messages, {sum(p.stat().st_size for p in run.bag.iterdir()) / 1024:.1f} KiB")
    # `prophec_bag reindex` turns it into a complete bag that rosbags and mcap's seeking reader open.
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    code, out, err = run_cli("reindex", run.bag, capsys=capsys)
    assert code == 0 and f"rewrote {len(contents.messages)} messages" in out, out + err
    flushed = [(m.topic, m.log_time_ns, m.data) for m in contents.messages]  # what the kill left on disk
    with Reader(run.bag) as reader:
        assert reader.message_count == len(flushed)
        assert {c.topic for c in reader.connections} == {t.resolved() for t in topics.ALL_TOPICS}
        from_rosbags = sorted((c.topic, t, bytes(raw)) for c, t, raw in reader.messages())
    with (run.bag / "killed-1_0.mcap").open("rb") as handle:
        seeking = make_reader(handle, validate_crcs=True)
        assert seeking.get_summary().statistics.message_count == len(flushed)
        from_mcap = sorted((ch.topic, m.log_time, bytes(m.data)) for _, ch, m in seeking.iter_messages())
    assert from_rosbags == from_mcap == sorted(flushed)
    reindexed = storage.read_bag(run.bag)
    assert reindexed.complete and episodes.episodes_of(reindexed).episodes[0].goals == episode.goals
    print(out)
