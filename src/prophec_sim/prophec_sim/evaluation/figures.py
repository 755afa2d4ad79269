"""The paper's figures from the episode rows: leaf-step histograms per method (fig. 5) and leaf steps
against distance with a linear fit per method (fig. 6).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_figures(rows: Sequence[Mapping[str, Any]], methods: Sequence[str], out_dir: Path, houses: str) -> list[Path]:
    """Per scenario: leaf-step histograms per method (fig. 5) and steps vs distance with fits (fig. 6).

    ``houses`` names the houses (split) the rows come from; every figure says it."""
    plt = _pyplot()
    written = []
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        cell = {m: [r for r in rows if r["scenario"] == scenario and r["method"] == m and r["found"]] for m in methods}
        cell = {m: v for m, v in cell.items() if v}
        if not cell:
            continue
        most = max(int(r["leaf_steps"]) for v in cell.values() for r in v)
        bins = np.arange(0.5, most + 1.5)
        fig, axes = plt.subplots(len(cell), 1, figsize=(6.4, 1.6 * len(cell) + 0.8), sharex=True, squeeze=False)
        for ax, (method, subset) in zip(axes[:, 0], cell.items()):
            steps = [int(r["leaf_steps"]) for r in subset]
            ax.hist(steps, bins=bins, color="tab:blue", edgecolor="white")
            ax.set_ylabel("episodes")
            ax.set_title(f"{method} (mean {np.mean(steps):.2f})", fontsize=9)
        axes[-1, 0].set_xlabel("leaf steps until the target is found")
        fig.suptitle(f"Leaf steps per method: {scenario}\n{houses}", fontsize=10)
        fig.tight_layout()
        path = out_dir / f"leaf_steps_hist_{scenario}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)

        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        colours = plt.get_cmap("tab20")  # up to 20 distinct methods (tab10 repeats its last colour)
        for i, (method, subset) in enumerate(cell.items()):
            x = np.array([float(r["leaf_steps"]) for r in subset])
            y = np.array([float(r["astar_m"]) for r in subset])
            ax.scatter(x, y, s=10, alpha=0.5, color=colours(i))
            label = method
            if np.unique(x).size >= 2:
                slope, intercept = np.polyfit(x, y, 1)
                grid = np.linspace(x.min(), x.max(), 2)
                ax.plot(grid, slope * grid + intercept, color=colours(i))
                label = f"{method}: {slope:.2f} m/step"
            ax.plot([], [], color=colours(i), marker="o", label=label)
        ax.set_xlabel("leaf steps")
        ax.set_ylabel("A* distance (m)")
        ax.set_title(f"Leaf steps against distance: {scenario}\n{houses}", fontsize=10)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out_dir / f"steps_vs_distance_{scenario}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written
