"""Saved-format versions: run directories of every earlier format load, resume and are rewritten as the current
one; unknown formats are refused by name."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest

import marladona
from marladona.train import checkpoint as ckpt_lib
from marladona.train import migrations
from marladona.train.config import StageConfig, TrainConfig, config_to_dict
from marladona.train.runner import Trainer, load_run_config, train

DATA = Path(__file__).resolve().parent / "data"
ROOT = Path(__file__).resolve().parents[1]


def _copy(name: str, tmp_path: Path) -> Path:
    run = tmp_path / name
    shutil.copytree(DATA / name, run)
    return run


def test_every_earlier_version_has_one_migration_of_each_kind():
    assert migrations.FORMAT_VERSION >= 2
    assert sorted(migrations.CONFIG_MIGRATIONS) == list(range(1, migrations.FORMAT_VERSION))
    assert sorted(migrations.STATE_MIGRATIONS) == list(range(1, migrations.FORMAT_VERSION))
    for name in ("format1", "format1-oldest"):  # the fixtures are of version 1
        assert "format" not in json.loads((DATA / name / "config.json").read_text())
        meta = ckpt_lib.read_meta(DATA / name)
        assert meta["format"] == 1


def test_format1_run_loads_with_its_saved_values():
    """The last layout of format 1 (every field present) loads as it was saved, state included."""
    config = load_run_config(DATA / "format1")
    checkpoint = marladona.load_checkpoint(DATA / "format1")
    assert checkpoint.config == config
    assert (config.seed, config.devices, config.num_envs, config.static_share) == (5, 1, 1, 1.0)
    assert (config.initial_field_level, config.initial_ball_level) == (0, 10)
    assert config.stages == StageConfig(team_size_min=(1,), team_size_max=(1,), dense_scale=(0.5,),
                                        static_share=(0.5,), max_iterations=0)
    assert config.env_params.ball_coupled_mass == 27.4
    assert config.env_params.contact_model == 1          # trained on the physics before contact model 2
    trainer = Trainer(config)
    template = trainer.state_template()
    shapes = lambda tree: [(x.shape, x.dtype) for x in jax.tree.leaves(tree)]
    assert shapes(checkpoint.params) == shapes(template.params)
    state, iteration = ckpt_lib.load_train_state(DATA / "format1", template)
    assert iteration == 1 and int(state.iteration) == 1
    for a, b in zip(jax.tree.leaves(state.params), jax.tree.leaves(checkpoint.params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_oldest_format1_run_resumes_as_it_was_trained_and_is_rewritten_in_the_current_format(tmp_path):
    """A run saved before devices, stages, their static share, the initial levels and the squeezed ball mass
    existed (and whose training state has no stage) loads as such a run trained: one device, no stages, its
    static share, levels drawn, the ball's own mass; it resumes at stage 0 and is saved again as the current
    format."""
    run = _copy("format1-oldest", tmp_path)
    config = load_run_config(run)
    assert config == marladona.load_checkpoint(run).config
    assert (config.devices, config.stages, config.static_share) == (1, StageConfig.off(), 0.25)
    assert (config.initial_field_level, config.initial_ball_level) == (None, None)
    assert config.env_params.ball_coupled_mass == config.env_params.ball_mass
    assert config.env_params.contact_model == 1
    state, _ = train(dataclasses.replace(config, resume=str(run), iterations=2))
    assert int(state.iteration) == 2 and int(state.task.stage.stage) == 0
    saved = json.loads((run / "config.json").read_text())
    assert saved["format"] == migrations.FORMAT_VERSION
    assert migrations.config_from_saved(saved["config"], saved["format"]) == load_run_config(run)
    assert load_run_config(run) == dataclasses.replace(config, iterations=2, resume=str(run), run_dir=str(run))
    assert ckpt_lib.read_meta(run)["format"] == migrations.FORMAT_VERSION  # the new checkpoint


def test_unknown_formats_are_refused_by_name(tmp_path):
    run = _copy("format1", tmp_path)
    ckpt = ckpt_lib.list_checkpoints(run)[-1]
    meta = json.loads((ckpt / "checkpoint.json").read_text())
    for bad in (migrations.FORMAT_VERSION + 1, 0, "2"):
        (ckpt / "checkpoint.json").write_text(json.dumps({**meta, "format": bad}))
        with pytest.raises(ValueError, match=rf"checkpoint.json: unsupported format {bad!r}; .* formats 1 to"):
            marladona.load_checkpoint(run)
    (run / "config.json").write_text(json.dumps(migrations.config_record(config_to_dict(TrainConfig())) |
                                                {"format": 99}))
    with pytest.raises(ValueError, match="config.json: unsupported format 99"):
        load_run_config(run)
    (run / "config.json").write_text(json.dumps({"format": migrations.FORMAT_VERSION}))
    with pytest.raises(ValueError, match=f'format {migrations.FORMAT_VERSION} holds its config under "config"'):
        load_run_config(run)


def test_current_configs_and_the_shipped_checkpoint_load_unchanged():
    """Migrations leave a current config alone; the shipped contact-model-1 checkpoint (format 1) was trained
    with this release's defaults but for the contact model (1, the physics before), the stage limit and the top
    level's stay, and loads as such."""
    data = config_to_dict(TrainConfig())
    model_1 = TrainConfig().env_params.replace(contact_model=1)
    assert migrations.config_from_saved(data, migrations.FORMAT_VERSION) == TrainConfig()
    assert migrations.config_from_saved(data, 1) == dataclasses.replace(TrainConfig(), env_params=model_1)
    assert ckpt_lib.read_meta(ROOT / "pretrained" / "3v3-cm1")["format"] == 1
    _, shipped = marladona.load_checkpoint(ROOT / "pretrained" / "3v3-cm1")
    default = TrainConfig()
    assert (shipped.static_share, shipped.stages, shipped.initial_field_level, shipped.initial_ball_level) == (
        default.static_share, dataclasses.replace(default.stages, max_iterations=0), default.initial_field_level,
        default.initial_ball_level)
    # trained before the recipe kept the games won on the full field there (field_top_stay 1)
    assert shipped.env == default.env and shipped.env_params == model_1.replace(field_top_stay=0.0)


def test_format2_configs_keep_contact_model_1_and_the_current_format_states_its_model():
    """Configs of format 2 were trained on contact model 1 and load it (the shipped ``pretrained/3v3-cm1``
    among them); a config written now states contact model 2 and reads back as it was written."""
    fresh = config_to_dict(TrainConfig())
    assert fresh["env_params"]["contact_model"] == 2
    assert migrations.config_from_saved(fresh, migrations.FORMAT_VERSION).env_params.contact_model == 2
    old = {**fresh, "env_params": {k: v for k, v in fresh["env_params"].items()
                                   if k not in ("contact_model", "ball_solver_steps", "wall_solver_mass")}}
    assert migrations.config_from_saved(old, 2).env_params.contact_model == 1
    assert marladona.load_checkpoint(ROOT / "pretrained" / "3v3-cm1").config.env_params.contact_model == 1


def test_format3_configs_started_from_drawn_parameters_in_stage_0():
    fresh = config_to_dict(dataclasses.replace(TrainConfig(), init_from="somewhere", initial_stage=2))
    assert migrations.config_from_saved(fresh, migrations.FORMAT_VERSION).init_from == "somewhere"
    old = {k: v for k, v in fresh.items() if k not in ("init_from", "initial_stage")}
    loaded = migrations.config_from_saved(old, 3)
    assert (loaded.init_from, loaded.initial_stage) == (None, 0)


def test_format4_configs_trained_without_the_saturation_penalty():
    fresh = config_to_dict(TrainConfig())
    assert TrainConfig().ppo.saturation_coef > 0
    assert migrations.config_from_saved(fresh, migrations.FORMAT_VERSION).ppo == TrainConfig().ppo
    old = {**fresh, "ppo": {k: v for k, v in fresh["ppo"].items() if k not in ("saturation_coef", "logit_floor")}}
    loaded = migrations.config_from_saved(old, 4)
    assert loaded.ppo.saturation_coef == 0.0 and loaded.ppo.logit_floor == TrainConfig().ppo.logit_floor
    assert marladona.load_checkpoint(ROOT / "pretrained" / "3v3-cm1").config.ppo.saturation_coef == 0.0


def test_format7_configs_kept_their_kl_target_without_dense_rewards():
    fresh = config_to_dict(TrainConfig())
    assert TrainConfig().selfplay.sparse_desired_kl == 0.003
    old = {**fresh, "selfplay": {k: v for k, v in fresh["selfplay"].items() if k != "sparse_desired_kl"}}
    assert migrations.config_from_saved(old, 7).selfplay.sparse_desired_kl is None
    assert migrations.config_from_saved(fresh, migrations.FORMAT_VERSION).selfplay == TrainConfig().selfplay
    assert marladona.load_checkpoint(ROOT / "pretrained" / "3v3").config.selfplay.sparse_desired_kl is None


def test_format8_stages_waited_for_their_trigger():
    fresh = config_to_dict(TrainConfig())
    assert TrainConfig().stages.max_iterations == 600
    assert migrations.config_from_saved(fresh, migrations.FORMAT_VERSION).stages == TrainConfig().stages
    old = {**fresh, "stages": {k: v for k, v in fresh["stages"].items() if k != "max_iterations"}}
    assert migrations.config_from_saved(old, 8).stages == dataclasses.replace(TrainConfig().stages,
                                                                              max_iterations=0)
    assert marladona.load_checkpoint(ROOT / "pretrained" / "3v3").config.stages.max_iterations == 0


def test_format5_configs_counted_the_standing_teams_in_the_selfplay_trigger():
    fresh = config_to_dict(TrainConfig())
    assert TrainConfig().selfplay.count_static is False
    assert migrations.config_from_saved(fresh, migrations.FORMAT_VERSION).selfplay == TrainConfig().selfplay
    old = {**fresh, "selfplay": {k: v for k, v in fresh["selfplay"].items() if k != "count_static"}}
    assert migrations.config_from_saved(old, 5).selfplay.count_static is True
    assert marladona.load_checkpoint(ROOT / "pretrained" / "3v3").config.selfplay.count_static is True


def test_format6_states_gain_the_goalies_catch_counters_at_zero():
    template = {"env_state": {"stats": {"score": np.zeros((4, 2)), "catches": np.zeros((4, 2), np.int32)}},
                "iteration": 0}
    saved = {"env_state": {"stats": {"score": np.ones((4, 2))}}, "iteration": 7}
    upgraded = migrations.upgrade_state(saved, 6, template)
    np.testing.assert_array_equal(upgraded["env_state"]["stats"]["catches"], np.zeros((4, 2)))
    np.testing.assert_array_equal(upgraded["env_state"]["stats"]["score"], np.ones((4, 2)))
    assert upgraded["iteration"] == 7
    assert TrainConfig().env_params.goalie_catch == (False, False)
    assert migrations.config_from_saved(config_to_dict(TrainConfig()), 6) == TrainConfig()
