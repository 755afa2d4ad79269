"""The learning evaluation's statistics, tables and figures, from its episode rows.

* **Across homes: the curve.** For one method and scenario, the metres of the episode at position
  ``i`` of order ``o`` (``i`` = episodes of experience in the store before it) form a matrix
  (orders x positions). Positions are grouped in bins of ``EXPERIENCE_BIN`` episodes; a bin's value
  per order is the mean over its found episodes; the curve is the mean over orders, its band the
  percentile bootstrap over ORDERS (resampling whole orders: an order's episodes share one store).
  The zero-shot methods do not learn: one episode per house, their mean over the houses is a flat
  line (every order holds every house once).
* **Across homes: the headline.** The experience method against a reference (the fitted domain prior)
  on the houses searched after ``after`` episodes of experience: per house, the mean over the orders
  that visit it at position >= ``after`` (found episodes), paired with the reference's metres on the
  same problem; the mean difference and the ratio of the means with percentile-bootstrap intervals
  that resample HOUSES (the problem-to-problem variation dominates and cancels in the pairing).
* **Within a home.** Search ``k`` of a home (1-based) with the experience method against the zero-shot
  method on the SAME problem (same target, start room and object placement, an empty store: what the
  first search of the day gives, since an experience prior with an empty store decides as its
  zero-shot prior): per ``k`` the mean over homes with a bootstrap over homes; the headline is the
  ratio of the summed metres of searches ``HEADLINE_SEARCHES`` (experience / zero-shot) over the
  homes where both found every target, with a bootstrap over homes; reduction = 1 - ratio.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from prophec_sim.evaluation.bootstrap import BOOTSTRAP_RESAMPLES, CONFIDENCE_LEVEL, Estimate, bootstrap_mean

#: Positions per point of the across-homes curve (episodes of experience).
EXPERIENCE_BIN = 10

#: Episodes of experience after which the across-homes headline compares (50 houses: the target's point).
HEADLINE_EXPERIENCE = 50

#: Searches of a home (1-based, inclusive) the within-home headline sums.
HEADLINE_SEARCHES = (5, 10)

#: Move probability of the within-home headline.
HEADLINE_MOVE_P = 0.1

#: The across-homes headline's ratio that counts as "within 1.1x of the reference", and the
#: within-home headline's reduction that counts as "at least 30 % fewer metres".
ACROSS_TARGET_RATIO = 1.1
WITHIN_TARGET_REDUCTION = 0.30


def metres(row: Mapping[str, Any]) -> float:
    """A found episode's A* metres; NaN for one that did not find the target (left out of means)."""
    return float(row["astar_m"]) if row["found"] else math.nan


@dataclass(frozen=True)
class CurvePoint:
    bin_start: int  # first position of the bin (episodes of experience)
    bin_end: int  # last position, inclusive
    estimate: Estimate  # mean over orders, bootstrap over orders


def across_curve(rows: Sequence[Mapping[str, Any]], scenario: str, method: str, rng: np.random.Generator,
                 bin_size: int = EXPERIENCE_BIN, resamples: int = BOOTSTRAP_RESAMPLES) -> list[CurvePoint]:
    """The binned learning curve of one experience method (module docstring)."""
    cells = [r for r in rows if r["scenario"] == scenario and r["method"] == method and int(r["order"]) >= 0]
    if not cells:
        return []
    orders = sorted({int(r["order"]) for r in cells})
    length = max(int(r["position"]) for r in cells) + 1
    matrix = np.full((len(orders), length), np.nan)
    index = {o: i for i, o in enumerate(orders)}
    for r in cells:
        matrix[index[int(r["order"])], int(r["position"])] = metres(r)
    points = []
    for start in range(0, length, bin_size):
        block = matrix[:, start:start + bin_size]
        with np.errstate(all="ignore"):
            per_order = np.array([np.nanmean(b) if np.isfinite(b).any() else np.nan for b in block])
        points.append(CurvePoint(start, min(start + bin_size, length) - 1, bootstrap_mean(per_order, rng, resamples)))
    return points


def flat_line(rows: Sequence[Mapping[str, Any]], scenario: str, method: str, rng: np.random.Generator,
              resamples: int = BOOTSTRAP_RESAMPLES) -> Estimate:
    """A zero-shot method's mean metres over the houses (bootstrap over houses)."""
    values = [metres(r) for r in rows if r["scenario"] == scenario and r["method"] == method]
    return bootstrap_mean(values, rng, resamples)


@dataclass(frozen=True)
class PairedRatio:
    """Method against reference on paired units: mean difference (m), ratio of means, their intervals."""

    method: str
    reference: str
    scenario: str
    units: int
    method_m: float
    reference_m: float
    difference: Estimate
    ratio: Estimate


def _paired_ratio(method: str, reference: str, scenario: str, a: np.ndarray, b: np.ndarray,
                  rng: np.random.Generator, resamples: int) -> PairedRatio:
    """Difference and ratio of means over units ``(a[i], b[i])``, both resampled by unit."""
    n = a.size
    if n == 0:
        nan = Estimate(math.nan, math.nan, math.nan, 0)
        return PairedRatio(method, reference, scenario, 0, math.nan, math.nan, nan, nan)
    difference = bootstrap_mean(a - b, rng, resamples)
    picks = rng.integers(0, n, size=(resamples, n))
    with np.errstate(all="ignore"):
        ratios = a[picks].sum(axis=1) / b[picks].sum(axis=1)
    tail = 100.0 * (1.0 - CONFIDENCE_LEVEL) / 2.0
    low, high = np.percentile(ratios, [tail, 100.0 - tail])
    ratio = Estimate(float(a.sum() / b.sum()), float(low), float(high), n)
    return PairedRatio(method, reference, scenario, n, float(a.mean()), float(b.mean()), difference, ratio)


def across_headline(rows: Sequence[Mapping[str, Any]], scenario: str, method: str, reference: str,
                    rng: np.random.Generator, after: int = HEADLINE_EXPERIENCE,
                    resamples: int = BOOTSTRAP_RESAMPLES) -> PairedRatio:
    """``method`` after ``after`` episodes of experience against ``reference`` (module docstring)."""
    late: dict[str, list[float]] = defaultdict(list)
    for r in rows:
        if (r["scenario"] == scenario and r["method"] == method and int(r["order"]) >= 0
                and int(r["position"]) >= after and r["found"]):
            late[str(r["problem_id"])].append(float(r["astar_m"]))
    ref = {str(r["problem_id"]): metres(r) for r in rows if r["scenario"] == scenario and r["method"] == reference}
    units = sorted(p for p in late if p in ref and math.isfinite(ref[p]))
    a = np.array([np.mean(late[p]) for p in units], dtype=float)
    b = np.array([ref[p] for p in units], dtype=float)
    return _paired_ratio(method, reference, scenario, a, b, rng, resamples)


def within_pairs(rows: Sequence[Mapping[str, Any]], scenario: str, p: float, method: str,
                 reference: str) -> dict[tuple[str, int], tuple[float, float]]:
    """(home, search) -> (method metres, reference metres) of one scenario and move probability."""
    by: dict[str, dict[tuple[str, int], float]] = {method: {}, reference: {}}
    for r in rows:
        if r["scenario"] == scenario and math.isclose(float(r["move_p"]), p) and r["method"] in by:
            by[str(r["method"])][(str(r["house_ref"]), int(r["position"]))] = metres(r)
    return {key: (value, by[reference][key]) for key, value in by[method].items() if key in by[reference]}


def within_curve(pairs: Mapping[tuple[str, int], tuple[float, float]], rng: np.random.Generator,
                 resamples: int = BOOTSTRAP_RESAMPLES) -> list[tuple[int, Estimate, Estimate, Estimate]]:
    """Per search k: (k, method's mean over homes, reference's mean over homes, the paired ratio of
    their sums over the homes where both found the target, bootstrap over homes)."""
    searches = sorted({k for _, k in pairs})
    out = []
    for k in searches:
        values = [v for (_, kk), v in pairs.items() if kk == k]
        both = np.array([v for v in values if math.isfinite(v[0]) and math.isfinite(v[1])], dtype=float).reshape(-1, 2)
        ratio = _paired_ratio("", "", "", both[:, 0], both[:, 1], rng, resamples).ratio
        out.append((k, bootstrap_mean([v[0] for v in values], rng, resamples),
                    bootstrap_mean([v[1] for v in values], rng, resamples), ratio))
    return out


def within_headline(pairs: Mapping[tuple[str, int], tuple[float, float]], method: str, reference: str,
                    scenario: str, rng: np.random.Generator, searches: tuple[int, int] = HEADLINE_SEARCHES,
                    resamples: int = BOOTSTRAP_RESAMPLES) -> PairedRatio:
    """Summed metres of searches ``searches`` per home, method against reference (module docstring)."""
    first, last = searches
    homes: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for (home, k), value in pairs.items():
        if first <= k <= last:
            homes[home].append(value)
    wanted = last - first + 1
    units = sorted(h for h, v in homes.items() if len(v) == wanted and all(map(math.isfinite, np.ravel(v))))
    a = np.array([sum(v[0] for v in homes[h]) for h in units], dtype=float)
    b = np.array([sum(v[1] for v in homes[h]) for h in units], dtype=float)
    return _paired_ratio(method, reference, scenario, a, b, rng, resamples)


# -- tables and figures -----------------------------------------------------------------------------


def headline_line(h: PairedRatio, unit: str) -> str:
    means = [f"{v:.2f}" if math.isfinite(v) else "n/a" for v in (h.method_m, h.reference_m)]
    return (f"| {h.scenario} | {h.method} | {h.reference} | {h.units} {unit} | {means[0]} | "
            f"{means[1]} | {h.difference.text()} | {h.ratio.text(3)} |")


HEADLINE_HEADER = ("| scenario | method | against | paired units | method m | reference m | "
                   "mean difference m [95% CI] | ratio of means [95% CI] |\n|---|---|---|---|---|---|---|---|")


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_across(curves: Mapping[tuple[str, str], list[CurvePoint]], flats: Mapping[tuple[str, str], Estimate],
                scenarios: Sequence[str], path: Path, houses: str) -> Path:
    """Metres per episode against episodes of experience, one panel per scenario."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(scenarios), figsize=(6.0 * len(scenarios), 4.6), squeeze=False, sharey=True)
    colours = plt.get_cmap("tab10")
    for ax, scenario in zip(axes[0], scenarios):
        learners = [m for (s, m) in curves if s == scenario]
        for i, method in enumerate(learners):
            points = [pt for pt in curves[(scenario, method)] if pt.estimate.n]
            x = [0.5 * (pt.bin_start + pt.bin_end) for pt in points]
            ax.plot(x, [pt.estimate.mean for pt in points], color=colours(i), label=method)
            ax.fill_between(x, [pt.estimate.low for pt in points], [pt.estimate.high for pt in points],
                            color=colours(i), alpha=0.2)
        for j, ((s, method), est) in enumerate(item for item in flats.items() if item[0][0] == scenario):
            ax.axhline(est.mean, color=colours(len(learners) + j), linestyle="--", linewidth=1,
                       label=f"{method} (zero-shot)")
        ax.set_xlabel("episodes of experience in the store")
        ax.set_title(scenario, fontsize=10)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel(f"A* metres per episode (mean of {EXPERIENCE_BIN}-episode bins)")
    fig.suptitle(f"Learning across homes: band = 95% bootstrap over visiting orders\n{houses}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_within(curves: Mapping[tuple[str, float], list[tuple[int, Estimate, Estimate, Estimate]]],
                scenarios: Sequence[str], method: str, reference: str, path: Path, houses: str) -> Path:
    """Metres of search k against k (top) and their paired ratio to the reference (bottom), per move
    probability, one column per scenario."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, len(scenarios), figsize=(6.0 * len(scenarios), 8.4), squeeze=False, sharey="row")
    colours = plt.get_cmap("tab10")
    for ax, scenario in zip(axes[1], scenarios):
        for i, p in enumerate(sorted(p for s, p in curves if s == scenario)):
            points = [pt for pt in curves[(scenario, p)] if pt[3].n]
            k = [pt[0] for pt in points]
            ax.plot(k, [pt[3].mean for pt in points], color=colours(i), marker="o", label=f"p = {p:g}")
            ax.fill_between(k, [pt[3].low for pt in points], [pt[3].high for pt in points], color=colours(i), alpha=0.15)
        ax.axhline(1.0, color="grey", linewidth=0.8)
        ax.set_xlabel("search k in the same home")
        ax.legend(fontsize=7)
    axes[1][0].set_ylabel(f"metres: {method} / {reference}\n(same problems, ratio of sums over homes)")
    for ax, scenario in zip(axes[0], scenarios):
        for i, p in enumerate(sorted(p for s, p in curves if s == scenario)):
            points = [pt for pt in curves[(scenario, p)] if pt[1].n]
            k = [pt[0] for pt in points]
            ax.plot(k, [pt[1].mean for pt in points], color=colours(i), marker="o", label=f"{method}, p = {p:g}")
            ax.fill_between(k, [pt[1].low for pt in points], [pt[1].high for pt in points], color=colours(i), alpha=0.15)
            ax.plot(k, [pt[2].mean for pt in points], color=colours(i), linestyle="--", linewidth=1,
                    label=f"{reference} (empty store), p = {p:g}")
        ax.set_title(scenario, fontsize=10)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("A* metres of search k (mean over homes)")
    fig.suptitle(f"Learning within a home: band = 95% bootstrap over homes\n{houses}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
