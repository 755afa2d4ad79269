"""``tools/run_tests.py``: parallel xdist workers by default, each on a ROS domain and log folder of its
own, the caller's own xdist options left alone, and "no tests collected" still a failure."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent
RUN_TESTS = ROOT / "tools" / "run_tests.py"
PROBE = ROOT / "tests" / "worker_probe" / "probe_worker_environment.py"
#: Workers of the probe run, and the probe's test count (its PROBES).
PROBE_WORKERS = 2
PROBE_TESTS = 8
#: A nested pytest run starts its own interpreters and workers; on a loaded 2-core machine allow minutes.
RUN_TIMEOUT_S = 240
#: pytest-xdist's "no tests ran" exit code, and what the wrapper turns it into.
PYTEST_NO_TESTS = 5
WRAPPER_FAILURE = 1
BAD_INPUT_EXIT = 2


def _wrapper() -> ModuleType:
    spec = importlib.util.spec_from_file_location("run_tests", RUN_TESTS)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(args: list[str], tmp_path: Path, **env: str) -> subprocess.CompletedProcess[str]:
    environment = {k: v for k, v in os.environ.items() if k != "PYTEST_XDIST_WORKER"}
    environment.update(env)
    return subprocess.run([sys.executable, str(RUN_TESTS), "-p", "no:cacheprovider",
                           "--basetemp", str(tmp_path / "basetemp"), *args],
                          cwd=ROOT, env=environment, capture_output=True, text=True, timeout=RUN_TIMEOUT_S, check=False)


def test_worker_count_is_one_per_core_capped_and_the_variable_overrides_it() -> None:
    wrapper = _wrapper()
    assert wrapper.worker_count({}, 2) == 2
    assert wrapper.worker_count({}, 1) == 1
    assert wrapper.worker_count({}, 64) == wrapper.MAX_WORKERS
    assert wrapper.worker_count({wrapper.WORKERS_VARIABLE: "0"}, 2) == 0
    assert wrapper.worker_count({wrapper.WORKERS_VARIABLE: " 3 "}, 2) == 3
    for bad in ("two", "-1", "1.5"):
        with pytest.raises(wrapper.BadWorkerCount, match=wrapper.WORKERS_VARIABLE):
            wrapper.worker_count({wrapper.WORKERS_VARIABLE: bad}, 2)


def test_xdist_options_are_added_only_when_the_caller_gave_none() -> None:
    wrapper = _wrapper()
    assert wrapper.xdist_arguments(["-q", "tests/test_docs.py"], 2) == ["-n", "2", "--dist", "loadfile"]
    assert wrapper.xdist_arguments(["-k", "name"], 4) == ["-n", "4", "--dist", "loadfile"]
    for chosen in (["-n", "0"], ["-n0"], ["-nauto"], ["--numprocesses=3"], ["--dist", "load"],
                   ["-p", "no:xdist"], ["-pno:xdist"], ["-q", "--maxprocesses", "1"]):
        assert wrapper.xdist_arguments(chosen, 2) == [], chosen
    assert wrapper.xdist_arguments(["-q"], 1) == []
    assert wrapper.xdist_arguments(["-q"], 0) == []
    assert wrapper.xdist_arguments(["-p", "no:randomly"], 2) == ["-n", "2", "--dist", "loadfile"]


def test_each_worker_gets_its_own_locked_domain_and_log_folder(tmp_path: Path) -> None:
    out = tmp_path / "probe"
    out.mkdir()
    done = _run(["-q", "-n", str(PROBE_WORKERS), "--dist", "load", str(PROBE)], tmp_path, PROPHEC_PROBE_OUT=str(out))
    assert done.returncode == 0, done.stdout + done.stderr
    records = [json.loads(p.read_text()) for p in sorted(out.glob("probe-*.json"))]
    assert len(records) == PROBE_TESTS, done.stdout
    by_worker = {r["worker"]: r for r in records}
    assert sorted(by_worker) == [f"gw{i}" for i in range(PROBE_WORKERS)], done.stdout
    for record in records:  # one process per worker, one domain and log folder per process
        assert (record["pid"], record["domain"], record["log_dir"]) == tuple(
            by_worker[record["worker"]][k] for k in ("pid", "domain", "log_dir"))
    domains = [r["domain"] for r in by_worker.values()]
    assert len(set(domains)) == PROBE_WORKERS, by_worker
    runner_domain = done.stdout.split("ROS_DOMAIN_ID=", 1)[1].split(",", 1)[0]
    assert runner_domain.isdigit() and int(runner_domain) not in domains, done.stdout
    for worker, record in by_worker.items():
        assert Path(record["log_dir"]).name == worker and Path(record["log_dir"]).is_dir()
        assert record["discovery"] == "LOCALHOST" and record["lock_held"], record
    assert len({r["log_dir"] for r in by_worker.values()}) == PROBE_WORKERS


def test_a_single_file_runs_without_xdist_on_the_runners_domain(tmp_path: Path) -> None:
    out = tmp_path / "probe"
    out.mkdir()
    done = _run(["-q", str(PROBE)], tmp_path, PROPHEC_PROBE_OUT=str(out), PROPHEC_TEST_WORKERS="0")
    assert done.returncode == 0, done.stdout + done.stderr
    records = [json.loads(p.read_text()) for p in out.glob("probe-*.json")]
    assert len(records) == PROBE_TESTS and {r["worker"] for r in records} == {""}, records
    runner_domain = int(done.stdout.split("ROS_DOMAIN_ID=", 1)[1].split(",", 1)[0])
    assert {r["domain"] for r in records} == {runner_domain} and records[0]["lock_held"]


def test_no_tests_collected_fails_the_run_on_workers_too(tmp_path: Path) -> None:
    done = _run(["-q", str(PROBE), "-k", "no_probe_has_this_name"], tmp_path, PROPHEC_TEST_WORKERS="2",
                PROPHEC_PROBE_OUT=str(tmp_path))
    assert done.returncode == WRAPPER_FAILURE, done.stdout + done.stderr
    assert "collected no tests" in done.stdout and "2 workers" in done.stdout, done.stdout


def test_a_bad_worker_count_is_named_and_nothing_runs(tmp_path: Path) -> None:
    done = _run(["-q", str(PROBE)], tmp_path, PROPHEC_TEST_WORKERS="many", PROPHEC_PROBE_OUT=str(tmp_path))
    assert done.returncode == BAD_INPUT_EXIT
    assert done.stderr.strip().count("\n") == 0 and "PROPHEC_TEST_WORKERS='many'" in done.stderr, done.stderr
    assert not list(tmp_path.glob("probe-*.json"))
