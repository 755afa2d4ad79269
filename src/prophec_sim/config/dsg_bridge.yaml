# dsg_bridge: a Spark-DSG graph (file or Hydra's ZMQ stream) in place of the household sim.
# Set exactly one of dsg_file and zmq_url.
/dsg_bridge:
  ros__parameters:
    dsg_file: ""
    zmq_url: "tcp://127.0.0.1:8001"
    container_list: ""
    settle_s: 1.0
    poll_period_s: 0.05
    map_resolution_m: 0.05
    map_margin_m: 2.0
