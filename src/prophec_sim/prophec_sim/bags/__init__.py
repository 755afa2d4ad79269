"""rosbag2 (MCAP) bags of search episodes: storage (write, read, recover), the episodes a bag holds,
verification against the planner library, playback schedules, the rclpy recorder and player, and
the ``prophec_bag`` CLI."""
