"""``prophec_experience``: inspect, export or empty an experience store.

    prophec_experience info --store experience.sqlite
    prophec_experience export --store experience.sqlite --format csv --out counts.csv
    prophec_experience reset --store experience.sqlite --yes

``info`` prints JSON: episodes (all, finished), checks, rooms, sightings, homes, the most-checked
contexts. ``export`` writes every row as JSON (``--format json``, per table) or the counts as CSV
(``--format csv``: room class, furniture class, object class, hits, checks; furniture class empty:
objects lying directly in the room), to ``--out`` or stdout. ``reset`` deletes every record and
needs ``--yes``. Exit 0; 2 for bad input (a missing store, another schema version, no ``--yes``),
one line on stderr.
"""

from __future__ import annotations

import csv
import io
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from prophec_msgs_py.cli_errors import EXIT_OK, TOOL_EXIT_CODES_EPILOG, CliParser, bad_input_guard

from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.experience.store import ExperienceStoreError

PROG = "prophec_experience"
#: Contexts ``info`` lists (the most-checked first).
TOP_CONTEXTS = 10
CSV_FIELDS = ("room_class", "furniture_class", "object_class", "hits", "checks")


def _parser() -> CliParser:
    parser = CliParser(prog=PROG, description=__doc__.splitlines()[0], epilog=TOOL_EXIT_CODES_EPILOG)
    commands = parser.add_subparsers(dest="command", required=True)
    info = commands.add_parser("info", help="what the store holds (JSON)")
    info.add_argument("--store", required=True, help="the store's SQLite file")
    export = commands.add_parser("export", help="every row (JSON) or the counts (CSV)")
    export.add_argument("--store", required=True, help="the store's SQLite file")
    export.add_argument("--format", choices=("json", "csv"), default="json")
    export.add_argument("--out", type=Path, help="file to write (default: stdout)")
    reset = commands.add_parser("reset", help="delete every record")
    reset.add_argument("--store", required=True, help="the store's SQLite file")
    reset.add_argument("--yes", action="store_true", help="confirm: every record is deleted")
    for sub in (info, export, reset):
        sub.error = parser.error  # type: ignore[method-assign]  # one-line errors for the sub-commands too
    return parser


def _info(path: str) -> str:
    with open_store(path, read_only=True) as store:
        info = asdict(store.info())
        counts = store.all_context_counts()
    checks: dict[tuple[str, str], int] = {}
    for room, furniture, _cls, _hits, n in counts:
        checks[(room, furniture)] = n
    top = sorted(checks.items(), key=lambda item: (-item[1], item[0]))[:TOP_CONTEXTS]
    info["most_checked_contexts"] = [{"room_class": r, "furniture_class": f, "checks": n} for (r, f), n in top]
    info["homes"] = list(info["homes"])
    return json.dumps(info, indent=2) + "\n"


def _export(path: str, fmt: str) -> str:
    with open_store(path, read_only=True) as store:
        if fmt == "json":
            return json.dumps(store.export(), indent=1) + "\n"
        rows = store.all_context_counts()
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_FIELDS)
    writer.writerows(rows)
    return buffer.getvalue()


@bad_input_guard(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "info":
        sys.stdout.write(_info(args.store))
    elif args.command == "export":
        text = _export(args.store, args.format)
        if args.out is None:
            sys.stdout.write(text)
        else:
            args.out.write_text(text, encoding="utf-8")
    else:
        if not args.yes:
            raise ExperienceStoreError(f"reset deletes every record of {args.store}; pass --yes to confirm")
        if not Path(args.store).is_file():
            raise ExperienceStoreError(f"experience store {args.store}: no such file")
        with open_store(args.store) as store:
            before = store.info().episodes
            store.reset()
        sys.stdout.write(f"{args.store}: {before} episodes deleted\n")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
