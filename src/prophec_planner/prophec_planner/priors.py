"""Priors over search leaves: where is the target object likely to be?

A prior scores each candidate leaf (room or furniture) of a scene graph with one float, a *logit*;
the belief the planners sample from is ``softmax_belief(logits, temperature)``. Four kinds:

- **Language** (``spacy_sm``, ``glove``, ``minilm``; models in ``language_models``): the leaf's context
  labels ``[leaf, parent, ..., root]`` (``SceneGraph.context``) are compared with the target word by
  cosine similarity of embeddings (``prophec_planner.embeddings``). ``ContextMode.WORDS`` (the paper's):
  the leaf's similarity is the **geometric mean** over its context, ``sim = (prod_i s(cos_i)) ** (1 / k)``,
  a soft AND (a leaf scores high only when every level of its context relates to the target).
  ``ContextMode.PHRASE`` (sentence models only): ``sim = s(cos(target, "a desk in a bedroom in a
  house"))``, one cosine with the whole context as a sentence. ``logits = similarity_scale * sim``.
  Each model has a default mode (``default_context``; MiniLM's was chosen on the tuning split).

  A cosine can be negative, where a geometric mean is undefined. ``NegativeCosine`` names the rule
  ``s`` applied to each cosine first:

  - ``FLOOR`` (default): ``s(c) = max(c, cosine_floor)`` with ``COSINE_FLOOR = 0.01``. Why default: a
    negative cosine means "unrelated", so it must never score *higher* than a small positive one. The
    rule is monotone in ``c``, and on a cosine at least the floor it is the reference code's ``|c|``.
    The similarity as a whole is not the reference code's: the context here ends with the root label
    (the reference drops the root), the scale is tuned (``similarity_scale``, not the reference's 10),
    and the reference's spaCy model is ``en_core_web_lg`` (``docs/deviations.md`` lists every
    departure). (Measured on the data set's vocabulary, 37 object types x 29 container labels: the
    small model gives no cosine below 0.022.)
  - ``ABSOLUTE``: ``s(c) = |c|``, the reference implementation's behaviour, kept to reproduce it. It
    rewards anti-correlated words as much as correlated ones, and a zero cosine makes the leaf's
    similarity exactly 0.
  - ``SHIFTED``: ``s(c) = (1 + c) / 2`` maps [-1, 1] onto [0, 1] smoothly; no kink, but it halves the
    dynamic range (so ``similarity_scale`` would need doubling to match) and a zero cosine counts as 0.5.

  A label without a vector (GloVe, out of vocabulary) has cosine 0 by definition (never NaN),
  which then goes through the same rule (``FLOOR``: the floor; ``ABSOLUTE``: 0; ``SHIFTED``: 0.5). A
  *target* without a vector gives uniform logits (all zeros) and a warning, once per target.

- **Domain** (``domain``): household statistics from a ``LinkModel``. With ``o`` the target type,
  ``R`` the type of the leaf's room, ``d = direct_in_room[o]`` (0 when not listed):

  - furniture leaf of type ``F``: ``p = P(o | F) * P(o | R) * (1 - d)``;
  - room leaf whose furniture is known: ``p = P(o | R) * d`` (objects lying directly in the room);
  - room leaf whose furniture is unknown (an unexplored room of the partially observed scenario):
    ``p = P(o | R) * d + P(o | R) * (1 - d) = P(o | R)``, adding the chance that the target is on some
    furniture of it. A room's furniture counts as known when its ``furnished`` flag says so, else
    when the graph holds furniture in it or knows its contour (the fully known scenario gives every
    room its contour, unexplored partially observed rooms have none): ``SceneGraph.furniture_known``.

  ``logits = log(max(p, PROBABILITY_FLOOR))``. Types missing from a table count as probability 0 (the
  floor). A target that is not an object type of the link model gives uniform logits (all zeros) and
  a warning, once per target: an unknown word carries no domain information, and sampling must go on.

- **Uniform** (``uniform``): all zeros (the random baseline).

Nothing heavy happens at import time: a language model is imported, loaded and self-checked once
per process, by ``load_language_model`` (the planner node calls it when it configures, the planners'
callers through ``factory.load_planner_models`` before a decision's clock starts), else on the
first call of a language prior; embeddings and cosines are cached per ``(model, label)``. Which prior a search method uses is the table in ``prophec_planner.methods``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from enum import Enum
from typing import Protocol, runtime_checkable

import numpy as np
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import NodeClass, SceneGraph
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.search import PlannerConfig

from prophec_planner.embeddings import ContextMode, EmbeddingModel, context_phrase, label_phrase
from prophec_planner.language_models import embedding_model, model_class
from prophec_planner.prior_errors import ModelCheckFailed, PriorError, PriorInputError, PriorUnavailable

__all__ = [
    "COSINE_FLOOR",
    "DEFAULT_SIMILARITY_SCALE",
    "ContextMode",
    "PROBABILITY_FLOOR",
    "DomainPrior",
    "LanguagePrior",
    "ModelCheckFailed",
    "NegativeCosine",
    "Prior",
    "PriorError",
    "PriorInputError",
    "PriorKind",
    "PriorUnavailable",
    "UniformPrior",
    "domain_probabilities",
    "load_language_model",
    "load_prior",
    "geometric_mean_similarity",
    "make_prior",
    "phrase_similarities",
    "similarities",
    "softmax_belief",
    "transform_cosines",
]

LOGGER = logging.getLogger(__name__)

#: Smallest per-label similarity under ``NegativeCosine.FLOOR`` (dimensionless cosine units).
COSINE_FLOOR = 0.01
#: Smallest probability the domain prior takes the log of, so logits stay finite.
PROBABILITY_FLOOR = 1e-6
#: Factor from similarity to logit: the PlannerConfig default (tuned on the tuning split; the reference
#: code used 10 on absolute cosines).
DEFAULT_SIMILARITY_SCALE = PlannerConfig().similarity_scale


class PriorKind(str, Enum):
    """Every prior; a language kind's value is its key in ``language_models.LANGUAGE_MODELS``."""

    SPACY_SM = "spacy_sm"
    GLOVE = "glove"
    MINILM = "minilm"
    DOMAIN = "domain"
    UNIFORM = "uniform"


class NegativeCosine(str, Enum):
    """How a cosine is made non-negative before the geometric mean (see the module docstring)."""

    FLOOR = "floor"
    ABSOLUTE = "absolute"
    SHIFTED = "shifted"


@runtime_checkable
class Prior(Protocol):
    kind: PriorKind

    def logits(self, graph: SceneGraph, leaves: Sequence[str], target: str) -> np.ndarray:
        """One float per leaf (same order), log-space preference; belief = softmax(logits / temperature)."""
        ...


# -- numerics --------------------------------------------------------------------------------------


def transform_cosines(
    cosines: np.ndarray | Sequence[float],
    negative: NegativeCosine | str = NegativeCosine.FLOOR,
    cosine_floor: float = COSINE_FLOOR,
) -> np.ndarray:
    """Apply the negative-cosine rule: every returned value is >= 0 (and >= the floor for FLOOR)."""
    rule = NegativeCosine(negative)
    values = np.asarray(cosines, dtype=np.float64)
    if values.size and not np.all(np.isfinite(values)):
        raise PriorInputError(f"cosines must be finite, got {values!r}")
    if rule is NegativeCosine.FLOOR:
        if not (math.isfinite(cosine_floor) and 0.0 < cosine_floor <= 1.0):
            raise PriorInputError(f"cosine_floor: {cosine_floor!r} must be in (0, 1]")
        return np.maximum(values, cosine_floor)
    if rule is NegativeCosine.ABSOLUTE:
        return np.abs(values)
    return (1.0 + values) / 2.0


def geometric_mean_similarity(
    cosines: np.ndarray | Sequence[float],
    negative: NegativeCosine | str = NegativeCosine.FLOOR,
    cosine_floor: float = COSINE_FLOOR,
) -> float:
    """Geometric mean of the transformed cosines of one context, ``(prod s(c_i)) ** (1/k)``."""
    values = transform_cosines(cosines, negative, cosine_floor)
    if values.ndim != 1 or values.size == 0:
        raise PriorInputError(f"a context needs at least one cosine, got shape {values.shape}")
    return float(np.prod(values) ** (1.0 / values.size))


def softmax_belief(logits: np.ndarray | Sequence[float], temperature: float) -> np.ndarray:
    """``softmax(logits / temperature)``: stable (max subtracted), non-negative, sums to 1."""
    values = np.asarray(logits, dtype=np.float64)
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"softmax_belief: need a non-empty 1-d array of logits, got shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ValueError("softmax_belief: logits must be finite")
    if not (isinstance(temperature, (int, float)) and math.isfinite(temperature) and temperature > 0):
        raise ValueError(f"softmax_belief: temperature {temperature!r} must be a finite number > 0")
    scaled = values / temperature
    weights = np.exp(scaled - scaled.max())
    return weights / weights.sum()


# -- shared leaf handling -------------------------------------------------------------------------


def _check_call(graph: SceneGraph, leaves: Sequence[str], target: str, check_leaves: bool = True) -> None:
    if not isinstance(target, str) or not label_phrase(target):
        raise PriorInputError(f"target {target!r} must be a non-empty object type word")
    if isinstance(leaves, str):
        raise PriorInputError(f"leaves must be a sequence of node ids, got the string {leaves!r}")
    if not check_leaves:
        return
    nodes = graph.nodes
    for leaf in leaves:
        if leaf not in nodes:
            raise PriorInputError(f"leaf {leaf!r} is not a node of the graph")


def _context_table(graph: SceneGraph, leaves: Sequence[str]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Unique context labels, a padded (leaves x depth) index matrix into them, and context lengths.

    Padding cells hold ``len(labels)``: callers append a neutral factor 1.0 at that index. Each
    ancestor's chain of label indices is built once per call (siblings share their parent's chain),
    so a leaf costs one parent look-up and one label look-up.
    """
    nodes = graph.nodes
    parent_of = graph.parent
    label_index: dict[str, int] = {}
    chains: dict[str | None, tuple[int, ...]] = {None: ()}

    def index_of(label: str) -> int:
        index = label_index.get(label)
        if index is None:
            index = label_index[label] = len(label_index)
        return index

    def chain(node_id: str) -> tuple[int, ...]:
        pending: list[str] = []
        current: str | None = node_id
        while current not in chains:
            pending.append(current)  # type: ignore[arg-type]
            if len(pending) > len(nodes):
                raise PriorError(f"contains-cycle above {node_id!r}")
            current = parent_of(current)  # type: ignore[arg-type]
        tail = chains[current]
        for nid in reversed(pending):
            tail = (index_of(nodes[nid].label), *tail)
            chains[nid] = tail
        return tail

    rows: list[tuple[int, ...]] = []
    for leaf in leaves:
        node = nodes.get(leaf)
        if node is None:
            raise PriorInputError(f"leaf {leaf!r} is not a node of the graph")
        parent = parent_of(leaf)
        above = chains.get(parent)
        if above is None:
            above = chain(parent)  # type: ignore[arg-type]
        index = label_index.get(node.label)
        if index is None:
            index = index_of(node.label)
        rows.append((index, *above))
    lengths = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    depth = int(lengths.max()) if rows else 0
    pad = len(label_index)
    if rows and int(lengths.min()) == depth:
        table = np.array(rows, dtype=np.int64).reshape(len(rows), depth)
    else:
        table = np.array([row + (pad,) * (depth - len(row)) for row in rows], dtype=np.int64).reshape(len(rows), depth)
    return list(label_index), table, lengths


def similarities(
    graph: SceneGraph,
    leaves: Sequence[str],
    target: str,
    embeddings: EmbeddingModel,
    negative: NegativeCosine | str = NegativeCosine.FLOOR,
    cosine_floor: float = COSINE_FLOOR,
) -> np.ndarray:
    """Geometric-mean context similarity per leaf (vectorised: one cosine per unique label)."""
    _check_call(graph, leaves, target, check_leaves=False)  # _context_table checks each leaf
    if not leaves:
        return np.zeros(0)
    labels, table, lengths = _context_table(graph, leaves)
    factors = np.append(transform_cosines(embeddings.cosines(target, labels), negative, cosine_floor), 1.0)
    return np.prod(factors[table], axis=1) ** (1.0 / lengths)


def phrase_similarities(
    graph: SceneGraph,
    leaves: Sequence[str],
    target: str,
    embeddings: EmbeddingModel,
    negative: NegativeCosine | str = NegativeCosine.FLOOR,
    cosine_floor: float = COSINE_FLOOR,
) -> np.ndarray:
    """Per leaf ``s(cos(target, context_phrase(context)))``: the context embedded as one sentence."""
    _check_call(graph, leaves, target)
    if not leaves:
        return np.zeros(0)
    phrase_of: dict[tuple[str, ...], str] = {}
    phrases = []
    for leaf in leaves:
        context = graph.context(leaf)
        phrase = phrase_of.get(context)
        if phrase is None:
            phrase = phrase_of[context] = context_phrase(context)
        phrases.append(phrase)
    unique = list(dict.fromkeys(phrases))
    values = dict(zip(unique, transform_cosines(embeddings.cosines(target, unique), negative, cosine_floor)))
    return np.array([values[p] for p in phrases], dtype=np.float64)


# -- priors ---------------------------------------------------------------------------------------


class UniformPrior:
    """No preference: every leaf gets logit 0 (the random baseline)."""

    kind = PriorKind.UNIFORM

    def logits(self, graph: SceneGraph, leaves: Sequence[str], target: str) -> np.ndarray:
        _check_call(graph, leaves, target)
        return np.zeros(len(leaves))


class LanguagePrior:
    """``similarity_scale * similarity`` of the leaf's context with the target word (``context``: the
    geometric mean over words, or one cosine with the context sentence)."""

    def __init__(
        self,
        kind: PriorKind,
        embeddings: EmbeddingModel,
        similarity_scale: float = DEFAULT_SIMILARITY_SCALE,
        negative: NegativeCosine | str = NegativeCosine.FLOOR,
        cosine_floor: float = COSINE_FLOOR,
        context: ContextMode | str = ContextMode.WORDS,
    ) -> None:
        _check_scale(similarity_scale)
        try:
            self.context = ContextMode(context)
        except ValueError:
            raise PriorInputError(f"context: {context!r} is not one of {[m.value for m in ContextMode]}") from None
        self.kind = PriorKind(kind)
        self.embeddings = embeddings
        self.similarity_scale = float(similarity_scale)
        self.negative = NegativeCosine(negative)
        transform_cosines([0.0], self.negative, cosine_floor)  # validates the floor
        self.cosine_floor = float(cosine_floor)
        self._warned: set[str] = set()

    def __repr__(self) -> str:
        return (
            f"LanguagePrior({self.kind.value}, scale={self.similarity_scale}, negative={self.negative.value}, "
            f"context={self.context.value})"
        )

    def load(self) -> None:
        """Load and self-check the model now (``EmbeddingModel.ensure_checked``). Why: a planner that
        loads before its decision clock starts spends its planning budget on planning, not loading."""
        self.embeddings.ensure_checked()

    def logits(self, graph: SceneGraph, leaves: Sequence[str], target: str) -> np.ndarray:
        _check_call(graph, leaves, target, check_leaves=False)
        if not self.embeddings.has_vector(target):
            _check_call(graph, leaves, target)
            if target not in self._warned:
                self._warned.add(target)
                LOGGER.warning("%s: target %r has no word vector; using uniform logits", self.kind.value, target)
            return np.zeros(len(leaves))
        score = phrase_similarities if self.context is ContextMode.PHRASE else similarities
        sims = score(graph, leaves, target, self.embeddings, self.negative, self.cosine_floor)
        return self.similarity_scale * sims


def domain_probabilities(
    graph: SceneGraph, leaves: Sequence[str], target: str, link_model: LinkModel
) -> np.ndarray:
    """The domain prior's unfloored score ``p`` per leaf (formula in the module docstring)."""
    _check_call(graph, leaves, target)
    nodes = graph.nodes
    d = float(link_model.direct_in_room.get(target, 0.0))
    on_room: dict[str, float] = {}
    out = np.empty(len(leaves), dtype=np.float64)
    for i, leaf in enumerate(leaves):
        node = nodes[leaf]
        room_id = graph.room_of(leaf)
        if room_id is None or node.node_class not in (NodeClass.ROOM, NodeClass.FURNITURE):
            raise PriorInputError(
                f"domain prior: leaf {leaf!r} ({node.node_class.value}) is not a room or a furniture piece in a room"
            )
        room_type = nodes[room_id].label
        p_room = on_room.get(room_type)
        if p_room is None:
            p_room = float(link_model.object_given_room.get(room_type, {}).get(target, 0.0))
            on_room[room_type] = p_room
        if node.node_class is NodeClass.FURNITURE:
            p_furniture = float(link_model.object_given_furniture.get(node.label, {}).get(target, 0.0))
            out[i] = p_furniture * p_room * (1.0 - d)
        elif _furniture_known(graph, leaf):
            out[i] = p_room * d
        else:
            out[i] = p_room * d + p_room * (1.0 - d)
    return out


def _furniture_known(graph: SceneGraph, room_id: str) -> bool:
    """Whether a room's furniture is in the graph (``SceneGraph.furniture_known``)."""
    return graph.furniture_known(room_id)


class DomainPrior:
    """``log(max(p, PROBABILITY_FLOOR))`` with ``p`` from the link model's tables."""

    kind = PriorKind.DOMAIN

    def __init__(self, link_model: LinkModel, probability_floor: float = PROBABILITY_FLOOR) -> None:
        if not (math.isfinite(probability_floor) and 0.0 < probability_floor < 1.0):
            raise PriorInputError(f"probability_floor: {probability_floor!r} must be in (0, 1)")
        self.link_model = link_model
        self.probability_floor = float(probability_floor)
        self._vocabulary = frozenset(link_model.object_types) | frozenset(link_model.direct_in_room)
        self._warned: set[str] = set()

    def __repr__(self) -> str:
        return f"DomainPrior(source={self.link_model.source!r}, floor={self.probability_floor})"

    def logits(self, graph: SceneGraph, leaves: Sequence[str], target: str) -> np.ndarray:
        _check_call(graph, leaves, target, check_leaves=False)
        if target not in self._vocabulary:
            _check_call(graph, leaves, target)
            if target not in self._warned:
                self._warned.add(target)
                LOGGER.warning(
                    "domain prior: target %r is not an object type of the link model; uniform logits", target
                )
            return np.zeros(len(leaves))
        p = domain_probabilities(graph, leaves, target, self.link_model)
        return np.log(np.maximum(p, self.probability_floor))


# -- loading ---------------------------------------------------------------------------------------


def load_prior(prior: Prior) -> float:
    """Load and self-check what ``prior`` needs (a language prior's model; nothing for the domain and
    uniform priors) and return the seconds it took (about 0 once loaded). Raises what loading raises
    (``PriorUnavailable``, ``ModelCheckFailed``)."""
    started = time.perf_counter()
    load = getattr(prior, "load", None)  # a language prior, or a prior wrapping one (experience)
    if callable(load):
        load()
    return time.perf_counter() - started


def load_language_model(kind: PriorKind | str) -> float:
    """Load and self-check the process-wide model of prior ``kind`` (nothing for the domain and uniform
    priors); the seconds it took. Raises ``PriorInputError`` for an unknown kind and what loading raises."""
    try:
        kind = PriorKind(kind)
    except ValueError:
        raise PriorInputError(f"unknown prior kind {kind!r}; known: {[k.value for k in PriorKind]}") from None
    started = time.perf_counter()
    if kind not in (PriorKind.DOMAIN, PriorKind.UNIFORM):
        embedding_model(kind.value).ensure_checked()
    return time.perf_counter() - started


# -- factories ------------------------------------------------------------------------------------

def _check_scale(similarity_scale: float) -> None:
    if (
        not isinstance(similarity_scale, (int, float))
        or isinstance(similarity_scale, bool)
        or not math.isfinite(similarity_scale)
        or similarity_scale < 0
    ):
        raise PriorInputError(f"similarity_scale: {similarity_scale!r} must be a finite number >= 0")


def make_prior(
    kind: PriorKind | str,
    link_model: LinkModel | None = None,
    similarity_scale: float = DEFAULT_SIMILARITY_SCALE,
    negative: NegativeCosine | str = NegativeCosine.FLOOR,
    context: ContextMode | str | None = None,
) -> Prior:
    """Build a prior. Language priors share the process-wide model and embedding cache per model;
    the model itself loads (and is self-checked) on the first ``logits`` call. ``context`` None is
    the model's default; ``PHRASE`` needs a sentence model. The domain prior uses ``link_model``
    or, when None, ``default_link_model()``."""
    try:
        kind = PriorKind(kind)
    except ValueError:
        raise PriorInputError(f"unknown prior kind {kind!r}; known: {[k.value for k in PriorKind]}") from None
    _check_scale(similarity_scale)
    if kind is PriorKind.UNIFORM:
        return UniformPrior()
    if kind is PriorKind.DOMAIN:
        if link_model is None:
            link_model = default_link_model()
        return DomainPrior(link_model)
    model = model_class(kind.value)
    mode = model.default_context if context is None else context
    try:
        mode = ContextMode(mode)
    except ValueError:
        raise PriorInputError(f"context: {context!r} is not one of {[m.value for m in ContextMode]}") from None
    if mode is ContextMode.PHRASE and not model.supports_phrase_context:
        raise PriorInputError(f"context 'phrase' needs a sentence model; {kind.value!r} embeds words")
    return LanguagePrior(kind, embedding_model(kind.value), similarity_scale, negative, context=mode)
