"""``marladona render`` and ``marladona value-map``: pictures of a checkpoint's play.

:func:`render_checkpoint` plays one game and writes its trajectory figure (``trajectory.png`` / ``.svg``), a
frame sequence (``frames.png``), ``game.gif`` and ``game.mp4``, the replay (``replay.json``), its viewer page
(``replay.html``) and the rcssserver log (``game.rcg``). :func:`value_maps` writes the critic's heat maps of a
scene: over the ball's position (``value_ball.png``) and over one agent's position (``value_agent.png``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from marladona.evaluate.games import record_games
from marladona.evaluate.scenarios import SCENARIOS, PlayConfig, play_env
from marladona.policy.gee import ActorCritic


def render_checkpoint(checkpoint: str, out_dir: str | os.PathLike, *, opponent: str = "bot",
                      team_size: int | None = None, seed: int = 0, scenario: str = "equal", gif_stride: int = 2,
                      play: PlayConfig = PlayConfig(), log=print) -> dict[str, Any]:
    """Play one game of ``checkpoint`` against ``opponent`` and write its pictures, video, replay and log."""
    from marladona.sim2d.rcg import write_rcg
    from marladona.train.checkpoint import load_checkpoint
    from marladona.viz.replay import replay_from_recording, save_replay, write_viewer
    from marladona.viz.trajectory import frame_images, frame_sequence, trajectory_figure
    from marladona.viz.video import MP4_MISSING, write_gif, write_mp4

    if scenario not in SCENARIOS:
        raise ValueError(f"scenario={scenario!r} is unknown; allowed: {list(SCENARIOS)}")
    params, config = load_checkpoint(checkpoint)
    size = config.env.max_team_size if team_size is None else team_size
    _, env_params = play_env(config.env, config.env_params, size, SCENARIOS[scenario], play)
    results, rec = record_games(params, config, opponent=opponent, games=1, seed=seed, team_size=size,
                                scenario=SCENARIOS[scenario], play=play)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    files["trajectory"] = trajectory_figure(rec, out / "trajectory.png", env_params, svg=True,
                                            title=f"{size}v{size} vs {opponent}, final score "
                                                  f"{int(results.goals[0, 0])}:{int(results.goals[0, 1])}")
    files["frames"] = frame_sequence(rec, out / "frames.png", env_params)
    images = frame_images(rec, env_params, stride=gif_stride)
    fps = 1.0 / (rec.control_dt * gif_stride)
    files["gif"] = write_gif(out / "game.gif", images, fps)
    mp4 = write_mp4(out / "game.mp4", images, fps)
    if mp4 is None:
        log(MP4_MISSING)
    files["mp4"] = mp4
    replay = replay_from_recording(rec, env_params, teams=(Path(checkpoint).name or "blue", opponent))
    files["replay"] = save_replay(out / "replay.json", replay)
    files["viewer"] = write_viewer(out / "replay.html", replay)
    files["rcg"] = write_rcg(out / "game.rcg", replay)
    return {"files": files, "score": [int(v) for v in results.goals[0]], "frames": replay["frames"]}


def value_maps(checkpoint: str, out_dir: str | os.PathLike, *, opponent: str = "bot", team_size: int | None = None,
               seed: int = 0, scenario: str = "equal", time_s: float = 2.0, agent: int = 0,
               resolution: int = 80, play: PlayConfig = PlayConfig()) -> dict[str, Any]:
    """The critic's heat maps of blue agent ``agent`` for the scene ``time_s`` seconds into a game against
    ``opponent``: over the ball's position (players fixed) and over that agent's position (ball fixed)."""
    from marladona.env.soccer import SoccerEnv
    from marladona.train.checkpoint import load_checkpoint
    from marladona.viz.heatmap import value_figure, value_map

    params, config = load_checkpoint(checkpoint)
    size = config.env.max_team_size if team_size is None else team_size
    if not 0 <= agent < size:
        raise ValueError(f"agent={agent} is out of range; allowed 0..{size - 1} (blue players)")
    env_cfg, env_params = play_env(config.env, config.env_params, size, SCENARIOS[scenario], play)
    _, rec = record_games(params, config, opponent=opponent, games=1, seed=seed, team_size=size,
                          scenario=SCENARIOS[scenario], play=play)
    t = int(min(rec.length[0], round(time_s / rec.control_dt)))
    pose, ball, active = rec.pose[t, 0], rec.ball[t, 0], rec.active[0]
    field = tuple(float(v) for v in rec.field[0])
    env = SoccerEnv(env_cfg)
    net = ActorCritic(config.network)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for over in ("ball", "agent"):
        values = value_map(params, net, env, env_params, pose, ball, (size, size), agent=agent, over=over,
                           resolution=resolution)
        files[over] = value_figure(out / f"value_{over}.png", values, pose, ball, active, field, env_params, agent,
                                   title=f"critic value of blue {agent + 1} over the {over}'s position "
                                         f"(t = {t * rec.control_dt:.1f} s)")
        files[f"{over}_range"] = [float(np.min(values)), float(np.max(values))]
    return files
