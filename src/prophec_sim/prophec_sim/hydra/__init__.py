"""Hydra / Spark-DSG tooling on top of ``prophec_msgs_py.spark_dsg_convert``: the ``prophec_dsg``
command (export houses, import graphs, describe a graph) and the ROS-free core of the ``dsg_bridge``
node (which checks of a live graph are complete, and what they revealed) and its floor plans
(``bridge_maps``: one all-free grid per floor, announced as the sim announces its floors)."""
