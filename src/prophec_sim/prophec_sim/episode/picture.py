"""Draw an episode as a PNG: floor plan, node labels, the robot's path, the target's location.

Like the paper's figures 3 and 4: rooms labelled, furniture dots, the travelled path coloured by
decision, visited leaves numbered in order, and the true container of the target starred. Labels stay
readable (drawn over decision circles, which sit beside the point they number), and the instance the
episode found is marked apart from the others and drawn on top. A multi-floor building gets one panel
per floor (ground floor at the bottom); each decision's route is re-planned
(``building_navigation.plan_route``, the runner's own planner, so the same route) to split it into
its per-floor legs, and a stairs or lift transition is marked where it leaves and arrives.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from prophec_msgs_py.house import House
from prophec_msgs_py.scene_graph import NodeClass

from prophec_sim.episode.wording import counted

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from prophec_sim.episode.record import EpisodeResult

#: Figure size in inches and resolution in dots per inch of the saved PNG.
FIGURE_SIZE_IN = 8.0
FIGURE_DPI = 110
ROOM_LABEL_FONT_PT = 9
FURNITURE_LABEL_FONT_PT = 6
PATH_LINE_WIDTH_PT = 2.0
#: Drawing order (matplotlib zorder), bottom to top: paths, decision circles, target instances,
#: labels (readable over everything they share a spot with), the found instance.
PATH_Z = 2
DECISION_Z = 4
TARGET_Z = 5
LABEL_Z = 6
FOUND_Z = 8
#: Decision circles sit this far (points, down-left) from the stand point they number, so the point
#: itself, its furniture label (up-right) and a star on it stay visible.
DECISION_OFFSET_PT = (-9.0, -9.0)
#: Furniture labels sit this far (points, up-right) from their dot, clear of a star on the stand point.
FURNITURE_LABEL_OFFSET_PT = (7.0, 5.0)
#: Opacity of the white box behind labels and of the decision circles.
LABEL_BOX_ALPHA = 0.75
DECISION_ALPHA = 0.85
TARGET_MARKER_SIZE = 14
FOUND_MARKER_SIZE = 20
#: Height in inches of one floor's panel of a multi-floor building.
FLOOR_PANEL_HEIGHT_IN = 5.0
TRANSITION_MARKER_PT = 11


def found_instances(house: House, result: EpisodeResult) -> frozenset[str]:
    """Ids of the target objects the episode found: those in the container its last step found."""
    found_at = {s.leaf for s in result.steps if s.found}
    return frozenset(
        n.id for n in house.graph.of_class(NodeClass.OBJECT)
        if n.label == result.target and house.graph.parent(n.id) in found_at
    )


def render_episode(house: House, result: EpisodeResult) -> Figure:
    """The episode figure (the caller closes it). Artists carry ids (``gid``) saying what they show:
    ``room-label:ID``, ``furniture-label:ID``, ``decision:N``, ``target:ID``, ``found:ID``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = house.grid
    extent = (
        grid.origin[0],
        grid.origin[0] + grid.width * grid.resolution_m,
        grid.origin[1],
        grid.origin[1] + grid.height * grid.resolution_m,
    )
    fig, ax = plt.subplots(figsize=(FIGURE_SIZE_IN, FIGURE_SIZE_IN))
    label_box = {"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": LABEL_BOX_ALPHA}
    ax.imshow(grid.occupied, cmap="gray_r", origin="lower", extent=extent, vmin=0, vmax=1.6)
    for node in house.graph.of_class(NodeClass.ROOM):
        ax.annotate(node.label, node.position, ha="center", fontsize=ROOM_LABEL_FONT_PT, color="navy",
                    weight="bold", zorder=LABEL_Z, bbox=label_box, gid=f"room-label:{node.id}")
    for node in house.graph.of_class(NodeClass.FURNITURE):
        ax.plot(*node.position, "o", color="firebrick", markersize=3, zorder=LABEL_Z)
        ax.annotate(node.label, node.position, xytext=FURNITURE_LABEL_OFFSET_PT, textcoords="offset points",
                    fontsize=FURNITURE_LABEL_FONT_PT, color="firebrick", zorder=LABEL_Z, bbox=label_box,
                    gid=f"furniture-label:{node.id}")
    colours = plt.get_cmap("viridis")
    reached = [s for s in result.steps if s.reached and len(s.path) > 1]
    for k, step in enumerate(reached):
        xs, ys = zip(*step.path)
        ax.plot(xs, ys, "-", color=colours(k / max(len(reached) - 1, 1)), linewidth=PATH_LINE_WIDTH_PT, zorder=PATH_Z)
    for number, step in enumerate(result.steps, start=1):
        ax.annotate(str(number), house.graph.node(step.leaf).stand_point, xytext=DECISION_OFFSET_PT,
                    textcoords="offset points", fontsize=ROOM_LABEL_FONT_PT, ha="center", va="center",
                    zorder=DECISION_Z, gid=f"decision:{number}",
                    bbox={"boxstyle": "circle", "fc": "gold" if step.found else "white", "ec": "black",
                          "alpha": DECISION_ALPHA})
    start = house.graph.node(result.start_room).stand_point
    ax.plot(*start, "s", color="green", markersize=9, label="start", zorder=TARGET_Z)
    found = found_instances(house, result)
    for node in house.graph.of_class(NodeClass.OBJECT):
        if node.label != result.target:
            continue
        parent = house.graph.parent(node.id)
        anchor = house.graph.node(parent).stand_point if parent else node.position
        if node.id in found:
            ax.plot(*anchor, "*", color="red", markersize=FOUND_MARKER_SIZE, markeredgecolor="black",
                    label=f"{result.target} found here", zorder=FOUND_Z, gid=f"found:{node.id}")
        else:
            ax.plot(*anchor, "*", color="orange", markersize=TARGET_MARKER_SIZE, markeredgecolor="black",
                    label=f"{result.target}" + (" (not the one found)" if found else ""), zorder=TARGET_Z,
                    gid=f"target:{node.id}")
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    ax.legend(unique.values(), unique.keys(), loc="upper right")
    ax.set_title(
        f"{house.id}: find {result.target} ({result.method.value}, {result.scenario.value}) - "
        f"{result.outcome.value} in {counted(result.leaf_steps, 'step')}, {result.astar_distance_m:.1f} m"
    )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    return fig


def draw_episode(house: House, result: EpisodeResult, out: Path) -> Path:
    """Render ``result`` over ``house`` to ``out`` (PNG) and return the path."""
    if house.is_multi_floor:
        return _draw_floors(house, result, out)
    import matplotlib.pyplot as plt

    fig = render_episode(house, result)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=FIGURE_DPI, bbox_inches="tight")
    finally:
        plt.close(fig)
    return out


def _draw_floors(house: House, result: EpisodeResult, out: Path) -> Path:
    """One panel per floor: that floor's plan, rooms, furniture, route legs and visited leaves."""
    import matplotlib

    matplotlib.use("Agg")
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
