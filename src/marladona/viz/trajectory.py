"""Pictures of a recorded game (any team size, 1v1 to 11v11), from a
:class:`~marladona.evaluate.games.Recording`:

* :func:`trajectory_figure`: the style of the paper's Figs. 5 and 6: big dots at the current positions, fading
  dot trails over the last frames, dotted full trajectories, the ball in white;
* :func:`frame_sequence`: a grid of top-down frames at evenly spaced times;
* :func:`frame_images`: RGB arrays of every (or every ``stride``-th) frame, for :mod:`marladona.viz.video`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from marladona.env.params import EnvParams
from marladona.viz.topdown import BLUE, RED, draw_field, draw_frame, plt, save_figure


def _game(rec, game: int):
    n = int(rec.length[game]) + 1
    return rec.pose[:n, game], rec.ball[:n, game], rec.active[game], tuple(float(v) for v in rec.field[game])


def _axes(field, params: EnvParams, width: float = 8.0):
    hl, hw, ghw = field
    wm = params.wall_margin
    fig, ax = plt.subplots(figsize=(width, width * (hw + wm) / (hl + wm)), dpi=100)
    draw_field(ax, hl, hw, ghw, params)
    return fig, ax


def draw_trajectory(ax, pose: np.ndarray, ball: np.ndarray, active: np.ndarray, params: EnvParams,
                    upto: int, trail_length: int = 15) -> None:
    """Dotted full trajectories of frames ``[0, upto]``, fading trails of the last ``trail_length`` frames and big
    dots at frame ``upto``; the ball in white."""
    m = pose.shape[1] // 2
    for i in np.flatnonzero(active):
        ax.plot(pose[: upto + 1, i, 0], pose[: upto + 1, i, 1], linestyle=":", linewidth=1.0,
                color=BLUE if i < m else RED, alpha=0.7, zorder=3)
    ax.plot(ball[: upto + 1, 0], ball[: upto + 1, 1], linestyle=":", linewidth=1.2, color="white", zorder=3)
    lo = max(0, upto - trail_length)
    draw_frame(ax, pose[upto], active, ball[upto], params, trail=pose[lo:upto, :, :2], ball_trail=ball[lo:upto])


def trajectory_figure(rec, path: str | os.PathLike, params: EnvParams, game: int = 0, title: str = "",
                      trail_length: int = 15, svg: bool = False) -> list[str]:
    """The trajectory figure of one recorded game at its last frame; writes ``path`` (and an SVG beside it)."""
    pose, ball, active, field = _game(rec, game)
    fig, ax = _axes(field, params)
    draw_trajectory(ax, pose, ball, active, params, len(pose) - 1, trail_length)
    ax.set_title(title or f"{int(active.sum() // 2)}v{int(active.sum() // 2)}, final score "
                          f"{int(rec.score[len(pose) - 1, game, 0])}:{int(rec.score[len(pose) - 1, game, 1])}")
    fig.tight_layout()
    paths = [path] + ([os.path.splitext(os.fspath(path))[0] + ".svg"] if svg else [])
    return save_figure(fig, paths)


def frame_sequence(rec, path: str | os.PathLike, params: EnvParams, game: int = 0, count: int = 6,
                   trail_length: int = 15) -> str:
    """A grid of ``count`` top-down frames of one game at evenly spaced times (the paper's Fig. 5 layout)."""
    pose, ball, active, field = _game(rec, game)
    hl, hw, _ = field
    times = np.linspace(0, len(pose) - 1, count).round().astype(int)
    cols = min(3, count)
    rows = -(-count // cols)
    aspect = (hw + params.wall_margin) / (hl + params.wall_margin)
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 4.0 * aspect * rows + 0.3), dpi=90, squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= count:
            ax.axis("off")
            continue
        draw_field(ax, *field, params)
        draw_trajectory(ax, pose, ball, active, params, int(times[k]), trail_length)
        ax.set_title(f"t = {times[k] * rec.control_dt:.1f} s   {int(rec.score[times[k], game, 0])}:"
                     f"{int(rec.score[times[k], game, 1])}", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, [path])[0]


def frame_images(rec, params: EnvParams, game: int = 0, stride: int = 1, trail_length: int = 15,
                 width: float = 6.0) -> list[np.ndarray]:
    """RGB ``[H, W, 3]`` uint8 images of every ``stride``-th frame of one game (and its last frame)."""
    pose, ball, active, field = _game(rec, game)
    fig, ax = _axes(field, params, width)
    frames: Sequence[int] = sorted(set(range(0, len(pose), stride)) | {len(pose) - 1})
    images = []
    for t in frames:
        ax.cla()
        draw_field(ax, *field, params)
        draw_trajectory(ax, pose, ball, active, params, t, trail_length)
        ax.set_title(f"t = {t * rec.control_dt:.1f} s   {int(rec.score[t, game, 0])}:{int(rec.score[t, game, 1])}",
                     fontsize=9)
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        h, w = img.shape[0] // 16 * 16, img.shape[1] // 16 * 16  # video codecs want multiples of 16
        images.append(img[:h, :w])
    plt.close(fig)
    return images
