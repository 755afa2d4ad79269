# Parameters of the planner node (prophec_planner.planner_node). The planner's own parameters
# (method, horizon, trajectories, seed, ...) travel in each search request.
/planner:
  ros__parameters:
    # Link-model JSON for hallucination and the domain prior; '' = the built-in generator tables.
    link_model_file: ""
    # Seconds to wait for the graph update an observation names before asking the sim for a snapshot.
    graph_wait_s: 5.0
