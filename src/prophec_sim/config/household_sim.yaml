# Parameters of the household sim node (prophec_sim.nodes.sim_node). Use with
#   --ros-args --params-file <this file>
/**:
  ros__parameters:
    # Seed of the generated house (used when dataset_file is empty).
    house_seed: 4
    # A data-set house JSON (e.g. .../houses/house_0000.json); '' = the generated house.
    dataset_file: ""
    # '' = the scenario named by each search request; fully_known | partially_observed = serve only that
    # scenario and reject requests for the other one.
    scenario: ""
    # Start room when the request names none; '' = the house's first room.
    start_room: ""
    # A multi-floor building preset (home, office36, office100, office200) instead of a house; '' = a house.
    building: ""
    # Seed of the generated building (used when building is set).
    building_seed: 0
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
