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
    # Message security (prophec_msgs_py.ros.message_security): sign every prophec JSON message published
    # and accept only verified ones (authentication, not encryption). keystore '' = $ROS_SECURITY_KEYSTORE;
    # enclave '' = /prophec/<node name> (what prophec_security create-suite makes).
    secure: false
    keystore: ''
    enclave: ''
    # Oldest a message on a non-latched topic may be when it arrives, s; how far a sender's clock may run ahead, s.
    max_message_age_s: 30.0
    max_clock_ahead_s: 5.0
    # Seconds a search request's source timestamp may be ahead of this node's clock before it is rejected.
    max_clock_skew_s: 5.0
    # Graph versions a scene-graph snapshot may be ahead of the held one; further ahead: not applied,
    # reported, and a snapshot is asked for.
    max_seq_gap: 20
