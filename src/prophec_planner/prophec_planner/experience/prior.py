"""The experience prior: a language (or uniform) prior updated by what the robot has seen.

API: ``ExperiencePrior(base, store, temperature, ExperienceConfig(...), home_id=None)``; it is a
``priors.Prior`` (``logits(graph, leaves, target)``); ``start_episode(home_id, time_s)`` names the home
and the clock for the memory. ``context_logits`` (cacheable per ``leaf_scoring.LeafKey``) and
``memory_adjust`` (needs the decision's whole leaf set) are the two halves ``logits`` combines;
``revision()`` changes whenever the store's counted contents do (the planners' caches drop then).

**Counts onto leaves.** A leaf's context is (room class, furniture class): a furniture piece ``F`` in
a room ``R`` is ``(R, F)``; a room whose furniture is known is ``(R, ROOM_ITSELF)`` (the objects lying
directly in it). The store gives, for the target ``o``, ``h_c`` checks of context ``c`` that saw an
``o`` out of ``k_c`` checks. A room whose furniture is unknown (a frontier room) has evidence
``k = rooms(R)`` entered rooms of its class and an expected content
``e = rate(R, ROOM_ITSELF) + sum_F n_F(R) * rate(R, F)`` (``n_F(R)``: furniture pieces of class ``F``
per entered ``R`` room, ``rate``: the posterior rates below), so ``h = k * e``.

**Pseudo-counts.** The base prior's unnormalised belief ``w_l = exp(logit_l / T)`` scaled to a rate,
``mu_l = a_o * w_l``, is the Dirichlet's mean; ``a_o`` matches the base prior to the store (the rates
predict the store's hits of ``o`` over its checked contexts: ``a_o = max(H_o, 1) / sum_c k_c w_c``).
``s = pseudo_count_strength`` (units: checks) is how many checks the language prior is worth. The
posterior mean rate of a leaf is ``(s * mu_l + h_l) / (s + k_l)``, the Dirichlet posterior with each
context's count divided by how often that context was checked (a Gamma-Poisson mean per leaf: a
context checked often because the planner likes it must not gain belief from being checked). The
logit returned is ``logit_l + T * (log(s + h_l / mu_l) - log(s + k_l))``: with no checks of a leaf's
context it is the base logit exactly, so an empty store gives exactly the base prior's decisions.

**Memory of this home.** For each instance of ``o`` last seen in this home at a leaf still to check
(``last_sightings``; an instance whose container was checked again without it is forgotten), the
chance it is still there is ``q = (1 - move_probability) ** n * 0.5 ** (dt / memory_half_life_s)``
(``n``: searches since, the current one included; ``dt``: seconds since the sighting; no clock: no
time decay), capped at ``MAX_STAY_PROBABILITY``. With ``m`` remembered instances, each gets ``q / m``
of the belief: ``b'_l = (1 - Q) b_l + M_l`` (``M_l``: the shares at ``l``, ``Q``: their sum). A later
finished search that sees the instance elsewhere moves its memory there.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph

from prophec_planner.experience.store import ROOM_ITSELF, ContextCount, ExperienceStore
from prophec_planner.prior_errors import PriorInputError
from prophec_planner.priors import Prior, PriorKind

__all__ = [
    "DEFAULT_MEMORY_HALF_LIFE_S",
    "DEFAULT_MOVE_PROBABILITY",
    "DEFAULT_PSEUDO_COUNT_STRENGTH",
    "MAX_STAY_PROBABILITY",
    "ExperienceConfig",
    "ExperiencePrior",
]

LOGGER = logging.getLogger(__name__)

#: How many checks the base prior is worth (``pseudo_count_strength``). Chosen on the tuning split
#: by ``prophec_fit_experience`` (its rule: the best mean held-out log-likelihood of the true
#: container for MiniLM, 5 folds of houses 0..499, 50 experience houses per fold, seed 29): 1 of the
#: grid 0.125 .. 128 (MiniLM -0.785 nats against -1.688 zero-shot; GloVe's best is also 1, spaCy
#: small's 2, uniform's 0.25).
DEFAULT_PSEUDO_COUNT_STRENGTH = 1.0
#: Seconds after which a sighting counts half (set, not fitted: a household's objects stay for days).
DEFAULT_MEMORY_HALF_LIFE_S = 7.0 * 24.0 * 3600.0
#: Chance that an object was moved between two searches of its home (set, not fitted; the
#: evaluation of learning moves objects with p in {0, 0.1, 0.3}).
DEFAULT_MOVE_PROBABILITY = 0.1
#: Largest chance that a remembered object is still where it was seen (keeps the belief elsewhere > 0).
MAX_STAY_PROBABILITY = 0.999


@dataclass(frozen=True)
class ExperienceConfig:
    """Attributes:
    pseudo_count_strength: checks the base prior is worth (> 0).
    memory_half_life_s: seconds for a sighting's weight to halve (> 0, ``math.inf``: no decay).
    move_probability: chance an object moved between two searches of its home, in [0, 1].
    """

    pseudo_count_strength: float = DEFAULT_PSEUDO_COUNT_STRENGTH
    memory_half_life_s: float = DEFAULT_MEMORY_HALF_LIFE_S
    move_probability: float = DEFAULT_MOVE_PROBABILITY

    def __post_init__(self) -> None:
        s = self.pseudo_count_strength
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (math.isfinite(s) and s > 0):
            raise PriorInputError(f"pseudo_count_strength: {s!r} must be a finite number > 0")
        h = self.memory_half_life_s
        if isinstance(h, bool) or not isinstance(h, (int, float)) or math.isnan(h) or h <= 0:
            raise PriorInputError(f"memory_half_life_s: {h!r} must be a number > 0 (inf: no decay)")
        p = self.move_probability
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not (0.0 <= p <= 1.0):
            raise PriorInputError(f"move_probability: {p!r} must be in [0, 1]")


@dataclass(frozen=True)
class _TargetCounts:
    """One target's counts and the matched scale ``log a_o``, per (revision, building label)."""

    contexts: Mapping[tuple[str, str], ContextCount]
    log_scale: float
    #: per room class: (entered rooms, expected hits of the target in one such room)
    frontier: Mapping[str, tuple[int, float]]


def _logaddexp_sum(values: np.ndarray) -> float:
    top = float(values.max())
    return top + math.log(float(np.exp(values - top).sum()))


class ExperiencePrior:
    """A base prior updated by an experience store (module docstring)."""

    def __init__(self, base: Prior, store: ExperienceStore, temperature: float,
                 config: ExperienceConfig = ExperienceConfig(), home_id: str | None = None) -> None:
        if not (isinstance(temperature, (int, float)) and math.isfinite(temperature) and temperature > 0):
            raise PriorInputError(f"temperature: {temperature!r} must be a finite number > 0")
        if not isinstance(config, ExperienceConfig):
            raise PriorInputError(f"config: {config!r} is not an ExperienceConfig")
        self.base = base
        self.kind: PriorKind = base.kind
        self.store = store
        self.temperature = float(temperature)
        self.config = config
        self.home_id = home_id
        self.now_s: float | None = None
        self._counts: dict[tuple[str, str], _TargetCounts] = {}
        self._counts_revision: int | None = None

    def __repr__(self) -> str:
        return f"ExperiencePrior({self.base!r}, store={self.store!r}, {self.config})"

    def load(self) -> None:
        """Load the base prior's model (``priors.load_prior``)."""
        load = getattr(self.base, "load", None)
        if callable(load):
            load()

    def start_episode(self, home_id: str | None, time_s: float | None = None) -> None:
        """Name the home whose memory applies (None: none) and the episode's clock (seconds, the
        store's time base; None: no time decay)."""
        if home_id is not None and (not isinstance(home_id, str) or not home_id):
            raise PriorInputError(f"home_id: {home_id!r} must be a non-empty string or None")
        if time_s is not None and not (isinstance(time_s, (int, float)) and math.isfinite(time_s)):
            raise PriorInputError(f"time_s: {time_s!r} must be a finite number of seconds or None")
        self.home_id = home_id
        self.now_s = None if time_s is None else float(time_s)

    def revision(self) -> int:
        return self.store.revision()

    # -- counts ---------------------------------------------------------------------------------

    def _target_counts(self, target: str, building: str) -> _TargetCounts:
        revision = self.store.revision()
        if revision != self._counts_revision:
            self._counts = {}
            self._counts_revision = revision
        cached = self._counts.get((target, building))
        if cached is not None:
            return cached
        contexts = dict(self.store.context_counts(target))
        furniture = self.store.furniture_counts()
        rooms = self.store.room_counts()
        s = self.config.pseudo_count_strength
        wanted = sorted(set(contexts) | {(r, f) for r, f in furniture} | {(r, ROOM_ITSELF) for r in rooms})
        log_w = self._context_log_weights(wanted, target, building)
        checked = [c for c in wanted if contexts.get(c, ContextCount(0, 0)).checks > 0]
        if checked:
            hits = sum(contexts[c].hits for c in checked)
            terms = np.array([math.log(contexts[c].checks) + log_w[c] for c in checked])
            log_scale = math.log(max(hits, 1)) - _logaddexp_sum(terms)
        else:
            log_scale = 0.0

        def rate(context: tuple[str, str]) -> float:
            count = contexts.get(context, ContextCount(0, 0))
            mu = math.exp(log_scale + log_w[context])
            return (s * mu + count.hits) / (s + count.checks)

        frontier: dict[str, tuple[int, float]] = {}
        for room, entered in rooms.items():
            if entered <= 0:
                continue
            expected = rate((room, ROOM_ITSELF))
            for (r, f), pieces in furniture.items():
                if r == room:
                    expected += pieces / entered * rate((r, f))
            frontier[room] = (entered, expected)
        result = _TargetCounts(contexts, log_scale, frontier)
        self._counts[(target, building)] = result
        return result

    def _context_log_weights(self, contexts: Sequence[tuple[str, str]], target: str,
                             building: str) -> dict[tuple[str, str], float]:
        """``logit / T`` of the base prior for each stored context, scored on a small graph of them."""
        if not contexts:
            return {}
        nodes = [Node("building", NodeClass.BUILDING, building, (0.0, 0.0))]
        edges: list[Edge] = []
        ids: list[str] = []
        room_ids: dict[str, str] = {}
        for room, furniture in contexts:
            room_id = room_ids.get(room)
            if room_id is None:
                room_id = room_ids[room] = f"room{len(room_ids)}"
                nodes.append(Node(room_id, NodeClass.ROOM, room, (0.0, 0.0), furnished=True))
                edges.append(Edge("building", room_id, Relation.CONTAINS))
            if furniture == ROOM_ITSELF:
                ids.append(room_id)
            else:
                leaf = f"{room_id}_f{len(ids)}"
                nodes.append(Node(leaf, NodeClass.FURNITURE, furniture, (0.0, 0.0)))
                edges.append(Edge(room_id, leaf, Relation.CONTAINS))
                ids.append(leaf)
        logits = np.asarray(self.base.logits(SceneGraph(nodes, edges), ids, target), dtype=float)
        return {c: float(v) / self.temperature for c, v in zip(contexts, logits)}

    # -- logits ---------------------------------------------------------------------------------

    def context_logits(self, graph: SceneGraph, leaves: Sequence[str], target: str) -> np.ndarray:
        """The counts part: depends on each leaf's class, context labels and furniture-known flag only."""
        base = np.asarray(self.base.logits(graph, leaves, target), dtype=float)
        if not len(leaves):
            return base
        root = graph.root
        building = graph.nodes[root].label if root is not None else ""
        counts = self._target_counts(target, building)
        if not counts.contexts and not counts.frontier:
            return base
        s = self.config.pseudo_count_strength
        T = self.temperature
        out = base.copy()
        nodes = graph.nodes
        for i, leaf in enumerate(leaves):
            node = nodes[leaf]
            room_id = graph.room_of(leaf)
            if room_id is None:
                continue
            room = nodes[room_id].label
            if node.node_class is NodeClass.FURNITURE:
                count = counts.contexts.get((room, node.label))
                hits, checks = (count.hits, count.checks) if count else (0, 0)
            elif node.node_class is NodeClass.ROOM and graph.furniture_known(leaf):
                count = counts.contexts.get((room, ROOM_ITSELF))
                hits, checks = (count.hits, count.checks) if count else (0, 0)
            elif node.node_class is NodeClass.ROOM:
                entered, expected = counts.frontier.get(room, (0, 0.0))
                hits, checks = entered * expected, entered
            else:
                continue
            if checks == 0:
                continue  # exactly the base logit
            log_mu = counts.log_scale + base[i] / T
            out[i] = base[i] + T * (math.log(s + hits * math.exp(-log_mu)) - math.log(s + checks))
        return out

    def memory_adjust(self, graph: SceneGraph, leaves: Sequence[str], target: str, logits: np.ndarray) -> np.ndarray:
        """The memory part: raises the leaves where the target's instances were last seen here."""
        if self.home_id is None or not len(leaves):
            return logits
        sightings = [x for x in self.store.last_sightings(self.home_id, target) if x.present]
        if not sightings:
            return logits
        position = {leaf: i for i, leaf in enumerate(leaves)}
        shares = np.zeros(len(leaves))
        config = self.config
        for sighting in sightings:
            index = position.get(sighting.container_id)
            if index is None:
                continue  # already checked, or not a search action
            searches = self.store.episodes_in_home_since(self.home_id, sighting.episode_seq) + 1
            stay = (1.0 - config.move_probability) ** searches
            if self.now_s is not None and math.isfinite(config.memory_half_life_s):
                stay *= 0.5 ** (max(self.now_s - sighting.time_s, 0.0) / config.memory_half_life_s)
            shares[index] += min(stay, MAX_STAY_PROBABILITY) / len(sightings)
        total = float(shares.sum())
        if total <= 0.0:
            return logits
        T = self.temperature
        scaled = np.asarray(logits, dtype=float) / T
        log_total_weight = _logaddexp_sum(scaled)
        # weight'_l = w_l + M_l / (1 - Q) * W  (W: the leaves' total weight), so b'_l = (1 - Q) b_l + M_l
        boosted = np.where(shares > 0, np.log(np.exp(scaled - log_total_weight) + shares / (1.0 - total))
                           + log_total_weight, scaled)
        return boosted * T

    def logits(self, graph: SceneGraph, leaves: Sequence[str], target: str) -> np.ndarray:
        return self.memory_adjust(graph, leaves, target, self.context_logits(graph, leaves, target))
