"""One search episode without ROS: the runner (the reference loop the nodes reproduce), its result
record, the episode picture, the CLI and the end-to-end planner benchmark."""
