"""The paper's evaluation: seeded paired problems, worker tasks, the episodes CSV, bootstrap
summaries, figures, the prior-optimal bound, the ROS cross-check and the ``prophec_evaluate`` CLI."""
