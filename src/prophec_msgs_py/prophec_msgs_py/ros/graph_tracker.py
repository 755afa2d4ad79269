"""The episode's observed scene graph on a ROS node, and which household_sims are on the domain.

``GraphTracker`` rebuilds the graph from /prophec/scene_graph updates (buffering other episodes',
detecting gaps and changed versions) and binds the episode to the sim instance of its first update
(``prophec_msgs_py.sim_identity``); ``SimPresence`` follows the sims' ``MapInfo`` writers (a
liveliness lease tells a live second sim from a restarted one). Used by the planner and executor.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable

from rclpy.event_handler import QoSLivelinessChangedInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from std_msgs.msg import String

from prophec_msgs_py import messages
from prophec_msgs_py.messages.update_header import UpdateHeader, peek_header
from prophec_msgs_py.ros.adapter import (
    DEFAULT_SNAPSHOT_WAIT_S,
    Backlog,
    ErrorReporter,
    clock_s,
    make_publisher,
    make_subscription,
    string_msg,
)
from prophec_msgs_py.scene_graph import SceneGraph
from prophec_msgs_py.sim_identity import MAX_KNOWN_MAPS, Source, foreign_reason
from prophec_msgs_py.topics import MAP_INFO, SCENE_GRAPH, SNAPSHOT_REQUEST

#: Default graph versions a snapshot may be ahead of the held version (the initial graph, seq 0,
#: before any). Why 20: the sim adds one version per reached check, and a receiver falls behind only
#: by the deltas a lossy link dropped in a row; a snapshot far ahead of that is not the sim's.
DEFAULT_MAX_SEQ_GAP = 20
#: Largest ``max_seq_gap`` accepted (versions): one per decision of the longest episode allowed.
MAX_SEQ_GAP_LIMIT = 10_000


class SimPresence:
    """The ``MapInfo`` of every sim instance heard (bounded) and how many sims are alive now.

    ``on_info`` lets the executor match floor plans to their announcement.
    """

    def __init__(self, node: Node, reporter: ErrorReporter,
                 on_info: Callable[[messages.MapInfo], None] | None = None) -> None:
        self._reporter = reporter
        self._on_info = on_info
        self.infos: OrderedDict[str, messages.MapInfo] = OrderedDict()
        self.alive = 0
        #: How many times a sim went away (a restart shows as a loss before its successor speaks).
        self.losses = 0
        make_subscription(node, MAP_INFO, self._on_message,
                          event_callbacks=SubscriptionEventCallbacks(liveliness=self._on_liveliness))

    def _on_liveliness(self, info: QoSLivelinessChangedInfo) -> None:
        if info.alive_count_change < 0 or info.not_alive_count_change > 0:
            self.losses += 1  # a sim went away (shut down, or killed: its lease expired)
        self.alive = int(info.alive_count)

    def _on_message(self, msg: String) -> None:
        info = self._reporter.decode(MAP_INFO.name, msg.data, messages.MapInfo)
        if info is None:
            return
        self.infos[info.sim_instance] = info
        self.infos.move_to_end(info.sim_instance)
        while len(self.infos) > MAX_KNOWN_MAPS:
            self.infos.popitem(last=False)
        if self._on_info is not None:
            self._on_info(info)

    def second_sim(self, losses_before: int) -> bool:
        """Whether another sim's message means a second sim: no sim went away since ``losses_before``
        (a restart loses the old sim first: its lease of ``SIM_LIVELINESS_LEASE_S`` is shorter than a
        sim's start-up), or more than one is alive now."""
        return self.losses == losses_before or self.alive > 1


class GraphTracker:
    """The observed graph of the current episode, rebuilt from /prophec/scene_graph updates.

    Why the buffer: a (re)started node receives the latched topics in no particular order, so
    scene-graph history may arrive before the search request that names the episode. Updates of
    other episodes are kept (bounded) and replayed in arrival order when ``reset`` selects their
    episode. A sequence gap or malformed update is reported (state unchanged) and a snapshot is
    requested from the sim.

    Why the versions: ``seq`` names a *version* of the episode's observed graph (0 = the initial
    graph, + 1 per reached check; a snapshot carries the current version's seq), so the same seq
    must always mean the same graph. A restarted sim has lost its latched history (TRANSIENT_LOCAL
    samples live in their writer) and republishes it from a rebuilt world; every version this
    tracker already holds is compared with the republished one. Equal: a duplicate, ignored (the
    graph never steps back to an older version). Different (another house, another start room):
    a ``conflict`` is reported and kept, the held graph stays, and the planner fails the episode
    with that reason instead of planning on a world that changed under it.

    Why other episodes' updates stay unparsed: a flood of large valid snapshots of an episode this
    node does not run (fifty of 4 MiB each) would otherwise be parsed one by one, in order, before the
    next episode's own graph behind them, tens of seconds on a loaded machine. Their header is read
    from the payload's prefix (``messages.update_header``), the text is buffered, and it is parsed only
    when ``reset`` selects its episode. A buffered update that a newer snapshot of the same episode,
    sim instance and house supersedes (a lower seq; the same seq as a delta, or as the same text) is
    dropped unparsed (``superseded``): one sim process's seq names one version of its history, and its
    snapshot is that whole version. A buffered snapshot of the same seq with other contents stays, so
    the conflict is found when the episode starts.

    Why the gap bound: a snapshot always applies, so one stamped far ahead (``max_seq_gap`` versions
    beyond the held one, a forgery's seq + 1000) would make every later real delta look stale and
    stall the episode in silence. Such a snapshot is not applied: it is reported and a snapshot is
    asked for, which the sim answers with its current version (resync).
    """

    def __init__(self, node: Node, reporter: ErrorReporter, snapshot_wait_s: float = DEFAULT_SNAPSHOT_WAIT_S,
                 on_map_info: Callable[[messages.MapInfo], None] | None = None,
                 max_seq_gap: int = DEFAULT_MAX_SEQ_GAP) -> None:
        self._node = node
        #: Versions a snapshot may be ahead of the held one (a node parameter).
        self.max_seq_gap = max_seq_gap
        #: Snapshots not applied because they were too far ahead.
        self.far_ahead = 0
        self.presence = SimPresence(node, reporter, on_map_info)
        #: The sim instance and house the episode's graph comes from (None before its first update).
        self.source: Source | None = None
        self._losses_at_bind = 0  # SimPresence.losses when the episode bound its sim instance
        self._foreign_reported: set[str] = set()
        self._reporter = reporter
        self._snapshot_pub = make_publisher(node, SNAPSHOT_REQUEST)
        self._snapshot_wait_s = snapshot_wait_s
        self.episode_id: str | None = None
        #: The episode the latest well-formed update named, this tracker's or not ('' = none yet):
        #: how a node notices traffic of an episode it never received the request of.
        self.last_update_episode = ""
        self._receiver = messages.SceneGraphReceiver()
        self._early: Backlog[tuple[UpdateHeader, str]] = Backlog()
        #: Buffered updates of other episodes dropped unparsed because a newer snapshot superseded them.
        self.superseded = 0
        self._versions: dict[int, SceneGraph] = {}
        self._house_id = ""
        self._waiting_since: float | None = None
        #: Why the episode's graph history is inconsistent ('' = consistent).
        self.conflict = ""
        #: Counters for logs and tests: gaps detected, snapshots requested, duplicate versions ignored.
        self.gaps = 0
        self.snapshot_requests = 0
        self.duplicates = 0

    def reset(self, episode_id: str) -> None:
        """Track ``episode_id`` from now on, replaying its buffered updates."""
        if episode_id == self.episode_id:
            return
        self.episode_id = episode_id
        self._receiver = messages.SceneGraphReceiver()
        self._versions, self._house_id, self.conflict, self._waiting_since = {}, "", "", None
        self.source = None
        for _, text in self._early.take(lambda item: item[0].episode_id == episode_id):
            update = self._reporter.decode(SCENE_GRAPH.name, text, messages.SceneGraphUpdate)
            if update is not None:
                self._apply(update, text)

    @property
    def graph(self) -> SceneGraph | None:
        return self._receiver.graph

    @property
    def house_id(self) -> str:
        """The house of the episode's graph ('' before its first update)."""
        return self._house_id

    @property
    def snapshot_wait_s(self) -> float:
        """Seconds a wait for a needed version lasts before a snapshot is requested (a node parameter)."""
        return self._snapshot_wait_s

    @snapshot_wait_s.setter
    def snapshot_wait_s(self, value: float) -> None:
        self._snapshot_wait_s = value

    @property
    def seq(self) -> int:
        """Seq of the last applied update (-1 before the first snapshot)."""
        seq = self._receiver.last_seq
        return -1 if seq is None else seq

    def on_message(self, msg: String) -> bool:
        """Decode and apply one update of the tracked episode, or buffer one of another episode
        unparsed; True when the graph changed."""
        header = peek_header(msg.data)
        if header is not None and header.episode_id != self.episode_id:
            self.last_update_episode = header.episode_id
            self._buffer(header, msg.data)
            return False
        update = self._reporter.decode(SCENE_GRAPH.name, msg.data, messages.SceneGraphUpdate)
        if update is None:
            return False
        self.last_update_episode = update.episode_id
        if self.episode_id is None or update.episode_id != self.episode_id:
            self._buffer(UpdateHeader.of(update), msg.data)
            return False
        return self._apply(update, msg.data)

    def _buffer(self, header: UpdateHeader, text: str) -> None:
        """Keep an update of another episode until ``reset`` selects it, dropping the buffered ones a
        snapshot ``header`` supersedes (see the class doc)."""
        if header.kind is messages.UpdateKind.SNAPSHOT:
            def superseded(item: tuple[UpdateHeader, str]) -> bool:
                held, held_text = item
                return (held.episode_id == header.episode_id and held.sim_instance == header.sim_instance
                        and held.house_id == header.house_id
                        and (held.seq < header.seq or (held.seq == header.seq and (
                            held.kind is messages.UpdateKind.DELTA or held_text == text))))

            self.superseded += len(self._early.take(superseded))
        self._early.append((header, text), len(text))

    def _known_version(self, update: messages.SceneGraphUpdate) -> SceneGraph | None:
        """The graph ``update`` describes, when it names a version this tracker already holds (else None)."""
        held = self._versions.get(update.seq)
        if held is None:
            return None
        if update.kind is messages.UpdateKind.SNAPSHOT:
            return update.to_graph()
        base = self._versions.get(update.seq - 1)
        return held if base is None else messages.apply_update(base, update)

    def reject_foreign(self, topic: str, source: Source, what: str, text: str) -> bool:
        """True when a message from ``source`` may not serve this episode (``sim_identity.foreign_reason``):
        reported once per instance, naming both sims; a second live sim is named as such."""
        reason = foreign_reason(self.source, source, what, self.presence.second_sim(self._losses_at_bind))
        if reason and source.instance not in self._foreign_reported:
            self._foreign_reported.add(source.instance)
            self._reporter.report(topic, reason, text)
        return bool(reason)

    def _apply(self, update: messages.SceneGraphUpdate, text: str) -> bool:
        source = Source(update.sim_instance or "", update.house_id)
        what = f"scene graph seq {update.seq} of episode {update.episode_id!r}"
        if self.reject_foreign(SCENE_GRAPH.name, source, what, text):
            if not self.presence.second_sim(self._losses_at_bind) and not self.conflict:
                # The episode's sim was replaced by one of another house: the episode cannot go on.
                self.conflict = foreign_reason(self.source, source, what, second_sim=False)
            return False  # a second sim's graph: rejected, the episode goes on with its own sim
        if self._house_id and update.house_id != self._house_id:
            self._set_conflict(
                f"episode {update.episode_id!r}: scene graph seq {update.seq} is of house {update.house_id!r}, "
                f"the episode's graph is of house {self._house_id!r} (sim restarted with other house parameters?)",
                text,
            )
            return False
        try:
            again = self._known_version(update)
        except messages.MessageError as exc:
            self._reporter.report(SCENE_GRAPH.name, str(exc), text)
            return False
        if again is not None:
            if again != self._versions[update.seq]:
                self._set_conflict(
                    f"episode {update.episode_id!r}: scene graph seq {update.seq} differs from the version received "
                    f"before ({len(again)} vs {len(self._versions[update.seq])} nodes; sim restarted with other "
                    "house or start-room parameters?)",
                    text,
                )
            else:
                self.duplicates += 1
            return False
        if update.kind is messages.UpdateKind.SNAPSHOT and update.seq < self.seq:
            self.duplicates += 1  # an older version this tracker never held: stepping back would lose knowledge
            return False
        if update.kind is messages.UpdateKind.SNAPSHOT and update.seq > max(self.seq, 0) + self.max_seq_gap:
            self.far_ahead += 1
            reason = (f"{what} not applied: it is {update.seq - max(self.seq, 0)} versions ahead of the held graph "
                      f"(seq {self.seq}; more than max_seq_gap = {self.max_seq_gap}); asking the sim for a snapshot")
            self._reporter.report(SCENE_GRAPH.name, reason, text)
            self.request_snapshot(reason)
            return False
        before = self._receiver.last_seq
        try:
            self._receiver.apply(update)
        except messages.SequenceGapError as exc:
            self.gaps += 1
            self._reporter.report(SCENE_GRAPH.name, str(exc), text)
            self.request_snapshot(str(exc))
            return False
        except messages.MessageError as exc:
            self._reporter.report(SCENE_GRAPH.name, str(exc), text)
            return False
        changed = self._receiver.last_seq != before or update.kind is messages.UpdateKind.SNAPSHOT
        if changed and self._receiver.graph is not None and self._receiver.last_seq is not None:
            self._versions[self._receiver.last_seq] = self._receiver.graph
            self._house_id = self._house_id or update.house_id
            if source.instance and (self.source is None or source.house_id == self.source.house_id):
                if source != self.source:
                    self._losses_at_bind = self.presence.losses
                self.source = source  # the first, or a restarted sim of the same house
            self._waiting_since = None
        return changed

    def _set_conflict(self, reason: str, text: str) -> None:
        if not self.conflict:
            self.conflict = reason
        self._reporter.report(SCENE_GRAPH.name, reason, text)

    def request_snapshot(self, reason: str) -> None:
        self.snapshot_requests += 1
        self._node.get_logger().warning(f"requesting a scene-graph snapshot: {reason}")
        request = messages.SnapshotRequest(requester=self._node.get_name(), reason=reason[:200])
        self._snapshot_pub.publish(string_msg(request))

    def wait_for(self, seq: int, why: str) -> bool:
        """True once version ``seq`` is applied; else ask for a snapshot every ``snapshot_wait_s``.

        Why: a lost *last* delta shows no gap (no later delta arrives), only a receiver that knows
        which version it needs (from an observation's ``graph_seq``) can notice and ask.
        """
        if self.seq >= seq and self.graph is not None:
            self._waiting_since = None
            return True
        now = clock_s(self._node)
        if self._waiting_since is None:
            self._waiting_since = now
        elif now - self._waiting_since > self._snapshot_wait_s:
            self.request_snapshot(f"{why} needs graph seq {seq}, have {self.seq}")
            self._waiting_since = now
        return False
