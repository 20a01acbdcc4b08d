"""The evaluation suite: the game metrics on hand-built games, the scenarios' ball spawns, team sizes beyond the
trained one, the report files and the league."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marladona.config import EnvConfig
from marladona.env.params import EnvParams
from marladona.env.soccer import SoccerEnv
from marladona.evaluate.metrics import GameResults, possession_counts, rate_ci, summarize
from marladona.evaluate.scenarios import SCENARIOS, PlayConfig, parse_scenarios, play_env

# A 2v2 scene: blue 0, blue 1, red 0, red 1; the ball is put next to the owner of each step (or far from all).
POSE = np.array([[-1.0, 0.0, np.pi], [0.0, 1.0, np.pi], [1.0, -1.0, 0.0], [2.0, 1.0, 0.0]], np.float32)
OWNERS = [0, 0, -1, 1, 1, 2, 2, 0]  # slot owning the ball at each of 8 steps (-1: nobody)


def _ball_next_to(slot: int) -> np.ndarray:
    if slot < 0:
        return np.array([0.5, -1.5], np.float32)
    return POSE[slot, :2] + np.array([0.2, 0.0], np.float32)  # within the ownership radius, not touching


def test_env_game_metrics_count_a_known_pass_sequence():
    env = SoccerEnv(EnvConfig(max_team_size=2, auto_reset=False))
    params = env.default_params.replace(team_size_min=2, team_size_max=2)
    state = env.make_state(POSE[None], _ball_next_to(-1)[None], [[2, 2]], field_level=3, params=params)
    step = jax.jit(lambda s: env.step(jax.random.split(jax.random.PRNGKey(0), 1), s, jnp.zeros((1, 4, 5)), params))
    owners = []
    for slot in OWNERS:  # teleport the ball, at rest, then play one step with every agent standing still
        state = state.replace(ball_pos=jnp.asarray(_ball_next_to(slot)[None]), ball_vel=jnp.zeros((1, 2)),
                              vel=jnp.zeros_like(state.vel))
        state, _, _, _, _, info = step(state)
        owners.append(int(state.owner[0]))
    assert owners == OWNERS
    res = GameResults.from_stats(info["episode"], env.control_dt(params)).to_numpy()
    np.testing.assert_array_equal(res.passes[0], [1, 0])            # blue 0 -> blue 1
    np.testing.assert_array_equal(res.ownership_losses[0], [1, 1])  # blue 1 -> red 0, red 0 -> blue 0
    np.testing.assert_allclose(res.ownership[0], [5 / 8, 2 / 8])
    assert res.duration_s[0] == pytest.approx(8 * env.control_dt(params))
    # the same counts from the owner sequence alone (hand-built trajectories, e.g. of Sim2D games)
    team = [-1 if s < 0 else s // 2 for s in OWNERS]
    counts = possession_counts(team, OWNERS)
    np.testing.assert_array_equal(counts["passes"], res.passes[0])
    np.testing.assert_array_equal(counts["ownership_losses"], res.ownership_losses[0])
    np.testing.assert_array_equal(counts["owned_steps"], [5, 2])


def test_sim2d_summaries_and_env_stats_give_the_same_typed_result():
    summary = {"blue": {"goals": 2, "ownership": 0.625, "passes": 1, "ownership_losses": 1, "catches": 0},
               "red": {"goals": 1, "ownership": 0.25, "passes": 0, "ownership_losses": 1, "catches": 2},
               "duration_s": 0.64}
    sim = GameResults.from_sim2d([summary, {**summary, "blue": {**summary["blue"], "goals": 0}}])
    assert sim.num_games == 2
    np.testing.assert_array_equal(sim.win, [True, False])
    np.testing.assert_array_equal(sim.loss, [False, True])
    from marladona.env.state import GameStats

    stats = GameStats.zeros(1).replace(score=jnp.array([[2, 1]]), length=jnp.array([8]),
                                       passes=jnp.array([[1, 0]]), ownership_losses=jnp.array([[1, 1]]),
                                       owned_steps=jnp.array([[5, 2]]), catches=jnp.array([[0, 2]]))
    env_res = GameResults.from_stats(stats, 0.08).to_numpy()
    for name in ("goals", "ownership", "passes", "ownership_losses", "duration_s", "catches"):
        np.testing.assert_allclose(getattr(env_res, name)[0], getattr(sim, name)[0], rtol=1e-6)
    s = summarize(GameResults.concatenate([env_res, sim]))
    assert s["win"].mean == pytest.approx(2 / 3)
    assert s["passes"].mean == 1.0 and s["passes"].low == s["passes"].high == 1.0  # no spread, no width
    assert s["goals_for"].mean == pytest.approx(4 / 3)
    assert s["opponent_catches"].mean == 2.0 and s["catches"].mean == 0.0
    # the 95 % interval of a share: Wilson's, inside [0, 1], with the textbook value for 8 of 10
    ci = rate_ci([True] * 8 + [False] * 2)
    assert (ci.low, ci.high) == pytest.approx((0.4901624, 0.9433178), abs=1e-6)
    totals = jax.jit(lambda r, d: r.totals(d))(GameResults.from_stats(stats, 0.08), jnp.array([True]))
    assert float(totals["wins"]) == 1.0 and float(totals["passes"]) == 1.0


def test_scenarios_move_only_the_ball_spawn():
    assert [s.name for s in parse_scenarios("all")] == ["offensive", "equal", "defensive"]
    with pytest.raises(ValueError, match="unknown"):
        parse_scenarios("equal,attack")
    cfg = EnvConfig(max_team_size=3)
    keys = jax.random.split(jax.random.PRNGKey(3), 512)
    balls, poses = {}, {}
    env = SoccerEnv(play_env(cfg, EnvParams(), 3)[0])
    reset = jax.jit(lambda p: env.reset(keys, p, field_level=jnp.full((512,), 3), ball_level=jnp.zeros(512, int))[0])
    for name, scen in SCENARIOS.items():
        ecfg, params = play_env(cfg, EnvParams(), 3, scen)
        assert ecfg == env.config
        state = reset(params)
        hl = float(env.geometry(jnp.asarray(3), params)[0])
        balls[name] = np.asarray(state.ball_pos[:, 0]) / hl
        poses[name] = np.asarray(state.pose)
        lo, hi = scen.ball_box[:2]
        inside = (balls[name] >= lo - 1e-6) & (balls[name] <= hi + 1e-6)
        assert inside.mean() > 0.97, (name, inside.mean())  # the rest pushed a little by the spawn separation
    assert balls["offensive"].max() < balls["equal"].mean() < balls["defensive"].min() + 0.5
    assert np.median(balls["offensive"]) < -0.4 and abs(np.median(balls["equal"])) < 0.05
    assert np.median(balls["defensive"]) > 0.4
    # the teams spawn the same way in every scenario (same keys: same poses, but where the ball pushed one away)
    same = np.all(np.abs(poses["offensive"] - poses["defensive"]) < 1e-6, axis=(1, 2))
    assert same.mean() > 0.9


def test_large_teams_observe_five_neighbours_on_a_larger_field():
    cfg, params = play_env(EnvConfig(max_team_size=3), EnvParams(), 11)
    assert cfg.max_team_size == 11 and cfg.num_neighbours == 5
    assert params.team_size_min == params.team_size_max == 11
    assert params.field_width == pytest.approx(3.6 * math.sqrt(11 / 5))
    cfg4, params4 = play_env(EnvConfig(max_team_size=3), EnvParams(), 4)
    assert cfg4.num_neighbours == 3 and params4.field_lengths == EnvParams().field_lengths
    assert PlayConfig(field_growth_from=11).field_scale(11) == 1.0
    with pytest.raises(ValueError, match="team_size"):
        play_env(EnvConfig(), EnvParams(), 12)


def test_evaluate_takes_the_large_team_settings_from_the_command_line(monkeypatch, capsys):
    """``--play.*`` sets PlayConfig for the games (neighbours observed, field growth) and the report names it."""
    import marladona.evaluate.report as report_mod
    from marladona.cli import main

    seen = []
    real = report_mod.play_games
    monkeypatch.setattr(report_mod, "play_games", lambda *a, **k: seen.append(k["play"]) or real(*a, **k))
    assert main(["evaluate", "--checkpoint", "pretrained/3v3", "--team-size", "5", "--games", "2", "--json",
                 "--play.large-team-neighbours", "4", "--play.field-growth-from", "3"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert seen == [PlayConfig(large_team_neighbours=4, field_growth_from=3)]
    assert line["play"] == {"large_team_from": 5, "large_team_neighbours": 4, "field_growth_from": 3}
    cfg, params = play_env(EnvConfig(max_team_size=3), EnvParams(), 5, play=seen[0])
    assert cfg.num_neighbours == 4 and params.field_width == pytest.approx(3.6 * math.sqrt(5 / 3))
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", "--checkpoint", "pretrained/3v3", "--play.large-team-neighbours", "0"])
    assert exit_info.value.code == 2
    err = " ".join(capsys.readouterr().err.split())
    assert "PlayConfig.large_team_neighbours=0 is outside the allowed range [1, 11]" in err


@pytest.fixture(scope="module")
def evaluation(tmp_path_factory):
    """``marladona evaluate`` of the shipped 3v3 team at 5v5 against itself, in all scenarios (small)."""
    from marladona.cli import main

    out = tmp_path_factory.mktemp("eval")
    assert main(["evaluate", "--checkpoint", "pretrained/3v3", "--scenarios", "all", "--opponents", "self",
                 "--team-size", "5", "--games", "3", "--seed", "4", "--out", str(out)]) == 0
    return out


def test_evaluate_writes_every_number_a_table_and_the_figure(evaluation):
    report = json.loads((evaluation / "results.json").read_text())
    assert report["team_size"] == 5 and report["opponents"] == ["self"]
    assert [c["scenario"] for c in report["cells"]] == ["offensive", "equal", "defensive"]
    for c in report["cells"]:
        assert c["games"] == 3 and c["win"] + c["draw"] + c["loss"] == 3
        for name in ("win", "ownership", "passes", "ownership_losses", "goals_for", "duration_s"):
            e = c["metrics"][name]
            assert e["low"] <= e["mean"] <= e["high"]
        assert 0 < c["metrics"]["duration_s"]["mean"] <= 30.0
    md = (evaluation / "results.md").read_text()
    assert md.count("| self |") == 3 and "95 %" in md
    import imageio.v3 as iio

    img = iio.imread(evaluation / "figure.png")
    assert img.shape[0] > 500 and img.shape[1] > 500 and img[..., :3].std() > 20
    assert (evaluation / "figure.svg").stat().st_size > 20_000


def test_evaluation_is_deterministic_for_a_seed(evaluation):
    from marladona.evaluate.games import play_games
    from marladona.train.checkpoint import load_checkpoint

    report = json.loads((evaluation / "results.json").read_text())
    params, config = load_checkpoint("pretrained/3v3")
    res = play_games(params, config, opponent="self", games=3, seed=4, team_size=5, scenario=SCENARIOS["equal"])
    cell = report["cells"][1]
    assert cell["metrics"]["duration_s"]["mean"] == pytest.approx(float(np.mean(res.duration_s)))
    assert cell["goals_for"] == int(res.goals[:, 0].sum())
    assert cell["metrics"]["passes"]["mean"] == pytest.approx(float(np.mean(res.passes[:, 0])))


def test_league_rates_round_robin_games_and_keeps_them(tmp_path):
    from marladona.evaluate.league import load_league, pairings, play_round, save_league, table, win_probability

    assert pairings(["a", "bot", "static", "sim2d"]) == [("a", "bot"), ("a", "static"), ("a", "sim2d"),
                                                         ("bot", "sim2d")]

    def games(blue, red, n, seed, team_size):  # "a" always wins 1:0, every other pair draws
        g = np.array([[1, 0]] * n) if blue == "a" else np.zeros((n, 2), int)
        z = np.zeros((n, 2))
        return GameResults(goals=g, ownership=z, passes=z, ownership_losses=z, duration_s=np.full(n, 10.0),
                           catches=z)

    path = tmp_path / "league.json"
    league = load_league(path)
    play_round(league, ["a", "bot", "sim2d"], games=4, play_pair=games)
    save_league(path, league)
    again = load_league(path)
    assert again["ratings"]["a"]["games"] == 8 and again["ratings"]["a"]["win"] == 8
    assert [r["name"] for r in table(again)][0] == "a"
    before = again["ratings"]["a"]["sigma"]
    record = play_round(again, ["a", "bot"], games=2, play_pair=games)
    assert record["seed"] == 1 and again["ratings"]["a"]["games"] == 10
    assert again["ratings"]["a"]["sigma"] < before  # new games make the rating surer
    assert win_probability(again, "a", "bot") > 0.5


def _blue_agents_in_play(dist, state, finished):
    """A probe: per game, blue's active agents in each step before the game ended, and their mean actions."""
    blue = dist.alpha.shape[1]
    return jnp.sum(state.active[:, :blue] & ~finished[:, None], axis=1), dist.mean()


def test_probe_games_reads_every_step_of_the_same_games():
    """``probe_games`` plays ``play_games``' games and hands the probe each step's state and distribution."""
    from marladona.evaluate.games import play_games, probe_games
    from marladona.train.checkpoint import load_checkpoint

    params, config = load_checkpoint("pretrained/3v3")
    kw = dict(opponent="bot", games=4, seed=3, scenario=SCENARIOS["offensive"])
    played = play_games(params, config, **kw)
    probed, (in_play, mean) = probe_games(params, config, _blue_agents_in_play, **kw)
    for field in ("goals", "duration_s", "passes", "ownership"):
        np.testing.assert_array_equal(getattr(probed, field), getattr(played, field))
    steps = np.rint(played.duration_s / SoccerEnv(config.env).control_dt(config.env_params)).astype(int)
    assert in_play.shape == (mean.shape[0], 4) and mean.shape[1:3] == (4, 3)
    # three blue agents in play at each step until the game ends, none after it
    np.testing.assert_array_equal(in_play.sum(axis=0), 3 * steps)
    assert set(np.unique(in_play)) <= {0, 3}
    assert np.isfinite(mean).all() and np.abs(mean).max() > 0.1  # the agents move


def test_evaluate_on_the_sim2d_pitch_plays_its_narrower_goal(monkeypatch, capsys):
    """``--sim2d-pitch`` plays on a level above the checkpoint's with the Sim2D pitch's length and goal, and
    refuses ``--field-level`` with it."""
    import marladona.evaluate.report as report_mod
    from marladona.cli import main
    from marladona.sim2d.bridge import Scales

    seen = []
    real = report_mod.play_games
    monkeypatch.setattr(report_mod, "play_games", lambda p, c, **k: seen.append((c.env_params, k["field_level"]))
                        or real(p, c, **k))
    assert main(["evaluate", "--checkpoint", "pretrained/3v3", "--games", "2", "--json", "--sim2d-pitch"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["sim2d_pitch"] is True and line["games"] == 2
    (env_params, level), = seen
    length, _, goal = Scales().field()
    assert level is None and env_params.field_level_max == env_params.num_levels - 1
    assert env_params.field_lengths[-1] == pytest.approx(length) and env_params.goal_widths[-1] == pytest.approx(goal)
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", "--checkpoint", "pretrained/3v3", "--sim2d-pitch", "--field-level", "3"])
    assert exit_info.value.code == 2
    assert "sim2d_pitch and field_level=3 exclude each other" in " ".join(capsys.readouterr().err.split())


def _fake_sim2d_games(monkeypatch, seen: list, key: str) -> None:
    """``run_sim2d_games`` replaced by one that returns a won game per call without playing; ``seen`` collects
    each call's argument ``key``."""
    import marladona.sim2d.evaluate as sim2d_evaluate

    summary = {"blue": {"goals": 1, "ownership": 0.5, "passes": 0, "ownership_losses": 0, "catches": 0},
               "red": {"goals": 0, "ownership": 0.2, "passes": 0, "ownership_losses": 0, "catches": 0},
               "duration_s": 3.0}

    def fake(team_cmd, games, **kw):
        seen.append(kw[key])
        return {"per_game": [summary] * games, "format": {"halves": 1, "half_time_s": 30.0, "end_on_goal": True,
                                                          "goal_width": kw.get("goal_width", 14.02)}}

    monkeypatch.setattr(sim2d_evaluate, "run_sim2d_games", fake)


SIM2D_EVALUATE = ["evaluate", "--checkpoint", "pretrained/3v3", "--games", "2", "--json", "--scenarios", "equal",
                  "--sim2d-team-cmd", "true"]


def test_evaluate_passes_the_sim2d_lineup_and_records_it(monkeypatch, capsys):
    """``--sim2d-lineup`` reaches the Sim2D games and each sim2d cell records the numbers played (the default:
    1 to the team size)."""
    from marladona.cli import main

    seen = []
    _fake_sim2d_games(monkeypatch, seen, "lineup")
    for extra, want in (([], [1, 2, 3]), (["--sim2d-lineup", "1", "7", "11"], [1, 7, 11])):
        assert main(SIM2D_EVALUATE + ["--opponents", "sim2d"] + extra) == 0
        line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert line["win"] == 2 and [c["lineup"] for c in line["cells"]] == [want]
    assert seen == [(), (1, 7, 11)]


def test_evaluate_passes_the_goal_width_to_the_sim2d_games_and_the_sim2d_pitch(monkeypatch, capsys):
    """``--sim2d-goal-width`` (Sim2D metres) reaches the Sim2D games, is recorded, and with ``--sim2d-pitch`` is
    the goal of the games against our adversaries too."""
    import marladona.evaluate.report as report_mod
    from marladona.cli import main

    widths, goals = [], []
    _fake_sim2d_games(monkeypatch, widths, "goal_width")
    real = report_mod.play_games
    monkeypatch.setattr(report_mod, "play_games",
                        lambda p, c, **k: goals.append(c.env_params.goal_widths[-1]) or real(p, c, **k))
    for extra, want in (([], 14.02), (["--sim2d-goal-width", "18.24"], 18.24)):
        assert main(SIM2D_EVALUATE + ["--opponents", "sim2d,bot", "--sim2d-pitch"] + extra) == 0
        line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert line["sim2d_goal_width"] == want
        assert [c["game"]["goal_width"] for c in line["cells"] if c["opponent"] == "sim2d"] == [want]
    assert widths == [14.02, 18.24]
    assert goals == [pytest.approx(14.02 / 19), pytest.approx(18.24 / 19)]
