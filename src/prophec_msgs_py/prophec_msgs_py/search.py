"""Search vocabulary shared by planner, world, nodes and the wire contract.

The planner parameters live here, once, because they travel inside the search request: the
planner node, the episode runner and the evaluation all build a ``PlannerConfig`` and nothing else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from enum import Enum

from prophec_msgs_py.scene_graph import LeafRule
from prophec_msgs_py.tuned import tuned_parameters

#: eta, similarity scale and temperature as ``prophec_tune`` chose them on the tuning split
#: (``prophec_msgs_py/tuned_parameters.json``, with their provenance).
_TUNED = tuned_parameters().planner


class Method(str, Enum):
    """Search methods: PROPHE-C with a prior, PROPHE-C+ (``prophec_plus_<prior>``), the paper's baselines,
    and both planners on priors that learn (``prophec_exp_<prior>``, ``prophec_plus_exp_<prior>``)."""

    RANDOM = "random"
    GREEDY_DOMAIN = "greedy_domain"
    GREEDY_LANG_SM = "greedy_lang_sm"
    GREEDY_LANG_GLOVE = "greedy_lang_glove"
    GREEDY_LANG_MINILM = "greedy_lang_minilm"
    PROPHEC_SM = "prophec_sm"
    PROPHEC_GLOVE = "prophec_glove"
    PROPHEC_MINILM = "prophec_minilm"
    PROPHEC_DOMAIN = "prophec_domain"
    PROPHEC_PLUS_SM = "prophec_plus_sm"
    PROPHEC_PLUS_GLOVE = "prophec_plus_glove"
    PROPHEC_PLUS_MINILM = "prophec_plus_minilm"
    PROPHEC_PLUS_DOMAIN = "prophec_plus_domain"
    # Priors that learn from an experience store (``prophec_planner.experience``): the language or
    # uniform prior as pseudo-counts, updated by what the robot saw in earlier searches.
    PROPHEC_EXP_SM = "prophec_exp_sm"
    PROPHEC_EXP_GLOVE = "prophec_exp_glove"
    PROPHEC_EXP_MINILM = "prophec_exp_minilm"
    PROPHEC_EXP_UNIFORM = "prophec_exp_uniform"
    PROPHEC_PLUS_EXP_SM = "prophec_plus_exp_sm"
    PROPHEC_PLUS_EXP_GLOVE = "prophec_plus_exp_glove"
    PROPHEC_PLUS_EXP_MINILM = "prophec_plus_exp_minilm"
    PROPHEC_PLUS_EXP_UNIFORM = "prophec_plus_exp_uniform"


class Scenario(str, Enum):
    """What the robot knows at the start (the paper's two scenarios)."""

    FULLY_KNOWN = "fully_known"  # every room and furniture piece known; objects unknown
    PARTIALLY_OBSERVED = "partially_observed"  # only the start room, its furniture and doorways


class EpisodeState(str, Enum):
    """Episode status state machine: requested -> searching -> found | exhausted | failed | preempted.

    ``preempted``: a request with another id arrived while this episode ran; the reason names it.
    """

    REQUESTED = "requested"
    SEARCHING = "searching"
    FOUND = "found"
    EXHAUSTED = "exhausted"
    FAILED = "failed"
    PREEMPTED = "preempted"

    @property
    def terminal(self) -> bool:
        return self in (EpisodeState.FOUND, EpisodeState.EXHAUSTED, EpisodeState.FAILED, EpisodeState.PREEMPTED)


#: Upper bounds of the planner parameters: a request is outside data, and planning cost grows
#: linearly with hallucinations x trajectories x horizon, so one request must not be able to stall a
#: planner for minutes (hallucinations = 20,000 already take 4.3 s per decision here).
PARAMETER_MAXIMA: dict[str, int] = {
    "horizon": 100,
    "trajectories": 10_000,
    "hallucinations": 1_000,
    "max_rooms": 1_000,
    "max_furniture_per_room": 1_000,
    "unseen_floor_rooms": 1_000,
    "max_decisions": 10_000,
}


class FloorHallucination(str, Enum):
    """How a multi-floor building is completed (``hallucination.floor_layout``; floor-less graphs
    are completed the same way under every setting).

    ``off``: as one house, the whole-building ``room_count`` path (no floor tables, no unseen floors);
    ``unseen_floors``: the known floors as one house (the whole-building ``room_count``, up to
    ``max_rooms`` extra rooms in all) plus imagined unseen floors; ``all``: every known floor drawn
    from its own ``floor_room_count`` (up to ``max_rooms`` extra rooms each) plus unseen floors.
    """

    OFF = "off"
    UNSEEN_FLOORS = "unseen_floors"
    ALL = "all"


class HallucinationModel(str, Enum):
    """Which model completes the unobserved part of the graph (``prophec_planner.sampling.complete``).

    ``off``: no completion (the observed graph is the only one: the ablation); ``independent``: the
    link model's per-piece tables (``hallucination.hallucinate``: a count, then each type on its own);
    ``fitted``: the joint tables fitted on the data set, conditioned on the known rooms
    (``fitted_hallucination``; a link model without them falls back to ``independent``; in a
    building, ``independent``); ``fitted_floors``: ``fitted``, and in a building whose link model has
    per-floor tables (``LinkModel.floor_completion``) the fitted rules floor by floor
    (``fitted_floor_hallucination``); on a floor-less graph the same as ``fitted``.
    """

    OFF = "off"
    INDEPENDENT = "independent"
    FITTED = "fitted"
    FITTED_FLOORS = "fitted_floors"


#: ``PlannerConfig.hallucination_model`` when not given (absent on the wire: payloads from before
#: it existed), chosen on the tuning split by the rule in ``docs/evaluation/hallucination_ablation.md``.
HALLUCINATION_MODEL_DEFAULT = HallucinationModel.FITTED


_BUILDINGS = tuned_parameters().buildings
#: ``PlannerConfig.floor_hallucination`` / ``unseen_floor_rooms`` when not given: the ``buildings``
#: section of ``tuned_parameters.json``, chosen on the buildings set's tuning seeds
#: (``docs/evaluation/building_hallucination_tuning.md``); without it, ``all`` and no cap.
FLOOR_HALLUCINATION_DEFAULT = FloorHallucination(_BUILDINGS["floor_hallucination"]) if _BUILDINGS else FloorHallucination.ALL
UNSEEN_FLOOR_ROOMS_DEFAULT: int | None = _BUILDINGS["unseen_floor_rooms"] if _BUILDINGS else None


class ConfigError(ValueError):
    """A planner parameter is out of range; the message names it."""


@dataclass(frozen=True)
class PlannerConfig:
    """PROPHE-C and baseline parameters.

    Attributes:
        horizon: leaves per sampled trajectory, n (3: the paper's value).
        trajectories: sampled trajectories per hallucinated graph, m (50: the reference code's value;
            the paper does not give it).
        hallucinations: hallucinated complete graphs per decision, g (10: the reference code's value;
            the paper does not give it).
        eta_per_m: weight of travelled distance against belief in a trajectory's value, 1/metre
            (default: tuned on the tuning split, ``tuned_parameters.json``).
        temperature: softmax temperature applied to similarity scores (dimensionless; tuned).
        similarity_scale: factor applied to similarities before the softmax (the reference code used
            10 on absolute cosine values; tuned).
        max_rooms: hallucination stops adding rooms beyond this many rooms in the house.
        max_furniture_per_room: hallucinated furniture per unexplored room, at most.
        max_decisions: an episode fails after this many decisions.
        seed: master seed; each decision derives its own streams from it.
        leaf_rule: which unexplored containers are actions (``LeafRule``): ``paper`` (default, the
            paper's: furniture and rooms without known furniture) or ``containers`` (every one).
        floor_hallucination: how a multi-floor building is completed (``FloorHallucination``); None
            (or absent on the wire: payloads from before it existed) becomes ``FLOOR_HALLUCINATION_DEFAULT``,
            chosen on the buildings set's tuning seeds (``docs/evaluation/building_hallucination_tuning.md``).
        unseen_floor_rooms: imagined rooms per unseen floor, at most, entry room included (rooms);
            None (or absent on the wire) becomes ``UNSEEN_FLOOR_ROOMS_DEFAULT`` (tuned, as above), and
            when that is None too the cap is ``max_rooms`` (never more than ``max_rooms``).
        hallucination_model: which model completes the graph (``HallucinationModel``); None (or absent
            on the wire) becomes ``HALLUCINATION_MODEL_DEFAULT``.

    Every instance is valid: the checks run in ``__post_init__`` (and so in ``dataclasses.replace``),
    so code downstream of where a config enters never re-validates one.
    """

    horizon: int = 3
    trajectories: int = 50
    hallucinations: int = 10
    eta_per_m: float = _TUNED["eta_per_m"]
    temperature: float = _TUNED["temperature"]
    similarity_scale: float = _TUNED["similarity_scale"]
    max_rooms: int = 6
    max_furniture_per_room: int = 8
    max_decisions: int = 200
    seed: int = 0
    leaf_rule: LeafRule = LeafRule.PAPER
    floor_hallucination: FloorHallucination | None = None
    unseen_floor_rooms: int | None = None
    hallucination_model: HallucinationModel | None = None

    def __post_init__(self) -> None:
        positive_ints = ("horizon", "trajectories", "hallucinations", "max_rooms", "max_decisions")
        for name in positive_ints:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"{name}: {value!r} must be a whole number >= 1")
        if not isinstance(self.max_furniture_per_room, int) or self.max_furniture_per_room < 0:
            raise ConfigError(f"max_furniture_per_room: {self.max_furniture_per_room!r} must be a whole number >= 0")
        if self.unseen_floor_rooms is None:
            object.__setattr__(self, "unseen_floor_rooms", UNSEEN_FLOOR_ROOMS_DEFAULT)
        rooms = self.unseen_floor_rooms
        if rooms is not None and (not isinstance(rooms, int) or isinstance(rooms, bool) or rooms < 1):
            raise ConfigError(f"unseen_floor_rooms: {rooms!r} must be a whole number >= 1 (or null: max_rooms)")
        for name, maximum in PARAMETER_MAXIMA.items():
            if (getattr(self, name) or 0) > maximum:
                raise ConfigError(f"{name}: {getattr(self, name)!r} is above the maximum {maximum}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or not 0 <= self.seed < 2**63:
            raise ConfigError(f"seed: {self.seed!r} must be a whole number in [0, 2^63)")
        for name in ("eta_per_m", "similarity_scale"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ConfigError(f"{name}: {value!r} must be a finite number >= 0")
        if not math.isfinite(self.temperature) or self.temperature <= 0:
            raise ConfigError(f"temperature: {self.temperature!r} must be a finite number > 0")
        self._set_enum("leaf_rule", LeafRule, None)
        self._set_enum("floor_hallucination", FloorHallucination, FLOOR_HALLUCINATION_DEFAULT)
        self._set_enum("hallucination_model", HallucinationModel, HALLUCINATION_MODEL_DEFAULT)

    def _set_enum(self, name: str, kind: type[Enum], default: Enum | None) -> None:
        """Field ``name`` as a member of ``kind`` (``default`` when it is None and there is one), or a
        ``ConfigError`` naming the field and the allowed values."""
        value = getattr(self, name)
        try:
            object.__setattr__(self, name, kind(default if value is None and default is not None else value))
        except ValueError:
            raise ConfigError(f"{name}: {value!r} is not one of {[m.value for m in kind]}") from None

    @property
    def unseen_floor_cap(self) -> int:
        """Imagined rooms per unseen floor, at most (rooms): ``unseen_floor_rooms`` up to ``max_rooms``."""
        return self.max_rooms if self.unseen_floor_rooms is None else min(self.unseen_floor_rooms, self.max_rooms)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))
