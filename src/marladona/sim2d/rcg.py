"""rcssserver game logs (``.rcg``, version 5, text) of our games, at Sim2D scale, and a small reader.

:func:`write_rcg` turns a replay (:mod:`marladona.viz.replay`, from an env game or any recorded game) into
the log rcssserver writes, so that the league's own viewers (rcssmonitor, soccerwindow2) replay it. Positions
and directions map to Sim2D as our bridge does (:class:`marladona.sim2d.bridge.Scales`: a point reflection
and 19 Sim2D metres per metre); our blue team is side ``r``, red side ``l``, as in our Sim2D games. One of our
control steps is one Sim2D cycle. The log holds the header ``ULG5``, a ``server_param`` line with the scaled
goal width and body sizes, the play mode and team lines, and one ``show`` line per cycle with all 11 slots of
each side (unused ones disabled, state ``0``); a replay with ``"playmode"`` (one rcssserver play-mode name per
frame, as our Sim2D server records) gets those modes and a ``playmode`` line at each change, any other is
``play_on`` throughout::

    (show T (pm 3) (tm RED BLUE sl sr) ((b) x y vx vy) ((l 1) 0 0x1 x y vx vy body neck (v h 90)
     (s 8000 1 1 130600) (c 0 0 0 0 0 0 0 0 0 0 0)) ...)

:func:`read_rcg` reads the ``show`` lines back (positions, directions, scores of the enabled players).
"""

from __future__ import annotations

import math
import os
import re
from typing import Any

import numpy as np

from marladona.sim2d.bridge import Scales, team_name

MAX_PLAYERS = 11
"""Player slots per side in every ``show`` line (rcssserver writes all of them; readers expect them)."""
_PLAYER_TAIL = " (v h 90) (s 8000 1 1 130600) (c 0 0 0 0 0 0 0 0 0 0 0))"
PLAY_MODES = ("", "before_kick_off", "time_over", "play_on", "kick_off_l", "kick_off_r", "kick_in_l", "kick_in_r",
              "free_kick_l", "free_kick_r", "corner_kick_l", "corner_kick_r", "goal_kick_l", "goal_kick_r",
              "goal_l", "goal_r", "drop_ball")
"""rcssserver's play modes by id (its ``PlayMode`` enum, the ids of ``(pm N)``), as far as our referee uses them."""
PLAY_ON = PLAY_MODES.index("play_on")
_SHOW_RE = re.compile(r"^\(show (\d+) \(pm (\d+)\) \(tm (\S+) (\S+) (\d+) (\d+)\) \(\(b\) (\S+) (\S+) (\S+) (\S+)\)")
_PLAYER_RE = re.compile(r"\(\((l|r) (\d+)\) \d+ (0x[0-9a-f]+) (\S+) (\S+) (\S+) (\S+) (\S+) (\S+)")


def write_rcg(path: str | os.PathLike, replay: dict[str, Any], scales: Scales = Scales()) -> str:
    """Write ``replay`` as an rcssserver version-5 game log; returns the path."""
    from marladona.train.checkpoint import atomic_write_bytes
    from marladona.viz.replay import check_replay

    check_replay(replay)
    nb, nr = replay["team_size"]
    pose = np.asarray(replay["pose"], np.float64)
    ball = np.asarray(replay["ball"], np.float64)
    score = np.asarray(replay["score"], int)
    step_s = scales.cycle_s
    vel = np.zeros_like(pose[..., :2])  # displacement per cycle (m)
    vel[1:] = pose[1:, :, :2] - pose[:-1, :, :2]
    bvel = np.zeros_like(ball)
    bvel[1:] = ball[1:] - ball[:-1]
    blue, red = team_name(replay["teams"]["blue"]), team_name(replay["teams"]["red"])
    f = replay["field"]
    lines = ["ULG5",
             f"(server_param (goal_width {2 * f['half_goal_width'] * scales.length:.4f})"
             f"(ball_size {replay['ball_radius'] * scales.length:.4f})"
             f"(player_size {replay['agent_radius'] * scales.length:.4f})"
             f"(simulator_step {round(step_s * 1000)})(half_time {math.ceil(replay['frames'] * step_s)}))",
             "(playmode 0 before_kick_off)", f"(team 0 {red} {blue} 0 0)"]
    modes = replay.get("playmode") or ["play_on"] * replay["frames"]
    if len(modes) != replay["frames"]:
        raise ValueError(f"replay playmode has {len(modes)} entries; expected {replay['frames']}")

    def q(v: float) -> str:
        return f"{v:.4f}"

    previous = None
    for t in range(replay["frames"]):
        mode = modes[t] if modes[t] in PLAY_MODES[1:] else "play_on"
        if mode != previous:
            lines.append(f"(playmode {t + 1} {mode})")
            previous = mode
        bx, by = scales.pos_to_sim(*ball[t])
        bvx, bvy = scales.pos_to_sim(*bvel[t])
        parts = [f"(show {t + 1} (pm {PLAY_MODES.index(mode)}) (tm {red} {blue} {score[t, 1]} {score[t, 0]})",
                 f"((b) {q(bx)} {q(by)} {q(bvx)} {q(bvy)})"]
        for side, first, count in (("l", nb, nr), ("r", 0, nb)):
            for k in range(MAX_PLAYERS):
                if k >= count:  # rcssserver lists every slot; an unused one is disabled (state 0)
                    parts.append(f"(({side} {k + 1}) 0 0 0 0 0 0 0 0{_PLAYER_TAIL}")
                    continue
                i = first + k
                x, y = scales.pos_to_sim(pose[t, i, 0], pose[t, i, 1])
                vx, vy = scales.pos_to_sim(*vel[t, i])
                body = scales.yaw_to_sim(pose[t, i, 2])
                parts.append(f"(({side} {k + 1}) 0 0x1 {q(x)} {q(y)} {q(vx)} {q(vy)} {body:.3f} 0.000{_PLAYER_TAIL}")
        lines.append(" ".join(parts) + ")")
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())
    return os.fspath(path)


def read_rcg(path: str | os.PathLike, scales: Scales | None = None) -> dict[str, Any]:
    """The ``show`` lines of a version-5 log: ``{"time" [T], "playmode" [T] (names), "ball" [T, 2], "players":
    {("l"|"r", unum): [T, 3] (x, y, body direction)}, "score" [T, 2] (l, r), "teams" (l, r)}``, in Sim2D
    coordinates; with ``scales``, in our world frame instead (positions and yaw mapped back, radians)."""
    with open(path) as f:
        header = f.readline().strip()
        if header not in ("ULG5", "ULG6"):
            raise ValueError(f"{path}: header {header!r} is not an rcg version 5 or 6 text log")
        times, modes, balls, scores, teams = [], [], [], [], None
        players: dict[tuple[str, int], list[tuple[float, float, float]]] = {}
        for line in f:
            m = _SHOW_RE.match(line)
            if not m:
                continue
            times.append(int(m.group(1)))
            mode_id = int(m.group(2))
            modes.append(PLAY_MODES[mode_id] if mode_id < len(PLAY_MODES) else str(mode_id))
            teams = (m.group(3), m.group(4))
            scores.append((int(m.group(5)), int(m.group(6))))
            bx, by = float(m.group(7)), float(m.group(8))
            balls.append(scales.pos_to_ours(bx, by) if scales else (bx, by))
            for pm in _PLAYER_RE.finditer(line):
                x, y, body = float(pm.group(4)), float(pm.group(5)), float(pm.group(8))
                if scales:
                    x, y = scales.pos_to_ours(x, y)
                    body = scales.yaw_to_ours(body)
                players.setdefault((pm.group(1), int(pm.group(2))), []).append((x, y, body))
    return {"time": np.array(times), "playmode": modes, "ball": np.array(balls), "score": np.array(scores),
            "teams": teams, "players": {k: np.array(v) for k, v in players.items()}}
