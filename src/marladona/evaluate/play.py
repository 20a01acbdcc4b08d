"""How a game was played, from its replays: who had the ball, how each team lost it, and its shots.

:func:`play_profile` reads replays (:mod:`marladona.viz.replay`: our environment's games and the Sim2D games the
server records alike) and returns, from blue's point of view:

* ``possession``: the share of the play frames in which the ball is ``loose`` (no player within the ownership
  radius), ``contested`` (players of both teams within it), ``blue``'s or ``red``'s (only that team's);
* ``ball_thirds``: the share of the play frames with the ball in blue's third, the middle and red's third;
* per team, ``spells``: the runs of frames that team has the ball alone, their number per minute of play, their
  mean length and how they ended: ``kicked`` (the ball left the team, loose), ``taken`` (the other team alone
  on it), ``contested`` or ``stopped`` (play stopped: a goal, the ball out, a set play, the end);
* per team, ``goals_per_game``;
* per team, ``shots``: balls sent at the other team's goal (the first frame the ball, next to one of the
  team's players in the other team's half, moves at ``ProfileConfig.shot_min_speed`` or faster, heading into
  the goal mouth; our agents run slower than that, so a dribble is not a shot), per game, their median distance
  to the goal line, and what became of each (followed until a touch, a stop of play, the ball at rest or
  ``ProfileConfig.shot_window_s``): ``goal``, ``keeper`` (first touched by the defending team's slot 0, the
  goalie of the bot, the formation bot and a Sim2D team), ``defender`` (first touched by another defender),
  ``teammate`` (first touched by the shooting team again, the shooter included: a push on the dribble) or
  ``missed`` (no one, or play stopped without a goal).

A Sim2D replay's frames are in play where its ``playmode`` is ``play_on``; every frame of our environment's
replays is. The thresholds are :class:`ProfileConfig` fields. ``marladona analyse`` prints the profile.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Any

import numpy as np

from marladona.config import check_range

POSSESSION = ("loose", "contested", "blue", "red")
SPELL_ENDS = ("kicked", "taken", "contested", "stopped")
SHOT_OUTCOMES = ("goal", "keeper", "defender", "teammate", "missed")


@dataclasses.dataclass(frozen=True)
class ProfileConfig:
    """Thresholds of :func:`play_profile` (metres and seconds of our field)."""

    ownership_radius: float = 0.25
    """A player within this distance of the ball has it (``EnvParams.ownership_radius``, the paper's 0.25 m)."""
    shot_reach: float = 0.3
    """A kick is a shot's start only with a player of the shooting team this close to the ball."""
    shot_min_speed: float = 0.5
    """Ball speed after the kick at least this (m/s)."""
    shot_window_s: float = 10.0
    """A shot is followed until a player touches the ball, play stops, the ball comes to rest or this time has
    passed (then ``missed``); the next shot is looked for after that."""
    rest_speed: float = 0.05
    """The ball is at rest below this speed (m/s)."""
    touch_margin: float = 0.05
    """A player touches the ball within agent radius + ball radius + this."""

    def __post_init__(self) -> None:
        for name, lo, hi in (("ownership_radius", 0.01, 5.0), ("shot_reach", 0.01, 5.0),
                             ("shot_min_speed", 0.0, 100.0),
                             ("shot_window_s", 0.1, 60.0), ("rest_speed", 0.0, 10.0),
                             ("touch_margin", 0.0, 1.0)):
            check_range(f"ProfileConfig.{name}", getattr(self, name), lo, hi)


def _in_play(replay: dict[str, Any]) -> np.ndarray:
    t = int(replay["frames"])
    modes = replay.get("playmode")
    if modes is None:
        return np.ones(t, bool)
    return np.array([m == "play_on" for m in modes[:t]], bool)


def _owners(pose: np.ndarray, ball: np.ndarray, m: int, radius: float) -> np.ndarray:
    """Per frame: 0 loose, 1 contested, 2 blue alone, 3 red alone (the order of :data:`POSSESSION`)."""
    d = np.linalg.norm(pose[:, :, :2] - ball[:, None, :], axis=2)
    near_b, near_r = d[:, :m].min(1) < radius, d[:, m:].min(1) < radius
    return np.where(near_b & near_r, 1, np.where(near_b, 2, np.where(near_r, 3, 0)))


def _spells(owner: np.ndarray, play: np.ndarray, team: int) -> tuple[list[int], dict[str, int]]:
    """Lengths (frames) of ``team``'s spells (2 blue, 3 red) and how they ended."""
    lengths, ends = [], dict.fromkeys(SPELL_ENDS, 0)
    t, n = 0, len(owner)
    while t < n:
        if not (play[t] and owner[t] == team):
            t += 1
            continue
        s = t
        while t < n and play[t] and owner[t] == team:
            t += 1
        lengths.append(t - s)
        if t >= n or not play[t]:
            ends["stopped"] += 1
        else:
            ends[{0: "kicked", 1: "contested"}.get(int(owner[t]), "taken")] += 1
    return lengths, ends


def _shots(replay: dict[str, Any], pose: np.ndarray, ball: np.ndarray, play: np.ndarray, m: int,
           cfg: ProfileConfig) -> dict[int, list[tuple[str, float]]]:
    """Per team (0 blue, 1 red): (outcome, distance to the goal line) of each shot."""
    dt = float(replay["dt"])
    hl, ghw = float(replay["field"]["half_length"]), float(replay["field"]["half_goal_width"])
    ball_r = float(replay["ball_radius"])
    touch = float(replay["agent_radius"]) + ball_r + cfg.touch_margin
    score = np.asarray(replay["score"], int)
    window = max(1, round(cfg.shot_window_s / dt))
    teams = {0: slice(0, m), 1: slice(m, pose.shape[1])}
    out: dict[int, list[tuple[str, float]]] = {0: [], 1: []}
    n = len(ball)
    vel = np.zeros_like(ball)
    vel[:-1] = (ball[1:] - ball[:-1]) / dt
    t = 1
    while t < n - 1:
        if not (play[t] and play[t + 1] and play[t - 1]):
            t += 1
            continue
        found = False
        for k in (0, 1):
            if _on_target(k, t, pose, ball, vel, teams, hl, ghw + ball_r, cfg) and not _on_target(
                    k, t - 1, pose, ball, vel, teams, hl, ghw + ball_r, cfg):
                outcome, decided = _shot_outcome(k, t, window, pose, ball, vel, play, score, teams, touch,
                                                 cfg.rest_speed)
                out[k].append((outcome, float(hl - ball[t, 0] * (1 if k == 0 else -1))))
                found = True
                break
        t = decided + 1 if found else t + 1
    return out


def _on_target(k: int, t: int, pose: np.ndarray, ball: np.ndarray, vel: np.ndarray, teams: dict[int, slice],
               hl: float, mouth: float, cfg: ProfileConfig) -> bool:
    """Whether the ball at frame ``t`` leaves a player of team ``k`` in the other team's half, fast enough and
    heading into the goal mouth (blue attacks +x, red -x)."""
    sign = 1.0 if k == 0 else -1.0
    v, p = vel[t], ball[t]
    if v[0] * sign <= 0 or p[0] * sign < 0 or np.linalg.norm(v) < cfg.shot_min_speed:
        return False
    if np.linalg.norm(pose[t, teams[k], :2] - p, axis=1).min() > cfg.shot_reach:
        return False
    cross = p[1] + v[1] * (sign * hl - p[0]) / v[0]
    return abs(cross) <= mouth


def _shot_outcome(k: int, t: int, window: int, pose: np.ndarray, ball: np.ndarray, vel: np.ndarray,
                  play: np.ndarray, score: np.ndarray, teams: dict[int, slice], touch: float,
                  rest_speed: float) -> tuple[str, int]:
    """What became of team ``k``'s shot at frame ``t``, and the frame it was decided."""
    n = len(ball)
    for s in range(t + 1, min(n, t + 1 + window)):
        if score[s, k] > score[t, k]:
            return "goal", s
        if not play[s]:
            return "missed", s
        if s < t + 2:
            continue
        d_def = np.linalg.norm(pose[s, teams[1 - k], :2] - ball[s], axis=1)
        if d_def.min() < touch:
            return ("keeper" if int(d_def.argmin()) == 0 else "defender"), s
        if np.linalg.norm(pose[s, teams[k], :2] - ball[s], axis=1).min() < touch:
            return "teammate", s
        if np.linalg.norm(vel[s]) < rest_speed:
            return "missed", s
    return "missed", min(n - 1, t + window)


def play_profile(replays: Iterable[dict[str, Any]], config: ProfileConfig = ProfileConfig()) -> dict[str, Any]:
    """The profile of ``replays`` together (see the module docstring): ``{"games", "play_s", "possession",
    "ball_thirds", "blue": {"spells", "shots"}, "red": {...}}``, shares as fractions."""
    games, play_frames, play_s = 0, 0, 0.0
    poss = np.zeros(len(POSSESSION))
    thirds = np.zeros(3)
    spells = {0: ([], dict.fromkeys(SPELL_ENDS, 0)), 1: ([], dict.fromkeys(SPELL_ENDS, 0))}
    spell_s = {0: 0.0, 1: 0.0}
    shots: dict[int, list[tuple[str, float]]] = {0: [], 1: []}
    goals = np.zeros(2, int)
    for replay in replays:
        m = int(replay["team_size"][0])
        pose, ball = np.asarray(replay["pose"], float), np.asarray(replay["ball"], float)
        play = _in_play(replay)
        dt, hl = float(replay["dt"]), float(replay["field"]["half_length"])
        owner = _owners(pose, ball, m, config.ownership_radius)
        games += 1
        play_frames += int(play.sum())
        play_s += float(play.sum()) * dt
        poss += np.bincount(owner[play], minlength=len(POSSESSION))
        x = ball[play, 0] / hl
        thirds += (np.sum(x < -1 / 3), np.sum(np.abs(x) <= 1 / 3), np.sum(x > 1 / 3))
        for k in (0, 1):
            lengths, ends = _spells(owner, play, 2 + k)
            spells[k][0].extend(lengths)
            spell_s[k] += sum(lengths) * dt
            for e, c in ends.items():
                spells[k][1][e] += c
        final = np.asarray(replay["score"], int)[-1]
        goals += final
        for k, found in _shots(replay, pose, ball, play, m, config).items():
            shots[k].extend(found)
    if games == 0:
        raise ValueError("play_profile got no replays")
    total = max(play_frames, 1)
    out: dict[str, Any] = {
        "games": games, "play_s": round(play_s, 2),
        "possession": {name: round(float(c) / total, 4) for name, c in zip(POSSESSION, poss, strict=True)},
        "ball_thirds": [round(float(c) / total, 4) for c in thirds],
    }
    for k, name in ((0, "blue"), (1, "red")):
        lengths, ends = spells[k]
        count = len(lengths)
        found = shots[k]
        out[name] = {
            "goals_per_game": round(goals[k] / games, 3),
            "spells": {
                "per_min": round(count / max(play_s, 1e-9) * 60.0, 3),
                "mean_s": round(spell_s[k] / count, 3) if count else None,
                "ended": {e: round(c / count, 4) if count else None for e, c in ends.items()},
            },
            "shots": {
                "per_game": round(len(found) / games, 3),
                "median_distance_m": round(float(np.median([d for _, d in found])), 3) if found else None,
                "outcome": {o: sum(1 for r, _ in found if r == o) for o in SHOT_OUTCOMES},
            },
        }
    return out


def profile_rows(label: str, profile: dict[str, Any]) -> list[str]:
    """Markdown table rows of one profile (see :data:`PROFILE_HEADER`), one per team."""
    p = profile["possession"]
    thirds = " / ".join(f"{100 * v:.0f}" for v in profile["ball_thirds"])
    rows = []
    for name in ("blue", "red"):
        s, sh = profile[name]["spells"], profile[name]["shots"]
        ended = s["ended"]
        out = sh["outcome"]
        rows.append(
            f"| {label} | {name} | {profile['games']} | {thirds} | {100 * p['loose']:.0f} / "
            f"{100 * p['contested']:.0f} | {100 * p[name]:.0f} | {s['per_min']:.1f} | {_num(s['mean_s'], 2)} | "
            + " / ".join(_pct(ended[e]) for e in SPELL_ENDS)
            + f" | {profile[name]['goals_per_game']:.2f} | {sh['per_game']:.2f} | "
            f"{_num(sh['median_distance_m'], 2)} | " + " / ".join(str(out[o]) for o in SHOT_OUTCOMES) + " |"
        )
    return rows


PROFILE_HEADER = (
    "| replays | team | games | ball: blue's / middle / red's third (%) | loose / contested (%) | team alone (%) | "
    "spells per min | spell (s) | spell ended: kicked / taken / contested / stopped (%) | goals per game | "
    "shots per game | shot distance (m) | shots: goal / keeper / defender / teammate / missed |\n"
    + "|---" * 13 + "|"
)
"""Header of :func:`profile_rows`' table."""


def _num(v: float | None, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.0f}"
