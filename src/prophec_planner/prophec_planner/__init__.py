"""PROPHE-C object-search planner library (no ROS imports) and its ROS 2 planner node."""
