"""Top-down map of a scenario with its semantic components (as the paper's Fig. 1 and Fig. 3),
optionally with robot trajectories and laser returns. Needs matplotlib (``sa_gym[plots]``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sa_gym._io import atomic_write_stream
from sa_gym.envs.indoor.geometry import Box2D
from sa_gym.envs.indoor.scenario import Scenario, load_scenario
from sa_gym.envs.indoor.semantics import scenario_components

#: colours of the paper's figures: doorways/gaps red, docking green, objects blue, walls violet
COMPONENT_COLOURS = {"doorway": "tab:red", "gap": "tab:red", "docking": "tab:green", "object": "tab:blue",
                     "wall": "darkviolet"}


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError('plotting needs matplotlib: pip install "sa_gym[plots]"') from exc
    return plt


def _box_corners(b: Box2D) -> np.ndarray:
    hx, hy = b.half
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
    c, s = np.cos(b.yaw), np.sin(b.yaw)
    return np.asarray(b.center) + local @ np.array([[c, s], [-s, c]])


def plot_scenario(scenario: str | Scenario, ax=None, *, components: bool = True, labels: bool = True,
                  trajectories: list[np.ndarray] | None = None, laser_points: np.ndarray | None = None):
    """Draw ``scenario`` on ``ax`` (a new figure when None); return the axes.

    ``trajectories`` are arrays of map-frame (x, y[, yaw]) rows; ``laser_points`` map-frame
    (x, y) returns. Component arrows point at each target point, coloured as in the paper.
    """
    plt = _pyplot()
    sc = load_scenario(scenario)
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 7 * (sc.bounds[3] - sc.bounds[1]) / (sc.bounds[2] - sc.bounds[0]) + 0.5))
    for w in sc.wall_pieces():
        xy = _box_corners(w.box())
        ax.fill(xy[:, 0], xy[:, 1], color="0.25", zorder=2)
    for o in sc.objects:
        if o.shape == "box":
            xy = _box_corners(Box2D(o.pos, o.yaw, o.size))
            ax.fill(xy[:, 0], xy[:, 1], color="lightsteelblue", ec="steelblue", zorder=2)
        else:
            ax.add_patch(plt.Circle(o.pos, o.radius, color="lightsteelblue", ec="steelblue", zorder=2))
    for t in sc.docking_tables:
        xy = _box_corners(Box2D(t.pos, t.yaw, t.size))
        ax.plot(xy[:, 0], xy[:, 1], color="tab:green", ls="--", zorder=2)
        for p in t.leg_centers():
            ax.add_patch(plt.Circle(p, 0.03, color="tab:green", zorder=3))
    if components:
        centre = np.array([(sc.bounds[0] + sc.bounds[2]) / 2.0, (sc.bounds[1] + sc.bounds[3]) / 2.0])
        for c in scenario_components(sc):
            colour = COMPONENT_COLOURS[c.type]
            if c.point is not None:
                tip = np.asarray(c.point)
                direction = np.asarray(c.normal) if c.normal is not None else np.array([0.0, -1.0])
            elif c.type == "wall":  # mid-wall, on the side facing the scenario's centre
                tip = np.asarray(c.shape.center) + np.asarray(c.normal) * c.shape.half[1] * np.sign(
                    np.asarray(c.normal) @ (centre - np.asarray(c.shape.center)) or 1.0)
                direction = (tip - np.asarray(c.shape.center)) / c.shape.half[1]
            else:
                tip = np.asarray(c.shape.nearest_point(centre))
                direction = tip - np.asarray(c.shape.center)
                direction = direction / max(np.linalg.norm(direction), 1e-9)
            tail = tip + 0.6 * direction
            ax.annotate("", xy=tip, xytext=tail, zorder=4,
                        arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.5})
            if labels:
                ax.text(*(tail + 0.1 * direction), c.id, fontsize=6, color=colour, zorder=5,
                        ha="center", va="center")
    for k, traj in enumerate(trajectories or []):
        traj = np.asarray(traj)
        ax.plot(traj[:, 0], traj[:, 1], lw=1.0, alpha=0.8, zorder=3, label=None if k else "trajectory")
        ax.plot(*traj[0, :2], "o", ms=3, color="k", zorder=4)
    if laser_points is not None:
        ax.scatter(laser_points[:, 0], laser_points[:, 1], s=2, color="tab:orange", zorder=3)
    ax.set_xlim(sc.bounds[0] - 0.3, sc.bounds[2] + 0.3)
    ax.set_ylim(sc.bounds[1] - 0.3, sc.bounds[3] + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"scenario {sc.name!r}")
    return ax


def save_scenario_figure(scenario: str | Scenario, path: str | Path, **kwargs) -> Path:
    """Render :func:`plot_scenario` to a PNG (written atomically)."""
    plt = _pyplot()
    ax = plot_scenario(scenario, **kwargs)
    try:
        return atomic_write_stream(path, lambda f: ax.figure.savefig(f, format="png", dpi=150,
                                                                     bbox_inches="tight"))
    finally:
        plt.close(ax.figure)
