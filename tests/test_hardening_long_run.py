"""Long run, short version: consecutive episodes through one never-restarted node trio.

The full run (``python -m prophec_sim.hardening.long_run --episodes 100``) prints memory growth
from episode 10 to 100; here every episode must equal the runner's and the nodes must not leak file
descriptors or threads. Memory is reported, not asserted (resident memory moves with allocator and
DDS pool behaviour, so a bound would flake).
"""

from __future__ import annotations


import pytest

#: Episodes in the test (the script runs 100).
EPISODES = 15
#: Episode after which fds / threads are the reference (warm-up: lazily created DDS entities).
REFERENCE = 5
#: File descriptors a node may gain after warm-up (DDS may open a socket for a late-matched reader).
FD_SLACK = 2
#: Threads a node may gain after warm-up.
THREAD_SLACK = 1
PROBLEM_SEED = 77


#: Monitor node name of this module's ``session`` (tests/conftest.py).
SESSION_MONITOR = "prophec_long_run_test"


@pytest.mark.ros
def test_consecutive_episodes_match_the_runner_without_fd_or_thread_growth(session) -> None:
    from prophec_sim.hardening.long_run import FAST_METHODS, long_run, make_requests

    requests = make_requests(session.house, EPISODES, PROBLEM_SEED, prefix="lr")
    assert {r.method for r in requests} == set(FAST_METHODS)
    assert len({r.target for r in requests}) > 3 and len({r.start_room for r in requests}) > 1
    report = long_run(session, requests)
    print("\n" + "\n".join(report.lines(REFERENCE)))
    assert len(report.outcomes) == EPISODES, session.logs()
    bad = [(o.episode_id, o.request.summary(), o.mismatches) for o in report.outcomes if not o.correct]
    assert not bad, (bad, session.logs())
    assert all(report.running.values())
    for name, growth in report.growth(REFERENCE).items():
        assert growth["fds_last"] <= growth["fds_ref"] + FD_SLACK, (name, growth)
        assert growth["threads_last"] <= growth["threads_ref"] + THREAD_SLACK, (name, growth)
