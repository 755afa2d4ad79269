"""The simulated household: generated floor plans, the ground truth with its revealing rules
(what the robot has observed), and A* navigation on the occupancy grid; benchmarks beside them."""
