"""Learning smoke test: PPO with the default settings must learn to score in 1v1 on the smallest field against
a static opponent within a few minutes on a 2-core CPU.

A random policy wins about 1 % of these games; a run with broken learning (wrong advantage sign, detached
gradients, a broken log-probability, ...) stays there. Measured with this configuration on a shared 2-core CPU
(load average 3.7-5.5): deterministic win rates of 0.78 (seed 0) and 0.93 (seed 1) after 300 iterations, in
4.7 and 10.6 minutes of wall time (other jobs shared the cores).
"""

from __future__ import annotations

import dataclasses

import pytest

from marladona.config import EnvConfig
from marladona.env.params import EnvParams
from marladona.evaluate.games import evaluate_policy
from marladona.train.config import StageConfig, TrainConfig
from marladona.train.runner import read_metrics, train

WIN_RATE = 0.4
"""Required deterministic win rate against the static opponent after ITERATIONS."""
ITERATIONS = 300

CONFIG = TrainConfig(
    num_envs=128, iterations=ITERATIONS, seed=0, adversary="static", checkpoint_every=ITERATIONS, progress=False,
    env=EnvConfig(max_team_size=1),
    env_params=EnvParams(team_size_min=1, team_size_max=1, field_level_min=0, field_level_max=0),
    stages=StageConfig.off())


@pytest.mark.slow
def test_learns_to_score_against_a_static_opponent(tmp_path):
    state, run_dir = train(dataclasses.replace(CONFIG, run_dir=str(tmp_path / "run")))
    result = evaluate_policy(state.params, CONFIG, opponent="static", games=200, seed=7)
    metrics = read_metrics(run_dir)
    early = sum(m["game/wins"] for m in metrics[:20]) / max(1.0, sum(m["game/games"] for m in metrics[:20]))
    late = sum(m["game/wins"] for m in metrics[-20:]) / max(1.0, sum(m["game/games"] for m in metrics[-20:]))
    assert early < 0.1  # the task is not trivial for the initial policy
    assert result["win_rate"] >= WIN_RATE, result
    assert late >= WIN_RATE / 2, late  # the training games show it too (stochastic actions)
