"""marladona.viz.curves and ``bench/time_to_skill.py --plot``: a run's training curves against training time."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from marladona.viz.curves import curve_figure, curve_summary, run_curve


def _run_dir(root: Path, name: str, evals: list[tuple[int, float]]) -> Path:
    """A run of 8 iterations of 30 s each: stage 0, stage 1 from iteration 3, stage 2 from 6; a buffer addition
    and the dense rewards' removal at iteration 7; evaluations (iteration, win rate) at 30 s per iteration."""
    d = root / name
    d.mkdir()
    rows = []
    for it in range(1, 9):
        rows.append({"train/iteration": it, "perf/iteration_s": 30.0,
                     "curriculum/stage": 0.0 if it < 3 else 1.0 if it < 6 else 2.0,
                     "curriculum/field_level": float(min(it, 3)), "game/win_rate": it / 10,
                     "selfplay/added": 1.0 if it == 7 else 0.0, "selfplay/dense_removed_now": 1.0 if it == 7 else 0.0})
    (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (d / "time_to_skill.jsonl").write_text("".join(
        json.dumps({"iteration": it, "train_s": 30.0 * it, "opponent": "bot", "win_rate": w}) + "\n"
        for it, w in evals))
    return d


def test_run_curve_reads_the_minutes_the_stages_and_the_events(tmp_path):
    c = run_curve(_run_dir(tmp_path, "a", [(2, 0.1), (4, 0.85), (8, 0.6)]))
    assert c["label"] == "a"  # no config.json: the directory's name
    assert c["minutes"] == pytest.approx([0.5 * k for k in range(1, 9)])
    # a stage begins when its first iteration starts: iteration 3 after 2 x 30 s, iteration 6 after 5 x 30 s
    assert c["stage_begins"] == [(0, 0.0), (1, 1.0), (2, 2.5)]
    assert c["added_minutes"] == [3.5] and c["dense_removed_minutes"] == 3.5
    assert c["eval_minutes"] == pytest.approx([1.0, 2.0, 4.0]) and c["eval_win_rate"] == [0.1, 0.85, 0.6]
    s = curve_summary(c, target=0.8)
    assert (s["best_win_rate"], s["best_at_min"], s["best_iteration"]) == (0.85, 2.0, 4)
    assert s["reached_target_at_min"] == 2.0 and s["stage_begins_min"] == {"0": 0.0, "1": 1.0, "2": 2.5}
    assert curve_summary(c, target=0.9)["reached_target_at_min"] is None


def test_curve_figure_writes_each_file_and_refuses_bad_input(tmp_path):
    curves = [run_curve(_run_dir(tmp_path, n, [(4, 0.5)])) for n in ("a", "b")]
    out = curve_figure(curves, [tmp_path / "c.png", tmp_path / "c.svg"])
    assert [Path(p).name for p in out] == ["c.png", "c.svg"]
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<svg" in (tmp_path / "c.svg").read_text()[:2000]
    with pytest.raises(ValueError, match=r"target=1.5 is outside the allowed range \[0, 1\]"):
        curve_figure(curves, [tmp_path / "d.png"], target=1.5)
    with pytest.raises(ValueError, match="at least one"):
        curve_figure([], [tmp_path / "d.png"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="empty"):
        run_curve(tmp_path / "empty")


def test_time_to_skill_plot_prints_a_line_per_run_and_a_summary(tmp_path):
    runs = [_run_dir(tmp_path, "a", [(4, 0.85)]), _run_dir(tmp_path, "b", [(4, 0.5)])]
    bench = Path(__file__).parents[1] / "bench" / "time_to_skill.py"
    out = subprocess.run([sys.executable, str(bench), "--plot", *map(str, runs), "--plot-out",
                          str(tmp_path / "f.png")], capture_output=True, text=True, timeout=120, check=True).stdout
    lines = [json.loads(line) for line in out.strip().splitlines()]
    assert [line["label"] for line in lines[:2]] == ["a", "b"]
    assert lines[0]["reached_target_at_min"] == 2.0 and lines[1]["reached_target_at_min"] is None
    assert lines[-1] == {"figure": [str(tmp_path / "f.png")], "target": 0.8, "runs": 2, "reached_target": 1}
    assert (tmp_path / "f.png").stat().st_size > 1000


def test_time_to_skill_hook_sums_the_training_time_once_and_stops_at_the_budget(tmp_path, monkeypatch):
    """The benchmark's hook reads the run's training seconds once, adds each iteration's, evaluates every
    ``eval_every`` iterations and at the budget, and then stops the run."""
    from conftest import load_bench

    bench = load_bench("time_to_skill")
    run = _run_dir(tmp_path, "a", [])  # 8 iterations of 30 s: 240 s
    (run / "time_to_skill.jsonl").unlink()
    reads, saved = [], []
    real_read = bench.read_metrics
    monkeypatch.setattr(bench, "read_metrics", lambda d: reads.append(d) or real_read(d))
    monkeypatch.setattr(bench, "_saved_config", lambda d: type("C", (), {"checkpoint_every": 4})())
    monkeypatch.setattr(bench, "save_run_checkpoint", lambda d, c, s, it: saved.append(it))
    monkeypatch.setattr(bench, "evaluate_policy", lambda *a, **k: {
        "win_rate": 0.5, "win": 1, "draw": 0, "loss": 1, "goals_for": 1, "goals_against": 1})
    hook = bench.make_hook(eval_every=4, eval_games=2, budget_s=300.0)
    state = SimpleNamespace(params=None)
    hook(run, 8, state, {"perf/iteration_s": 30.0})
    hook(run, 9, state, {"perf/iteration_s": 30.0})
    with pytest.raises(bench._StopAfter):
        hook(run, 10, state, {"perf/iteration_s": 30.0})
    rows = [json.loads(line) for line in (run / "time_to_skill.jsonl").read_text().splitlines()]
    assert [(r["iteration"], r["train_s"]) for r in rows] == [(8, 240.0), (10, 300.0)]
    assert len(reads) == 1          # metrics.jsonl is read once, not every iteration
    assert saved == [10]            # the runner checkpoints multiples of 4; the hook saves the stop's iteration


def test_time_to_skill_plays_helios_every_n_iterations_and_logs_it(tmp_path, monkeypatch):
    """``--helios-every``: the hook runs bench/helios_eval.py on the iteration's checkpoint and logs its summary
    (or its failure, and the run goes on) to helios.jsonl."""
    import subprocess as sp

    from conftest import load_bench

    bench = load_bench("time_to_skill")
    run = _run_dir(tmp_path, "a", [])
    (run / "time_to_skill.jsonl").unlink()
    calls = []
    summary = {"modes": {"matched": {"games": 15, "win": 20.0, "draw": 60.0, "loss": 20.0, "decided_win": 50.0,
                                     "scenarios": {"equal": {}}}}}
    outcomes = [sp.CompletedProcess([], 0, "[1/15] ...\n" + json.dumps(summary) + "\n", ""),
                sp.CompletedProcess([], 2, "", "helios_eval: HELIOS not found")]
    monkeypatch.setattr(bench.subprocess, "run", lambda cmd, **k: calls.append(cmd) or outcomes[len(calls) - 1])
    monkeypatch.setattr(bench, "_saved_config", lambda d: type("C", (), {"checkpoint_every": 4})())
    monkeypatch.setattr(bench, "evaluate_policy", lambda *a, **k: {
        "win_rate": 0.5, "win": 1, "draw": 0, "loss": 1, "goals_for": 1, "goals_against": 1})
    hook = bench.make_hook(eval_every=4, eval_games=2, budget_s=1e9, helios_every=8, helios_args="--games 5")
    state = SimpleNamespace(params=None)
    hook(run, 8, state, {"perf/iteration_s": 30.0})
    for it in range(9, 17):
        hook(run, it, state, {"perf/iteration_s": 30.0})   # evaluates the bot at 12 and 16, HELIOS at 16 only
    assert len(calls) == 2
    assert calls[0][-4:] == ["--checkpoint", str(run / "checkpoints" / "iter_00000008"), "--games", "5"]
    rows = [json.loads(line) for line in (run / "helios.jsonl").read_text().splitlines()]
    assert [(r["iteration"], r["train_s"]) for r in rows] == [(8, 240.0), (16, 480.0)]
    assert rows[0]["modes"] == {"matched": {"games": 15, "win": 20.0, "draw": 60.0, "loss": 20.0,
                                            "decided_win": 50.0}}
    assert "modes" not in rows[1] and rows[1]["error"].startswith("exit code 2: helios_eval: HELIOS not found")
    assert len((run / "time_to_skill.jsonl").read_text().splitlines()) == 3
    # the curves read the games that were played (the failed row is left out), and draw and summarise them
    curve = run_curve(run)
    assert (curve["helios_mode"], curve["helios_iteration"], curve["helios_win_rate"]) == ("matched", [8], [0.2])
    assert curve["helios_minutes"] == [4.0] and curve["helios_games"] == [15]
    summary = curve_summary(curve)
    assert (summary["helios_best_win_rate"], summary["helios_best_iteration"], summary["helios_evaluations"],
            summary["helios_last_win_rate"]) == (0.2, 8, 1, 0.2)
    assert "helios_best_win_rate" not in curve_summary(run_curve(_run_dir(tmp_path, "b", [(4, 0.5)])))
    assert curve_figure([curve], [tmp_path / "h.png"]) == [str(tmp_path / "h.png")]
    assert (tmp_path / "h.png").stat().st_size > 1000


@pytest.mark.parametrize("argv, message", [
    (["--helios-every", "30"], "--helios-every=30: allowed 0 or a positive multiple of --eval-every (25)"),
    (["--helios-every", "50", "--helios-args", "--helios-dir /nonexistent"], "--helios-every needs HELIOS"),
])
def test_time_to_skill_refuses_bad_helios_options_before_training(argv, message, monkeypatch, capsys):
    from conftest import load_bench

    bench = load_bench("time_to_skill")
    monkeypatch.setattr(sys, "argv", ["time_to_skill.py", *argv])
    monkeypatch.delenv("MARLADONA_HELIOS_DIR", raising=False)
    with pytest.raises(SystemExit) as e:
        bench.main()
    assert e.value.code == 2 and message in capsys.readouterr().err
