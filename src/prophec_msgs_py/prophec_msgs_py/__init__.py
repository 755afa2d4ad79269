"""Shared scene-graph model, link model, occupancy grid, data-set loader and the JSON message contract."""
