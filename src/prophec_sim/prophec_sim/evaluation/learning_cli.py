"""``prophec_learning_eval``: the evaluation of learning (experience priors) from the command line.

Two studies (``learning_runs``, ``learning_problems``, ``learning_summary``): *across homes* (one
robot visits every house of the split in seeded orders, its store growing) and *within a home*
(searches in a row in one home, objects moving between them). Example, the published tables::

    prophec_learning_eval --dataset /work/shared/data/houses --study across --workers 2
    prophec_learning_eval --dataset /work/shared/data/houses --study within --workers 2
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from prophec_msgs_py.cli_errors import CliParser, bad_input_guard
from prophec_msgs_py.dataset import Split
from prophec_msgs_py.search import Method, PlannerConfig, Scenario

from prophec_sim.evaluation.bootstrap import BOOTSTRAP_RESAMPLES
from prophec_sim.evaluation.learning_report import STUDIES, across_report, within_report, write_json
from prophec_sim.evaluation.learning_runs import (
    STUDY_ACROSS,
    RunSetup,
    Sequence_,
    manifest,
    plan_sequences,
    prepare_out,
    run_sequences,
    stored_rows,
)
from prophec_sim.evaluation.learning_summary import HEADLINE_MOVE_P
from prophec_sim.evaluation.problems import DEFAULT_HOUSE_POOL, EvaluationError, HouseSource

LOG = logging.getLogger(__name__)

DEFAULT_OUT_DIR = Path("out/learning")
DEFAULT_ORDERS = 10
DEFAULT_HOMES = 40
DEFAULT_SEARCHES = 10
DEFAULT_MOVE_PS = (0.0, HEADLINE_MOVE_P, 0.3)
#: Across homes: the learners (PROPHE-C+ on each language prior and on the uniform prior, seeded with
#: experience), the zero-shot flat lines, and the headline's pair.
DEFAULT_LEARNERS = ("prophec_plus_exp_minilm", "prophec_plus_exp_glove", "prophec_plus_exp_sm",
                    "prophec_plus_exp_uniform")
DEFAULT_ZERO_SHOT = ("prophec_plus_domain", "prophec_plus_minilm", "prophec_plus_glove", "prophec_plus_sm", "random")
HEADLINE_METHOD = "prophec_plus_exp_minilm"
REFERENCE_METHOD = "prophec_plus_domain"
WITHIN_METHOD = "prophec_plus_exp_minilm"
WITHIN_REFERENCE = "prophec_plus_minilm"


def _methods(text: str) -> tuple[str, ...]:
    names = [v.strip() for v in text.split(",") if v.strip()]
    known = {m.value for m in Method}
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"{text!r}: unknown or no method names {unknown}; known: {sorted(known)}")
    return tuple(names)


def _probabilities(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not comma-separated numbers") from None
    if not values or not all(0.0 <= v <= 1.0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: move probabilities must be in [0, 1]")
    return values


def build_parser() -> argparse.ArgumentParser:
    parser = CliParser(prog="prophec_learning_eval",
                       description="Evaluate learning: experience priors across homes and within a home.")
    parser.add_argument("--study", choices=STUDIES, required=True, help="across homes or within a home")
    parser.add_argument("--dataset", type=Path, default=None, help="data-set folder (default: generated houses)")
    parser.add_argument("--split", choices=[s.value for s in Split], default=Split.TEST.value,
                        help="data-set houses: test = 500..699 (default), tuning = 0..499 (for choices)")
    parser.add_argument("--house-pool", type=int, default=DEFAULT_HOUSE_POOL, help="generated houses: seeds 0..N-1")
    parser.add_argument("--orders", type=int, default=DEFAULT_ORDERS, help=f"visiting orders (default {DEFAULT_ORDERS})")
    parser.add_argument("--orders-from", type=int, default=0,
                        help="across: run only orders N..(--orders)-1 and no zero-shot sequence (share one run's work "
                        "between processes with their own --out; copy the sequences together and --report-only)")
    parser.add_argument("--homes", type=int, default=DEFAULT_HOMES, help=f"within: homes (default {DEFAULT_HOMES})")
    parser.add_argument("--searches", type=int, default=DEFAULT_SEARCHES,
                        help=f"within: searches per home (default {DEFAULT_SEARCHES})")
    parser.add_argument("--move-p", type=_probabilities, default=DEFAULT_MOVE_PS,
                        help="within: move probabilities between searches (default 0,0.1,0.3)")
    parser.add_argument("--learners", type=_methods, default=DEFAULT_LEARNERS, help="across: experience methods")
    parser.add_argument("--zero-shot", type=_methods, default=DEFAULT_ZERO_SHOT, help="across: zero-shot flat lines")
    parser.add_argument("--headline", type=_methods, default=(HEADLINE_METHOD, REFERENCE_METHOD),
                        help="across: METHOD,REFERENCE of the headline")
    parser.add_argument("--within", type=_methods, default=(WITHIN_METHOD, WITHIN_REFERENCE),
                        help="within: METHOD,REFERENCE (the reference runs the same problems with nothing learnt)")
    parser.add_argument("--scenarios", default=",".join(s.value for s in Scenario),
                        help="comma-separated scenarios (default both)")
    parser.add_argument("--seed", type=int, default=0, help="master seed")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (sequences run in parallel)")
    parser.add_argument("--max-decisions", type=int, default=PlannerConfig().max_decisions, help="step cap")
    parser.add_argument("--bootstrap-resamples", type=int, default=BOOTSTRAP_RESAMPLES)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT_DIR, help=f"output folder (default {DEFAULT_OUT_DIR})")
    parser.add_argument("--report-dir", type=Path, default=None,
                        help="where the tables and figure go (default --out; docs/evaluation for the published ones)")
    parser.add_argument("--fresh", action="store_true", help="delete the sequences and stores in --out first")
    parser.add_argument("--report-only", action="store_true",
                        help="run nothing: report the sequences already in --out (a run cut short says how many "
                        "are missing)")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return parser


def _check(args: argparse.Namespace) -> tuple[str, ...]:
    """The scenarios; a clear error naming the first bad option."""
    for name in ("orders", "homes", "searches", "workers", "max_decisions", "bootstrap_resamples"):
        value = getattr(args, name)
        if value < 1:
            raise EvaluationError(f"--{name.replace('_', '-')}: {value} must be a whole number >= 1")
    if args.seed < 0:
        raise EvaluationError(f"--seed: {args.seed} must be a whole number >= 0")
    for option in ("headline", "within"):
        if len(getattr(args, option)) != 2:
            raise EvaluationError(f"--{option}: give exactly METHOD,REFERENCE")
    try:
        return tuple(Scenario(s.strip()).value for s in args.scenarios.split(",") if s.strip())
    except ValueError:
        raise EvaluationError(f"--scenarios: {args.scenarios!r} holds an unknown scenario; known: "
                              f"{[s.value for s in Scenario]}") from None


@bad_input_guard("prophec_learning_eval")
def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = getattr(logging, args.log_level)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        scenarios = _check(args)
        source = HouseSource(args.dataset, args.house_pool, args.split)
        setup = RunSetup(source, args.seed, args.orders, args.homes, args.searches,
                         replace(PlannerConfig(), max_decisions=args.max_decisions), args.out, level)
        zero_shot = tuple(dict.fromkeys(args.zero_shot + (args.headline[1],)))
        sequences = plan_sequences(args.study, source, args.seed, args.orders, args.homes, args.searches, scenarios, args.learners,
                                   zero_shot, args.move_p, *args.within, out_dir=args.out,
                                   orders_from=args.orders_from)
        prepare_out(setup, args.fresh and not args.report_only)
    except (EvaluationError, ValueError, OSError) as err:
        parser.exit(2, f"prophec_learning_eval: {err}\n")
    started = time.perf_counter()
    rows: list[dict[str, Any]] = []

    def done(_: Sequence_, new: list[dict[str, Any]]) -> None:
        rows.extend(new)

    missing = 0
    try:
        if args.report_only:
            rows, missing = stored_rows(args.out, sequences)
            errors: list[str] = []
        else:
            errors = run_sequences(setup, sequences, args.workers, not args.no_progress, done)
    except KeyboardInterrupt:
        sys.stderr.write(f"interrupted: finished sequences are in {args.out}; run again to resume\n")
        return 130
    report_dir = args.report_dir or args.out
    report_dir.mkdir(parents=True, exist_ok=True)
    header = {
        "houses": source.split_label, "master seed": args.seed, "scenarios": ", ".join(scenarios),
        "planner": f"PlannerConfig defaults, max_decisions {args.max_decisions}",
        "experience prior": json.dumps(manifest(setup)["experience"]),
        "episodes": f"{len(rows)} in {len(sequences) - missing} sequences ({len(errors)} failed"
                    + (f"; {missing} planned sequences not run" if missing else "") + ")",
        "wall time this invocation": f"{time.perf_counter() - started:.0f} s with {args.workers} worker(s)",
        "command": "prophec_learning_eval " + " ".join(argv if argv is not None else sys.argv[1:]),
    }
    if args.study == STUDY_ACROSS:
        header["orders"] = args.orders
        part = {"across": across_report(rows, header, scenarios, args.learners, zero_shot, *args.headline,
                                        report_dir, source.split_label, args.seed, args.bootstrap_resamples)}
    else:
        header.update({"homes": args.homes, "searches per home": args.searches,
                       "move probabilities": ", ".join(f"{p:g}" for p in args.move_p)})
        part = {"within": within_report(rows, header, scenarios, args.move_p, *args.within, report_dir,
                                        source.split_label, args.seed, args.bootstrap_resamples)}
    write_json(report_dir, args.study, header, part)
    if errors:
        sys.stderr.write(f"{len(errors)} sequences failed:\n" + "\n".join(errors) + "\n")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
