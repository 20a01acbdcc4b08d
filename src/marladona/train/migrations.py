"""Versions of the saved run format and the migrations that read the earlier ones.

A run directory's ``config.json`` and every checkpoint's ``checkpoint.json`` carry ``"format":
FORMAT_VERSION`` next to the saved :class:`~marladona.train.config.TrainConfig`; the checkpoint's
``train_state.msgpack`` is read by the same version. Reading a file of an earlier version applies the
migrations from its version up, in order: ``CONFIG_MIGRATIONS[k]`` turns a saved config dict of version ``k``
into one of version ``k + 1``, ``STATE_MIGRATIONS[k]`` does the same for a saved training state. A change of
what is saved (a new config field, a renamed one, a new entry in the training state) bumps FORMAT_VERSION and
adds one such function here, which gives a new field the value that reproduces what the older runs did.

Versions:

1. ``config.json`` is the bare config dict. Its first releases lacked some fields: ``devices``, ``stages``
   (and later ``stages.static_share``), ``initial_field_level``, ``initial_ball_level``,
   ``env_params.ball_coupled_mass``; none has ``selfplay`` (they ran without self-play). The training state
   holds the curriculum's stage state as ``stage`` (absent in the first releases).
2. ``config.json`` is ``{"format": 2, "config": {...}}``; every field is written. The training state holds
   ``task``: the curriculum's ``stage`` and the ``selfplay`` buffer and switches.
3. ``env_params`` states the physics: ``contact_model`` (2, the ball's contacts solved together), with
   ``ball_solver_steps`` and ``wall_solver_mass``. Every earlier run was trained with contact model 1.
4. The config says how a fresh run starts: ``init_from`` (a checkpoint's parameters, or none) and
   ``initial_stage``. Every earlier run started from drawn parameters in stage 0.
5. PPO has the saturation penalty (``ppo.saturation_coef``, ``ppo.logit_floor``). Every earlier run trained
   without it (``saturation_coef`` 0).
6. The self-play trigger says whether standing red teams count among the adversaries it averages over
   (``selfplay.count_static``, off by default). Every earlier run counted them.
7. The games' counters hold the goalies' catches (``stats.catches`` in the environment state;
   ``EnvParams.goalie_catch``, off by default, as every earlier run played). Earlier states start it at 0.
8. The self-play config says what KL target the adaptive learning rate has once the dense rewards are removed
   (``selfplay.sparse_desired_kl``). Every earlier run kept ``ppo.desired_kl`` (None).
9. A curriculum stage ends after at most ``stages.max_iterations`` iterations. Every earlier run waited for its
   trigger (0).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from marladona.env.params import EnvParams
from marladona.train.config import SelfPlayConfig, TrainConfig, config_from_dict, config_to_dict

FORMAT_VERSION = 9
"""The version this code writes."""

_NO_STAGES = {"team_size_min": [], "team_size_max": [], "dense_scale": [], "static_share": []}
_NO_SELFPLAY = config_to_dict(SelfPlayConfig.off())


def config_v1_to_v2(config: dict[str, Any]) -> dict[str, Any]:
    """Version 1 to 2: fill the fields that version-1 files lack with what those runs did: one device,
    no stages, the same static share in every stage, initial levels drawn, the ball's own mass in the contact
    solver, no self-play."""
    config = dict(config)
    config.setdefault("devices", 1)
    config.setdefault("stages", _NO_STAGES)
    if isinstance(config["stages"], dict):
        config["stages"] = {"static_share": [], **config["stages"]}
    config.setdefault("initial_field_level", None)
    config.setdefault("initial_ball_level", None)
    config.setdefault("selfplay", _NO_SELFPLAY)
    if isinstance(config.get("env_params"), dict):
        env_params = config["env_params"] = dict(config["env_params"])
        env_params.setdefault("ball_coupled_mass", env_params.get("ball_mass", EnvParams().ball_mass))
    return config


def config_v2_to_v3(config: dict[str, Any]) -> dict[str, Any]:
    """Version 2 to 3: runs of versions 1 and 2 were trained with contact model 1 (the squeezed ball a rigid
    spacer of ``ball_coupled_mass``), so they keep it and play on the physics they learned."""
    config = dict(config)
    if isinstance(config.get("env_params"), dict):
        config["env_params"] = {**config["env_params"], "contact_model": 1}
    return config


def config_v3_to_v4(config: dict[str, Any]) -> dict[str, Any]:
    """Version 3 to 4: runs of versions 1 to 3 started from drawn parameters in curriculum stage 0."""
    return {"init_from": None, "initial_stage": 0, **config}


def config_v4_to_v5(config: dict[str, Any]) -> dict[str, Any]:
    """Version 4 to 5: runs of versions 1 to 4 trained without the saturation penalty."""
    ppo = config.get("ppo")
    if not isinstance(ppo, dict):
        return config
    return {**config, "ppo": {"saturation_coef": 0.0, **ppo}}


def config_v5_to_v6(config: dict[str, Any]) -> dict[str, Any]:
    """Version 5 to 6: the self-play trigger of runs of versions 1 to 5 counted the standing red teams."""
    selfplay = config.get("selfplay")
    if not isinstance(selfplay, dict):
        return config
    return {**config, "selfplay": {"count_static": True, **selfplay}}


def config_v6_to_v7(config: dict[str, Any]) -> dict[str, Any]:
    """Version 6 to 7: the config is unchanged (the goalie catch's fields default to what earlier runs did)."""
    return config


def config_v7_to_v8(config: dict[str, Any]) -> dict[str, Any]:
    """Version 7 to 8: runs of versions 1 to 7 kept their KL target after the dense rewards were removed."""
    selfplay = config.get("selfplay")
    if not isinstance(selfplay, dict):
        return config
    return {**config, "selfplay": {"sparse_desired_kl": None, **selfplay}}


def config_v8_to_v9(config: dict[str, Any]) -> dict[str, Any]:
    """Version 8 to 9: the stages of runs of versions 1 to 8 waited for their trigger however long it took."""
    stages = config.get("stages")
    if not isinstance(stages, dict):
        return config
    return {**config, "stages": {"max_iterations": 0, **stages}}


def _fill_missing(saved: Any, fresh: Any) -> Any:
    """``saved`` with the keys of ``fresh`` that it lacks (nested dicts), taken from ``fresh``."""
    if not isinstance(saved, dict) or not isinstance(fresh, dict):
        return saved
    return {**fresh, **{k: _fill_missing(v, fresh.get(k)) for k, v in saved.items()}}


def state_v1_to_v2(state: dict[str, Any], template: dict[str, Any]) -> dict[str, Any]:
    """Version 1 to 2: version 1 kept the curriculum's stage state at the top level as ``stage`` (absent before
    the staged curriculum, whose runs had no stages); version 2 keeps it in the task state, ``task.stage``, next
    to the self-play buffer. The parts version 1 lacks start as in a fresh run (``template``: stage 0, an empty
    self-play buffer, dense rewards on)."""
    state = dict(state)
    if "task" not in state:
        state["task"] = {"stage": state.pop("stage")} if "stage" in state else {}
    return _fill_missing(state, template)


def state_v2_to_v3(state: dict[str, Any], template: dict[str, Any]) -> dict[str, Any]:
    """Version 2 to 3: the training state is unchanged (only the config gained the contact model)."""
    return state


def state_v3_to_v4(state: dict[str, Any], template: dict[str, Any]) -> dict[str, Any]:
    """Version 3 to 4: the training state is unchanged (only the config gained how a run starts)."""
    return state


def state_v4_to_v5(state: dict[str, Any], template: dict[str, Any]) -> dict[str, Any]:
    """Version 4 to 5: the training state is unchanged (only the config gained the saturation penalty)."""
    return state


def state_v5_to_v6(state: dict[str, Any], template: dict[str, Any]) -> dict[str, Any]:
    """Version 5 to 6: the training state is unchanged (only the config gained ``selfplay.count_static``)."""
    return state


def state_v6_to_v7(state: dict[str, Any], template: dict[str, Any]) -> dict[str, Any]:
    """Version 6 to 7: the games' counters gain ``catches``, taken from ``template`` (zeros: no goalie caught
    in those runs)."""
    return _fill_missing(state, template)


def state_v7_to_v8(state: dict[str, Any], template: dict[str, Any]) -> dict[str, Any]:
    """Version 7 to 8: the training state is unchanged (only the config gained
    ``selfplay.sparse_desired_kl``)."""
    return state


def state_v8_to_v9(state: dict[str, Any], template: dict[str, Any]) -> dict[str, Any]:
    """Version 8 to 9: the training state is unchanged (only the config gained ``stages.max_iterations``)."""
    return state


CONFIG_MIGRATIONS: dict[int, Callable[[dict[str, Any]], dict[str, Any]]] = {1: config_v1_to_v2, 2: config_v2_to_v3,
                                                                          3: config_v3_to_v4, 4: config_v4_to_v5,
                                                                          5: config_v5_to_v6, 6: config_v6_to_v7,
                                                                          7: config_v7_to_v8, 8: config_v8_to_v9}
"""``CONFIG_MIGRATIONS[k]``: a saved config dict of version ``k`` to one of version ``k + 1``."""
STATE_MIGRATIONS: dict[int, Callable[[dict[str, Any], dict[str, Any]], dict[str, Any]]] = {1: state_v1_to_v2,
                                                                                         2: state_v2_to_v3,
                                                                                         3: state_v3_to_v4,
                                                                                         4: state_v4_to_v5,
                                                                                         5: state_v5_to_v6,
                                                                                         6: state_v6_to_v7,
                                                                                         7: state_v7_to_v8,
                                                                                         8: state_v8_to_v9}
"""``STATE_MIGRATIONS[k]``: a saved training state (state dict) of version ``k`` to one of version ``k + 1``,
given the state dict of the current code's initial state."""


def check_format(version: Any, where: str) -> int:
    """``version`` if this code reads it, else a ``ValueError`` naming ``where``, the version and the range."""
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= FORMAT_VERSION:
        raise ValueError(f"{where}: unsupported format {version!r}; this version of marladona reads formats 1 "
                         f"to {FORMAT_VERSION}")
    return version


def config_record(config: dict[str, Any]) -> dict[str, Any]:
    """The JSON object a run directory's ``config.json`` holds for the config dict ``config``."""
    return {"format": FORMAT_VERSION, "config": config}


def read_config_record(data: dict[str, Any], where: str) -> tuple[int, dict[str, Any]]:
    """``(version, config dict)`` of a parsed ``config.json`` (version 1: the bare config dict)."""
    if "format" not in data:
        return 1, data
    version = check_format(data["format"], where)
    if not isinstance(data.get("config"), dict):
        raise ValueError(f"{where}: format {version} holds its config under \"config\"; none found")
    return version, data["config"]


def upgrade_config(config: dict[str, Any], version: int) -> dict[str, Any]:
    """A saved config dict of ``version`` as the current version writes it."""
    for k in range(version, FORMAT_VERSION):
        config = CONFIG_MIGRATIONS[k](config)
    return config


def upgrade_state(state: dict[str, Any], version: int, template: dict[str, Any]) -> dict[str, Any]:
    """A saved training state of ``version`` as the current version writes it (``template``: the state dict of
    the current code's initial state)."""
    for k in range(version, FORMAT_VERSION):
        state = STATE_MIGRATIONS[k](state, template)
    return state


def config_from_saved(config: dict[str, Any], version: int, where: str = "saved config") -> TrainConfig:
    """The :class:`TrainConfig` of a saved config dict of format ``version`` (``where`` names the file in
    errors)."""
    return config_from_dict(TrainConfig, upgrade_config(config, check_format(version, where)))
