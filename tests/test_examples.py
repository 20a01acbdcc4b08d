"""examples/train_in_python.py runs as its docstring says: trains, evaluates in its hook, resumes exactly."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from marladona.train.checkpoint import checkpoint_name, list_checkpoints
from marladona.train.runner import load_run_config, read_metrics

ROOT = Path(__file__).parents[1]
EXAMPLE = ROOT / "examples" / "train_in_python.py"


def _run(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    run = subprocess.run([sys.executable, str(EXAMPLE), *args], capture_output=True, text=True, timeout=900,
                         env=env, cwd=str(ROOT))
    assert run.returncode == 0, run.stderr[-4000:]
    return run


def test_train_in_python_trains_evaluates_and_resumes(tmp_path):
    run_dir = tmp_path / "example"
    common = ("--run-dir", str(run_dir), "--num-envs", "8", "--eval-every", "2", "--eval-games", "4")
    first = _run(*common, "--iterations", "2", "--ball-to-goal", "0.5", "--team-sizes", "3", "11")
    lines = first.stdout.strip().splitlines()
    assert any(line.startswith("iteration 2: W/D/L ") and "of 4 games against the bot" in line for line in lines)
    out = json.loads(lines[-1])
    assert out["iteration"] == 2 and out["run_dir"] == str(run_dir)
    assert set(out["against_bot"]) == {"3v3", "11v11"}
    for result in out["against_bot"].values():
        assert result["games"] == 4 and result["win"] + result["draw"] + result["loss"] == 4
    # The reward weight changed in one place reaches the run's saved configuration; the rest is the default.
    saved = load_run_config(run_dir)
    assert saved.env_params.w_ball_to_goal == 0.5 and saved.num_envs == 8
    assert [c.name for c in list_checkpoints(run_dir)] == [checkpoint_name(2)]  # the last iteration's

    second = _run(*common, "--iterations", "3", "--resume", "--team-sizes", "3")
    out = json.loads(second.stdout.strip().splitlines()[-1])
    assert out["iteration"] == 3 and set(out["against_bot"]) == {"3v3"}
    assert [m["train/iteration"] for m in read_metrics(run_dir)] == [1, 2, 3]
    assert load_run_config(run_dir).env_params.w_ball_to_goal == 0.5  # the resumed run kept its own config
