"""Which metric the planners score travel with in the evaluation, and the rule that picks the default.

``prophec_evaluate`` without ``--metric`` runs every planner on its own metric (``PlannerConfig.metric``
None; the paper's rule: scene-graph shortest paths through room centres; PROPHE-C+: straight lines
between stand points, the scene-graph distance between floors); ``--metric grid`` runs PROPHE-C
(``ProphecPlanner(grid_metric=True)``) and PROPHE-C+ (``Metric.GRID``) on grid metres: the geodesic
table of the decision's maps (``SearchState.maps``), the metres the robot drives. The greedy baselines and random do not weigh
distance, so their rows are the same under both settings (``setting_comparison`` checks it: a
difference is a broken comparison). The outcome is the A* metres driven in both runs.

The rule (written before any run; applied by ``main`` to two tuning-split runs):

1. Run ``prophec_evaluate`` on the TUNING split (data-set houses 0..499), ``--problems 100
   --floor-problems 0 --seed 0``, both scenarios, methods ``prophec_minilm, prophec_domain,
   prophec_plus_minilm, prophec_plus_domain`` (and ``greedy_lang_minilm, greedy_domain`` as the
   check above), once without ``--metric`` and once with ``--metric grid`` (same problems, same
   planner seeds).
2. Per cell (scenario x method), the paired difference grid - own of the A* metres over the
   problems both runs found, with a 95 % percentile bootstrap (2000 resamples, bootstrap seed 0):
   ``setting_comparison.compare_runs``.
3. Grid metres become the default of a planner family (the paper's rule: ``prophec_minilm`` and
   ``prophec_domain``; PROPHE-C+: ``prophec_plus_minilm`` and ``prophec_plus_domain``) if in each of
   its four cells (two priors x two scenarios) the mean difference is below 0 m and the interval's
   upper bound is below ``+UPPER_BOUND_LIMIT_M``. Otherwise the family keeps its own metric. Each
   family is decided on its own.

The test split (houses 500..699, 250 problems per scenario) is only reported on, nothing is chosen
there. ``python -m prophec_sim.evaluation.metric_choice OWN_DIR GRID_DIR`` prints the paired tables
and the verdict per family (``--tables-only``: the tables alone, for the test split).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from prophec_msgs_py.search import Method, Scenario

from prophec_sim.evaluation.bootstrap import BOOTSTRAP_RESAMPLES, Estimate
from prophec_sim.evaluation.problems import EvaluationError
from prophec_sim.evaluation.setting_comparison import compare_runs, load_run, markdown

#: A family adopts grid metres only if no cell's 95 % interval reaches this far above 0 (metres):
#: a cell may be inconclusive, but not plausibly worse by more than half a metre.
UPPER_BOUND_LIMIT_M = 0.5

#: The run names ``main`` pairs (folder names do not matter: the order of the arguments does).
OWN_RUN = "own"
GRID_RUN = "grid"


#: The planner families the rule decides, with the methods whose cells it reads.
FAMILIES: Mapping[str, tuple[Method, ...]] = {
    "prophec": (Method.PROPHEC_MINILM, Method.PROPHEC_DOMAIN),
    "prophec_plus": (Method.PROPHEC_PLUS_MINILM, Method.PROPHEC_PLUS_DOMAIN),
}

#: The scenarios every family is decided on.
RULE_SCENARIOS: tuple[Scenario, ...] = (Scenario.FULLY_KNOWN, Scenario.PARTIALLY_OBSERVED)


@dataclass(frozen=True)
class Verdict:
    """The rule's outcome for one family: its cells' paired differences (grid - own) and the choice."""

    family: str
    cells: Mapping[tuple[str, str], Estimate]  # (scenario, method) -> grid - own, metres
    missing: tuple[tuple[str, str], ...]  # cells the runs do not hold

    @property
    def adopt_grid(self) -> bool:
        return not self.missing and all(
            e.n > 0 and e.mean < 0.0 and e.high < UPPER_BOUND_LIMIT_M for e in self.cells.values()
        )

    def text(self) -> str:
        if self.missing:
            return f"{self.family}: undecided, the runs lack " + ", ".join(f"{s}/{m}" for s, m in self.missing)
        failing = [f"{s}/{m} {e.text(2)}" for (s, m), e in self.cells.items()
                   if not (e.n > 0 and e.mean < 0.0 and e.high < UPPER_BOUND_LIMIT_M)]
        if not failing:
            return f"{self.family}: grid metres become the default (every cell: mean < 0, upper < +{UPPER_BOUND_LIMIT_M} m)"
        return f"{self.family}: keeps its own metric; failing cells: " + "; ".join(failing)


def decide(paired: Mapping[tuple[str, str], Estimate]) -> list[Verdict]:
    """The rule of the module doc over paired differences per (scenario, method value)."""
    verdicts = []
    for family, members in FAMILIES.items():
        wanted = [(s.value, m.value) for s in RULE_SCENARIOS for m in members]
        verdicts.append(Verdict(family, {c: paired[c] for c in wanted if c in paired},
                                tuple(c for c in wanted if c not in paired)))
    return verdicts


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("own", type=Path, help="evaluation output folder of the --metric own run")
    parser.add_argument("grid", type=Path, help="evaluation output folder of the --metric grid run (same problems)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    parser.add_argument("--bootstrap-resamples", type=int, default=BOOTSTRAP_RESAMPLES)
    parser.add_argument("--tables-only", action="store_true",
                        help="the paired tables without the rule's verdict (the test split: reported on, nothing chosen)")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    paired: dict[tuple[str, str], Estimate] = {}
    mismatches = 0
    try:
        runs = [load_run(args.own, OWN_RUN), load_run(args.grid, GRID_RUN)]
        for scenario in RULE_SCENARIOS:
            if not any(r["scenario"] == scenario.value for run in runs for r in run.rows):
                continue
            comparison = compare_runs(runs, OWN_RUN, scenario.value, rng, args.bootstrap_resamples)
            mismatches += len(comparison.greedy_mismatches)
            sys.stdout.write(f"## {scenario.value}\n\n" + markdown(comparison, [OWN_RUN, GRID_RUN], OWN_RUN) + "\n")
            for group, method in comparison.cells:
                paired[(scenario.value, method)] = comparison.paired[GRID_RUN][(group, method)]
    except (EvaluationError, OSError, ValueError, KeyError) as err:
        parser.exit(2, f"metric_choice: {err}\n")
    if not args.tables_only:
        sys.stdout.write("## The rule's verdict\n\n" + "\n".join(f"- {v.text()}" for v in decide(paired)) + "\n")
    return 1 if mismatches else 0


if __name__ == "__main__":
    raise SystemExit(main())
