"""A store writer for the crash and sharing tests of ``test_experience_store``: a script file the
tests start with ``subprocess`` (never inline code).

Writes ``--finished`` episodes (each: ``--checks`` checks of (kitchen, table) that saw one cup, and
one kitchen entry with that many tables), printing ``finished <seq>`` after each commit; then, with
``--then-open``, begins one more episode, prints ``open <seq>`` after its first committed check and
goes on recording checks until it is killed.
"""

from __future__ import annotations

import argparse
import sys

from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.experience.store import ContainerCheck, RoomEntry

KITCHEN = "kitchen"
TABLE = "table"
CUP = "cup"


def record_episode(store, home: str, name: str, checks: int, time_s: float) -> int:  # type: ignore[no-untyped-def]
    seq = store.begin_episode(name, home, CUP, time_s)
    store.record_room(seq, RoomEntry(f"{name}-kitchen", KITCHEN, (TABLE,) * checks, time_s))
    for i in range(checks):
        store.record_check(seq, ContainerCheck(f"{name}-table{i}", KITCHEN, TABLE, ((CUP, f"{name}-cup{i}"),), time_s))
    return seq


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--store", required=True)
    parser.add_argument("--home", required=True)
    parser.add_argument("--finished", type=int, required=True)
    parser.add_argument("--checks", type=int, required=True)
    parser.add_argument("--then-open", action="store_true")
    args = parser.parse_args(argv)
    with open_store(args.store) as store:
        for n in range(args.finished):
            seq = record_episode(store, args.home, f"{args.home}-{n}", args.checks, float(n))
            store.finish_episode(seq, "found", float(n))
            print(f"finished {seq}", flush=True)
        if args.then_open:
            seq = store.begin_episode(f"{args.home}-open", args.home, CUP, 0.0)
            i = 0
            while True:
                store.record_check(seq, ContainerCheck(f"open-table{i}", KITCHEN, TABLE, ((CUP, f"open-cup{i}"),), 0.0))
                if i == 0:
                    print(f"open {seq}", flush=True)
                i += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
