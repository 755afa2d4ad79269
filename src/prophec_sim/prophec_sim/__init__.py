"""Household world: generator, partial observability, A* navigation, episode runner, sim/executor nodes."""
