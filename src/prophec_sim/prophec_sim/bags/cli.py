"""``prophec_bag``: record, play, verify and summarise search-episode bags (rosbag2, MCAP).

    prophec_bag record OUT [--namespace NS] [--topics T ...] [--duration S] [--ready-file FILE]
    prophec_bag play BAG [--namespace NS] [--rate R] [--topics T ...] [--start-offset S] [--lockstep] [--wait-subscribers N]
    prophec_bag verify BAG [--episode ID] [--set NAME=VALUE ...] [--method M] [--link-model FILE] [--json] [--keystore DIR]
    prophec_bag info BAG [--json] [--keystore DIR]
    prophec_bag reindex BAG [--json]

A bag recorded with ``secure`` on carries signed envelopes: ``verify`` and ``info`` need
``--keystore DIR`` to check them (``bags.envelopes``); verify exits 1 when any is rejected.

Exit codes: 0 success (verify: every decision matches), 1 verify found a divergence (play
--lockstep: a live goal differed from the bag), 2 bad input (one line on stderr naming what is wrong),
141 stdout was closed by its reader (``prophec_bag info BAG | head``): the command stops quietly, as
a Unix tool killed by SIGPIPE does. Only ``record`` and ``play`` import rclpy.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from prophec_msgs_py.search import Method

from prophec_msgs_py import topics
from prophec_msgs_py.cli_errors import CliParser, bad_input_guard, report_bad_input
from prophec_sim.bags import envelopes, episodes, playback, storage, verify

PROG = "prophec_bag"
EXIT_OK = 0
EXIT_DIVERGED = 1
EXIT_BAD_INPUT = 2
#: Exit code of a command whose stdout reader went away: a shell's code for a process killed by SIGPIPE.
EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE


def _parser() -> argparse.ArgumentParser:
    parser = CliParser(prog=PROG, description="Record, replay and verify prophec search episodes "
                                                            "as rosbag2 (MCAP) bags.")
    sub = parser.add_subparsers(dest="command", required=True)

    rec = sub.add_parser("record", help="record the prophec topics into a new bag until Ctrl-C/SIGTERM")
    rec.add_argument("out", type=Path, help="bag folder to create (must not exist)")
    rec.add_argument("--namespace", default=topics.ROOT_NAMESPACE, metavar="NS",
                     help="namespace of the suite to record (its nodes started with -r __ns:=NS); the topics "
                          "are recorded as NS/prophec/...; default: / (the root namespace)")
    rec.add_argument("--topics", nargs="+", default=[], metavar="TOPIC",
                     help="topics to record (full names or names under /prophec); default: all")
    rec.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    rec.add_argument("--ready-file", type=Path, default=None, metavar="FILE",
                     help="write FILE (JSON: pid, bag, matched publishers per topic) once subscribed, and "
                          "rewrite it whenever a matched publisher count changes; launchers wait on it")

    ply = sub.add_parser("play", help="republish a bag's messages with the recorded timing")
    ply.add_argument("bag", type=Path)
    ply.add_argument("--namespace", default=None, metavar="NS",
                     help="publish the prophec topics under NS; default: the namespace the bag was recorded in")
    ply.add_argument("--rate", type=float, default=1.0, help="playback speed factor (2 = twice as fast)")
    ply.add_argument("--topics", nargs="+", default=[], metavar="TOPIC", help="topics to play; default: all in the bag")
    ply.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                     help="skip the first S seconds of the bag")
    ply.add_argument("--wait-subscribers", type=int, default=0, metavar="N",
                     help="before playing, wait until every played topic has N matched subscribers")
    ply.add_argument("--wait-timeout", type=float, default=30.0, metavar="S", help="limit of --wait-subscribers")
    ply.add_argument("--lockstep", action="store_true",
                     help="hold every message recorded after the goal of decision k (its scene-graph delta, its "
                          "observation) until the live planner published its goal k, and compare the live goals with the recorded ones (exit 1 on a difference)")
    ply.add_argument("--lockstep-timeout", type=float, default=15.0, metavar="S")
    ply.add_argument("--linger", type=float, default=1.0, metavar="S",
                     help="keep the publishers this long after the last message")

    ver = sub.add_parser("verify", help="re-run the planner on a bag's inputs and compare every decision")
    ver.add_argument("bag", type=Path)
    ver.add_argument("--episode", default=None, help="verify only this episode id")
    ver.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="overrides",
                     help="override a planner parameter of the recorded request (e.g. seed=4)")
    ver.add_argument("--method", choices=[m.value for m in Method], default=None, help="override the method")
    ver.add_argument("--link-model", type=Path, default=None, help="link-model JSON (default: built-in tables)")
    ver.add_argument("--json", action="store_true", help="print the results as JSON")
    ver.add_argument("--keystore", type=Path, default=None, metavar="DIR",
                     help="a bag recorded with secure on: check every message's signed envelope against the "
                          "keystore DIR (certificate, signature, permissions, replays), then verify the decisions "
                          "on the opened payloads (exit 1 when any envelope is rejected)")

    inf = sub.add_parser("info", help="summarise a bag: episodes, decisions, outcome, counts per topic")
    inf.add_argument("bag", type=Path)
    inf.add_argument("--json", action="store_true", help="print the summary as JSON")
    inf.add_argument("--keystore", type=Path, default=None, metavar="DIR",
                     help="a bag recorded with secure on: open its signed envelopes, checked against DIR")

    rix = sub.add_parser("reindex", help="rebuild the bag a killed recorder left (no metadata.yaml, no MCAP "
                                         "summary) into a complete bag: like ros2 bag reindex, and the MCAP file "
                                         "is rewritten with its summary and index")
    rix.add_argument("bag", type=Path, help="bag folder holding <name>_0.mcap")
    rix.add_argument("--json", action="store_true", help="print what was done as JSON")
    return parser


def _opened(contents: storage.BagContents, keystore: Path | None) -> tuple[storage.BagContents, Any]:
    """The bag's contents with envelopes opened (``--keystore``) and the check's findings (None
    without a keystore; a bag with envelopes then raises ``BagError`` naming the option)."""
    if keystore is None:
        return envelopes.require_plain(contents), None
    return envelopes.open_envelopes(contents, keystore)


def _info(args: argparse.Namespace) -> int:
    contents, check = _opened(storage.read_bag(args.bag), args.keystore)
    if check is not None and not args.json:
        print(check.describe())
    summary = episodes.summarize(contents)
    print(json.dumps(summary, indent=1) if args.json else episodes.format_info(summary))
    return EXIT_OK


def _verify(args: argparse.Namespace) -> int:
    link_model = None
    if args.link_model is not None:
        from prophec_msgs_py.link_model import LinkModel

        try:
            link_model = LinkModel.load(args.link_model)
        except (ValueError, OSError) as exc:
            raise storage.BagError(f"--link-model {args.link_model}: {exc}") from None
    overrides = verify.parse_overrides(args.overrides)
    contents, check = _opened(storage.read_bag(args.bag), args.keystore)
    results = verify.verify_bag(contents, link_model, overrides, Method(args.method) if args.method else None,
                              args.episode)
    if args.json:
        print(json.dumps({"bag": str(args.bag), "complete": contents.complete, "recovery_note": contents.recovery_note,
                          **({"envelopes": check.to_dict()} if check is not None else {}),
                          "results": [r.to_dict() for r in results]}, indent=1))
    else:
        if not contents.complete:
            print(f"note: {contents.recovery_note}")
        if check is not None:
            print(check.describe())
        for result in results:
            print(result.describe())
    authentic = check is None or check.ok
    return EXIT_OK if authentic and all(r.ok for r in results) else EXIT_DIVERGED


def _namespace(option: str, value: str) -> str:
    try:
        return topics.validate_namespace(value)
    except ValueError as exc:
        raise storage.BagError(f"{option} {value!r}: {exc}") from None


def _play(args: argparse.Namespace) -> int:
    namespace = None if args.namespace is None else _namespace("--namespace", args.namespace)
    contents = storage.read_bag(args.bag)
    names = [_root_name(t, contents) for t in args.topics]
    if names:
        missing = [t for t, n in zip(args.topics, names) if n not in contents.topic_types]
        if missing:
            raise storage.MissingTopics(f"{args.bag}: not in the bag: {', '.join(missing)} "
                                     f"(topics: {', '.join(map(contents.recorded_name, contents.topic_types))})")
    played = names if names else list(contents.topic_types)
    lockstep = args.lockstep
    if lockstep and topics.LEAF_GOAL.resolved() in played:
        raise storage.BagError(f"--lockstep waits for the live planner's goals: leave {topics.LEAF_GOAL.resolved()} out of --topics")
    items = [m for m in contents.messages if m.topic in set(played)]
    if not items:
        raise storage.MissingTopics(f"{args.bag}: no messages on {', '.join(played)}")
    schedule = playback.play_schedule(items, args.rate, args.start_offset)
    if not schedule:
        raise storage.BagError(f"--start-offset {args.start_offset}: the bag lasts only {contents.duration_s:.2f} s")
    if not contents.complete:
        print(f"note: {contents.recovery_note}")
    print(f"playing {len(schedule)} messages on {len(played)} topics over {schedule[-1].at_s:.2f} s "
          f"(rate {args.rate:g}; {playback.environment_summary()})", flush=True)
    from prophec_sim.bags import ros_nodes as bag_nodes

    return bag_nodes.play(contents, schedule, played, args.wait_subscribers, args.wait_timeout,
                          args.lockstep_timeout if lockstep else None, args.linger, namespace=namespace)


def _root_name(name: str, contents: storage.BagContents) -> str:
    """A ``--topics`` name as ``BagContents`` names it: a recorded full name loses the bag's namespace."""
    hit = storage.split_namespace(name)
    return hit[1] if hit is not None and hit[0] == contents.namespace else name


def _record(args: argparse.Namespace) -> int:
    if args.duration is not None and not args.duration > 0:
        raise storage.BagError(f"--duration {args.duration}: must be > 0")
    namespace = _namespace("--namespace", args.namespace)
    specs = storage.select_topics(args.topics, namespace)
    if args.ready_file is not None and not args.ready_file.parent.is_dir():
        raise storage.BagError(f"--ready-file {args.ready_file}: folder {args.ready_file.parent} does not exist")
    stop = playback.StopFlag()  # handled from here on: a signal during start-up still closes the bag normally
    restore = stop.install()
    try:
        where = "" if namespace == topics.ROOT_NAMESPACE else f" under {namespace}"
        print(f"{PROG} record: {args.out}, {len(specs)} topics{where} ({playback.environment_summary()}); "
              "Ctrl-C stops", flush=True)
        from prophec_sim.bags import ros_nodes as bag_nodes

        return bag_nodes.record(args.out, [s.resolved() for s in specs], args.duration, stop=stop,
                                ready_file=args.ready_file, namespace=namespace)
    finally:
        restore()


def _reindex(args: argparse.Namespace) -> int:
    from prophec_sim.bags.reindex import reindex

    report = reindex(args.bag)
    if args.json:
        print(json.dumps({"bag": str(report.bag), "rewritten": report.rewritten, "messages": report.messages,
                          "topics": report.topics, "duration_s": report.duration_s,
                          "kept": str(report.kept) if report.kept else None, "note": report.note}, indent=1))
    else:
        print(report.describe())
    return EXIT_OK


COMMANDS = {"info": _info, "verify": _verify, "play": _play, "record": _record, "reindex": _reindex}


@bad_input_guard(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format=f"{PROG}: %(message)s")
    try:
        code = COMMANDS[args.command](args)
        sys.stdout.flush()  # a pipe's buffered output fails here, not at interpreter exit
        return code
    except storage.BagError as exc:
        return report_bad_input(f"{PROG} {args.command}: error", exc)
    except BrokenPipeError:
        _discard_stdout()
        return EXIT_BROKEN_PIPE


def _discard_stdout() -> None:
    """Point stdout at /dev/null: its reader is gone, and the interpreter's final flush must not fail.

    Why not ``signal(SIGPIPE, SIG_DFL)``: a recorder or player killed by the signal would not close its
    bag or its DDS participant; the exception unwinds through their ``finally`` blocks instead."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    finally:
        os.close(devnull)


if __name__ == "__main__":
    sys.exit(main())
