"""The best expected search distance achievable under a belief: exact dynamic programme over orders.

A robot that knows the layout (every container and the distances between them) but not where the
target is holds a belief ``b`` over the L candidate leaves (the target lies in exactly one of them).
It visits the leaves in some order ``a_1 .. a_L`` from its start ``a_0`` and stops as soon as it finds
the target, so the leg ``a_{k-1} -> a_k`` is travelled only when the target was not in the first
``k-1`` leaves:

    E[cost(order)] = sum_k P(target not in a_1..a_{k-1}) * d(a_{k-1}, a_k)
                   = sum_k (1 - b(a_1) - ... - b(a_{k-1})) * d(a_{k-1}, a_k)

Minimising over the L! orders is a Held-Karp dynamic programme over subsets, because the remaining
probability mass after visiting a set S depends on S only, not on the order inside S:

    V[{j}, j] = b(all) * d(start, j)          (b(all) = 1 for a full belief)
    V[S, j]   = min_{i in S - {j}} V[S - {j}, i] + (1 - b(S - {j})) * d(i, j)
    optimum   = min_j V[all, j]

O(2^L * L^2) time and O(2^L * L) memory, vectorised with numpy one subset size (popcount layer) at a
time; L <= 14 costs 16384 x 14 states (milliseconds), L = 18 about a second. The distances are
whatever metric the caller passes; the evaluation uses the ground-truth scene-graph metric
(``SceneGraph.distance_matrix``: Dijkstra over traversable edges weighted by Euclidean length).

Legs travelled with zero remaining probability cost nothing (0 * inf is taken as 0), so an unreachable
leaf that cannot hold the target does not make the bound infinite.
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

LOG = logging.getLogger(__name__)

#: Largest leaf count the exact programme accepts at all (2^L * L floats of memory: L = 22 is 740 MB).
HARD_MAX_LEAVES = 20
#: Largest leaf count the evaluation solves by default (the brief's budget: 16384 x 14 states).
DEFAULT_MAX_LEAVES = 14
#: Masks processed per vectorised block, bounding the (block, L, L) temporary to a few tens of MB.
_BLOCK_MASKS = 4096
#: Belief sums may differ from 1 by this much (float rounding) before being rejected.
BELIEF_SUM_TOLERANCE = 1e-6
#: Brute force over permutations is only offered for tiny instances (tests, cross-checks).
BRUTE_FORCE_MAX_LEAVES = 8


class BoundError(ValueError):
    """Bad input to a bound computation; the message names the argument and what is wrong."""


class TooManyLeaves(BoundError):
    """The instance has more leaves than the exact programme is allowed to solve."""


@dataclass(frozen=True)
class BoundResult:
    """The optimal expected distance and one order achieving it (indices into the leaf arrays)."""

    expected_m: float
    order: tuple[int, ...]


def _check_instance(
    belief: np.ndarray | Sequence[float], start_m: np.ndarray | Sequence[float], leaf_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    b = np.asarray(belief, dtype=np.float64)
    d0 = np.asarray(start_m, dtype=np.float64)
    d = np.asarray(leaf_m, dtype=np.float64)
    if b.ndim != 1 or b.size == 0:
        raise BoundError(f"belief: need a non-empty 1-d array, got shape {b.shape}")
    n = b.size
    if d0.shape != (n,):
        raise BoundError(f"start_m: need shape ({n},) (start -> each leaf), got {d0.shape}")
    if d.shape != (n, n):
        raise BoundError(f"leaf_m: need shape ({n}, {n}) (leaf -> leaf), got {d.shape}")
    if not np.all(np.isfinite(b)) or np.any(b < 0):
        raise BoundError("belief: probabilities must be finite and >= 0")
    if abs(b.sum() - 1.0) > BELIEF_SUM_TOLERANCE:
        raise BoundError(f"belief: probabilities must sum to 1, got {b.sum():.9f}")
    if np.any(np.isnan(d0)) or np.any(np.isnan(d)) or np.any(d0 < 0) or np.any(d < 0):
        raise BoundError("distances must be >= 0 (inf allowed for unreachable pairs, NaN not)")
    return b, d0, d


def _leg_cost(remaining: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """remaining * distance with 0 * inf = 0 (a leg travelled only with probability 0 costs nothing)."""
    with np.errstate(invalid="ignore"):
        cost = remaining * distance
    return np.where(remaining > 0, cost, 0.0)


def expected_cost(
    order: Sequence[int], belief: np.ndarray | Sequence[float], start_m: np.ndarray | Sequence[float], leaf_m: np.ndarray
) -> float:
    """Expected travel of visiting the leaves in ``order`` (every leaf once) until the target is found."""
    b, d0, d = _check_instance(belief, start_m, leaf_m)
    order = [int(i) for i in order]
    if sorted(order) != list(range(b.size)):
        raise BoundError(f"order: {order} must be a permutation of 0..{b.size - 1}")
    idx = np.asarray(order)
    legs = np.concatenate([[d0[idx[0]]], d[idx[:-1], idx[1:]]])
    remaining = np.clip(1.0 - np.concatenate([[0.0], np.cumsum(b[idx])[:-1]]), 0.0, None)
    return float(_leg_cost(remaining, legs).sum())


def brute_force_bound(
    belief: np.ndarray | Sequence[float], start_m: np.ndarray | Sequence[float], leaf_m: np.ndarray
) -> BoundResult:
    """The optimum by trying every order (reference for tests; L <= BRUTE_FORCE_MAX_LEAVES)."""
    b, d0, d = _check_instance(belief, start_m, leaf_m)
    if b.size > BRUTE_FORCE_MAX_LEAVES:
        raise TooManyLeaves(f"brute force: {b.size} leaves > {BRUTE_FORCE_MAX_LEAVES}")
    best = BoundResult(math.inf, tuple(range(b.size)))
    for order in itertools.permutations(range(b.size)):
        cost = expected_cost(order, b, d0, d)
        if cost < best.expected_m:
            best = BoundResult(cost, tuple(order))
    return best


def _held_karp(b: np.ndarray, d0: np.ndarray, d: np.ndarray) -> BoundResult:
    """The programme of the module docstring with remaining mass ``b.sum() - b(S)``.

    ``b`` need not sum to 1: with the least likely leaves left out it gives the certified lower
    bound of ``bounded_expected_distance``.
    """
    n = b.size
    total = float(b.sum())
    full = (1 << n) - 1
    masks = np.arange(1 << n, dtype=np.int64)
    j_bits = np.left_shift(1, np.arange(n, dtype=np.int64))
    bits = (masks[:, None] & j_bits[None, :]) != 0  # (2^n, n)
    remaining = np.clip(total - bits.astype(np.float64) @ b, 0.0, None)
    sizes = bits.sum(axis=1)
    value = np.full((1 << n, n), np.inf)
    # The first leg is travelled with the whole (possibly reduced) mass still unfound: total * d0[j]
    # (seeding with d0[j] alone overstated reduced instances, whose total is < 1).
    value[j_bits, np.arange(n)] = _leg_cost(np.full(n, total), d0)
    d_t = d.T  # d_t[j, i] = d(i, j)
    for size in range(2, n + 1):
        layer = masks[sizes == size]
        for start in range(0, layer.size, _BLOCK_MASKS):
            block = layer[start : start + _BLOCK_MASKS]
            in_block = bits[block]  # (m, n): j in the subset
            prev = np.where(in_block, block[:, None] ^ j_bits[None, :], 0)  # subset before j
            # candidate[m, j, i] = V[prev(m, j), i] + remaining(prev) * d(i, j); V[0, :] is inf
            candidate = value[prev] + _leg_cost(remaining[prev][:, :, None], d_t[None, :, :])
            value[block] = np.where(in_block, candidate.min(axis=2), np.inf)
    last = int(np.argmin(value[full]))
    optimum = float(value[full, last])
    if not math.isfinite(optimum):
        return BoundResult(optimum, tuple(range(n)))
    # Walk back: the predecessor of j in S is an i achieving V[S, j] (recomputed, O(n) per step).
    order = [last]
    mask, j = full, last
    while mask != (1 << j):
        prev = mask ^ (1 << j)
        options = value[prev] + _leg_cost(np.full(n, remaining[prev]), d[:, j])
        i = int(np.argmin(options))
        order.append(i)
        mask, j = prev, i
    order.reverse()
    return BoundResult(optimum, tuple(order))


def optimal_expected_distance(
    belief: np.ndarray | Sequence[float],
    start_m: np.ndarray | Sequence[float],
    leaf_m: np.ndarray,
    max_leaves: int = HARD_MAX_LEAVES,
) -> BoundResult:
    """Exact minimum over visiting orders of the expected travel until the target is found.

    ``belief[i]``: probability that the target is in leaf i (sums to 1); ``start_m[i]``: distance from
    the start to leaf i; ``leaf_m[i, j]``: distance between leaves. Raises ``TooManyLeaves`` above
    ``max_leaves`` (and never solves more than ``HARD_MAX_LEAVES``).
    """
    b, d0, d = _check_instance(belief, start_m, leaf_m)
    limit = min(max_leaves, HARD_MAX_LEAVES)
    if b.size > limit:
        raise TooManyLeaves(f"{b.size} leaves > {limit}: the exact programme needs 2^{b.size} x {b.size} states")
    return _held_karp(b, d0, d)


@dataclass(frozen=True)
class BoundInterval:
    """The optimum lies in [lower_m, upper_m]; equal (``exact``) when every leaf was in the programme."""

    lower_m: float
    upper_m: float
    exact: bool
    leaves: int  # leaves of the instance
    solved_leaves: int  # leaves inside the exact programme
    dropped_mass: float  # belief of the leaves left out
    order: tuple[int, ...]  # a full order whose expected cost is upper_m

    @property
    def relative_gap(self) -> float:
        """(upper - lower) / upper; 0 when exact (or both 0)."""
        if self.upper_m <= 0 or not math.isfinite(self.upper_m):
            return 0.0 if self.upper_m == self.lower_m else math.inf
        return (self.upper_m - self.lower_m) / self.upper_m


def bounded_expected_distance(
    belief: np.ndarray | Sequence[float],
    start_m: np.ndarray | Sequence[float],
    leaf_m: np.ndarray,
    max_leaves: int = DEFAULT_MAX_LEAVES,
) -> BoundInterval:
    """The exact optimum for L <= ``max_leaves``; above, a certified interval around it.

    Above the limit the ``max_leaves`` most likely leaves are solved exactly with their unnormalised
    belief (remaining mass = their total minus the visited part). Whenever the distances obey the
    triangle inequality (any shortest-path metric, the scene-graph metric included), deleting a leaf z
    from an order never increases its cost once z's mass is also taken off every leg (the legs
    x -> z -> y shrink to x -> y), so that optimum is a LOWER bound on the full optimum. The UPPER
    bound is the exact expected cost of a real full order: the reduced optimum followed by the left-out
    leaves in nearest-neighbour order. The gap is at most (left-out mass) x (length of that order).
    """
    b, d0, d = _check_instance(belief, start_m, leaf_m)
    n = b.size
    limit = min(max_leaves, HARD_MAX_LEAVES)
    if limit < 1:
        raise BoundError(f"max_leaves: {max_leaves!r} must be >= 1")
    if n <= limit:
        result = _held_karp(b, d0, d)
        return BoundInterval(result.expected_m, result.expected_m, True, n, n, 0.0, result.order)
    keep = np.sort(np.argsort(-b, kind="stable")[:limit])
    reduced = _held_karp(b[keep], d0[keep], d[np.ix_(keep, keep)])
    prefix = [int(keep[i]) for i in reduced.order]
    order = nearest_neighbour_completion(prefix, d0, d)
    upper = expected_cost(order, b, d0, d)
    dropped = float(1.0 - b[keep].sum())
    return BoundInterval(reduced.expected_m, upper, False, n, limit, max(dropped, 0.0), order)


def nearest_neighbour_completion(
    prefix: Sequence[int], start_m: np.ndarray | Sequence[float], leaf_m: np.ndarray
) -> tuple[int, ...]:
    """``prefix`` followed by the unvisited leaves in nearest-neighbour order (ties: lowest index).

    Makes a full order out of an episode's realised prefix so its expected cost can be compared with
    the optimum (any full order costs at least the optimum)."""
    d0 = np.asarray(start_m, dtype=np.float64)
    d = np.asarray(leaf_m, dtype=np.float64)
    n = d0.size
    order = [int(i) for i in prefix]
    if len(set(order)) != len(order) or any(not 0 <= i < n for i in order):
        raise BoundError(f"prefix: {order} must hold distinct leaf indices in 0..{n - 1}")
    left = [i for i in range(n) if i not in set(order)]
    here = d0 if not order else d[order[-1]]
    while left:
        nxt = min(left, key=lambda i: (here[i], i))
        order.append(nxt)
        left.remove(nxt)
        here = d[nxt]
    return tuple(order)
