"""The learning evaluation's report: markdown tables, a JSON twin and the two figures, from the rows
of every sequence (``learning_runs``), with the statistics of ``learning_summary``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from prophec_sim.evaluation.bootstrap import BOOTSTRAP_RESAMPLES
from prophec_sim.evaluation.learning_runs import STUDY_ACROSS, STUDY_WITHIN
from prophec_sim.evaluation.learning_summary import (
    ACROSS_TARGET_RATIO,
    EXPERIENCE_BIN,
    HEADLINE_EXPERIENCE,
    HEADLINE_HEADER,
    HEADLINE_MOVE_P,
    HEADLINE_SEARCHES,
    WITHIN_TARGET_REDUCTION,
    PairedRatio,
    across_curve,
    across_headline,
    flat_line,
    headline_line,
    plot_across,
    plot_within,
    within_curve,
    within_headline,
    within_pairs,
)

ACROSS_MD = "learning_across_homes.md"
WITHIN_MD = "learning_within_home.md"
ACROSS_PNG = "learning_across_homes.png"
WITHIN_PNG = "learning_within_home.png"

#: Curve bins shown as table columns (episodes of experience, inclusive ranges).
TABLE_BINS = ((0, 9), (10, 49), (50, 99), (100, 199))


def _rng(seed: int, *keys: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, 2400, *keys]))


def _header_lines(header: Mapping[str, Any]) -> list[str]:
    return [f"- {k}: {v}" for k, v in header.items()] + [""]


def _range_mean(rows: Sequence[Mapping[str, Any]], scenario: str, method: str, low: int, high: int,
                rng: np.random.Generator, resamples: int) -> str:
    """Mean metres over the positions low..high, bootstrap over orders (one value per order)."""
    from prophec_sim.evaluation.bootstrap import bootstrap_mean
    from prophec_sim.evaluation.learning_summary import metres

    per_order: dict[int, list[float]] = {}
    for r in rows:
        if r["scenario"] == scenario and r["method"] == method and low <= int(r["position"]) <= high:
            per_order.setdefault(int(r["order"]), []).append(metres(r))
    values = [float(np.nanmean(v)) for v in per_order.values() if np.isfinite(v).any()]
    return bootstrap_mean(values, rng, resamples).text()


def across_report(rows: Sequence[Mapping[str, Any]], header: Mapping[str, Any], scenarios: Sequence[str],
                  learners: Sequence[str], zero_shot: Sequence[str], headline_method: str, reference: str,
                  out_dir: Path, houses: str, seed: int, resamples: int = BOOTSTRAP_RESAMPLES) -> dict[str, Any]:
    """Across homes: tables (markdown), the figure, and the JSON cells; returns the JSON part."""
    rows = [r for r in rows if r["study"] == STUDY_ACROSS]
    curves, flats, headlines = {}, {}, []
    for si, scenario in enumerate(scenarios):
        for mi, method in enumerate(learners):
            curves[(scenario, method)] = across_curve(rows, scenario, method, _rng(seed, 1, si, mi), EXPERIENCE_BIN,
                                                      resamples)
        for mi, method in enumerate(zero_shot):
            flats[(scenario, method)] = flat_line(rows, scenario, method, _rng(seed, 2, si, mi), resamples)
        if any(r["method"] == headline_method for r in rows) and any(r["method"] == reference for r in rows):
            headlines.append(across_headline(rows, scenario, headline_method, reference, _rng(seed, 3, si),
                                             HEADLINE_EXPERIENCE, resamples))
    lines = ["# Learning across homes", ""] + _header_lines(header)
    lines += [
        "One robot visits every house of the split once, in a seeded order, one search each; an experience "
        "method's store grows episode by episode (a fresh SQLite file per order). Metres = A* path length of "
        "found episodes. Cells: mean over orders of the mean over the positions in range [95% bootstrap over "
        "orders]. Zero-shot methods: mean over all houses [95% bootstrap over houses] (they do not depend on "
        "the order).", "",
    ]
    for si, scenario in enumerate(scenarios):
        cols = [f"{lo}..{hi}" for lo, hi in TABLE_BINS]
        lines += [f"## {scenario}", "", "| method | orders | " + " | ".join(f"experience {c}" for c in cols) + " |",
                  "|---|---|" + "---|" * len(cols)]
        for mi, method in enumerate(learners):
            cells = [_range_mean(rows, scenario, method, lo, hi, _rng(seed, 4, si, mi, lo), resamples)
                     for lo, hi in TABLE_BINS]
            orders = len({int(r["order"]) for r in rows if r["scenario"] == scenario and r["method"] == method})
            lines.append(f"| {method} | {orders} | " + " | ".join(cells) + " |")
        for method in zero_shot:
            est = flats[(scenario, method)]
            lines.append(f"| {method} (zero-shot) | - | " + " | ".join([est.text()] * len(cols)) + " |")
        lines.append("")
    lines += [f"## Headline: after {HEADLINE_EXPERIENCE} houses of experience", "",
              f"Per house: the mean over the orders that visit it after {HEADLINE_EXPERIENCE} or more episodes of "
              f"experience, paired with the reference's metres on the same problem; intervals: 95% percentile "
              f"bootstrap over houses. Target: ratio within {ACROSS_TARGET_RATIO}x.", "", HEADLINE_HEADER]
    lines += [headline_line(h, "houses") for h in headlines] + [""]
    (out_dir / ACROSS_MD).write_text("\n".join(lines) + "\n", encoding="utf-8")
    plot_across(curves, flats, scenarios, out_dir / ACROSS_PNG, houses)
    return {"curves": {f"{s}/{m}": [asdict(p) for p in pts] for (s, m), pts in curves.items()},
            "flat": {f"{s}/{m}": asdict(e) for (s, m), e in flats.items()},
            "headline": [_headline_dict(h) for h in headlines]}


def _headline_dict(h: PairedRatio) -> dict[str, Any]:
    return {k: (v if not isinstance(v, float) or math.isfinite(v) else None) for k, v in asdict(h).items()}


def within_report(rows: Sequence[Mapping[str, Any]], header: Mapping[str, Any], scenarios: Sequence[str],
                  move_ps: Sequence[float], method: str, reference: str, out_dir: Path, houses: str, seed: int,
                  resamples: int = BOOTSTRAP_RESAMPLES) -> dict[str, Any]:
    """Within a home: tables, the figure and the JSON cells."""
    rows = [r for r in rows if r["study"] == STUDY_WITHIN]
    curves, headlines = {}, []
    for si, scenario in enumerate(scenarios):
        for pi, p in enumerate(move_ps):
            pairs = within_pairs(rows, scenario, p, method, reference)
            curves[(scenario, p)] = within_curve(pairs, _rng(seed, 5, si, pi), resamples)
            h = within_headline(pairs, method, reference, scenario, _rng(seed, 6, si, pi), HEADLINE_SEARCHES, resamples)
            headlines.append((p, h))
    first, last = HEADLINE_SEARCHES
    lines = ["# Learning within a home", ""] + _header_lines(header)
    lines += [
        f"Each home: searches 1..k for distinct targets in a row, the store (fresh per home) learning from each; "
        f"between searches each object held by furniture moves with probability p to a furniture piece drawn "
        f"from the fitted domain prior's score for its type. Every search is paired with {reference} on the SAME "
        f"problem (target, start room, object placement) with nothing learnt: what a first search gives. "
        f"Cells: mean A* metres over homes [95% bootstrap over homes]; ratio: summed metres of the "
        f"method over the reference's on the same problems (both found) [95% bootstrap over homes].", "",
    ]
    for scenario in scenarios:
        lines += [f"## {scenario}", "", "| search k | " + " | ".join(
            f"{method} p={p:g} | {reference} p={p:g} | ratio p={p:g}" for p in move_ps) + " |",
            "|---|" + "---|---|---|" * len(move_ps)]
        searches = sorted({pt[0] for p in move_ps for pt in curves[(scenario, p)]})
        for k in searches:
            cells = []
            for p in move_ps:
                point = next((pt for pt in curves[(scenario, p)] if pt[0] == k), None)
                cells += [point[1].text(), point[2].text(), point[3].text(3)] if point else ["n/a"] * 3
            lines.append(f"| {k} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += [f"## Headline: searches {first}..{last} against the same problems searched with nothing learnt", "",
              f"Per home: metres summed over searches {first}..{last} (homes where both found every target); ratio "
              f"of the sums over homes [95% bootstrap over homes]; reduction = 1 - ratio (target: at least "
              f"{100 * WITHIN_TARGET_REDUCTION:.0f} % at p = {HEADLINE_MOVE_P:g}).", "",
              "| p | " + HEADLINE_HEADER.split("\n")[0][2:] + " reduction |",
              "|---|" + HEADLINE_HEADER.split("\n")[1][1:] + "---|"]
    for p, h in headlines:
        reduction = "n/a" if not h.ratio.n else f"{100 * (1 - h.ratio.mean):.1f} % [{100 * (1 - h.ratio.high):.1f}, " \
                                                f"{100 * (1 - h.ratio.low):.1f}]"
        lines.append(f"| {p:g} {headline_line(h, 'homes')} {reduction} |")
    lines.append("")
    (out_dir / WITHIN_MD).write_text("\n".join(lines) + "\n", encoding="utf-8")
    plot_within(curves, scenarios, method, reference, out_dir / WITHIN_PNG, houses)
    return {"curves": {f"{s}/p={p:g}": [{"k": k, "method": asdict(a), "reference": asdict(b), "ratio": asdict(r)}
                                         for k, a, b, r in pts]
                       for (s, p), pts in curves.items()},
            "headline": [dict(_headline_dict(h), move_p=p) for p, h in headlines]}


def write_json(out_dir: Path, study: str, header: Mapping[str, Any], parts: Mapping[str, Any]) -> Path:
    """The report's JSON twin, one file per study (``learning_<study>.json``)."""
    path = out_dir / f"learning_{study}.json"
    path.write_text(json.dumps({"header": dict(header), **parts}, indent=1, default=str) + "\n", encoding="utf-8")
    return path


STUDIES = (STUDY_ACROSS, STUDY_WITHIN)
