"""The ROS 2 nodes (household sim, executor) and the tooling that starts and watches them: the
process suite and monitor, private ROS domains, the demo."""
