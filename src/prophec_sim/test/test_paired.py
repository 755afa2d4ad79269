"""Paired statistics on synthetic rows whose answers are known without the code under test."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prophec_sim.evaluation import paired, results, summary

SCENARIO = "fully_known"


def row(problem: int, method: str, metres: float, found: bool = True, bound_usable: bool = False) -> dict[str, object]:
    """A synthetic episode row: only what the paired statistics and the summary read is meaningful."""
    out: dict[str, object] = {name: 0.0 for name in results.CSV_FIELDS}
    out.update(
        problem_id=f"p{problem:04d}", scenario=SCENARIO, method=method, found=found, leaf_steps=1,
        astar_m=metres, ratio_oracle_astar=1.0, ratio_bound=2.0 if bound_usable else math.nan,
        ratio_order_bound=1.5 if bound_usable else math.nan, bound_usable=bound_usable,
        bound_lower_m=1.0 if bound_usable else math.nan, order_expected_m=1.5, planning_ms="1.0",
    )
    return out


def test_a_constant_shift_has_a_zero_width_paired_interval() -> None:
    # greedy travels anything from 5 to 95 m; PROPHE-C exactly 3 m less on every problem. The answer
    # is -3 with no uncertainty at all, while the per-method intervals are wide and overlap.
    rng = np.random.default_rng(0)
    base = rng.uniform(5.0, 95.0, size=60)
    rows = [row(i, "greedy_lang_sm", float(m)) for i, m in enumerate(base)]
    rows += [row(i, "prophec_sm", float(m) - 3.0) for i, m in enumerate(base)]
    diff = paired.paired_difference(rows, SCENARIO, "prophec_sm", "greedy_lang_sm", np.random.default_rng(1), 500)
    assert diff.difference_m.n == 60
    assert diff.difference_m.mean == pytest.approx(-3.0)
    assert diff.difference_m.low == pytest.approx(-3.0) and diff.difference_m.high == pytest.approx(-3.0)
    assert diff.share_shorter == 1.0
    cells = summary.summarise(rows, seed=0, resamples=500)
    widths = [c.distance_m.high - c.distance_m.low for c in cells]
    assert all(w > 6.0 for w in widths)  # unpaired: the two intervals overlap by far


def test_paired_interval_agrees_with_the_normal_theory_interval() -> None:
    # differences ~ N(-2, 1), n = 400: the 95% interval is mean +- 1.96 * s / sqrt(n) (about +-0.098)
    rng = np.random.default_rng(7)
    n = 400
    base = rng.uniform(10.0, 80.0, size=n)
    delta = rng.normal(-2.0, 1.0, size=n)
    rows = [row(i, "greedy_domain", float(b)) for i, b in enumerate(base)]
    rows += [row(i, "prophec_domain", float(b + d)) for i, (b, d) in enumerate(zip(base, delta))]
    est = paired.paired_difference(rows, SCENARIO, "prophec_domain", "greedy_domain", np.random.default_rng(3), 4000)
    half = 1.96 * delta.std(ddof=1) / math.sqrt(n)
    assert est.difference_m.mean == pytest.approx(delta.mean())
    assert est.difference_m.low == pytest.approx(delta.mean() - half, abs=0.15 * half)
    assert est.difference_m.high == pytest.approx(delta.mean() + half, abs=0.15 * half)
    assert est.share_shorter == pytest.approx(float(np.mean(delta < 0)))


def test_only_problems_both_methods_solved_are_paired() -> None:
    rows = [row(0, "greedy_domain", 10.0), row(0, "prophec_domain", 4.0)]
    rows += [row(1, "greedy_domain", 10.0, found=False), row(1, "prophec_domain", 1.0)]
    rows += [row(2, "greedy_domain", 7.0)]  # prophec_domain has no row for p0002
    est = paired.paired_difference(rows, SCENARIO, "prophec_domain", "greedy_domain", np.random.default_rng(0), 100)
    assert est.difference_m.n == 1 and est.difference_m.mean == pytest.approx(-6.0)


def test_win_shares_split_ties_and_count_a_miss_as_infinitely_far() -> None:
    methods = ["random", "greedy_domain", "prophec_domain"]
    rows = [row(0, "random", 9.0), row(0, "greedy_domain", 5.0), row(0, "prophec_domain", 6.0)]  # greedy
    rows += [row(1, "random", 9.0), row(1, "greedy_domain", 4.0), row(1, "prophec_domain", 4.0)]  # tie
    rows += [row(2, "random", 30.0), row(2, "greedy_domain", 1.0, found=False), row(2, "prophec_domain", 50.0)]
    rows += [row(3, "random", 1.0)]  # not every method ran p0003: left out
    shares, n = paired.win_shares(rows, SCENARIO, methods)
    assert n == 3
    assert shares == pytest.approx({"random": 1 / 3, "greedy_domain": 1.5 / 3, "prophec_domain": 0.5 / 3})
    assert sum(shares.values()) == pytest.approx(1.0)


def test_comparison_pairs_greedy_with_the_same_prior_then_prophec_against_all() -> None:
    methods = ["random", "greedy_domain", "greedy_lang_sm", "prophec_sm", "prophec_domain"]
    pairs = paired.comparison_pairs(methods)
    assert pairs[:2] == [("prophec_sm", "greedy_lang_sm"), ("prophec_domain", "greedy_domain")]
    assert set(pairs[2:]) == {
        ("prophec_sm", "random"), ("prophec_sm", "greedy_domain"), ("prophec_sm", "prophec_domain"),
        ("prophec_domain", "random"), ("prophec_domain", "greedy_lang_sm"),
    }
    assert paired.greedy_reference("prophec_sm", methods) == "greedy_lang_sm"
    assert paired.greedy_reference("random", methods) is None
    assert paired.greedy_reference("greedy_domain", methods) is None


def test_ratio_to_the_bound_only_over_problems_where_every_method_has_one() -> None:
    # greedy has a bound on p0 and p1, PROPHE-C on p1 and p2: only p1 is common
    rows = [row(0, "greedy_domain", 5.0, bound_usable=True), row(1, "greedy_domain", 5.0, bound_usable=True)]
    rows += [row(2, "greedy_domain", 5.0)]
    rows += [row(0, "prophec_domain", 5.0), row(1, "prophec_domain", 5.0, bound_usable=True)]
    rows += [row(2, "prophec_domain", 5.0, bound_usable=True)]
    cells = summary.summarise(rows, seed=0, resamples=100)
    assert [c.bound_problems for c in cells] == [1, 1]
    assert [c.ratio_bound.n for c in cells] == [1, 1]
    assert [c.ratio_order_bound.n for c in cells] == [1, 1]
    text = summary.markdown_summary(cells, {"houses": "data set, test (houses 500..699)"}, 100)
    assert "over the 1 problems whose bound exists for every method" in text
    assert "## fully_known: data set, test (houses 500..699)" in text
