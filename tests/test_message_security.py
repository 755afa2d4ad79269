"""Message security over real DDS: every node with ``secure:=true`` signs what it sends and verifies what
it receives (``prophec_msgs_py.ros.message_security``).

One secured suite per module (keystore made by ``prophec_security``'s library, recorder, sim, planner,
executor, a signed client probe): a genuine episode runs to its end and its bag verifies, envelopes and
decisions. Then four kinds of participant each publish a forged goal, map (MapInfo), observation,
snapshot and request: one with no certificate, one whose certificate comes from another CA, one with
a certificate of the keystore but no permission for the topic (the executor's enclave), and one that
replays recorded genuine messages. Each forged message is sent alone and every node that subscribes
to its topic must report it, naming the reason; the nodes' tallies show 0 of them accepted. The map
is its MapInfo (the signed announcement of a grid's digest) and a forged grid, which the executor
rejects as announced by no authentic MapInfo. Last, ``prophec_search --secure`` runs an episode on
the same suite.
"""

from __future__ import annotations

import json
import secrets
import signal
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from ros_harness import EXECUTOR, NODE_TOPICS, PLANNER, SIM, Probe, ProcessGroup, configure_ros_environment, distinct_by_index

from prophec_msgs_py import messages, topics
from prophec_msgs_py.cli_errors import EXIT_FOUND, EXIT_NOT_FOUND
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.ros.adapter import grid_to_msg
from prophec_msgs_py.ros.message_security import parse_tally
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario
from prophec_msgs_py.security import keystore
from prophec_msgs_py.security.envelope import SigningKey
from prophec_msgs_py.security.errors import RejectReason
from prophec_msgs_py.security.node_security import SecurityConfig
from prophec_sim.bags import cli as bag_cli
from prophec_sim.bags import envelopes, episodes, storage

HOUSE_SEED = 7
TARGET = "book"
START_ROOM = "living_room0"
#: The probe's node name; its enclave is /prophec/<name>, a client.
PROBE_NODE = "secure_probe"
#: Node start-up + discovery bound, one episode's bound, and how long a report may take (s).
STARTUP_TIMEOUT_S = 30.0
EPISODE_TIMEOUT_S = 60.0
REPORT_TIMEOUT_S = 10.0
#: Bound on the client process: its start, discovery and one episode (s).
CLIENT_TIMEOUT_S = 120.0
#: Subscribers of the search request before it is sent: sim, planner, executor, recorder.
REQUEST_SUBSCRIBERS = 4

#: The forged messages' topics, and the suite nodes that subscribe to each.
FORGED_TOPICS: dict[str, tuple[topics.TopicSpec, tuple[str, ...]]] = {
    "goal": (topics.LEAF_GOAL, (topics.SIM_NODE, topics.EXECUTOR_NODE)),  # the sim checks arrivals at goals
    "map": (topics.MAP_INFO, (topics.PLANNER_NODE, topics.EXECUTOR_NODE)),
    "observation": (topics.OBSERVATION, (topics.PLANNER_NODE, topics.EXECUTOR_NODE)),
    "snapshot": (topics.SCENE_GRAPH, (topics.PLANNER_NODE, topics.EXECUTOR_NODE)),
    "request": (topics.SEARCH_REQUEST, (topics.SIM_NODE, topics.PLANNER_NODE, topics.EXECUTOR_NODE)),
}
#: The participant kinds and the reason every receiver must name.
PARTICIPANTS: dict[str, RejectReason] = {
    "no certificate": RejectReason.UNCERTIFIED,
    "certificate of another CA": RejectReason.FOREIGN_CA,
    "no permission for the topic": RejectReason.NOT_PERMITTED,
    "replay of a genuine message": RejectReason.REPLAYED,
}
#: The forged floor plan: an empty grid no sim announces (cells, m per cell).
FORGED_GRID_CELLS = (8, 8)
FORGED_GRID_RESOLUTION_M = 0.1
#: The genuine enclave whose certificate is valid but whose role (executor) may publish none of them.
UNPERMITTED_ENCLAVE = keystore.suite_enclave(topics.EXECUTOR_NODE)
#: Who signs each topic genuinely (the enclave a foreign CA's look-alike claims to be).
SENDERS = {"goal": topics.PLANNER_NODE, "map": topics.SIM_NODE, "observation": topics.SIM_NODE,
           "snapshot": topics.SIM_NODE, "request": PROBE_NODE}


@dataclass
class SecuredRun:
    root: Path
    foreign: Path
    bag: Path
    group: ProcessGroup
    probe: Probe
    request: messages.SearchRequest
    status: messages.EpisodeStatus
    recorder_code: int | None


def _keystores(base: Path) -> tuple[Path, Path]:
    """The suite's keystore (suite enclaves + the probe, a client) and another CA's look-alike."""
    domain = keystore.domain_id_from_env()
    root, foreign = base / "keystore", base / "foreign_keystore"
    for store in (root, foreign):
        keystore.create_suite(store, domain_id=domain)
        enclave = keystore.suite_enclave(PROBE_NODE)
        keystore.create_enclave(store, enclave, domain)
        keystore.create_permissions(store, enclave, "client", node_name=PROBE_NODE, domain_id=domain)
    return root, foreign


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SecuredRun]:
    from prophec_sim.bags.readiness import wait_recorder
    from prophec_sim.bags.ros_nodes import start_recorder

    configure_ros_environment()
    base = tmp_path_factory.mktemp("secure")
    root, foreign = _keystores(base)
    secure = {"secure": True, "keystore": str(root)}
    group = ProcessGroup(base / "logs")
    probe = Probe(PROBE_NODE, security=SecurityConfig(secure=True, keystore=str(root)))
    bag = base / "secured-bag"
    try:
        recorder = start_recorder(group, bag)
        group.start(SIM, "sim", params={"house_seed": HOUSE_SEED, **secure})
        group.start(EXECUTOR, "executor", params={"speed_mps": 0.0, **secure})
        group.start(PLANNER, "planner", params=secure)
        wait_recorder(recorder, NODE_TOPICS)
        assert probe.wait_for_suite(REQUEST_SUBSCRIBERS, STARTUP_TIMEOUT_S), group.logs()
        request = messages.SearchRequest(
            episode_id="secure-1", target=TARGET, method=Method.PROPHEC_DOMAIN, scenario=Scenario.PARTIALLY_OBSERVED,
            start_room=START_ROOM, planner=PlannerConfig(seed=3))
        probe.publish(topics.SEARCH_REQUEST, request)
        status = probe.wait_for_episode(request.episode_id, EPISODE_TIMEOUT_S)
        assert status is not None, group.logs()
        assert episodes.wait_until_recorded(bag, request.episode_id, REPORT_TIMEOUT_S, keystore=root), recorder.output()
        code = recorder.stop(signal.SIGINT)
        yield SecuredRun(root, foreign, bag, group, probe, request, status, code)
    finally:
        probe.close()
        group.close()


def _auth_reports(probe: Probe, node: str) -> list[messages.ErrorReport]:
    return [r for r in probe.reports_of(node) if parse_tally(r.reason) is not None]


@pytest.mark.ros
def test_secured_episode_completes_and_its_bag_verifies(secured: SecuredRun,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert secured.status.state in (EpisodeState.FOUND, EpisodeState.EXHAUSTED), secured.status
    assert secured.recorder_code == 0
    goals = distinct_by_index(secured.probe.of(topics.LEAF_GOAL, messages.LeafGoal, secured.request.episode_id))
    assert len(goals) == secured.status.decisions > 0
    for node in (topics.SIM_NODE, topics.PLANNER_NODE, topics.EXECUTOR_NODE):
        assert _auth_reports(secured.probe, node) == [], secured.group.logs()
    assert secured.probe.rejections == []
    contents = storage.read_bag(secured.bag)
    assert envelopes.sealed_messages(contents) > 0  # the wire carried envelopes, not plain JSON
    with pytest.raises(storage.BagError, match="--keystore"):
        envelopes.require_plain(contents)

    code = bag_cli.main(["verify", str(secured.bag), "--keystore", str(secured.root), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0, report
    assert report["envelopes"]["rejected"] == []
    assert set(report["envelopes"]["verified"]) >= {keystore.suite_enclave(n) for n in (
        topics.SIM_NODE, topics.PLANNER_NODE, topics.EXECUTOR_NODE, PROBE_NODE)}
    assert [(r["episode_id"], r["ok"], r["outcome_matched"], r["decisions"]) for r in report["results"]] == [
        (secured.request.episode_id, True, True, secured.status.decisions)], report

    # One changed byte in one recorded goal's payload: verify names the bad signature and fails.
    tampered_bag = secured.bag.parent / "tampered-bag"
    items = list(contents.messages)
    at = next(i for i, m in enumerate(items) if m.topic == topics.LEAF_GOAL.resolved())
    items[at] = items[at].with_text(items[at].text().replace('"decision_index":0', '"decision_index":7'))
    storage.write_bag(tampered_bag, items)
    code = bag_cli.main(["verify", str(tampered_bag), "--keystore", str(secured.root), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 1
    assert [r["topic"] for r in report["envelopes"]["rejected"]] == [topics.LEAF_GOAL.resolved()]
    assert report["envelopes"]["rejected"][0]["reason"].startswith(RejectReason.BAD_SIGNATURE.value)


def _genuine(contents: storage.BagContents, topic: topics.TopicSpec, kind: str) -> str:
    """A recorded genuine envelope of ``topic`` (a snapshot for the snapshot, the map's MapInfo)."""
    for item in contents.on(topic.resolved()):
        text = item.text()
        if kind != "snapshot" or '"kind":"snapshot"' in text:
            return text
    raise AssertionError(f"no recorded {kind} on {topic.name}")


def _forged(kind: str, participant: str, genuine: str, run: SecuredRun) -> str:
    """The forged envelope ``participant`` sends as its ``kind`` message (a valid prophec payload)."""
    topic = FORGED_TOPICS[kind][0].resolved()
    if participant == "replay of a genuine message":
        return genuine
    header, payload = genuine.split("\n", 1)
    if kind == "request":  # a new episode: if accepted it would start one
        payload = messages.encode(replace(messages.decode(payload, messages.SearchRequest), episode_id="forged-1"))
    if participant == "certificate of another CA":
        key = SigningKey.load(run.foreign, keystore.suite_enclave(SENDERS[kind]))
        return key.writer(topic).seal(payload)
    if participant == "no permission for the topic":
        return SigningKey.load(run.root, UNPERMITTED_ENCLAVE).writer(topic).seal(payload)
    # no certificate: an envelope carrying none, under a fingerprint no receiver knows
    fields = json.loads(header)
    fields.update(cert=None, cert_sha256=secrets.token_hex(32), writer=secrets.token_hex(16))
    return json.dumps(fields, separators=(",", ":")) + "\n" + payload


@pytest.mark.ros
def test_forged_messages_are_rejected_and_reported_by_every_receiver(secured: SecuredRun) -> None:
    contents = storage.read_bag(secured.bag)
    probe = secured.probe
    forger = Probe("forger")  # a participant without security: it publishes whatever text it is given
    expected: dict[str, set[tuple[str, str]]] = {}
    try:
        for kind, (topic, receivers) in FORGED_TOPICS.items():
            assert forger.wait_for_subscribers(topic, len(receivers), STARTUP_TIMEOUT_S), secured.group.logs()
            genuine = _genuine(contents, topic, kind)
            for participant, reason in PARTICIPANTS.items():
                before = {node: len(_auth_reports(probe, node)) for node in receivers}
                forger.publish_text(topic, _forged(kind, participant, genuine, secured))
                for node in receivers:
                    expected.setdefault(node, set()).add((topic.name, reason.value))
                    reports = probe.spin_until(
                        lambda node=node: len(_auth_reports(probe, node)) > before[node] and _auth_reports(probe, node),
                        REPORT_TIMEOUT_S)
                    assert reports, f"{node} did not report the {kind} of the {participant}\n{secured.group.logs()}"
                    newest = reports[-1]
                    assert newest.topic == topic.name
                    assert f": {reason.value}: " in newest.reason, (participant, kind, newest.reason)
        # The floor plan itself is a plain nav_msgs/OccupancyGrid (RViz reads it): a forged grid is
        # never driven on because no authentic MapInfo announces its digest, and the executor says so.
        forger.publisher(topics.MAP).publish(grid_to_msg(OccupancyGrid(np.zeros(FORGED_GRID_CELLS, dtype=bool),
                                                                       FORGED_GRID_RESOLUTION_M)))
        unclaimed = probe.wait_for_report(topics.EXECUTOR_NODE, lambda r: r.reason.startswith("map rejected"),
                                          REPORT_TIMEOUT_S)
        assert any(r.reason.startswith("map rejected") and r.topic == topics.MAP.name for r in unclaimed), unclaimed
    finally:
        forger.close()
    sent = len(PARTICIPANTS)
    for node, pairs in expected.items():
        reports = _auth_reports(probe, node)
        assert {(r.topic, r.reason.split(": ", 2)[1]) for r in reports} == pairs
        tallies = [parse_tally(r.reason) for r in reports]
        assert [t.rejected for t in tallies] == list(range(1, len(reports) + 1))  # each forged message once
        assert len(reports) == sent * sum(node in receivers for _, receivers in FORGED_TOPICS.values())
        # 0 of them accepted: the node accepted nothing between its first and its last rejection
        assert tallies[0].accepted == tallies[-1].accepted, (node, tallies)
    forged_statuses = probe.of(topics.EPISODE_STATUS, messages.EpisodeStatus, "forged-1")
    assert forged_statuses == []  # no forged request started an episode


@pytest.mark.ros
def test_a_signed_prophec_search_client_runs_an_episode_on_the_secured_suite(secured: SecuredRun) -> None:
    """``prophec_search --secure``: its request is verified by every node, and it follows the signed
    goals, observations and statuses to the end."""
    result = subprocess.run(
        [sys.executable, "-m", "prophec_sim.nodes.search_client", "--target", TARGET, "--start-room", START_ROOM,
         "--episode-id", "secure-client", "--secure", "--keystore", str(secured.root),
         "--timeout-s", str(EPISODE_TIMEOUT_S), "--discovery-timeout-s", str(STARTUP_TIMEOUT_S)],
        capture_output=True, text=True, timeout=CLIENT_TIMEOUT_S)
    assert result.returncode in (EXIT_FOUND, EXIT_NOT_FOUND), result.stdout + result.stderr
    status = secured.probe.spin_until(lambda: secured.probe.terminal_status("secure-client"), REPORT_TIMEOUT_S)
    assert status is not None and status.state in (EpisodeState.FOUND, EpisodeState.EXHAUSTED), result.stdout
    assert (result.returncode == EXIT_FOUND) == (status.state is EpisodeState.FOUND)
    assert status.summary() in result.stdout
    assert "rejected message" not in result.stderr
