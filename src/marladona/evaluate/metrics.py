"""The paper's game metrics, counted once for every kind of game: :class:`GameResults`.

A :class:`GameResults` holds a batch of finished games (index 0 = blue, 1 = red on the team axis): goals, ball
ownership (share of the game's steps a team owned the ball), successful passes, ownership losses and the
duration. Environment games build it from the env's :class:`~marladona.env.state.GameStats`
(:meth:`GameResults.from_stats`, jittable), Sim2D games from the Sim2D game summary
(:meth:`GameResults.from_sim2d`), hand-built trajectories from owner sequences (:func:`possession_counts`).
:func:`summarize` turns games into the per-metric means with 95 % confidence intervals of the paper's Fig. 7.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np
from flax import struct

Z95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal distribution."""


@struct.dataclass
class GameResults:
    """A batch of ``B`` finished games from blue's point of view (arrays: NumPy or JAX)."""

    goals: Any             # [B, 2] goals scored
    ownership: Any         # [B, 2] share of the game's control steps (cycles) the team owned the ball, 0..1
    passes: Any            # [B, 2] successful passes (ownership moved between teammates)
    ownership_losses: Any  # [B, 2] ownership moved from this team to the other
    duration_s: Any        # [B] game duration (s)
    catches: Any           # [B, 2] balls the team's goalie caught (EnvParams.goalie_catch; Sim2D's catch)

    @staticmethod
    def from_stats(stats: Any, control_dt: Any) -> GameResults:
        """The games of a :class:`~marladona.env.state.GameStats` (``info["episode"]`` of ``SoccerEnv.step``)
        with control period ``control_dt`` (s). Jittable; the arrays stay JAX arrays."""
        length = stats.length
        steps = jnp.maximum(length, 1).astype(jnp.float32)[:, None]
        return GameResults(goals=stats.score, ownership=stats.owned_steps.astype(jnp.float32) / steps,
                           passes=stats.passes, ownership_losses=stats.ownership_losses,
                           duration_s=length.astype(jnp.float32) * control_dt, catches=stats.catches)

    @staticmethod
    def from_sim2d(summaries: Sequence[dict]) -> GameResults:
        """The games of Sim2D game summaries (``Sim2DGame.summary()``; our blue team plays side r)."""
        def pair(key: str) -> np.ndarray:
            return np.array([[s["blue"][key], s["red"][key]] for s in summaries], dtype=np.float64)

        return GameResults(goals=pair("goals").astype(np.int64), ownership=pair("ownership"),
                           passes=pair("passes").astype(np.int64),
                           ownership_losses=pair("ownership_losses").astype(np.int64),
                           duration_s=np.array([s["duration_s"] for s in summaries], dtype=np.float64),
                           catches=pair("catches").astype(np.int64))

    @staticmethod
    def concatenate(parts: Sequence[GameResults]) -> GameResults:
        """One batch of the games of ``parts`` (NumPy)."""
        return GameResults(**{f.name: np.concatenate([np.asarray(getattr(p, f.name)) for p in parts])
                              for f in dataclasses.fields(GameResults)})

    def to_numpy(self) -> GameResults:
        return GameResults(**{f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)})

    @property
    def num_games(self) -> int:
        return int(self.duration_s.shape[0])

    @property
    def win(self) -> Any:
        """``[B]`` bool: blue scored more."""
        return self.goals[:, 0] > self.goals[:, 1]

    @property
    def draw(self) -> Any:
        return self.goals[:, 0] == self.goals[:, 1]

    @property
    def loss(self) -> Any:
        return self.goals[:, 0] < self.goals[:, 1]

    def totals(self, done: Any) -> dict[str, Any]:
        """Sums over the games where ``done [B]`` is true (jittable): ``games``, ``wins``, ``draws``,
        ``losses``, ``goals_for``, ``goals_against``, ``duration_s`` (summed), ``ownership``, ``passes``,
        ``ownership_losses`` (blue's, summed). The training logs divide them by ``games``."""
        d = jnp.asarray(done).astype(jnp.float32)
        f = lambda x: jnp.sum(d * jnp.asarray(x).astype(jnp.float32))
        return {"games": jnp.sum(d), "wins": f(self.win), "draws": f(self.draw), "losses": f(self.loss),
                "goals_for": f(self.goals[:, 0]), "goals_against": f(self.goals[:, 1]),
                "duration_s": f(self.duration_s), "ownership": f(self.ownership[:, 0]),
                "passes": f(self.passes[:, 0]), "ownership_losses": f(self.ownership_losses[:, 0])}


def possession_events(owner_team: Sequence[int], owner_slot: Sequence[int]) -> list[tuple[int, str, int]]:
    """``(step, "pass" | "ownership_loss", team)`` events of a game's per-step owner (team ``0``/``1`` or ``-1``
    for nobody; agent slot or ``-1``), as the env's referee counts them: a pass when the ball goes from one agent
    to a teammate (whether or not nobody owned it in between), a loss (counted for the team that lost it) when it
    goes to the other team."""
    events = []
    last_team, last_slot = -1, -1
    for t, (team, slot) in enumerate(zip(owner_team, owner_slot, strict=True)):
        if team < 0:
            continue
        if last_team == team and last_slot != slot:
            events.append((t, "pass", int(team)))
        elif last_team >= 0 and last_team != team:
            events.append((t, "ownership_loss", int(last_team)))
        last_team, last_slot = int(team), int(slot)
    return events


def possession_counts(owner_team: Sequence[int], owner_slot: Sequence[int]) -> dict[str, np.ndarray]:
    """Ownership steps, passes and ownership losses ``[2]`` per team of a game's per-step owner
    (:func:`possession_events`)."""
    owned = np.array([sum(1 for t in owner_team if t == k) for k in (0, 1)], np.int64)
    passes = np.zeros(2, np.int64)
    losses = np.zeros(2, np.int64)
    for _, kind, team in possession_events(owner_team, owner_slot):
        (passes if kind == "pass" else losses)[team] += 1
    return {"owned_steps": owned, "passes": passes, "ownership_losses": losses}


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A mean with its 95 % confidence interval ``[low, high]``."""

    mean: float
    low: float
    high: float

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def mean_ci(values: Any) -> Estimate:
    """Mean and normal-approximation 95 % interval (``mean +- 1.96 s / sqrt(n)``, sample std ``s``)."""
    x = np.asarray(values, np.float64)
    n = len(x)
    if n == 0:
        raise ValueError("mean_ci needs at least one value")
    m = float(x.mean())
    half = Z95 * float(x.std(ddof=1)) / math.sqrt(n) if n > 1 else 0.0
    return Estimate(m, m - half, m + half)


def rate_ci(hits: Any) -> Estimate:
    """Share of true values with the Wilson 95 % score interval (stays inside [0, 1], sensible at 0 and n)."""
    x = np.asarray(hits, bool)
    n = len(x)
    if n == 0:
        raise ValueError("rate_ci needs at least one value")
    p = float(x.mean())
    z2 = Z95 * Z95
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return Estimate(p, min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half)))


METRICS = ("win", "draw", "loss", "ownership", "passes", "ownership_losses", "goals_for", "goals_against",
           "duration_s", "opponent_ownership", "opponent_passes", "opponent_ownership_losses", "catches",
           "opponent_catches")
"""Names of the summarised metrics (win / draw / loss and ownership as shares 0..1)."""


def summarize(results: GameResults) -> dict[str, Estimate]:
    """Per-metric mean and 95 % interval over the games (blue's point of view; ``opponent_*`` for red)."""
    r = results.to_numpy()
    if r.num_games == 0:
        raise ValueError("summarize needs at least one game")
    return {
        "win": rate_ci(r.win), "draw": rate_ci(r.draw), "loss": rate_ci(r.loss),
        "ownership": mean_ci(r.ownership[:, 0]), "passes": mean_ci(r.passes[:, 0]),
        "ownership_losses": mean_ci(r.ownership_losses[:, 0]), "goals_for": mean_ci(r.goals[:, 0]),
        "goals_against": mean_ci(r.goals[:, 1]), "duration_s": mean_ci(r.duration_s),
        "opponent_ownership": mean_ci(r.ownership[:, 1]), "opponent_passes": mean_ci(r.passes[:, 1]),
        "opponent_ownership_losses": mean_ci(r.ownership_losses[:, 1]),
        "catches": mean_ci(r.catches[:, 0]), "opponent_catches": mean_ci(r.catches[:, 1]),
    }


def outcome_counts(results: GameResults) -> dict[str, int]:
    """``{"games", "win", "draw", "loss", "goals_for", "goals_against"}`` (counts and totals)."""
    r = results.to_numpy()
    return {"games": r.num_games, "win": int(r.win.sum()), "draw": int(r.draw.sum()), "loss": int(r.loss.sum()),
            "goals_for": int(r.goals[:, 0].sum()), "goals_against": int(r.goals[:, 1].sum())}
