"""``--resume``: every value given with it is applied or refused by name, whatever the defaults are."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest

from marladona import cli
from marladona.config import EnvConfig
from marladona.env.params import EnvParams
from marladona.train.config import PPOConfig, StageConfig, TrainConfig, config_to_dict
from marladona.train.runner import load_run_config, merge_resume_config

SAVED = TrainConfig(num_envs=8, seed=5, progress=False, env=EnvConfig(max_team_size=2),
                    env_params=EnvParams(team_size_min=1, team_size_max=2), stages=StageConfig.off(),
                    ppo=PPOConfig(num_steps=8, num_epochs=2, num_minibatches=2), devices=1)
ALLOWED = "only checkpoint_every, iterations, keep_checkpoints, progress may change"


@pytest.fixture()
def run(tmp_path):
    """A run directory's saved config (seed 5, 8 steps per iteration); nothing else is needed to refuse."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(config_to_dict(dataclasses.replace(SAVED, run_dir=str(run)))))
    return str(run)


def test_a_given_value_equal_to_the_default_is_refused_by_name(run, capsys):
    """`--resume RUN --seed 0` on a seed-5 run: 0 is the default seed, and it must not be dropped silently."""
    assert cli.main(["train", "--resume", run, "--seed", "0"]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert "TrainConfig.seed=0 differs from the run's 5" in err and ALLOWED in err
    assert cli.main(["train", f"--resume={run}", "--ppo.num-steps", "48"]) == 2  # the default, not the run's 8
    assert "TrainConfig.ppo.num_steps=48 differs from the run's 8" in " ".join(capsys.readouterr().err.split())
    saved = load_run_config(run)
    assert saved.seed == 5 and saved.ppo.num_steps == 8


def test_merge_applies_the_mutable_fields_and_refuses_the_others(run):
    saved = load_run_config(run)
    for change, name in (({"seed": 0}, "seed=0"), ({"devices": 0}, "devices=0"),
                         ({"run_dir": "elsewhere"}, "run_dir='elsewhere'"),
                         ({"stages": StageConfig(team_size_min=(2,), team_size_max=(2,), dense_scale=(1.0,),
                                                 static_share=(), max_iterations=0)}, "stages.team_size_min=(2,)")):
        refused = re.escape(f"TrainConfig.{name} differs from the run's") + f".*; {ALLOWED}"
        with pytest.raises(ValueError, match=refused):
            merge_resume_config(saved, dataclasses.replace(saved, resume=run, **change))
    mutable = {"iterations": 9, "checkpoint_every": 3, "keep_checkpoints": 1, "progress": True}
    merged = merge_resume_config(saved, dataclasses.replace(saved, resume=run, run_dir=None, **mutable))
    assert merged == dataclasses.replace(saved, resume=run, run_dir=run, **mutable)
    assert merge_resume_config(saved, dataclasses.replace(saved, resume=run, run_dir=run)).run_dir == run
