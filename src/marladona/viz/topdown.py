"""Top-down frames of a game: field, walls, goals, agents with headings, ball, fading trails.

Works from numpy arrays of one game (world frame) so that it can draw states, recorded trajectories and
Sim2D games alike. Uses matplotlib's non-interactive Agg backend.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from marladona.env.params import EnvParams  # noqa: E402

BLUE = "#1f5fbf"
RED = "#c8282d"
FIELD = "#3d8b3d"


def draw_field(ax, half_length: float, half_width: float, goal_half_width: float, params: EnvParams) -> None:
    """Field, lines, centre circle, goals, posts and the surrounding walls."""
    wm = params.wall_margin
    ax.add_patch(Rectangle((-half_length - wm, -half_width - wm), 2 * (half_length + wm), 2 * (half_width + wm),
                           facecolor=FIELD, edgecolor="#555555", linewidth=3, zorder=0))
    ax.add_patch(Rectangle((-half_length, -half_width), 2 * half_length, 2 * half_width, fill=False,
                           edgecolor="white", linewidth=1.5, zorder=1))
    ax.plot([0, 0], [-half_width, half_width], color="white", linewidth=1.2, zorder=1)
    ax.add_patch(Circle((0, 0), 0.3, fill=False, edgecolor="white", linewidth=1.2, zorder=1))
    for sx, color in ((-1, BLUE), (1, RED)):  # blue defends -x
        ax.plot([sx * half_length] * 2, [-goal_half_width, goal_half_width], color=color, linewidth=4, zorder=2)
        for sy in (-1, 1):
            ax.add_patch(Circle((sx * half_length, sy * goal_half_width), params.post_radius, color="white",
                                zorder=3))
    ax.set_xlim(-half_length - wm - 0.05, half_length + wm + 0.05)
    ax.set_ylim(-half_width - wm - 0.05, half_width + wm + 0.05)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def draw_frame(ax, pose: np.ndarray, active: np.ndarray, ball: np.ndarray, params: EnvParams,
               trail: np.ndarray | None = None, ball_trail: np.ndarray | None = None,
               labels: bool = True) -> None:
    """Agents ``pose [A, 3]`` (blue slots first), ``active [A]``, ``ball [2]``; optional fading trails
    ``trail [T, A, 2]`` and ``ball_trail [T, 2]`` (oldest first)."""
    a = pose.shape[0]
    m = a // 2
    r = params.agent_radius
    if trail is not None and len(trail):
        alphas = np.linspace(0.05, 0.5, len(trail))
        for i in range(a):
            if active[i]:
                ax.scatter(trail[:, i, 0], trail[:, i, 1], s=6, c=BLUE if i < m else RED, alpha=alphas,
                           linewidths=0, zorder=4)
    if ball_trail is not None and len(ball_trail):
        ax.scatter(ball_trail[:, 0], ball_trail[:, 1], s=4, c="white",
                   alpha=np.linspace(0.05, 0.6, len(ball_trail)), linewidths=0, zorder=4)
    for i in range(a):
        if not active[i]:
            continue
        x, y, th = pose[i]
        color = BLUE if i < m else RED
        ax.add_patch(Circle((x, y), r, facecolor=color, edgecolor="black", linewidth=0.8, zorder=5))
        ax.plot([x, x + r * np.cos(th)], [y, y + r * np.sin(th)], color="white", linewidth=1.5, zorder=6)
        if labels:
            ax.text(x, y, str(i % m + 1), color="white", fontsize=6, ha="center", va="center", zorder=7)
    ax.add_patch(Circle(tuple(ball), params.ball_radius, facecolor="white", edgecolor="black", linewidth=0.8,
                        zorder=8))


def render_game(path: str | os.PathLike, poses: Sequence[np.ndarray], balls: Sequence[np.ndarray],
                active: np.ndarray, field: tuple[float, float, float], params: EnvParams,
                title: str = "", trail_length: int = 20) -> str:
    """Write a PNG of the last frame of a trajectory (``poses [T, A, 3]``, ``balls [T, 2]``) with the whole
    ball path dotted and the last ``trail_length`` agent positions as fading trails. Returns the path."""
    poses = np.asarray(poses)
    balls = np.asarray(balls)
    hl, hw, ghw = field
    fig, ax = plt.subplots(figsize=(8, 8 * (hw + params.wall_margin) / (hl + params.wall_margin)), dpi=110)
    draw_field(ax, hl, hw, ghw, params)
    ax.scatter(balls[::2, 0], balls[::2, 1], s=2, c="white", alpha=0.35, linewidths=0, zorder=4)
    draw_frame(ax, poses[-1], np.asarray(active), balls[-1], params,
               trail=poses[-trail_length - 1:-1, :, :2], ball_trail=balls[-trail_length - 1:-1])
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return save_figure(fig, [path])[0]


def save_figure(fig, paths: Sequence[str | os.PathLike], dpi: int | None = None) -> list[str]:
    """Write ``fig`` to each path (the format from its suffix), atomically, then close it; returns the paths."""
    out = []
    for path in paths:
        path = os.fspath(path)
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        root, ext = os.path.splitext(path)
        tmp = f"{root}.tmp{ext}"
        fig.savefig(tmp, dpi=dpi)
        os.replace(tmp, path)
        out.append(path)
    plt.close(fig)
    return out
