# Parameters of the executor node (prophec_sim.nodes.executor_node; prophec_sim.nodes.executor_config).
/**:
  ros__parameters:
    # Driving speed along the A* path, m/s; 0 = arrive at once (tests, batch runs).
    speed_mps: 0.5
    # Seconds a goal may wait for the request, the map and the graph update it depends on.
    goal_wait_s: 15.0
    # Seconds an episode's goals may wait for a building's floor plans before the episode fails naming them.
    floor_wait_s: 30.0
    # Seconds an arrival may stay unanswered by an observation before it is re-sent (lossy links).
    arrival_resend_s: 2.0
    # Seconds a goal waits for the graph version it needs before asking the sim for a snapshot.
    graph_wait_s: 2.0
