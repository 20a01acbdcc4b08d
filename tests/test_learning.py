"""Learning smoke test: PPO with the default settings must learn to score in 1v1 on the smallest field against
a static opponent within a few minutes on a 2-core CPU.

A random policy wins about 1 % of these games; a run with broken learning (wrong advantage sign, detached
gradients, a broken log-probability, ...) stays there. Deterministic win rates of 200 games measured with this
configuration on a 2-core CPU after 50 / 100 / 150 / 200 / 250 / 300 iterations: seed 1 0.03 / 0.0 / 0.075 /
0.54 / 0.77 / 0.89; seed 0 0.18 / 0.135 / 0.34 / 0.58 / 0.94 / 0.98 with the previous physics (2 contact
iterations), below 0.4 at 150 and 0.47 at 300 with the current one. Runs part by seed, and a different CPU
computes a different run from the same seed, hence a bound well below the typical outcome.
"""

from __future__ import annotations

import dataclasses

import pytest

from marladona.config import EnvConfig
from marladona.env.params import EnvParams
from marladona.evaluate.games import evaluate_policy
from marladona.train.config import StageConfig, TrainConfig
from marladona.train.runner import read_metrics, train

WIN_RATE = 0.3
"""Required deterministic win rate against the static opponent within ITERATIONS."""
ITERATIONS = 300
FIRST_LOOK = 200
"""The policy is evaluated after this many iterations and, only if it misses WIN_RATE there, again after
ITERATIONS (the run resumed exactly from its checkpoint): the requirement stays "WIN_RATE within ITERATIONS",
and a run that learns fast ends early."""

CONFIG = TrainConfig(
    num_envs=128, iterations=ITERATIONS, seed=1, adversary="static", checkpoint_every=FIRST_LOOK, progress=False,
    env=EnvConfig(max_team_size=1),
    env_params=EnvParams(team_size_min=1, team_size_max=1, field_level_min=0, field_level_max=0),
    stages=StageConfig.off())


@pytest.mark.slow
def test_learns_to_score_against_a_static_opponent(tmp_path):
    run = str(tmp_path / "run")
    state, run_dir = train(dataclasses.replace(CONFIG, run_dir=run, iterations=FIRST_LOOK))
    result = evaluate_policy(state.params, CONFIG, opponent="static", games=200, seed=7)
    if result["win_rate"] < WIN_RATE:
        state, run_dir = train(dataclasses.replace(CONFIG, resume=run))
        result = evaluate_policy(state.params, CONFIG, opponent="static", games=200, seed=7)
    metrics = read_metrics(run_dir)
    early = sum(m["game/wins"] for m in metrics[:20]) / max(1.0, sum(m["game/games"] for m in metrics[:20]))
    late = sum(m["game/wins"] for m in metrics[-20:]) / max(1.0, sum(m["game/games"] for m in metrics[-20:]))
    assert early < 0.1  # the task is not trivial for the initial policy
    assert result["win_rate"] >= WIN_RATE, result
    assert late >= WIN_RATE / 2, late  # the training games show it too (stochastic actions)
    print(f"win rate {result['win_rate']:.3f} after {len(metrics)} iterations; training games {late:.3f}")
