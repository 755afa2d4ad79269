"""Label embeddings for the language priors: the per-model cache of unit vectors and cosines, the
phrase a label or a leaf context is embedded as, and the load-time self-check hook.

The models themselves live in ``spacy_models`` (spaCy small, GloVe in a spaCy ``Vectors`` table)
and ``sentence_models`` (MiniLM on onnxruntime); ``language_models`` is the one table naming them.
An encoder is any callable ``phrase -> raw vector``; one with an ``encode_batch(phrases) -> rows``
method is called once per batch of new labels (a sentence model runs one forward pass per batch).

Labels are embedded as phrases: underscores become spaces (``tv_set`` -> ``"tv set"``). A leaf
context ``[leaf, parent, ..., root]`` can also be embedded as one sentence (``ContextMode.PHRASE``,
``"a desk in a bedroom in a house"``) instead of word by word. Each ``(model, label)`` is embedded
once per process and cached, so sampling loops never call a model. The first embedding runs the
model's self-check (``model_check``) over the vocabulary it will be asked about; a model that
fails it is refused with ``ModelCheckFailed`` on every later call too.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable, Sequence
from enum import Enum

import numpy as np

from prophec_planner.model_check import CheckReport, check_model
from prophec_planner.prior_errors import ModelCheckFailed, PriorError, PriorInputError, PriorUnavailable

__all__ = [
    "ZERO_NORM",
    "ContextMode",
    "EmbeddingModel",
    "ModelCheckFailed",
    "PriorError",
    "PriorInputError",
    "PriorUnavailable",
    "context_phrase",
    "label_phrase",
]

#: Vector norms below this count as "no vector" (spaCy returns exact zeros for unknown words).
ZERO_NORM = 1e-12
#: Initial letters that take "an" in ``context_phrase`` ("an oven in a kitchen in a house").
VOWELS = frozenset("aeiou")


class ContextMode(str, Enum):
    """How a leaf's context labels become one similarity (see ``priors``)."""

    WORDS = "words"  # the paper's geometric mean of the target's cosine with each label
    PHRASE = "phrase"  # one cosine with the sentence "a <leaf> in a <parent> in a <root>"


def label_phrase(label: str) -> str:
    """The phrase a label is embedded as: underscores become spaces, runs of spaces collapse."""
    return " ".join(label.replace("_", " ").split())


def context_phrase(context: Sequence[str]) -> str:
    """A leaf context as one sentence: ``["desk", "bedroom", "house"]`` -> ``"a desk in a bedroom in a house"``."""
    parts = []
    for label in context:
        phrase = label_phrase(label)
        if not phrase:
            raise PriorInputError(f"context {list(context)!r} has an empty label")
        parts.append(f"{'an' if phrase[0].lower() in VOWELS else 'a'} {phrase}")
    if not parts:
        raise PriorInputError("a context needs at least one label")
    return " in ".join(parts)


class EmbeddingModel:
    """Unit-normalised label embeddings with a per-label cache, and cached cosines.

    ``encoder`` maps a phrase to a raw vector (a model of ``language_models``; tests inject small
    fakes). A label whose raw vector is (numerically) zero has *no vector*: it is stored as the zero
    vector, and its cosine with anything is 0. With ``check_vocabulary`` the model's self-check runs
    before the first embedding is handed out (None: no check, for fakes).
    """

    def __init__(
        self,
        name: str,
        encoder: Callable[[str], np.ndarray],
        check_vocabulary: Sequence[str] | None = None,
    ) -> None:
        self.name = name
        self._encoder = encoder
        self._batch: Callable[[Sequence[str]], np.ndarray] | None = getattr(encoder, "encode_batch", None)
        self._unit: dict[str, np.ndarray] = {}
        self._cosine: dict[tuple[str, str], float] = {}
        self._dimension: int | None = None
        self._check_vocabulary = None if check_vocabulary is None else tuple(check_vocabulary)
        self._check_lock = threading.Lock()
        self._check_error: ModelCheckFailed | None = None
        self.check_report: CheckReport | None = None
        self.encoder_calls = 0

    def __repr__(self) -> str:
        return f"EmbeddingModel({self.name!r}, {len(self._unit)} labels cached)"

    @property
    def cached_labels(self) -> tuple[str, ...]:
        return tuple(self._unit)

    def ensure_checked(self) -> CheckReport | None:
        """Run the self-check once (loading the model); raise ``ModelCheckFailed`` if it failed."""
        if self._check_vocabulary is None or self.check_report is not None:
            return self.check_report
        with self._check_lock:
            if self._check_error is not None:
                raise self._check_error
            if self.check_report is None:
                try:
                    self.check_report = check_model(self.name, self._embed_unchecked, self._check_vocabulary)
                except ModelCheckFailed as err:
                    self._check_error = err
                    raise
        return self.check_report

    def _store(self, label: str, raw: np.ndarray) -> np.ndarray:
        raw = np.asarray(raw, dtype=np.float64).ravel()
        if self._dimension is None:
            self._dimension = raw.size
        elif raw.size != self._dimension:
            raise PriorError(f"model {self.name!r}: label {label!r} has a {raw.size}-d vector, others {self._dimension}-d")
        if not np.all(np.isfinite(raw)):
            raise PriorError(f"model {self.name!r}: label {label!r} has a non-finite vector")
        norm = float(np.linalg.norm(raw))
        vector = raw / norm if norm > ZERO_NORM else np.zeros_like(raw)
        vector.setflags(write=False)
        self._unit[label] = vector
        return vector

    def _embed_unchecked(self, labels: Sequence[str]) -> np.ndarray:
        """Rows of unit vectors; the new labels go to the encoder (one batch call when it has one)."""
        new: list[str] = []
        for label in labels:
            if label in self._unit:
                continue
            if not isinstance(label, str) or not label_phrase(label):
                raise PriorInputError(f"label {label!r} must be a non-empty string")
            if label not in new:
                new.append(label)
        if new:
            phrases = [label_phrase(label) for label in new]
            if self._batch is not None:
                rows = np.asarray(self._batch(phrases), dtype=np.float64)
                if rows.ndim != 2 or rows.shape[0] != len(new):
                    raise PriorError(f"model {self.name!r}: a batch of {len(new)} phrases gave shape {rows.shape}")
                self.encoder_calls += 1
                for label, raw in zip(new, rows):
                    self._store(label, raw)
            else:
                for label, phrase in zip(new, phrases):
                    self.encoder_calls += 1
                    self._store(label, self._encoder(phrase))
        if not labels:
            return np.zeros((0, self._dimension or 0))
        return np.stack([self._unit[label] for label in labels])

    def embed(self, label: str) -> np.ndarray:
        """The unit vector of ``label``'s phrase (zero vector when the model has none); cached."""
        vector = self._unit.get(label)
        if vector is None:
            self.ensure_checked()
            vector = self._embed_unchecked([label])[0]
        return vector

    def has_vector(self, label: str) -> bool:
        return bool(np.any(self.embed(label)))

    def embed_many(self, labels: Iterable[str]) -> np.ndarray:
        """Rows of unit vectors, one per label (new labels embedded in one batch)."""
        labels = list(labels)
        self.ensure_checked()
        return self._embed_unchecked(labels)

    def cosines(self, target: str, labels: Sequence[str]) -> np.ndarray:
        """cos(emb(target), emb(label)) per label, in [-1, 1]; 0 when either has no vector. Cached."""
        out = np.empty(len(labels), dtype=np.float64)
        missing: list[int] = []
        for i, label in enumerate(labels):
            value = self._cosine.get((target, label))
            if value is None:
                missing.append(i)
            else:
                out[i] = value
        if missing:
            t = self.embed(target)
            rows = self.embed_many(labels[i] for i in missing)
            values = np.clip(rows @ t, -1.0, 1.0)
            for i, value in zip(missing, values):
                out[i] = float(value)
                self._cosine[(target, labels[i])] = float(value)
        return out
