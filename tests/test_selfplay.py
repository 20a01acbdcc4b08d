"""Self-play: the buffer trigger on synthetic game outcomes, the replacement rule, one policy per team, and the
dense-reward removal."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import marladona
from marladona.config import EnvConfig
from marladona.policy.gee import ActorCritic
from marladona.train import selfplay
from marladona.train.adversary import get_adversary
from marladona.train.config import SelfPlayConfig, StageConfig
from marladona.train.task import SoccerTask

CONFIG = SelfPlayConfig(buffer_size=3, trigger_win_rate=0.75, window=2, min_iterations=3, count_static=True)
"""Counts the standing teams (column 0) among the adversaries, as runs of format 5 and earlier did."""

def _feed(config: SelfPlayConfig, outcomes, active=True):
    """Buffer count after each iteration's ``(wins per column, games per column)``; the policy added at
    iteration i is the constant i."""
    state = selfplay.init_selfplay_state(config, {"w": jnp.zeros(2)}, 4)

    @jax.jit
    def step(state, wins, games, i):
        state = selfplay.record(state, wins, games, config.window)
        fire = selfplay.trigger(state, config, jnp.asarray(active))
        return selfplay.add_policy(state, {"w": jnp.full(2, i, jnp.float32)}, fire, config), fire

    counts, fired = [], []
    for i, (wins, games) in enumerate(outcomes):
        state, fire = step(state, jnp.asarray(wins, jnp.float32), jnp.asarray(games, jnp.float32), i)
        counts.append(int(state.count))
        fired.append(bool(fire))
    return state, counts, fired


def test_trigger_fires_at_the_average_win_rate_and_not_before():
    # count_static=True here; the default leaves the standing teams out (next test).
    # Columns: static, bot, three buffer entries. Against the static team 100 %, the bot 50 %: average 75 %.
    at = ([4, 2, 0, 0, 0], [4, 4, 0, 0, 0])
    _, counts, fired = _feed(CONFIG, [at] * 7)
    assert fired == [False, False, True, False, False, True, False]  # min_iterations 3 after each addition
    assert counts == [0, 0, 1, 1, 1, 2, 2]
    # Just below the average (static 100 %, bot 3 / 8 = 37.5 %: 68.75 %) never fires.
    below = ([4, 3, 0, 0, 0], [4, 8, 0, 0, 0])
    assert not any(_feed(CONFIG, [below] * 6)[2])
    # The average is over adversaries, not games: 20 wins of 24 games overall (83 %) but 50 % against the bot.
    skewed = ([20, 2, 0, 0, 0], [20, 4, 0, 0, 0])
    assert _feed(CONFIG, [skewed] * 3)[2] == [False, False, True]
    assert not any(_feed(CONFIG, [([4, 1, 0, 0, 0], [4, 4, 0, 0, 0])] * 4)[2])  # (100 + 25) / 2 = 62.5 %
    # Inactive (an earlier curriculum stage) or without finished games it never fires.
    assert not any(_feed(CONFIG, [at] * 5, active=False)[2])
    assert not any(_feed(CONFIG, [([0] * 5, [0] * 5)] * 5)[2])


def test_by_default_the_trigger_leaves_the_standing_teams_out_of_its_average():
    default = dataclasses.replace(CONFIG, count_static=False)
    assert SelfPlayConfig().count_static is False
    # Static 100 %, bot 50 %: 75 % with the standing teams counted, 50 % without.
    at = ([4, 2, 0, 0, 0], [4, 4, 0, 0, 0])
    assert _feed(CONFIG, [at] * 3)[2] == [False, False, True]
    assert not any(_feed(default, [at] * 6)[2])
    # The bot at 75 % fires on its own, whatever the standing teams' games say.
    bot = ([0, 3, 0, 0, 0], [4, 4, 0, 0, 0])
    assert _feed(default, [bot] * 3)[2] == [False, False, True]
    assert not any(_feed(CONFIG, [bot] * 6)[2])  # counted: (0 + 75) / 2
    # Only standing teams met: no adversary in the average, no trigger.
    assert not any(_feed(default, [([4, 0, 0, 0, 0], [4, 0, 0, 0, 0])] * 6)[2])
    # Bot 50 %, a buffer entry 100 %: 75 %, with or without standing teams in the window.
    mixed = ([4, 2, 4, 0, 0], [4, 4, 4, 0, 0])
    assert _feed(default, [mixed] * 3)[2] == [False, False, True]
    state = selfplay.record(selfplay.init_selfplay_state(default, {"w": jnp.zeros(2)}, 4),
                            jnp.asarray(mixed[0], jnp.float32), jnp.asarray(mixed[1], jnp.float32), 2)
    assert float(selfplay.window_win_rate(state, False)) == pytest.approx(0.75)
    assert float(selfplay.window_win_rate(state, True)) == pytest.approx((1 + 0.5 + 1) / 3)


def test_full_buffer_drops_its_oldest_entry():
    everything = ([1, 1, 1, 1, 1], [1, 1, 1, 1, 1])
    config = SelfPlayConfig(buffer_size=3, trigger_win_rate=0.5, window=1, min_iterations=1)
    state, counts, fired = _feed(config, [everything] * 5)
    assert fired == [True] * 5 and counts == [1, 2, 3, 3, 3]
    # Policies 0..4 were added; 0 and 1 went, in order: entry 0 now holds 3, entry 1 holds 4, entry 2 holds 2.
    np.testing.assert_array_equal(np.asarray(state.params["w"])[:, 0], [3, 4, 2])
    assert int(state.added) == 5
    # 'easiest' drops the entry beaten at the highest rate instead (entry 1 here).
    easiest = SelfPlayConfig(buffer_size=2, trigger_win_rate=0.5, window=1, min_iterations=1, replacement="easiest")
    outcomes = [([1, 1, 0, 0], [1, 1, 0, 0])] * 2 + [([1, 1, 0, 1], [1, 1, 1, 1])]
    state, counts, _ = _feed(easiest, outcomes)
    np.testing.assert_array_equal(np.asarray(state.params["w"])[:, 0], [0, 2])


@pytest.fixture(scope="module")
def teams():
    env = marladona.SoccerEnv(EnvConfig(max_team_size=3))
    params = env.default_params.replace(team_size_min=3, team_size_max=3)
    _, obs = env.reset(jax.random.split(jax.random.PRNGKey(0), 8), params)
    net = ActorCritic()
    entries = [net.init(jax.random.PRNGKey(k), jax.tree.map(lambda x: x[:, :3], obs.actor)) for k in (1, 2)]
    return env, params, obs, net, entries


def test_every_red_team_plays_one_policy(teams):
    """2 standing games, 4 buffer games (entries drawn per game), 2 bot games; each red team's actions are
    those of one policy for all its players."""
    env, params, obs, net, entries = teams
    config = SelfPlayConfig(buffer_size=2, share=(0.5,), remove_dense=False)
    task = SoccerTask(get_adversary("bot"), StageConfig.off(), 0.25, config, net)
    state = task.init_state(entries[0], 8)
    buffer = jax.tree.map(lambda a, b: jnp.stack([a, b]), entries[0]["actor"], entries[1]["actor"])
    sp = state.selfplay.replace(params=buffer, count=jnp.int32(2))
    sp = selfplay.draw_opponents(sp, jax.random.PRNGKey(5), jnp.ones(8, bool))
    state = state.replace(selfplay=sp)
    drawn = np.asarray(sp.opponent)
    assert set(drawn[2:6]) == {1, 2}  # both entries play in this draw
    red = np.asarray(jax.jit(task.act_opponents)(state, None, obs.actor, params))[:, 3:]
    np.testing.assert_array_equal(red[:2], 0.0)
    bot = np.asarray(get_adversary("bot")(None, obs.actor, params))[:, 3:]
    np.testing.assert_allclose(red[6:], bot[6:], atol=1e-6)
    for game in range(2, 6):
        mine = np.asarray(net.deterministic_action(entries[drawn[game] - 1], obs.actor))[game, 3:]
        other = np.asarray(net.deterministic_action(entries[2 - drawn[game]], obs.actor))[game, 3:]
        np.testing.assert_allclose(red[game], mine, atol=1e-5)
        assert np.abs(red[game] - other).max() > 1e-4  # every player of the team plays the drawn entry only


def test_a_game_keeps_its_entry_until_it_ends(teams):
    """Only finished buffer games draw again; an empty buffer leaves them to the scripted adversary."""
    env, params, obs, net, entries = teams
    config = SelfPlayConfig(buffer_size=4, share=(0.5,))
    task = SoccerTask(get_adversary("bot"), StageConfig.off(), 0.25, config, net)
    sp = task.init_state(entries[0], 8).selfplay
    empty = selfplay.draw_opponents(sp, jax.random.PRNGKey(0), jnp.ones(8, bool))
    np.testing.assert_array_equal(np.asarray(empty.opponent), 0)
    full = sp.replace(count=jnp.int32(4))
    first = selfplay.draw_opponents(full, jax.random.PRNGKey(1), jnp.ones(8, bool))
    ended = jnp.asarray([False, True] * 4)
    again = selfplay.draw_opponents(first, jax.random.PRNGKey(2), ended)
    keep = ~np.asarray(ended)
    np.testing.assert_array_equal(np.asarray(again.opponent)[keep], np.asarray(first.opponent)[keep])
    assert np.all((np.asarray(again.opponent) >= 1) & (np.asarray(again.opponent) <= 4))


def test_selfplay_config_errors_name_the_field():
    with pytest.raises(ValueError, match=r"SelfPlayConfig.trigger_win_rate=1.5"):
        SelfPlayConfig(trigger_win_rate=1.5)
    with pytest.raises(ValueError, match=r"SelfPlayConfig.share\[1\]=2"):
        SelfPlayConfig(share=(0.0, 2.0))
    with pytest.raises(ValueError, match="SelfPlayConfig.replacement='newest'"):
        SelfPlayConfig(replacement="newest")
    assert SelfPlayConfig(share=(0.0, 0.1)).share_of(5) == 0.1
