"""The paper's evaluation: every method on the same seeded object-search problems, two scenarios.

Protocol (one master seed makes the whole run reproduce):

* **Problems.** Problem ``i`` is drawn from its own stream ``SeedSequence([seed, i])``, so the first N
  problems do not depend on how many are asked for (a run can be extended). A draw picks a house of
  the source (the data set's TEST split by default, houses 500..699; or generator seeds
  ``0 .. house_pool-1``), a start room, and a target object type held by furniture in that house (the
  paper's draw), not lying directly in the start room (visible at the start), whose nearest
  container is reachable by A* (else the draw is repeated). ``floor_problems`` more problems draw
  targets lying on a room's floor from ``SeedSequence([seed, 1, i])``; they are summarised as
  separate rows. The buildings set (``HouseSource.buildings``, ``prophec_evaluate --set buildings``)
  draws its own problems per building size instead (``evaluation.building_set``) and is summarised
  per size (``evaluation.building_summary``). The same problems are used in both scenarios and by every method (paired
  comparisons: ``prophec_sim.evaluation.paired``). The planner seed of the problem
  (``PlannerConfig.seed``) comes from the same stream and is written into the CSV.
* **Episodes** run through ``prophec_sim.episode.runner.run_episode`` (the reference loop the ROS nodes
  reproduce) until the target is observed, with the paper's parameters (``PlannerConfig`` defaults:
  horizon 3, 50 trajectories, 10 hallucinations).
* **Bounds.** The *oracle* distance goes straight to the nearest true container. The *prior's optimal
  bound* is the smallest expected distance achievable by a robot that knows the layout (every room
  and furniture piece: the fully known start, in BOTH scenarios, because the partially observed robot
  does not know the full leaf set and no order over unknown leaves can be scored) but not the
  object: belief = ``softmax_belief(prior logits on the layout graph, temperature)`` over the
  candidate leaves of the planners' leaf rule (``PlannerConfig.leaf_rule``), minimised over visiting orders by
  the exact programme of ``prophec_sim.evaluation.bounds`` (metric: the ground-truth scene-graph distance,
  ``SceneGraph.distance_matrix``, the metric of the episode's ``graph_distance_m``). Above
  ``bound_max_leaves`` leaves it is a certified interval; a ratio is reported only when the
  interval's relative gap is at most ``BOUND_GAP_TOLERANCE`` (exact instances have gap 0).
* **Ratios** (found episodes only): realised A* distance / oracle A* distance; realised scene-graph
  distance / bound; and the expected cost (under the same belief) of the method's realised visiting
  order, completed by nearest neighbour, / bound: the DP can never exceed that expected cost (checked
  and reported).

Outputs in ``--out``: ``episodes.csv`` (one row per episode, appended as episodes finish: an
interrupted run resumes by skipping (problem, scenario, method) rows already there), ``problems.csv``,
``run.json`` (what the run was; a resume must match it), ``summary.md`` + ``summary.json`` (per
scenario: success rate, leaf steps, distance, ratios with seeded percentile-bootstrap 95% confidence
intervals, decision times), and PNG figures: leaf-step histograms per method (paper fig. 5) and leaf
steps against distance with a linear fit per method (paper fig. 6).

Parallelism: a ``ProcessPoolExecutor`` (spawned workers); each worker loads the link model and the
spaCy models its methods need once, in its initialiser, and keeps small per-process caches of houses
and bounds.
"""

from __future__ import annotations

import csv
import itertools
import json
import logging
import multiprocessing
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_planner.methods import zero_shot_methods

from prophec_sim.evaluation.bounds import (
    DEFAULT_MAX_LEAVES,
    HARD_MAX_LEAVES,
)
from prophec_sim.evaluation.building_set import preset_of, sample_building_problems
from prophec_sim.evaluation.building_summary import (
    BuildingGroup,
    buildings_json,
    markdown_buildings,
    summarise_buildings,
)
from prophec_sim.evaluation.figures import plot_figures
from prophec_sim.evaluation.paired import paired_differences
from prophec_sim.evaluation.problems import (
    EvaluationError,
    HouseSource,
    ProblemSpec,
    TargetPlacement,
    building_seeds_label,
    sample_problems,
)
from prophec_sim.evaluation.results import (
    CSV_FIELDS,
    EPISODES_CSV,
    PROBLEMS_CSV,
    TaskKey,
    _cell,
    _write_rows,
    read_episode_rows,
    row_key,
)
from prophec_sim.evaluation.summary import (
    BOOTSTRAP_RESAMPLES,
    SUMMARY_JSON,
    SUMMARY_MD,
    MethodSummary,
    _summary_dict,
    markdown_summary,
    summarise,
)
from prophec_sim.evaluation.tasks import init_worker, run_batch, run_task

LOG = logging.getLogger(__name__)


#: Every zero-shot method: the baselines, PROPHE-C and PROPHE-C+ on each fixed prior (the method
#: table's order). The experience methods learn from a store that grows along a sequence of
#: searches, which the evaluation of learning runs; here each would use an empty store and decide
#: exactly as its zero-shot twin.
DEFAULT_METHODS: tuple[Method, ...] = zero_shot_methods()


DEFAULT_SCENARIOS: tuple[Scenario, ...] = (Scenario.FULLY_KNOWN, Scenario.PARTIALLY_OBSERVED)


#: Problems per scenario (the paper's count), targets held by furniture (the paper's draw).
DEFAULT_PROBLEMS = 250


#: Extra problems per scenario whose target lies on a room's floor (a separate row, not in the paper table).
DEFAULT_FLOOR_PROBLEMS = 40


DEFAULT_OUT_DIR = Path("out/evaluation")


MANIFEST_JSON = "run.json"


#: Version of the run manifest and CSV layout (a resume refuses other versions).
RUN_FORMAT = "prophec-evaluation/2"


@dataclass(frozen=True)
class EvaluationOptions:
    out_dir: Path = DEFAULT_OUT_DIR
    problems: int = DEFAULT_PROBLEMS
    floor_problems: int = DEFAULT_FLOOR_PROBLEMS
    methods: tuple[Method, ...] = DEFAULT_METHODS
    scenarios: tuple[Scenario, ...] = DEFAULT_SCENARIOS
    source: HouseSource = HouseSource()
    seed: int = 0
    workers: int = 1
    resume: bool = True
    bound_max_leaves: int = DEFAULT_MAX_LEAVES
    bootstrap_resamples: int = BOOTSTRAP_RESAMPLES
    config: PlannerConfig = PlannerConfig()
    progress: bool = True
    log_level: int = logging.WARNING

    def validate(self) -> EvaluationOptions:
        if not isinstance(self.floor_problems, int) or self.floor_problems < 0:
            raise EvaluationError(f"floor problems: {self.floor_problems!r} must be a whole number >= 0")
        if not isinstance(self.workers, int) or self.workers < 1:
            raise EvaluationError(f"workers: {self.workers!r} must be a whole number >= 1")
        if not 1 <= self.bound_max_leaves <= HARD_MAX_LEAVES:
            raise EvaluationError(f"bound max leaves: {self.bound_max_leaves!r} must be in 1..{HARD_MAX_LEAVES}")
        if not self.methods or not self.scenarios:
            raise EvaluationError("need at least one method and one scenario")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise EvaluationError(f"seed: {self.seed!r} must be a whole number >= 0")
        return self

    def manifest(self) -> dict[str, Any]:
        """What a resumed run must share with the rows already written."""
        planner = asdict(self.config)
        planner.pop("seed")  # per problem
        return {
            "format": RUN_FORMAT,
            "seed": self.seed,
            "source": self.source.describe(),
            "planner": planner,
            "bound_max_leaves": self.bound_max_leaves,
        }


@dataclass
class EvaluationReport:
    rows: list[dict[str, Any]]
    summaries: list[MethodSummary]
    floor_summaries: list[MethodSummary]
    ran: int
    skipped: int
    errors: list[str]
    wall_s: float
    files: list[Path]
    #: the buildings set: its per-size summaries (empty for houses)
    building_groups: list[BuildingGroup] = field(default_factory=list)


def _prepare_out(options: EvaluationOptions) -> tuple[Path, list[dict[str, Any]]]:
    out = Path(options.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / EPISODES_CSV
    manifest_path = out / MANIFEST_JSON
    manifest = options.manifest()
    if not options.resume:
        for name in (EPISODES_CSV, MANIFEST_JSON):
            (out / name).unlink(missing_ok=True)
    rows: list[dict[str, Any]] = []
    if csv_path.exists():
        if not manifest_path.exists():
            raise EvaluationError(f"{csv_path} exists without {MANIFEST_JSON}: cannot tell what it holds; use --fresh")
        previous = json.loads(manifest_path.read_text(encoding="utf-8"))
        if previous != manifest:
            raise EvaluationError(
                f"{out} holds a different run ({previous}); this run is {manifest}: use --fresh or another --out"
            )
        rows, broken = read_episode_rows(csv_path)
        seen: dict[TaskKey, dict[str, Any]] = {}
        for row in rows:
            seen.setdefault(row_key(row), row)
        if broken or len(seen) != len(rows):
            LOG.warning("%s: dropping %d broken and %d duplicate rows", csv_path, broken, len(rows) - len(seen))
        rows = list(seen.values())
        _write_rows(csv_path, rows)  # always: also ends a complete last row that lost its line break
    else:
        _write_rows(csv_path, [])
    manifest_path.write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return csv_path, rows


def _check_stored(rows: Sequence[Mapping[str, Any]], problems: Sequence[ProblemSpec]) -> None:
    by_id = {p.problem_id: p for p in problems}
    for row in rows:
        spec = by_id.get(row["problem_id"])
        if spec is None:
            continue
        stored = (row["house_ref"], row["start_room"], row["target"], row["seed"], row["placement"])
        wanted = (spec.house_ref, spec.start_room, spec.target, spec.seed, spec.placement)
        if stored != wanted:
            raise EvaluationError(
                f"{row['problem_id']}: stored row {stored} differs from the sampled problem {wanted}; use --fresh"
            )


def _write_problems(path: Path, problems: Sequence[ProblemSpec]) -> None:
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        names = [f.name for f in ProblemSpec.__dataclass_fields__.values()]
        writer.writerow(names)
        for spec in problems:
            writer.writerow([getattr(spec, n) for n in names])


Task = tuple[ProblemSpec, str, str]


def _execute(
    tasks: Sequence[Task],
    options: EvaluationOptions,
    on_row: Callable[[dict[str, Any]], None],
    errors: list[str],
) -> None:
    """Run the tasks (in-process for one worker, else in a spawned pool), calling ``on_row`` in order of completion."""
    from tqdm import tqdm

    methods = [m.value for m in options.methods]
    init_args = (options.source, options.config, options.bound_max_leaves, methods, options.log_level)
    bar = tqdm(total=len(tasks), desc="episodes", unit="ep", disable=not options.progress, smoothing=0.05)

    def failed(task: Task, why: str) -> None:
        message = f"{task[0].problem_id} {task[1]} {task[2]}: {why}"
        LOG.error("episode failed: %s", message)
        errors.append(message)

    try:
        if options.workers == 1:
            init_worker(*init_args)
            for task in tasks:
                try:
                    on_row(run_task(*task))
                except Exception as err:  # one broken episode must not lose the run
                    failed(task, f"{type(err).__name__}: {err}")
                bar.update()
            return
        # One submission per problem: its episodes share the worker's house, A* memo and bounds.
        batches = [list(group) for _, group in itertools.groupby(tasks, key=lambda t: t[0].problem_id)]
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(options.workers, mp_context=context, initializer=init_worker, initargs=init_args) as pool:
            pending: dict[Future[list[tuple[dict[str, Any] | None, str]]], list[Task]] = {}
            queue = iter(batches)
            window = 2 * options.workers  # bounded queue: an interrupt loses little, Ctrl-C is quick
            try:
                for batch in queue:
                    pending[pool.submit(run_batch, batch)] = batch
                    if len(pending) >= window:
                        break
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for future in done:
                        batch = pending.pop(future)
                        try:
                            outcomes = future.result()
                        except Exception as err:  # the worker itself died
                            outcomes = [(None, f"{type(err).__name__}: {err}")] * len(batch)
                        for task, (row, error) in zip(batch, outcomes):
                            if row is None:
                                failed(task, error)
                            else:
                                try:
                                    on_row(row)
                                except Exception as err:
                                    failed(task, f"{type(err).__name__}: {err}")
                        bar.update(len(batch))
                        nxt = next(queue, None)
                        if nxt is not None:
                            pending[pool.submit(run_batch, nxt)] = nxt
            except BaseException:
                # Interrupted (Ctrl-C): drop the queued batches and stop the running ones now; the
                # rows written so far are complete and a rerun resumes after them.
                pool.shutdown(wait=False, cancel_futures=True)
                for worker in multiprocessing.active_children():
                    worker.terminate()
                raise
    finally:
        bar.close()


def run_evaluation(options: EvaluationOptions) -> EvaluationReport:
    """Sample, run what is missing (resuming), summarise, draw. See the module docstring."""
    options.validate()
    started = time.perf_counter()
    csv_path, stored = _prepare_out(options)
    out = csv_path.parent
    LOG.info("sampling problems (seed %d) from %s", options.seed, options.source.split_label)
    if options.source.buildings:  # its own counts per building size; targets on furniture only
        problems = sample_building_problems(options.source, options.seed)
    else:
        problems = sample_problems(options.source, options.problems, options.seed)
        problems += sample_problems(options.source, options.floor_problems, options.seed, TargetPlacement.FLOOR)
    _write_problems(out / PROBLEMS_CSV, problems)
    _check_stored(stored, problems)
    done = {row_key(r) for r in stored}
    tasks = [
        (spec, scenario.value, method.value)
        for spec in problems
        for scenario in options.scenarios
        for method in options.methods
        if (spec.problem_id, scenario.value, method.value) not in done
    ]
    skipped = len(problems) * len(options.scenarios) * len(options.methods) - len(tasks)
    if skipped:
        LOG.info("resuming: %d episodes already in %s, %d to run", skipped, csv_path, len(tasks))
    errors: list[str] = []
    rows = list(stored)
    with csv_path.open("a", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)

        def on_row(row: dict[str, Any]) -> None:
            writer.writerow([_cell(row[name]) for name in CSV_FIELDS])
            handle.flush()
            rows.append(row)

        _execute(tasks, options, on_row, errors)
    wanted_ids = {p.problem_id for p in problems}
    scenarios = [s.value for s in options.scenarios]
    methods = [m.value for m in options.methods]
    selected = [r for r in rows if r["problem_id"] in wanted_ids and r["scenario"] in scenarios and r["method"] in methods]
    order = {key: i for i, key in enumerate((p.problem_id, s, m) for p in problems for s in scenarios for m in methods)}
    selected.sort(key=lambda r: order[row_key(r)])
    if options.source.buildings:
        # Completion order depends on the workers: the set's CSV ends in task order, so that a re-run
        # writes the same file (timing columns aside); rows of other methods or problems stay, last.
        _write_rows(csv_path, sorted(rows, key=lambda r: (order.get(row_key(r), len(order)), row_key(r))))
        return _report_buildings(options, selected, methods, scenarios, csv_path, len(tasks), skipped, errors, started)
    paper = [r for r in selected if r["placement"] == TargetPlacement.FURNITURE.value]
    floor = [r for r in selected if r["placement"] == TargetPlacement.FLOOR.value]
    summaries = summarise(paper, options.seed, options.bootstrap_resamples, methods, scenarios)
    floor_summaries = summarise(floor, options.seed, options.bootstrap_resamples, methods, scenarios)
    differences = paired_differences(paper, options.seed, methods, scenarios, options.bootstrap_resamples)
    wall_s = time.perf_counter() - started
    header = {
        "houses": options.source.split_label,
        "problems per scenario": f"{options.problems} with targets on furniture (the paper's draw: the tables), "
        f"{options.floor_problems} with targets on a room's floor (the floor rows)",
        "source": json.dumps(options.source.describe()),
        "master seed": options.seed,
        "planner": json.dumps(options.manifest()["planner"]),
        "bound": f"exact DP up to {options.bound_max_leaves} leaves, scene-graph metric",
        "episodes": f"{len(selected)} ({len(tasks) - len(errors)} run now, {skipped} resumed, {len(errors)} failed)",
        "wall time this invocation": f"{wall_s:.1f} s with {options.workers} worker(s)",
    }
    (out / SUMMARY_MD).write_text(
        markdown_summary(summaries, header, options.bootstrap_resamples, differences, floor_summaries),
        encoding="utf-8",
    )
    (out / SUMMARY_JSON).write_text(
        json.dumps(
            {
                "header": header,
                "cells": [_summary_dict(s) for s in summaries],
                "floor_cells": [_summary_dict(s) for s in floor_summaries],
                "paired_differences": [_summary_dict(d) for d in differences],
            },
            indent=1,
        )
        + "\n",
        encoding="utf-8",
    )
    files = [csv_path, out / PROBLEMS_CSV, out / MANIFEST_JSON, out / SUMMARY_MD, out / SUMMARY_JSON]
    files += plot_figures(paper, methods, out, options.source.split_label)
    return EvaluationReport(selected, summaries, floor_summaries, len(tasks), skipped, errors, wall_s, files)


def _report_buildings(
    options: EvaluationOptions,
    rows: list[dict[str, Any]],
    methods: list[str],
    scenarios: list[str],
    csv_path: Path,
    ran: int,
    skipped: int,
    errors: list[str],
    started: float,
) -> EvaluationReport:
    """The buildings set's summary (per building size, ``evaluation.building_summary``) and figures
    (per size, in ``<out>/<preset>/``)."""
    out = csv_path.parent
    cap = options.config.max_decisions
    groups = summarise_buildings(rows, options.seed, cap, methods, scenarios, options.bootstrap_resamples)
    wall_s = time.perf_counter() - started
    header = {
        "houses": options.source.split_label,
        "problems per scenario": ", ".join(f"{n} {p}" for p, n in options.source.buildings)
        + " (targets held by furniture; start rooms on the ground floor)",
        "source": json.dumps(options.source.describe()),
        "master seed": options.seed,
        "planner": json.dumps(options.manifest()["planner"]),
        "step cap": f"{cap} decisions per episode",
        "episodes": f"{len(rows)} ({ran - len(errors)} run now, {skipped} resumed, {len(errors)} failed)",
        "episodes' wall time": f"{sum(float(r['episode_s']) for r in rows):.0f} s summed over episodes "
        "(of the invocations that ran them)",
        "wall time this invocation": f"{wall_s:.1f} s with {options.workers} worker(s)",
    }
    (out / SUMMARY_MD).write_text(markdown_buildings(groups, header, options.bootstrap_resamples, cap), encoding="utf-8")
    (out / SUMMARY_JSON).write_text(json.dumps(buildings_json(groups, header), indent=1) + "\n", encoding="utf-8")
    files = [csv_path, out / PROBLEMS_CSV, out / MANIFEST_JSON, out / SUMMARY_MD, out / SUMMARY_JSON]
    for group in groups:
        subset = [r for r in rows if preset_of(str(r["house_ref"])) == group.group]
        (out / group.group).mkdir(exist_ok=True)
        label = f"{group.group}: buildings set, {building_seeds_label(options.source.building_seed_base)}"  # fits the title
        files += plot_figures(subset, methods, out / group.group, label)
    summaries = [c.summary for g in groups for c in g.cells]
    return EvaluationReport(rows, summaries, [], ran, skipped, errors, wall_s, files, groups)
