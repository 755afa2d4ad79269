"""Draw an episode as a PNG: floor plan, node labels, the robot's path, the target's location.

Like the paper's figures 3 and 4: rooms labelled, furniture dots, the travelled path coloured by
decision, visited leaves numbered in order, and the true container of the target starred. A
multi-floor building gets one panel per floor (ground floor at the bottom); each decision's route is
re-planned (``building_navigation.plan_route``, the runner's own planner, so the same route) to split
it into its per-floor legs, and a stairs or lift transition is marked where it leaves and arrives.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from prophec_msgs_py.house import House
from prophec_msgs_py.scene_graph import NodeClass

if TYPE_CHECKING:
    from prophec_sim.episode.record import EpisodeResult

#: Figure size in inches and resolution in dots per inch of the saved PNG.
FIGURE_SIZE_IN = 8.0
FIGURE_DPI = 110
ROOM_LABEL_FONT_PT = 9
FURNITURE_LABEL_FONT_PT = 6
PATH_LINE_WIDTH_PT = 2.0


#: Height in inches of one floor's panel of a multi-floor building.
FLOOR_PANEL_HEIGHT_IN = 5.0
TRANSITION_MARKER_PT = 11


def draw_episode(house: House, result: EpisodeResult, out: Path) -> Path:
    """Render ``result`` over ``house`` to ``out`` (PNG) and return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if house.is_multi_floor:
        return _draw_floors(house, result, out)

    grid = house.grid
    extent = (
        grid.origin[0],
        grid.origin[0] + grid.width * grid.resolution_m,
        grid.origin[1],
        grid.origin[1] + grid.height * grid.resolution_m,
    )
    fig, ax = plt.subplots(figsize=(FIGURE_SIZE_IN, FIGURE_SIZE_IN))
    try:
        ax.imshow(grid.occupied, cmap="gray_r", origin="lower", extent=extent, vmin=0, vmax=1.6)
        for node in house.graph.of_class(NodeClass.ROOM):
            ax.annotate(node.label, node.position, ha="center", fontsize=ROOM_LABEL_FONT_PT, color="navy",
                        weight="bold")
        for node in house.graph.of_class(NodeClass.FURNITURE):
            ax.plot(*node.position, "o", color="firebrick", markersize=3)
            ax.annotate(node.label, node.position, xytext=(3, 3), textcoords="offset points",
                        fontsize=FURNITURE_LABEL_FONT_PT, color="firebrick")
        colours = plt.get_cmap("viridis")
        reached = [s for s in result.steps if s.reached and len(s.path) > 1]
        for k, step in enumerate(reached):
            xs, ys = zip(*step.path)
            ax.plot(xs, ys, "-", color=colours(k / max(len(reached) - 1, 1)), linewidth=PATH_LINE_WIDTH_PT)
        for number, step in enumerate(result.steps, start=1):
            x, y = house.graph.node(step.leaf).stand_point
            ax.annotate(str(number), (x, y), fontsize=ROOM_LABEL_FONT_PT, ha="center", va="center",
                        bbox={"boxstyle": "circle", "fc": "gold" if step.found else "white", "ec": "black"})
        start = house.graph.node(result.start_room).stand_point
        ax.plot(*start, "s", color="green", markersize=9, label="start")
        for node in house.graph.of_class(NodeClass.OBJECT):
            if node.label == result.target:
                parent = house.graph.parent(node.id)
                anchor = house.graph.node(parent).stand_point if parent else node.position
                ax.plot(*anchor, "*", color="orange", markersize=16, markeredgecolor="black",
                        label=f"{result.target}")
        handles, labels = ax.get_legend_handles_labels()
        unique = dict(zip(labels, handles))
        ax.legend(unique.values(), unique.keys(), loc="upper right")
        ax.set_title(
            f"{house.id}: find {result.target} ({result.method.value}, {result.scenario.value}) - "
            f"{result.outcome.value} in {result.leaf_steps} steps, {result.astar_distance_m:.1f} m"
        )
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=FIGURE_DPI, bbox_inches="tight")
    finally:
        plt.close(fig)
    return out


def _draw_floors(house: House, result: EpisodeResult, out: Path) -> Path:
    """One panel per floor: that floor's plan, rooms, furniture, route legs and visited leaves."""
    import matplotlib.pyplot as plt

    from prophec_sim.world.building_navigation import plan_route

    graph = house.graph
    floors = house.floors()
    first = house.floor_grids[floors[0]]
    width_m, height_m = first.width * first.resolution_m, first.height * first.resolution_m
    panel_width = FLOOR_PANEL_HEIGHT_IN * width_m / max(height_m, first.resolution_m)
    fig, axes = plt.subplots(len(floors), 1, figsize=(panel_width, FLOOR_PANEL_HEIGHT_IN * len(floors)), squeeze=False)
    panel = {floor: axes[len(floors) - 1 - k][0] for k, floor in enumerate(floors)}  # ground floor at the bottom
    colours = plt.get_cmap("viridis")
    try:
        for floor, ax in panel.items():
            grid = house.floor_grids[floor]
            extent = (grid.origin[0], grid.origin[0] + grid.width * grid.resolution_m,
                      grid.origin[1], grid.origin[1] + grid.height * grid.resolution_m)
            ax.imshow(grid.occupied, cmap="gray_r", origin="lower", extent=extent, vmin=0, vmax=1.6)
            ax.set_title(f"{floor} ({graph.node(floor).label})")
            ax.set_aspect("equal")
        for node in graph.of_class(NodeClass.ROOM):
            panel[graph.floor_of(node.id)].annotate(  # type: ignore[index]
                node.label, node.position, ha="center", fontsize=FURNITURE_LABEL_FONT_PT + 1, color="navy", weight="bold")
        for node in graph.of_class(NodeClass.FURNITURE):
            panel[graph.floor_of(node.id)].plot(*node.position, "o", color="firebrick", markersize=2)  # type: ignore[index]
        robot = result.start_room
        reached = [s for s in result.steps if s.reached]
        for k, step in enumerate(reached):
            colour = colours(k / max(len(reached) - 1, 1))
            route = plan_route(house, robot, step.leaf)
            for leg in route.legs:
                if len(leg.path.points) > 1:
                    xs, ys = zip(*leg.path.points)
                    panel[leg.floor].plot(xs, ys, "-", color=colour, linewidth=PATH_LINE_WIDTH_PT)  # type: ignore[index]
            for transition in route.transitions:
                for room, marker in ((transition.from_room, "^"), (transition.to_room, "v")):
                    panel[graph.floor_of(room)].plot(  # type: ignore[index]
                        *graph.node(room).stand_point, marker, color=colour, markersize=TRANSITION_MARKER_PT,
                        markeredgecolor="black")
            robot = step.leaf
        for number, step in enumerate(result.steps, start=1):
            panel[graph.floor_of(step.leaf)].annotate(  # type: ignore[index]
                str(number), graph.node(step.leaf).stand_point, fontsize=ROOM_LABEL_FONT_PT, ha="center", va="center",
                bbox={"boxstyle": "circle", "fc": "gold" if step.found else "white", "ec": "black"})
        panel[graph.floor_of(result.start_room)].plot(  # type: ignore[index]
            *graph.node(result.start_room).stand_point, "s", color="green", markersize=9, label="start")
        for node in graph.of_class(NodeClass.OBJECT):
            if node.label == result.target:
                parent = graph.parent(node.id)
                anchor = graph.node(parent).stand_point if parent else node.position
                panel[graph.floor_of(node.id)].plot(  # type: ignore[index]
                    *anchor, "*", color="orange", markersize=16, markeredgecolor="black", label=result.target)
        for ax in panel.values():
            handles, labels = ax.get_legend_handles_labels()
            if handles:
                unique = dict(zip(labels, handles))
                ax.legend(unique.values(), unique.keys(), loc="upper right")
        fig.suptitle(
            f"{house.id}: find {result.target} ({result.method.value}, {result.scenario.value}) - "
            f"{result.outcome.value} in {result.leaf_steps} steps, {result.astar_distance_m:.1f} m (stairs/lift included)"
        )
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=FIGURE_DPI, bbox_inches="tight")
    finally:
        plt.close(fig)
    return out
