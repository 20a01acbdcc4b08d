"""Learning smoke test: PPO with the default settings must learn to score in 1v1 on the smallest field against
a static opponent within a few minutes on a 2-core CPU.

A random policy wins about 1 % of these games; a run with broken learning (wrong advantage sign, detached
gradients, a broken log-probability, ...) stays there. Deterministic win rates of 200 games measured with this
configuration on contact model 2, each seed on one core of a 2-core CPU, after 150 / 200 / 250 / 300
iterations: seed 0 0.17 / 0.20 / 0.77 / 0.885; seed 1 0.015 / 0.50 / 0.67 / 0.98. The same seed 1 in the
full test suite on the same machine (2 cores shared by the suite's workers) was at 0.16 after 300 iterations
(7 % training wins at 250, against 59 % in the run above): runs part by seed, and a different CPU or thread
layout computes a different run from the same seed, hence a bound well below the typical outcome and looks up
to 400 iterations.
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
LOOKS = (200, 300, 400)
"""The policy is evaluated after the first of these iteration counts and, only while it misses WIN_RATE, again
after each next one (the run resumed exactly from its checkpoint): the requirement is "WIN_RATE within
LOOKS[-1] iterations", and a run that learns fast ends early."""
ITERATIONS = LOOKS[-1]
FIRST_LOOK = LOOKS[0]

CONFIG = TrainConfig(
    num_envs=128, iterations=ITERATIONS, seed=1, adversary="static", checkpoint_every=100, progress=False,
    env=EnvConfig(max_team_size=1),
    env_params=EnvParams(team_size_min=1, team_size_max=1, field_level_min=0, field_level_max=0),
    stages=StageConfig.off())


@pytest.mark.slow
def test_learns_to_score_against_a_static_opponent(tmp_path):
    run = str(tmp_path / "run")
    state, run_dir = train(dataclasses.replace(CONFIG, run_dir=run, iterations=FIRST_LOOK))
    result = evaluate_policy(state.params, CONFIG, opponent="static", games=200, seed=7)
    for look in LOOKS[1:]:
        if result["win_rate"] >= WIN_RATE:
            break
        state, run_dir = train(dataclasses.replace(CONFIG, resume=run, iterations=look))
        result = evaluate_policy(state.params, CONFIG, opponent="static", games=200, seed=7)
    metrics = read_metrics(run_dir)
    early = sum(m["game/wins"] for m in metrics[:20]) / max(1.0, sum(m["game/games"] for m in metrics[:20]))
    late = sum(m["game/wins"] for m in metrics[-20:]) / max(1.0, sum(m["game/games"] for m in metrics[-20:]))
    assert early < 0.1  # the task is not trivial for the initial policy
    assert result["win_rate"] >= WIN_RATE, result
    assert late >= WIN_RATE / 2, late  # the training games show it too (stochastic actions)
    print(f"win rate {result['win_rate']:.3f} after {len(metrics)} iterations; training games {late:.3f}")
