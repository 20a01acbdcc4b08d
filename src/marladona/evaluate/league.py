"""``marladona league``: TrueSkill-style ratings (openskill's Plackett-Luce model) of checkpoints, the bot and a
Sim2D team from round-robin games, kept in a JSON file and updated when new games are played.

Every pair of participants plays ``games`` deterministic games (seeded by the pair and the round). A pair with a
checkpoint plays in our environment with the checkpoint as blue (two checkpoints: the first listed is blue);
a pair with the Sim2D team plays through :func:`marladona.sim2d.evaluate.run_sim2d_games` (the other side
blue). Scripted teams do not play each other; of them only the bot plays the Sim2D team. Each game updates both
ratings once (a draw ranks them equal). The file::

    {"format": "marladona-league", "version": 1, "model": "PlackettLuce",
     "ratings": {name: {"mu", "sigma", "games", "win", "draw", "loss"}}, "rounds": [{"seed", "pairs": [...]}]}

The table orders participants by the conservative rating ``mu - 3 sigma``.
"""

from __future__ import annotations

import itertools
import json
import os
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from marladona.evaluate.metrics import GameResults
from marladona.train.adversary import is_adversary

FORMAT = "marladona-league"
VERSION = 1


def empty_league() -> dict[str, Any]:
    return {"format": FORMAT, "version": VERSION, "model": "PlackettLuce", "ratings": {}, "rounds": []}


def load_league(path: str | os.PathLike) -> dict[str, Any]:
    """The league file at ``path``, or an empty league when there is none."""
    if not Path(path).is_file():
        return empty_league()
    with open(path) as f:
        league = json.load(f)
    if league.get("format") != FORMAT or league.get("version") != VERSION:
        raise ValueError(f"{path}: not a {FORMAT} version {VERSION} file")
    return league


def save_league(path: str | os.PathLike, league: dict[str, Any]) -> None:
    from marladona.train.checkpoint import atomic_write_json

    atomic_write_json(path, league)


def rate_games(league: dict[str, Any], blue: str, red: str, results: GameResults) -> None:
    """Update ``blue``'s and ``red``'s ratings with each game of ``results`` (blue's point of view)."""
    from openskill.models import PlackettLuce

    model = PlackettLuce()
    r = results.to_numpy()
    for name in (blue, red):
        league["ratings"].setdefault(name, {"mu": model.mu, "sigma": model.sigma, "games": 0, "win": 0,
                                            "draw": 0, "loss": 0})
    a, b = league["ratings"][blue], league["ratings"][red]
    for win, draw in zip(r.win.tolist(), r.draw.tolist(), strict=True):
        ranks = [0, 0] if draw else ([0, 1] if win else [1, 0])
        [[ra], [rb]] = model.rate([[model.rating(mu=a["mu"], sigma=a["sigma"])],
                                   [model.rating(mu=b["mu"], sigma=b["sigma"])]], ranks=ranks)
        a["mu"], a["sigma"], b["mu"], b["sigma"] = ra.mu, ra.sigma, rb.mu, rb.sigma
        outcome = "draw" if draw else ("win" if win else "loss")
        other = {"win": "loss", "loss": "win", "draw": "draw"}[outcome]
        for rating, key in ((a, outcome), (b, other)):
            rating["games"] += 1
            rating[key] += 1


def pairings(participants: Sequence[str]) -> list[tuple[str, str]]:
    """(blue, red) pairs of a round robin: a checkpoint is blue against a scripted or Sim2D team; the Sim2D team
    is always red; scripted teams do not meet each other, and of them only the bot meets the Sim2D team."""
    def rank(p: str) -> int:
        return 2 if p == "sim2d" else 1 if is_adversary(p) else 0

    pairs = []
    for x, y in itertools.combinations(participants, 2):
        blue, red = sorted((x, y), key=rank)
        if rank(blue) == 1 and (rank(red) == 1 or blue != "bot"):
            continue  # scripted teams do not meet; of them only the bot plays Sim2D games
        pairs.append((blue, red))
    return pairs


def env_pair_games(blue: str, red: str, games: int, seed: int, team_size: int | None) -> GameResults:
    """Games of checkpoint ``blue`` against ``red`` (a scripted adversary or a checkpoint) in our environment."""
    from marladona.evaluate.games import play_games
    from marladona.train.checkpoint import load_checkpoint

    params, config = load_checkpoint(blue)
    return play_games(params, config, opponent=red, games=games, seed=seed, team_size=team_size)


def play_round(league: dict[str, Any], participants: Sequence[str], *, games: int = 10, seed: int | None = None,
               team_size: int | None = None, sim2d_team_cmd: str = "",
               play_pair: Callable[[str, str, int, int, int | None], GameResults] | None = None,
               progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Play one round robin of ``participants`` and update ``league`` in place; returns the round's record.

    ``seed`` defaults to the number of rounds played so far (a new round plays new games). ``play_pair``
    replaces how a pair's games are played (``(blue, red, games, seed, team_size) -> GameResults``).
    """
    if len(set(participants)) < 2:
        raise ValueError(f"participants={list(participants)} needs at least two different names")
    if games < 1:
        raise ValueError(f"games={games} is out of range; allowed >= 1")
    seed = len(league["rounds"]) if seed is None else seed
    record = {"seed": seed, "games": games, "pairs": []}
    for blue, red in pairings(participants):
        if progress is not None:
            progress(f"{blue} vs {red}")
        pair_seed = seed * 1_000_003 + zlib.crc32(f"{blue}|{red}".encode()) % 1_000_003
        if play_pair is not None:
            res = play_pair(blue, red, games, pair_seed, team_size)
        elif red == "sim2d":
            from marladona.evaluate.report import sim2d_results

            if not sim2d_team_cmd.strip():
                raise ValueError("participants include sim2d but sim2d_team_cmd is empty")
            res, _ = sim2d_results(blue, sim2d_team_cmd, games, team_size or 3, pair_seed)
        else:
            res = env_pair_games(blue, red, games, pair_seed, team_size)
        rate_games(league, blue, red, res)
        r = res.to_numpy()
        record["pairs"].append({"blue": blue, "red": red, "win": int(r.win.sum()), "draw": int(r.draw.sum()),
                                "loss": int(r.loss.sum())})
    league["rounds"].append(record)
    return record


def table(league: dict[str, Any]) -> list[dict[str, Any]]:
    """Participants by conservative rating ``mu - 3 sigma``, best first."""
    rows = [{"name": k, "rating": v["mu"] - 3 * v["sigma"], **v} for k, v in league["ratings"].items()]
    return sorted(rows, key=lambda r: -r["rating"])


def format_table(league: dict[str, Any]) -> str:
    lines = ["| # | participant | rating (mu - 3 sigma) | mu | sigma | games | W / D / L |",
             "|---|---|---|---|---|---|---|"]
    for i, r in enumerate(table(league), 1):
        lines.append(f"| {i} | {r['name']} | {r['rating']:.2f} | {r['mu']:.2f} | {r['sigma']:.2f} | {r['games']} | "
                     f"{r['win']} / {r['draw']} / {r['loss']} |")
    return "\n".join(lines) + "\n"


def win_probability(league: dict[str, Any], a: str, b: str) -> float:
    """The model's probability that ``a`` beats ``b``."""
    from openskill.models import PlackettLuce

    model = PlackettLuce()
    ra, rb = (model.rating(mu=league["ratings"][n]["mu"], sigma=league["ratings"][n]["sigma"]) for n in (a, b))
    return float(np.asarray(model.predict_win([[ra], [rb]]))[0])
