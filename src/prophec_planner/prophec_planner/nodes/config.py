"""The planner node's parameters (frozen into ``PlannerNodeConfig``) and its timing constants.

Why apart from the node: the parameter file test, the launch tooling and the evaluation read the
parameters without starting a node; the planner's own parameters travel in each request.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from prophec_msgs_py.episode_ids import DEFAULT_MAX_CLOCK_SKEW_S, MAX_CLOCK_SKEW_LIMIT_S
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.ros.graph_tracker import DEFAULT_MAX_SEQ_GAP, MAX_SEQ_GAP_LIMIT
from prophec_msgs_py.ros.adapter import NodeConfigError

from prophec_planner.methods import DEFAULT_METHOD, prior_for_method
from prophec_planner.priors import PriorKind

#: Period of the planner's decision loop (s).
TICK_PERIOD_S = 0.05
#: Default seconds a goal may stay unanswered by an observation before it is re-sent.
DEFAULT_GOAL_RESEND_S = 5.0
#: Default seconds without progress (no new observation or goal) before the episode fails.
DEFAULT_DECISION_TIMEOUT_S = 300.0
#: Longest wait, re-send period or timeout accepted (s): one day.
MAX_WAIT_S = 86_400.0
#: Default seconds a request waits for its episode's first scene graph before the episode fails.
DEFAULT_FIRST_GRAPH_TIMEOUT_S = 30.0
#: Default planning budget of one decision (s): default requests decide in milliseconds, a request
#: at the parameter maxima is cut here (see ``prophec_msgs_py.search.PARAMETER_MAXIMA``).
DEFAULT_MAX_PLANNING_S = 5.0
#: Seconds of waiting after which the planner says what it waits for (once per wait, in a status).
WAITING_REPORT_S = 2.0
#: Default seconds an episode's scene graph may precede its request before
#: the planner fails it as never requested: discovery of a just-started publisher takes 0.3-4 s on
#: a loaded host, latched samples arrive in no particular order.
DEFAULT_REQUEST_WAIT_S = 15.0
#: Priors whose language model the planner loads and self-checks when it configures: the default
#: request's (``methods.DEFAULT_METHOD``), so no decision of a default request waits for a load.
DEFAULT_PRELOAD_PRIORS = prior_for_method(DEFAULT_METHOD).value
#: A model load before a decision longer than this (s) is logged (a preloaded model loads in about 0).
MODEL_LOAD_REPORT_S = 0.01
#: Separator of the prior kinds in ``preload_priors``.
PRELOAD_SEPARATOR = ","


def preload_kinds(text: str) -> tuple[PriorKind, ...]:
    """The prior kinds ``preload_priors`` names ('' = none), in order, without repeats; a ValueError
    naming an unknown one."""
    names = [part.strip() for part in text.split(PRELOAD_SEPARATOR) if part.strip()]
    known = [k.value for k in PriorKind]
    unknown = [name for name in names if name not in known]
    if unknown:
        raise ValueError(f"preload_priors: {unknown} not prior kinds (known: {', '.join(known)})")
    return tuple(dict.fromkeys(PriorKind(name) for name in names))
#: Default seconds a decision waits for the floor plans its episode's sim announced (MapInfo) but whose
#: grids have not arrived: a grid is latched beside its MapInfo, so it normally follows at once.
DEFAULT_MAP_WAIT_S = 10.0
#: Default seconds a decision waits for a MapInfo of its episode's sim before it plans without a map
#: (the graph and the latched MapInfo arrive on separately matched topics, in no fixed order).
DEFAULT_MAP_ANNOUNCE_WAIT_S = 2.0
#: Most floor map topics the planner subscribes to (announced floors of every sim it heard).
MAX_FLOOR_SUBSCRIPTIONS = 64


@dataclass(frozen=True)
class PlannerNodeConfig:
    """Parameters of the planner node (the planner's own parameters travel in the request)."""

    # Read-only: the link model is loaded once, at start.
    link_model_file: str = field(
        default="", metadata={"description": "link-model JSON for hallucination/domain prior; '' = the rule of "
                                             "prophec_planner.link_model_choice per episode (a building's tables, "
                                             "the fitted model on a data-set house, else the household tables)"}
    )
    household_tables: bool = field(
        default=False, metadata={"description": "with link_model_file '': search data-set houses with the "
                                                "hand-written household tables instead of the model fitted on the "
                                                "data set's tuning split"}
    )
    # Read-only: models load once, when the node configures.
    preload_priors: str = field(
        default=DEFAULT_PRELOAD_PRIORS,
        metadata={"description": "comma-separated prior kinds (spacy_sm, glove, minilm; domain and uniform load "
                                 "nothing) whose language model is loaded and self-checked when the node "
                                 "configures (in its decision thread, ahead of every decision); '' = none. A "
                                 "request of another prior loads it before its first decision's planning clock "
                                 "starts: never inside max_planning_s"}
    )
    episode_record_file: str = field(
        default="", metadata={"description": "sqlite3 file of finished episodes (read at start, before any request "
                                             "is admitted; every terminal status is written to it), so an id runs "
                                             "once across restarts; '' = remembered by this process only"}
    )
    # Read-only: the store opens when the node configures and closes when it shuts down.
    experience_store: str = field(
        default="", metadata={"description": "SQLite file of the experience store (what every checked container "
                                             "and entered room showed: the experience priors' counts and the "
                                             "memory of each home), updated as each episode runs; '' = none "
                                             "(experience methods then decide as their zero-shot twins and nothing "
                                             "is recorded); a file that cannot open fails configure"}
    )
    experience_read_only: bool = field(
        default=False, metadata={"description": "open experience_store read-only: the experience priors use its "
                                                "counts, no episode adds to them"}
    )
    experience_reset: bool = field(
        default=False, metadata={"description": "empty experience_store when the node configures (every count "
                                                "and sighting is deleted), then learn afresh"}
    )
    graph_wait_s: float = field(
        default=5.0,
        metadata={"description": "seconds to wait for the graph update an observation names before asking "
                                 "the sim for a snapshot (repeated every graph_wait_s)",
                  "range": (0.0, MAX_WAIT_S), "runtime": True},
    )

    goal_resend_s: float = field(
        default=DEFAULT_GOAL_RESEND_S,
        metadata={"description": "seconds without the observation answering the current goal before the goal "
                                 "is re-sent (repeated every goal_resend_s)", "range": (0.0, MAX_WAIT_S),
                  "runtime": True},
    )
    decision_timeout_s: float = field(
        default=DEFAULT_DECISION_TIMEOUT_S,
        metadata={"description": "seconds without progress (no new observation or goal) before the episode "
                                 "is FAILED; must exceed the longest drive at the executor's speed",
                  "range": (0.0, MAX_WAIT_S), "runtime": True},
    )

    max_planning_s: float = field(
        default=DEFAULT_MAX_PLANNING_S,
        metadata={"description": "seconds one decision may plan: PROPHE-C stops sampling completions when it is "
                                 "spent (at least one is used; the decision record's first_actions say how many)",
                  "range": (0.0, MAX_WAIT_S), "runtime": True},
    )
    first_graph_timeout_s: float = field(
        default=DEFAULT_FIRST_GRAPH_TIMEOUT_S,
        metadata={"description": "seconds a request waits for its episode's first scene graph (is a "
                                 "household_sim running?) before the episode is FAILED",
                  "range": (0.0, MAX_WAIT_S), "runtime": True},
    )
    request_wait_s: float = field(
        default=DEFAULT_REQUEST_WAIT_S,
        metadata={"description": "seconds the scene graph of an episode may precede its request before the "
                                 "planner ends that episode FAILED as never requested (its publisher left before "
                                 "the planner discovered it)",
                  "range": (0.0, MAX_WAIT_S), "runtime": True},
    )
    map_wait_s: float = field(
        default=DEFAULT_MAP_WAIT_S,
        metadata={"description": "seconds a decision waits for the grids its episode's sim announced on map_info "
                                 "before the episode is FAILED naming the missing floor plans (a sim that "
                                 "announces no map: the decisions are map-less at once)",
                  "range": (0.0, MAX_WAIT_S), "runtime": True},
    )

    map_announce_wait_s: float = field(
        default=DEFAULT_MAP_ANNOUNCE_WAIT_S,
        metadata={"description": "seconds a decision waits for a MapInfo of its episode's sim instance before it "
                                 "plans without a map (a Hydra graph without occupancy; the scene-graph metric)",
                  "range": (0.0, MAX_WAIT_S), "runtime": True},
    )
    max_clock_skew_s: float = field(default=DEFAULT_MAX_CLOCK_SKEW_S, metadata={
        "description": "seconds a search request's source timestamp may be ahead of this node's clock (a "
                       "request stamped further ahead is rejected and reported: it would supersede every later "
                       "request); a superseded request stamped further behind is reported as a lagging clock",
        "range": (0.0, MAX_CLOCK_SKEW_LIMIT_S), "runtime": True})
    max_seq_gap: int = field(default=DEFAULT_MAX_SEQ_GAP, metadata={
        "description": "graph versions a scene-graph snapshot may be ahead of the held one; one further ahead "
                       "is not applied, it is reported and a snapshot is asked for (resync)",
        "range": (1, MAX_SEQ_GAP_LIMIT), "runtime": True})

    def validate(self) -> PlannerNodeConfig:
        if self.max_seq_gap < 1:
            raise ValueError(f"max_seq_gap: {self.max_seq_gap} must be >= 1")
        for name in ("graph_wait_s", "goal_resend_s", "decision_timeout_s", "first_graph_timeout_s",
                     "max_planning_s", "request_wait_s", "map_wait_s",
                     "map_announce_wait_s", "max_clock_skew_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: {value} must be a finite number > 0")
        if self.link_model_file and not Path(self.link_model_file).is_file():
            raise ValueError(f"link_model_file: {self.link_model_file!r} is not a readable file")
        preload_kinds(self.preload_priors)
        if (self.experience_read_only or self.experience_reset) and not self.experience_store:
            raise ValueError("experience_read_only and experience_reset need an experience_store file")
        if self.experience_read_only and self.experience_reset:
            raise ValueError("experience_read_only and experience_reset are exclusive: a read-only store is not reset")
        if self.link_model_file and self.household_tables:
            raise ValueError("link_model_file and household_tables are exclusive: set one")
        return self


def load_link_model(path: str) -> LinkModel | None:
    """The model ``link_model_file`` names; None for '' (the rule chooses per episode)."""
    if not path:
        return None
    try:
        return LinkModel.load(path)
    except (ValueError, OSError) as exc:
        raise NodeConfigError(f"link_model_file {path!r}: {exc}") from exc
