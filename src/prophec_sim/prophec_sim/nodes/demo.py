"""The main job: one search episode through the three ROS 2 nodes, as separate processes.

Starts the household sim, the planner and the executor on a private ROS_DOMAIN_ID with discovery
limited to this host, sends the search request, prints each decision and observation as it
happens, writes the result JSON and the episode picture, stops the nodes cleanly and exits 0 when
the episode reached a terminal state (found or exhausted).

With ``--building NAME`` (a multi-floor building preset, seeded by ``--house-seed``, default 0) the
sim generates the building (parameters ``building``, ``building_seed``) and publishes one map per
floor, the executor routes across floors and the planner uses the office link model for an office
(the rule of ``building_tables.link_model_for_graph``); ``--record`` records it like a house.

With ``--secure`` it makes a keystore (a throwaway temporary one, or ``--keystore DIR``) with one
enclave per node and one for the demo's monitor, and runs every node with ``secure:=true``: each
prophec message is signed by its sender's enclave key and verified by its receivers
(``prophec_msgs_py.ros.message_security``; authentication, not encryption).

With ``--experience-store PATH`` the planner node opens that SQLite experience store (its
``experience_store`` parameter): the episode is recorded into it as it runs, and the experience methods
(``prophec_exp_*``, ``prophec_plus_exp_*``) learn from every episode recorded there before.
"""

from __future__ import annotations

import logging
import math
import sys
import tempfile
import time
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from prophec_msgs_py import messages, topics
from prophec_msgs_py.cli_errors import EXIT_NOT_FOUND, SEARCH_EXIT_CODES_EPILOG, CliParser, bad_input_guard, search_exit_code
from prophec_msgs_py.search import EpisodeState, Method, Scenario
from prophec_msgs_py.statistics import dataset_link_model_path
from prophec_planner.decision import decision_record
from prophec_sim.episode.cli import (
    absent_target_warning,
    add_problem_arguments,
    config_from_args,
    load_house_from_args,
    record_json,
    start_room_from_args,
)
from prophec_sim.episode.record import Problem, Step
from prophec_sim.episode.runner import record_of_steps
from prophec_sim.episode.wording import counted, metres
from prophec_sim.nodes.ros_env import claim_domain, private_ros_environment

log = logging.getLogger("prophec_demo")

#: Whole-episode time limit (s): start-up, discovery, model loading and every decision.
DEFAULT_TIMEOUT_S = 120.0
#: Time the nodes get to match each other's topics before the request goes out (s).
DISCOVERY_TIMEOUT_S = 30.0
#: Where results go by default (relative to the working directory).
DEFAULT_OUT_DIR = Path("out") / "demo"
#: File names of the result record and the episode picture inside the output folder.
RESULT_FILE = "result.json"
PICTURE_FILE = "episode.png"
#: The demo monitor's node name (its enclave is ``/prophec/prophec_demo`` with ``--secure``).
DEMO_NODE = "prophec_demo"
#: The permissions role of the demo monitor: a client (requests and cancels).
CLIENT_ROLE = "client"
#: Subscribers of the search request that must be matched (sim, planner, executor).
SUITE_NODES = 3
#: How long the recorder gets to write the episode's last messages before it is stopped (s).
RECORD_DRAIN_TIMEOUT_S = 10.0
#: Topics the bag recorder (``--record``) must hear a node on before the request goes out: every
#: topic except the request itself (its publisher is the demo's; latched, so a late match is harmless).
RECORDER_WAIT_TOPICS = tuple(t.resolved() for t in topics.ALL_TOPICS if t not in topics.USER_TOPICS)


def make_demo_keystore(root: Path, domain_id: int) -> tuple[Any, dict[str, Any]]:
    """A keystore at ``root`` with the suite's enclaves and the demo's own (a client), for ``domain_id``:
    the demo monitor's ``SecurityConfig`` and the parameters that turn every node's security on."""
    from prophec_msgs_py.security import keystore
    from prophec_msgs_py.security.node_security import SecurityConfig

    keystore.create_suite(root, domain_id=domain_id)
    enclave = keystore.suite_enclave(DEMO_NODE)
    keystore.create_enclave(root, enclave, domain_id)
    keystore.create_permissions(root, enclave, CLIENT_ROLE, node_name=DEMO_NODE, domain_id=domain_id)
    return SecurityConfig(secure=True, keystore=str(root)), {"secure": True, "keystore": str(root)}


def decision_of_goal(goal: messages.LeafGoal) -> dict[str, Any]:
    """The decision entry of a step, as the runner writes it (``Decision.to_dict``), from the goal."""
    return decision_record(goal.node_id, goal.method, goal.belief, goal.first_actions, goal.best_values,
                           goal.planning_time_s, goal.seed, goal.map_digest)


def _steps_from_messages(goals: dict[int, messages.LeafGoal], observations: dict[int, messages.Observation],
                         paths: list[tuple[tuple[float, float], ...]]) -> tuple[Step, ...]:
    """Steps from the goals and observations; graph distances are filled in by ``record_of_steps``."""
    steps = []
    driven = iter(paths)  # the executor publishes one path per reached goal, in order
    for index, goal in goals.items():
        obs = observations.get(index)
        if obs is None:
            continue
        path = next(driven, ()) if obs.reached else ()
        steps.append(Step(
            index=index, leaf=goal.node_id, reached=obs.reached, found=obs.found,
            revealed=tuple(obs.revealed_node_ids), astar_m=obs.path_length_m if obs.reached else math.inf,
            graph_m=math.inf, planning_time_s=goal.planning_time_s, path=path, decision=decision_of_goal(goal),
        ))
    return tuple(steps)


@bad_input_guard("prophec_demo")
def main(argv: Sequence[str] | None = None) -> int:
    parser = CliParser(prog="prophec_demo", epilog=SEARCH_EXIT_CODES_EPILOG,
                                     description="Run one prophec search episode through the ROS 2 node suite.")
    add_problem_arguments(parser)
    parser.add_argument("--speed-mps", type=float, default=0.0, help="robot speed in m/s (0 = arrive at once)")
    parser.add_argument("--out-dir", type=Path, default=DEFAULT_OUT_DIR, help="result JSON, picture and node logs")
    parser.add_argument("--timeout-s", type=float, default=DEFAULT_TIMEOUT_S, help="episode time limit (s)")
    parser.add_argument("--record", type=Path, default=None, metavar="PATH",
                        help="record every topic of the episode into a new rosbag2 (MCAP) bag folder PATH")
    parser.add_argument("--secure", action="store_true",
                        help="run every node with message security: each prophec message signed by its sender's "
                             "enclave key and verified by its receivers (authentication, not encryption)")
    parser.add_argument("--keystore", type=Path, default=None, metavar="DIR",
                        help="with --secure: make the keystore in DIR (a new folder, kept) instead of a "
                             "throwaway temporary one")
    args = parser.parse_args(argv)
    if args.keystore is not None and not args.secure:
        raise ValueError("--keystore needs --secure")
    if args.keystore is not None and args.keystore.exists():
        raise ValueError(f"--keystore {args.keystore}: exists already; the demo makes a new keystore")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    house = load_house_from_args(args.house_seed, args.dataset_file, building=args.building)
    config = config_from_args(args)
    start_room = start_room_from_args(house, args.start_room)
    if args.record is not None and args.record.exists():
        raise ValueError(f"--record {args.record}: exists already; a bag is never overwritten")
    if args.record is not None:
        args.record.parent.mkdir(parents=True, exist_ok=True)

    warning = absent_target_warning(house, args.target)
    if warning:
        log.warning(warning)
    out_dir: Path = args.out_dir
    earlier = [out_dir / name for name in (RESULT_FILE, PICTURE_FILE) if (out_dir / name).exists()]
    if earlier:
        log.info("note: replacing %s of an earlier run (--out-dir DIR keeps them)",
                 " and ".join(str(path) for path in earlier))
    out_dir.mkdir(parents=True, exist_ok=True)
    domain, _lock = claim_domain()
    private_ros_environment(domain, out_dir / "ros_log")
    log.info("prophec demo: %s (%s), find %r from %s, %s, %s; ROS_DOMAIN_ID=%d, loopback discovery",
             house.id, house.source, args.target, start_room, args.scenario, args.method, domain)

    from prophec_sim.nodes.suite import SuiteMonitor, distinct_by_index
    from prophec_sim.processes.group import ProcessGroup

    throwaway = None
    security = None
    secure_params: dict[str, Any] = {}
    if args.secure:
        keystore = args.keystore
        if keystore is None:
            throwaway = tempfile.TemporaryDirectory(prefix="prophec_keystore_")
            keystore = Path(throwaway.name) / "keystore"
        security, secure_params = make_demo_keystore(keystore.resolve(), domain)
        log.info("message security on: keystore %s, one enclave per node (signed, not encrypted)", keystore)

    if args.building:
        house_params: dict[str, Any] = {"building": args.building, "building_seed": house.meta.get("seed", 0)}
    elif args.dataset_file:
        house_params = {"dataset_file": str(Path(args.dataset_file).resolve())}
    else:
        house_params = {"house_seed": house.meta.get("seed", args.house_seed)}
    if args.experience_store:  # a store the planner cannot open is bad input, said before any node starts
        from prophec_planner.experience.sqlite_store import open_store

        open_store(args.experience_store).close()
    group = ProcessGroup(out_dir / "node_logs")
    monitor: SuiteMonitor | None = None
    started = time.monotonic()
    recorder = None
    try:
        if args.record is not None:
            from prophec_sim.bags.ros_nodes import start_recorder

            recorder = start_recorder(group, args.record)
        # data-set houses: the link model fitted on the tuning split (as prophec_episode and the evaluation)
        planner_params = {"link_model_file": str(dataset_link_model_path())} if args.dataset_file else {}
        if args.experience_store:
            planner_params["experience_store"] = str(Path(args.experience_store).resolve())
        group.start_suite(with_files=False, params={  # the nodes of launch/search.launch.py
            topics.SIM_NODE: {**house_params, "scenario": args.scenario, "start_room": start_room, **secure_params},
            topics.PLANNER_NODE: {**planner_params, **secure_params},
            topics.EXECUTOR_NODE: {"speed_mps": args.speed_mps, **secure_params},
        })
        monitor = SuiteMonitor(DEMO_NODE, security=security)
        if recorder is not None:
            from prophec_sim.bags.readiness import RecorderNotReady, wait_recorder

            try:
                wait_recorder(recorder, RECORDER_WAIT_TOPICS)
            except RecorderNotReady as exc:
                log.error("%s; logs in %s", exc, group.log_dir)
                return EXIT_NOT_FOUND
        expected = SUITE_NODES + (1 if recorder is not None else 0)
        if not monitor.wait_for_suite(expected, DISCOVERY_TIMEOUT_S):
            log.error("the nodes did not come up within %.0f s; logs in %s", DISCOVERY_TIMEOUT_S, group.log_dir)
            return EXIT_NOT_FOUND
        episode_id = f"demo-{uuid.uuid4().hex[:8]}"
        request = messages.SearchRequest(
            episode_id=episode_id, target=args.target, method=Method(args.method),
            scenario=Scenario(args.scenario), start_room=start_room, planner=config,
        )
        monitor.publish(topics.SEARCH_REQUEST, request)
        printed_goals: set[int] = set()
        printed_obs: set[int] = set()

        def progress() -> messages.EpisodeStatus | None:
            for index, goal in distinct_by_index(monitor.of(topics.LEAF_GOAL, messages.LeafGoal, episode_id)).items():
                if index not in printed_goals:
                    printed_goals.add(index)
                    log.info("decision %d: go to %s at (%.2f, %.2f) m, belief %.3f, planned in %.1f ms",
                             index, goal.node_id, *goal.position, goal.belief.get(goal.node_id, 0.0),
                             1e3 * goal.planning_time_s)
            for index, obs in distinct_by_index(
                    monitor.of(topics.OBSERVATION, messages.Observation, episode_id)).items():
                if index not in printed_obs:
                    printed_obs.add(index)
                    outcome = "FOUND" if obs.found else ("not here" if obs.reached else f"unreachable: {obs.reason}")
                    log.info("observation %d: %s after %.2f m -> %s (revealed %s)", index, obs.node_reached,
                             obs.path_length_m, outcome, counted(len(obs.revealed_node_ids), "node"))
            return monitor.terminal_status(episode_id)

        status = monitor.spin_until(progress, args.timeout_s)
        if status is not None:
            status = monitor.wait_for_episode(episode_id, args.timeout_s)
            progress()  # print what trailed the status
        if status is None:
            log.error("no terminal episode status within %.0f s; logs in %s", args.timeout_s, group.log_dir)
            return EXIT_NOT_FOUND
        if args.record is not None:
            from prophec_sim.bags.episodes import wait_until_recorded

            if not wait_until_recorded(args.record, episode_id, RECORD_DRAIN_TIMEOUT_S,
                                       keystore=security.keystore if security is not None else None):
                log.warning("the bag recorder had not written the end of the episode after %.0f s; the bag may "
                            "lack its last messages", RECORD_DRAIN_TIMEOUT_S)
        goals = distinct_by_index(monitor.of(topics.LEAF_GOAL, messages.LeafGoal, episode_id))
        observations = distinct_by_index(monitor.of(topics.OBSERVATION, messages.Observation, episode_id))
        paths = monitor.paths()
        rejected = monitor.rejections
    finally:
        if monitor is not None:
            monitor.close()
        codes = group.close()
        if throwaway is not None:
            throwaway.cleanup()
    elapsed = time.monotonic() - started
    steps = _steps_from_messages(goals, observations, paths)
    problem = Problem(start_room, args.target, Scenario(args.scenario))
    result = record_of_steps(house, problem, Method(args.method), config, status.state, status.reason, steps)
    record = {**result.to_dict(with_paths=True), "episode_id": episode_id, "wall_time_s": elapsed,
              "ros_domain_id": domain, "node_exit_codes": codes, "transport": "ros2",
              **({"floors": list(house.floors())} if house.is_multi_floor else {})}
    result_path = out_dir / RESULT_FILE
    result_path.write_text(record_json(record), encoding="utf-8")
    from prophec_sim.episode.picture import draw_episode

    picture = draw_episode(house, result, out_dir / PICTURE_FILE)
    log.info("%s: %s; %s, %s; %.1f s wall time", status.state.value, status.reason,
             counted(result.leaf_steps, "leaf step"), metres(result.astar_distance_m), elapsed)
    log.info("wrote %s and %s; nodes stopped with exit codes %s", result_path, picture, codes)
    if args.secure:
        log.info("message security: every prophec message was signed; the demo rejected %d it received%s",
                 len(rejected), "".join(f"\n  {topic}: {error}" for topic, error in rejected))
    if args.record is not None and args.secure:
        if args.keystore is not None:
            log.info("recorded the signed episode into %s (check it with: prophec_bag verify %s --keystore %s)",
                     args.record, args.record, args.keystore)
        else:
            log.info("recorded the signed episode into %s; its throwaway keystore is gone (run with --keystore DIR "
                     "to keep one for prophec_bag verify --keystore DIR)", args.record)
    elif args.record is not None:
        log.info("recorded the episode into %s (inspect with: prophec_bag info %s)", args.record, args.record)
    clean_exit = all(code == 0 for code in codes.values())
    return search_exit_code(status.state is EpisodeState.FOUND) if clean_exit else EXIT_NOT_FOUND


if __name__ == "__main__":
    sys.exit(main())
