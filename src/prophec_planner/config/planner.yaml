# Parameters of the planner node (prophec_planner.planner_node). The planner's own parameters
# (method, horizon, trajectories, seed, ...) travel in each search request.
/**:
  ros__parameters:
    # Link-model JSON for hallucination and the domain prior; '' = the built-in generator tables.
    link_model_file: ""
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
