"""Running the learning evaluation: sequences of episodes that share one experience store.

A *sequence* is the unit of work: across homes, one visiting order of one experience method in one
scenario (a fresh SQLite store, the houses in order, one search each, the store growing); within a
home, the ``searches`` searches of one home for one move probability and scenario (a fresh store; the
experience method on the store, and the zero-shot method on the same problem with nothing learnt).
A zero-shot method across homes is one sequence per scenario (no store: its episodes do not depend
on the order). A sequence runs its episodes one after the other (the store of episode ``i`` holds
episodes ``0..i-1``); sequences run in parallel across spawned worker processes, each writing its
rows to its own CSV when it finishes (``<out>/sequences/``), so an interrupted run resumes by skipping
the sequences already written. Stores are kept in ``<out>/stores/`` (one file per sequence: what a
replay of one of its episodes needs is the store as it was before that episode).

Time in the store: episode ``i`` of a sequence begins at ``i * ACROSS_INTERVAL_S`` (one house a day)
across homes and at ``k * WITHIN_INTERVAL_S`` (one search an hour) within a home: the clock of the
memory's decay.
"""

from __future__ import annotations

import csv
import logging
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from prophec_msgs_py.search import Method, PlannerConfig, Scenario

from prophec_sim.evaluation.learning_problems import (
    eligible_homes,
    home_problems,
    house_problem,
    move_objects,
    split_refs,
    visit_orders,
    within_homes,
)
from prophec_sim.evaluation.problems import EvaluationError, HouseSource, ProblemSpec, _HouseCache

LOG = logging.getLogger(__name__)

#: Seconds between the episodes of a sequence, on the store's clock.
ACROSS_INTERVAL_S = 86_400.0
WITHIN_INTERVAL_S = 3_600.0

STUDY_ACROSS = "across"
STUDY_WITHIN = "within"

SEQUENCES_DIR = "sequences"
STORES_DIR = "stores"

#: Columns of a sequence's CSV (one row per episode).
ROW_FIELDS = (
    "study", "order", "position", "move_p", "scenario", "method", "problem_id", "house_ref", "start_room",
    "target", "seed", "found", "outcome", "leaf_steps", "astar_m", "graph_m", "oracle_astar_m",
    "store_episodes", "moved", "target_moved", "planning_median_ms", "episode_s",
)
_INT_FIELDS = {"order", "position", "seed", "leaf_steps", "store_episodes", "moved"}
_FLOAT_FIELDS = {"move_p", "astar_m", "graph_m", "oracle_astar_m", "planning_median_ms", "episode_s"}
_BOOL_FIELDS = {"found", "target_moved"}


@dataclass(frozen=True)
class Sequence_:
    """One unit of work (module docstring). ``index``: the order (across) or the home's ref (within)."""

    study: str
    index: str
    scenario: str
    method: str
    move_p: float = 0.0
    reference: str = ""  # within a home: the zero-shot method run on the same problems

    @property
    def name(self) -> str:
        p = f"-p{self.move_p:g}" if self.study == STUDY_WITHIN else ""
        return f"{self.study}-{self.index.replace('.json', '')}{p}-{self.scenario}-{self.method}"


@dataclass(frozen=True)
class RunSetup:
    """What every worker needs to run any sequence."""

    source: HouseSource
    seed: int
    orders: int
    homes: int
    searches: int
    config: PlannerConfig
    out_dir: Path
    log_level: int = logging.WARNING


_SETUP: RunSetup | None = None
_HOUSES: _HouseCache | None = None


def init_worker(setup: RunSetup) -> None:
    """Process initialiser: the setup and a house cache (language models load on first use, once)."""
    global _SETUP, _HOUSES
    if multiprocessing.parent_process() is not None:
        logging.basicConfig(level=setup.log_level, format="%(levelname)s %(name)s: %(message)s")
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the workers
    _SETUP, _HOUSES = setup, _HouseCache(setup.source)


def _is_experience(method: str) -> bool:
    from prophec_planner.methods import method_spec

    return method_spec(method).experience


def _fresh_store(path: Path) -> Any:
    """A new, empty SQLite experience store at ``path`` (an earlier file of the sequence is replaced)."""
    from prophec_planner.experience.sqlite_store import open_store

    for suffix in ("", "-wal", "-shm"):
        Path(f"{path}{suffix}").unlink(missing_ok=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    return open_store(path)


def _episode_row(seq: Sequence_, position: int, spec: ProblemSpec, result: Any, store_episodes: int,
                 moved: int, target_moved: bool, episode_s: float) -> dict[str, Any]:
    import numpy as np

    times = np.asarray(result.planning_times_s, dtype=float) * 1e3
    return {
        "study": seq.study, "order": int(seq.index) if seq.study == STUDY_ACROSS else -1, "position": position,
        "move_p": seq.move_p, "scenario": seq.scenario, "method": str(result.method.value), "problem_id": spec.problem_id,
        "house_ref": spec.house_ref, "start_room": spec.start_room, "target": spec.target, "seed": spec.seed,
        "found": result.found, "outcome": result.outcome.value, "leaf_steps": result.leaf_steps,
        "astar_m": result.astar_distance_m, "graph_m": result.graph_distance_m,
        "oracle_astar_m": result.oracle_astar_m, "store_episodes": store_episodes, "moved": moved,
        "target_moved": target_moved, "planning_median_ms": float(np.median(times)) if times.size else math.nan,
        "episode_s": episode_s,
    }


def _run_one(house: Any, spec: ProblemSpec, scenario: str, method: str, config: PlannerConfig, store: Any,
             now_s: float) -> tuple[Any, float]:
    """One episode (the runner's loop), learning into ``store`` when it is given; (result, seconds)."""
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode

    assert _SETUP is not None
    started = time.perf_counter()
    link_model = _SETUP.source.link_model_of(house)
    result = run_episode(house, Problem(spec.start_room, spec.target, Scenario(scenario)), Method(method),
                         replace(config, seed=spec.seed), link_model, experience=store, now_s=now_s)
    return result, time.perf_counter() - started


def run_sequence(seq: Sequence_) -> list[dict[str, Any]]:
    """Run one sequence in this worker and return its rows (module docstring)."""
    setup, houses = _SETUP, _HOUSES
    if setup is None or houses is None:
        raise EvaluationError("run_sequence called in a process without init_worker")
    refs = split_refs(setup.source)
    rows: list[dict[str, Any]] = []
    learns = _is_experience(seq.method)
    store = _fresh_store(setup.out_dir / STORES_DIR / f"{seq.name}.sqlite") if learns else None
    try:
        if seq.study == STUDY_ACROSS:
            visits = visit_orders(refs, setup.orders, setup.seed)[int(seq.index)] if learns else refs
            for position, ref in enumerate(visits):
                house = houses.get(ref)
                spec = house_problem(house, ref, setup.seed)
                episodes = store.info().finished_episodes if store is not None else 0
                result, seconds = _run_one(house, spec, seq.scenario, seq.method, setup.config, store,
                                           position * ACROSS_INTERVAL_S)
                rows.append(_episode_row(seq, position if learns else -1, spec, result, episodes, 0, False, seconds))
        else:
            ref = seq.index
            house = houses.get(ref)
            link_model = setup.source.link_model_of(house)
            for k, spec in enumerate(home_problems(house, ref, setup.searches, setup.seed)):
                moves: list[Any] = []
                if k > 0:
                    house, moves = move_objects(house, link_model, seq.move_p, setup.seed, ref, k)
                target_moved = any(m.label == spec.target for m in moves)
                episodes = store.info().finished_episodes if store is not None else 0
                now = k * WITHIN_INTERVAL_S
                for method, learning_store in ((seq.method, store), (seq.reference, None)):
                    result, seconds = _run_one(house, spec, seq.scenario, method, setup.config, learning_store, now)
                    rows.append(_episode_row(seq, k + 1, spec, result, episodes, len(moves), target_moved, seconds))
    finally:
        if store is not None:
            store.close()
    return rows


# -- the sequence files and the pool ------------------------------------------------------------------


MANIFEST_JSON = "run.json"

#: Version of the sequence CSVs and the manifest (a resume refuses other versions).
RUN_FORMAT = "prophec-learning/1"


def manifest(setup: RunSetup) -> dict[str, Any]:
    """What the sequences already written must share with this run: the draws, the planner and the
    experience prior's parameters (a changed pseudo-count strength makes every learner row stale)."""
    from dataclasses import asdict

    from prophec_planner.experience.prior import ExperienceConfig

    planner = asdict(setup.config)
    planner.pop("seed")  # per problem
    return {"format": RUN_FORMAT, "seed": setup.seed, "source": setup.source.describe(), "planner": planner,
            "searches": setup.searches, "experience": asdict(ExperienceConfig()),
            "intervals_s": {"across": ACROSS_INTERVAL_S, "within": WITHIN_INTERVAL_S}}


def prepare_out(setup: RunSetup, fresh: bool) -> None:
    """Check (or, ``fresh``, clear) ``out_dir`` against this run's manifest, then write it."""
    import json
    import shutil

    out = setup.out_dir
    path = out / MANIFEST_JSON
    wanted = json.loads(json.dumps(manifest(setup)))
    if fresh:
        for name in (SEQUENCES_DIR, STORES_DIR):
            shutil.rmtree(out / name, ignore_errors=True)
        path.unlink(missing_ok=True)
    if (out / SEQUENCES_DIR).exists() and any((out / SEQUENCES_DIR).iterdir()):
        if not path.exists():
            raise EvaluationError(f"{out} holds sequences without {MANIFEST_JSON}: cannot tell what they are; use --fresh")
        held = json.loads(path.read_text(encoding="utf-8"))
        if held != wanted:
            raise EvaluationError(f"{out} holds another run ({held}); this run is {wanted}: use --fresh or another --out")
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(wanted, indent=1) + "\n", encoding="utf-8")


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_rows(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """The sequence's CSV, written whole and renamed into place (a killed run leaves no half file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(".partial")
    with partial.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(ROW_FIELDS)
        for row in rows:
            writer.writerow([_cell(row[name]) for name in ROW_FIELDS])
    os.replace(partial, path)


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The typed rows of one sequence's CSV."""
    out = []
    with path.open(newline="", encoding="utf-8") as handle:
        for raw in csv.DictReader(handle):
            row: dict[str, Any] = dict(raw)
            for name in _INT_FIELDS:
                row[name] = int(row[name])
            for name in _FLOAT_FIELDS:
                row[name] = float(row[name])
            for name in _BOOL_FIELDS:
                row[name] = row[name] == "1"
            out.append(row)
    return out


def run_sequences(setup: RunSetup, sequences: Sequence[Sequence_], workers: int, progress: bool,
                  on_done: Callable[[Sequence_, list[dict[str, Any]]], None]) -> list[str]:
    """Run the sequences without a CSV yet (in-process for one worker, else a spawned pool), writing
    each one's CSV as it finishes; the errors (one line per failed sequence)."""
    from tqdm import tqdm

    todo = [s for s in sequences if not (setup.out_dir / SEQUENCES_DIR / f"{s.name}.csv").exists()]
    for s in sequences:
        if s not in todo:
            on_done(s, read_rows(setup.out_dir / SEQUENCES_DIR / f"{s.name}.csv"))
    errors: list[str] = []
    bar = tqdm(total=len(todo), desc="sequences", unit="seq", disable=not progress)

    def finished(seq: Sequence_, rows: list[dict[str, Any]]) -> None:
        write_rows(setup.out_dir / SEQUENCES_DIR / f"{seq.name}.csv", rows)
        on_done(seq, rows)
        bar.update()

    try:
        if workers == 1:
            init_worker(setup)
            for seq in todo:
                try:
                    finished(seq, run_sequence(seq))
                except Exception as err:  # one broken sequence must not lose the run
                    errors.append(f"{seq.name}: {type(err).__name__}: {err}")
                    LOG.error("sequence failed: %s", errors[-1])
            return errors
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=context, initializer=init_worker, initargs=(setup,)) as pool:
            pending: dict[Future[list[dict[str, Any]]], Sequence_] = {pool.submit(run_sequence, s): s for s in todo}
            try:
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for future in done:
                        seq = pending.pop(future)
                        try:
                            finished(seq, future.result())
                        except Exception as err:
                            errors.append(f"{seq.name}: {type(err).__name__}: {err}")
                            LOG.error("sequence failed: %s", errors[-1])
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                for worker in multiprocessing.active_children():
                    worker.terminate()
                raise
    finally:
        bar.close()
    return errors


def _eligible(source: HouseSource, searches: int, seed: int, cache: Path | None) -> tuple[str, ...]:
    """``learning_problems.eligible_homes`` of the split, kept in ``cache`` (a JSON file naming what it
    was computed for): the draw loads every house, a resumed run need not."""
    import json

    key = {"source": source.describe(), "searches": searches, "seed": seed}
    if cache is not None and cache.exists():
        held = json.loads(cache.read_text(encoding="utf-8"))
        if held.get("key") == key:
            return tuple(held["homes"])
    homes = eligible_homes(source, split_refs(source), searches, seed)
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps({"key": key, "homes": list(homes)}, indent=1) + "\n", encoding="utf-8")
    return homes


ELIGIBLE_JSON = "eligible_homes.json"


def plan_sequences(study: str, source: HouseSource, seed: int, orders: int, homes: int, searches: int,
                   scenarios: Sequence[str], learners: Sequence[str], zero_shot: Sequence[str],
                   move_ps: Sequence[float], within_method: str, within_reference: str,
                   out_dir: Path | None = None, orders_from: int = 0) -> list[Sequence_]:
    """The sequences of a study, in a fixed order: the zero-shot ones first, then order by order (home
    by home), every scenario and method of one before the next, so that a run cut short holds whole
    orders (homes) of every scenario. ``orders_from`` > 0: only orders ``orders_from..orders-1`` and no
    zero-shot sequence (a second process sharing the work of one run, in another folder)."""
    out: list[Sequence_] = []
    if study == STUDY_ACROSS:
        if not 0 <= orders_from < orders:
            raise EvaluationError(f"orders from: {orders_from!r} must be in 0..{orders - 1}")
        for scenario in scenarios if orders_from == 0 else ():
            out += [Sequence_(STUDY_ACROSS, "-1", scenario, m) for m in zero_shot]
        for o in range(orders_from, orders):
            for scenario in scenarios:
                out += [Sequence_(STUDY_ACROSS, str(o), scenario, m) for m in learners]
    elif study == STUDY_WITHIN:
        cache = None if out_dir is None else out_dir / ELIGIBLE_JSON
        chosen = within_homes(_eligible(source, searches, seed, cache), homes, seed)
        for ref in chosen:
            for p in move_ps:
                for scenario in scenarios:
                    out.append(Sequence_(STUDY_WITHIN, ref, scenario, within_method, float(p), within_reference))
    else:
        raise EvaluationError(f"study: {study!r} is not one of {[STUDY_ACROSS, STUDY_WITHIN]}")
    return out


def stored_rows(out_dir: Path, sequences: Sequence[Sequence_]) -> tuple[list[dict[str, Any]], int]:
    """The rows of the sequences already written (a report of a run cut short) and how many are missing."""
    rows: list[dict[str, Any]] = []
    missing = 0
    for seq in sequences:
        path = out_dir / SEQUENCES_DIR / f"{seq.name}.csv"
        if path.exists():
            rows += read_rows(path)
        else:
            missing += 1
    return rows, missing
