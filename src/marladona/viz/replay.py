"""Replay files of games and their browser viewer.

A replay is one JSON object (no pickle), compact enough to keep::

    {"format": "marladona-replay", "version": 1, "dt": 0.08, "frames": T,
     "field": {"half_length", "half_width", "half_goal_width", "wall_margin"}, "agent_radius", "ball_radius",
     "team_size": [blue, red], "teams": {"blue": name, "red": name},
     "pose": [T][blue + red][x, y, yaw], "ball": [T][x, y], "score": [T][blue, red],
     "events": [{"t": step, "type": "goal" | "pass" | "ownership_loss", "team": 0 | 1}, ...]}

Positions are metres in the world frame (blue defends -x), rounded to millimetres. :func:`write_viewer` embeds a
replay in one self-contained HTML page (``viewer.html``: no server, no network, no build step) with play /
pause, scrubbing, speed, trails, team colours, the score and the events.
"""

from __future__ import annotations

import json
import os
from importlib import resources
from typing import Any

import numpy as np

from marladona.env.params import EnvParams
from marladona.env.referee import team_of
from marladona.evaluate.metrics import possession_events

FORMAT = "marladona-replay"
VERSION = 1


def replay_from_recording(rec, params: EnvParams, game: int = 0, teams: tuple[str, str] = ("blue", "red")
                          ) -> dict[str, Any]:
    """The replay of game ``game`` of a :class:`~marladona.evaluate.games.Recording` (active players only)."""
    n = int(rec.length[game]) + 1
    active = np.asarray(rec.active[game], bool)
    m = active.shape[0] // 2
    slots = np.flatnonzero(active)
    pose = np.round(rec.pose[:n, game][:, slots], 3)
    ball = np.round(rec.ball[:n, game], 3)
    score = np.asarray(rec.score[:n, game], int)
    owner = np.asarray(rec.owner[:n, game], int)
    events = [{"t": int(t), "type": "goal", "team": int(k)} for t in range(1, n) for k in (0, 1)
              if score[t, k] > score[t - 1, k]]
    team = np.asarray(team_of(owner, 2 * m))
    events += [{"t": t, "type": kind, "team": k} for t, kind, k in possession_events(team.tolist(), owner.tolist())]
    events.sort(key=lambda e: (e["t"], e["type"]))
    hl, hw, ghw = (float(v) for v in rec.field[game])
    return {
        "format": FORMAT, "version": VERSION, "dt": float(rec.control_dt), "frames": n,
        "field": {"half_length": hl, "half_width": hw, "half_goal_width": ghw,
                  "wall_margin": float(params.wall_margin)},
        "agent_radius": float(params.agent_radius), "ball_radius": float(params.ball_radius),
        "team_size": [int(active[:m].sum()), int(active[m:].sum())], "teams": {"blue": teams[0], "red": teams[1]},
        "pose": pose.tolist(), "ball": ball.tolist(), "score": score.tolist(), "events": events,
    }


def check_replay(replay: Any) -> dict[str, Any]:
    """Validate a replay's structure; the error names the first bad field. Returns the replay."""
    if not isinstance(replay, dict) or replay.get("format") != FORMAT:
        raise ValueError(f"not a {FORMAT} file (format={replay.get('format') if isinstance(replay, dict) else None!r})")
    if replay.get("version") != VERSION:
        raise ValueError(f"replay version={replay.get('version')!r} is unsupported; this version reads {VERSION}")
    t = replay.get("frames")
    if not isinstance(t, int) or t < 1:
        raise ValueError(f"replay frames={t!r} is out of range; allowed >= 1")
    n = sum(replay["team_size"])
    shapes = {"pose": (t, n, 3), "ball": (t, 2), "score": (t, 2)}
    for key, shape in shapes.items():
        got = np.asarray(replay.get(key), dtype=float).shape
        if got != shape:
            raise ValueError(f"replay {key} has shape {got}; expected {shape}")
    return replay


def save_replay(path: str | os.PathLike, replay: dict[str, Any]) -> str:
    from marladona.train.checkpoint import atomic_write_bytes

    atomic_write_bytes(path, json.dumps(check_replay(replay), separators=(",", ":")).encode())
    return os.fspath(path)


def load_replay(path: str | os.PathLike) -> dict[str, Any]:
    with open(path) as f:
        return check_replay(json.load(f))


def viewer_html(replay: dict[str, Any] | None = None) -> str:
    """The viewer page, with ``replay`` embedded (``None``: an empty viewer that opens replay files)."""
    page = resources.files("marladona.viz").joinpath("viewer.html").read_text()
    data = "" if replay is None else json.dumps(check_replay(replay), separators=(",", ":")).replace("</", "<\\/")
    return page.replace("/*REPLAY*/", data, 1)


def write_viewer(path: str | os.PathLike, replay: dict[str, Any] | None = None) -> str:
    from marladona.train.checkpoint import atomic_write_bytes

    atomic_write_bytes(path, viewer_html(replay).encode())
    return os.fspath(path)
