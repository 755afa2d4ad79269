# Parameters of the planner node (prophec_planner.nodes.planner_node; prophec_planner.nodes.config). The planner's own parameters
# (method, horizon, trajectories, seed, ...) travel in each search request.
/**:
  ros__parameters:
    # Link-model JSON for hallucination and the domain prior; '' = the rule of
    # prophec_planner.link_model_choice per episode (a building's tables, the model fitted on the tuning
    # split for a data-set house, else the household tables).
    link_model_file: ""
    # With link_model_file '': search data-set houses with the hand-written household tables instead.
    household_tables: false
    # Prior kinds whose language model loads and self-checks when the node configures (comma-separated;
    # '' = none); a request of another prior loads it before its first decision's planning clock starts.
    preload_priors: "minilm"
    # sqlite3 file of finished episodes, read at start before any request is admitted, so an id runs once
    # across restarts; '' = remembered by this process only.
    episode_record_file: ""
    # SQLite file of the experience store (counts of what checked containers and entered rooms showed,
    # and the memory of each home), opened at configure and updated as episodes run; '' = none.
    experience_store: ""
    # Use the store's counts without adding to them.
    experience_read_only: false
    # Empty the store when the node configures, then learn afresh.
    experience_reset: false
    # Seconds to wait for the graph update an observation names before asking the sim for a snapshot.
    graph_wait_s: 5.0
    # Seconds the current goal may stay unanswered by an observation before it is re-sent (lossy links).
    goal_resend_s: 5.0
    # Seconds without a new observation or goal before the episode is FAILED (never a hang); must exceed
    # the longest drive at the executor's speed.
    decision_timeout_s: 300.0
    # Seconds one decision may plan: PROPHE-C stops sampling completions when they are spent.
    max_planning_s: 5.0
    # Seconds a request waits for its episode's first scene graph (is a household_sim running?) before the
    # episode is FAILED.
    first_graph_timeout_s: 30.0
    # Seconds the scene graph of an episode may precede its request before the planner ends that
    # episode FAILED as never requested (its publisher left before the planner discovered it).
    request_wait_s: 15.0
    # Message security (prophec_msgs_py.ros.message_security): sign every prophec JSON message published
    # and accept only verified ones (authentication, not encryption). keystore '' = $ROS_SECURITY_KEYSTORE;
    # enclave '' = /prophec/<node name> (what prophec_security create-suite makes).
    secure: false
    keystore: ''
    enclave: ''
    # Oldest a message on a non-latched topic may be when it arrives, s; how far a sender's clock may run ahead, s.
    max_message_age_s: 30.0
    max_clock_ahead_s: 5.0
    # Seconds a decision waits for the grids its episode's sim announced on map_info before the episode
    # is FAILED naming the missing floor plans (a sim that announces no map: map-less decisions at once).
    map_wait_s: 10.0
    # Seconds a decision waits for a MapInfo of its episode's sim before it plans without a map (the
    # scene-graph metric: a Hydra graph without occupancy).
    map_announce_wait_s: 2.0
    # Seconds a search request's source timestamp may be ahead of this node's clock before it is rejected
    # (and behind, for a superseded request to be reported as from a lagging clock).
    max_clock_skew_s: 5.0
    # Graph versions a scene-graph snapshot may be ahead of the held one; further ahead: not applied,
    # reported, and a snapshot is asked for.
    max_seq_gap: 20
