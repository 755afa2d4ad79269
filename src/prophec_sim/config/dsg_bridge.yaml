# Parameters of the dsg_bridge node (prophec_sim.nodes.dsg_bridge_node): a Spark-DSG graph (a file or
# Hydra's ZMQ stream) in place of the household sim. Use with
#   --ros-args --params-file <this file> -p dsg_file:=<graph.json>      (or -p zmq_url:=tcp://127.0.0.1:8001)
# Exactly one of dsg_file and zmq_url must be set; both are empty here, so the -p picks the source.
/**:
  ros__parameters:
    # Spark-DSG graph file (.json or binary): the ground truth the robot searches; '' = use zmq_url.
    dsg_file: ""
    # ZMQ URL of Hydra's DsgSender (the live graph is what the robot has seen); '' = use dsg_file.
    zmq_url: ""
    # YAML 'containers: [...]' of the labels imported as furniture; '' = the household furniture types.
    container_list: ""
    # Seconds an unchanged live graph (zmq_url) needs after an arrival to complete a check.
    settle_s: 1.0
    # Period of the ZMQ poll and check timer, s.
    poll_period_s: 0.05
    # Cell size of the all-free maps, m.
    map_resolution_m: 0.05
    # Free margin around the graph's (a floor's) extent, m.
    map_margin_m: 2.0
    # Message security (prophec_msgs_py.ros.message_security): sign every prophec JSON message published
    # and accept only verified ones (authentication, not encryption). keystore '' = $ROS_SECURITY_KEYSTORE;
    # enclave '' = /prophec/<node name> (what prophec_security create-suite makes).
    secure: false
    keystore: ''
    enclave: ''
    # Oldest a message on a non-latched topic may be when it arrives, s; how far a sender's clock may run ahead, s.
    max_message_age_s: 30.0
    max_clock_ahead_s: 5.0
