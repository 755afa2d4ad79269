"""The planner node's experience store: opened at configure, fed as each episode runs, closed at shutdown.

A mixin of ``PlannerNode`` (like ``nodes.reporting``). What it does, and why so:

* **configure**: ``experience_store`` '' = none (experience methods then decide as their zero-shot
  twins, over the factory's empty store, and nothing is recorded: what the episode runner does
  without a store); else ``experience.sqlite_store.open_store(path, experience_read_only)``, emptied
  first with ``experience_reset``. A store that cannot open is a ``NodeConfigError`` naming the path
  (configure fails; the node does not serve with a store it was told to use but cannot).
* **as the episode runs**: the recorder (``experience.recorder.ExperienceRecorder``, the runner's)
  begins with the episode's first graph (its house id is the home) and records every explored
  container of each new graph version at once (stamped with the episode's clock, as the runner
  stamps them with ``now_s``), each in its own committed transaction: a killed
  planner loses only the episode in progress (its records never count: unfinished).
* **the episode's end**: the terminal status may come before the graph version that carries the last
  check's reveal (FOUND is read from the observation), so the episode is finished when the graph
  holds that version, or when the next episode starts or the node shuts down, with what arrived.
* **the prior**: an experience method's planner gets the store (``factory.make_planner(store=...)``)
  and, before every decision, ``start_episode(home, episode clock)``: the episode's clock is the node
  clock when its recorder began (the time its records and the memory's decay use; the runner's
  ``now_s``). Counts change only when an episode finishes, so a running episode's prior is fixed.
* **failures**: a store error while recording is logged and reported on /prophec/errors; the episode
  goes on unrecorded (the search must not fail because the store did).
"""

from __future__ import annotations

import sqlite3
from typing import Any

from prophec_msgs_py import messages, topics
from prophec_msgs_py.ros.adapter import NodeConfigError, clock_s

from prophec_planner.experience.prior import ExperiencePrior
from prophec_planner.experience.recorder import ExperienceRecorder
from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.experience.store import ExperienceStore, ExperienceStoreError


class ExperienceWiring:
    """The experience store of ``PlannerNode`` (module docstring)."""

    request: messages.SearchRequest | None
    observations: dict[int, messages.Observation]
    tracker: Any
    errors: Any

    def _open_experience(self, path: str, read_only: bool, reset: bool) -> None:
        self.experience: ExperienceStore | None = None
        self.experience_recorder: ExperienceRecorder | None = None
        self.experience_episode = ""  # the episode the recorder serves
        self.experience_time_s: float | None = None  # the episode's clock (node clock at its start)
        self.experience_ending: tuple[int, str] | None = None  # (graph seq to wait for, outcome)
        if not path:
            return
        try:
            store = open_store(path, read_only=read_only)
            if reset:
                store.reset()
            info = store.info()
        except (ExperienceStoreError, OSError, sqlite3.Error) as exc:
            name = self.get_name()  # type: ignore[attr-defined]
            raise NodeConfigError(f"{name}: experience_store {path!r} cannot be opened: {exc}") from exc
        self.experience = store
        self.get_logger().info(  # type: ignore[attr-defined]
            f"experience store {path}{' (read-only)' if read_only else ''}{' (reset)' if reset else ''}: "
            f"{info.finished_episodes} finished episodes, {info.checks} checks, {len(info.homes)} homes")

    def _experience_failed(self, what: str, exc: BaseException) -> None:
        """A store error mid-episode: said, and the episode goes on unrecorded."""
        reason = f"experience store: {what}: {exc}; this episode is not recorded"
        self.get_logger().error(reason)  # type: ignore[attr-defined]
        self.errors.report(topics.SCENE_GRAPH.name, reason[:messages.MAX_STRING_LENGTH - 1])
        self.experience_recorder, self.experience_ending = None, None

    def _experience_track(self) -> None:
        """Begin the current episode's record with its first graph, record what the graph shows, and
        finish an ended episode once its last reveal is in (module docstring)."""
        request, graph = self.request, self.tracker.graph
        if request is None or graph is None or self.tracker.episode_id != request.episode_id:
            return
        if self.experience_episode != request.episode_id:
            self._experience_close()
            self.experience_episode = request.episode_id
            self.experience_time_s = clock_s(self)  # type: ignore[arg-type]
            store = self.experience
            if store is not None and not store.read_only and self.tracker.house_id:
                try:
                    recorder = ExperienceRecorder(store, self.tracker.house_id)
                    recorder.begin(request.episode_id, request.target, self.experience_time_s)
                    self.experience_recorder = recorder
                except (ExperienceStoreError, sqlite3.Error) as exc:
                    self._experience_failed(f"episode {request.episode_id} cannot begin", exc)
        recorder = self.experience_recorder
        if recorder is None:
            return
        try:
            recorder.observe(graph, self.experience_time_s)
        except (ExperienceStoreError, sqlite3.Error) as exc:
            self._experience_failed(f"episode {request.episode_id}", exc)
            return
        ending = self.experience_ending
        if ending is not None and self.tracker.seq >= ending[0]:
            self._experience_close()

    def _experience_prior_start(self, planner: Any) -> None:
        """Before a decision: the experience prior's home and the episode's clock (runner: ``now_s``)."""
        prior = getattr(planner, "prior", None)
        if isinstance(prior, ExperiencePrior):
            prior.start_episode(self.tracker.house_id or None, self.experience_time_s)

    def _experience_ended(self, status: messages.EpisodeStatus) -> None:
        """The current episode's terminal status: finish its record once its last reveal is in."""
        if self.experience_recorder is None or self.experience_episode != status.episode_id:
            return
        reached = [o.graph_seq for o in self.observations.values() if o.reached]
        self.experience_ending = (max(reached, default=0), status.state.value)
        self._experience_track()

    def _experience_close(self) -> None:
        """Finish the ended episode's record (a running one stays unfinished: it never counts)."""
        recorder, ending = self.experience_recorder, self.experience_ending
        self.experience_recorder, self.experience_ending = None, None
        if recorder is None or ending is None:
            return
        try:
            recorder.finish(ending[1], clock_s(self))  # type: ignore[arg-type]
        except (ExperienceStoreError, sqlite3.Error) as exc:
            self._experience_failed(f"episode {self.experience_episode} cannot finish", exc)

    def _shutdown_experience(self) -> None:
        """At shutdown: finish an ended episode with what arrived, then close the store."""
        self._experience_close()
        store = getattr(self, "experience", None)
        if store is not None:
            store.close()
            self.experience = None
