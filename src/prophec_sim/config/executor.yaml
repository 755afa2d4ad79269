# Parameters of the executor node (prophec_sim.executor_node).
/executor:
  ros__parameters:
    # Driving speed along the A* path, m/s; 0 = arrive at once (tests, batch runs).
    speed_mps: 0.5
    # Seconds a goal may wait for the request, the map and the graph update it depends on.
    goal_wait_s: 15.0
