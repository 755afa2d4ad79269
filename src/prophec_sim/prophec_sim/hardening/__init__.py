"""Hardening scripts for the node suite (each module has a ``main()`` printing its figures).

``lossy_relay``: a node forwarding ``/prophec_raw/<topic>`` to ``/prophec/<topic>`` while dropping a
configurable, seeded share of messages (the nodes' recovery from lost messages is tested through it).
``kill_soak``: SIGKILLs the sim, planner or executor at random points of episodes, restarts it and
checks that every episode completes with the decisions of ``prophec_sim.episode.runner.run_episode``.
``fuzz``: malformed and hostile input on every subscribed topic.
``long_run``: many consecutive episodes through one never-restarted trio (leaks, carried-over state).
"""
