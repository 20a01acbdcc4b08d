"""Frozen, validated configuration of a training run; the ``marladona train`` CLI is generated from it.

Defaults are the paper's (Table 3) and the public code's PPO settings. Every run writes its resolved
:class:`TrainConfig` as ``config.json`` in its run directory; :func:`config_to_dict` / :func:`config_from_dict`
convert without pickle.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any, Literal

from marladona.config import EnvConfig, check_int, check_range
from marladona.env.params import EnvParams
from marladona.policy.gee import NetworkConfig


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO as in rsl_rl (clipped surrogate and value loss, entropy bonus, KL-adaptive learning rate)."""

    num_steps: int = 48
    """Control steps per game per iteration (rollout length; 48 x 0.08 s = 3.84 s of play)."""
    num_epochs: int = 5
    """Passes over the iteration's samples."""
    num_minibatches: int = 4
    """Minibatches per epoch (gradient steps per iteration = num_epochs * num_minibatches)."""
    gamma: float = 0.99
    """Discount factor per control step."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_ratio: float = 0.2
    """PPO clip range of the probability ratio (also the value clip range when clip_value_loss)."""
    clip_value_loss: bool = True
    """Use the clipped value loss max((V - R)^2, (V_old + clip(V - V_old) - R)^2)."""
    value_loss_coef: float = 1.0
    """Weight of the value loss."""
    entropy_coef: float = 0.003
    """Weight of the entropy bonus (joint entropy of the 5 action Betas)."""
    saturation_coef: float = 0.01
    """Weight of the saturation penalty ``mean(sum(relu(logit_floor - z)))`` over the actor's logits ``z``
    (``alpha, beta = softplus(z) + 1``). Below the floor softplus's slope vanishes: a Beta there goes flat (both
    logits low: mean action 0, an agent that stands still in deterministic play) or sticks to an edge, and
    learns nothing more. The penalty's gradient, ``-saturation_coef`` on every logit below the floor and 0
    above, brings such logits back at a bounded pace however far they drifted. 0 turns it off."""
    logit_floor: float = -3.0
    """Logit below which the saturation penalty acts (softplus(-3) = 0.049: concentration 1.049, slope 0.047)."""
    learning_rate: float = 1e-3
    """Initial Adam learning rate (adapted from the KL when lr_schedule is 'adaptive')."""
    lr_schedule: Literal["adaptive", "fixed"] = "adaptive"
    """'adaptive': before every minibatch step, divide the rate by 1.5 if KL > 2 desired_kl, multiply it by 1.5 if
    0 < KL < desired_kl / 2 (rsl_rl); 'fixed': keep learning_rate."""
    desired_kl: float = 0.01
    """Target KL(old || new) per sample for the adaptive schedule."""
    lr_min: float = 1e-5
    """Lower bound of the adaptive learning rate."""
    lr_max: float = 1e-2
    """Upper bound of the adaptive learning rate."""
    max_grad_norm: float = 1.0
    """Gradients are clipped to this global norm."""
    adam_eps: float = 1e-8
    """Adam epsilon."""
    gradient_chunk: int = 1024
    """Rows per forward/backward pass inside a minibatch (the minibatch gradient is the sum over its chunks):
    a compute layout, not a hyperparameter; about 1024 keeps the activations in the CPU caches."""
    normalize_advantages: bool = True
    """Normalise the advantages to zero mean and unit std over the iteration's active samples."""
    mirror_augmentation: bool = False
    """Double every minibatch with its y-mirrored copy (observations and actions mirrored, old log-prob,
    advantage and return reused; the KL for the learning rate uses the original half). Doubles the update cost."""

    def __post_init__(self) -> None:
        check_int("PPOConfig.num_steps", self.num_steps, 1, 100_000)
        check_int("PPOConfig.num_epochs", self.num_epochs, 1, 1000)
        check_int("PPOConfig.num_minibatches", self.num_minibatches, 1, 100_000)
        check_range("PPOConfig.gamma", self.gamma, 0.0, 1.0)
        check_range("PPOConfig.gae_lambda", self.gae_lambda, 0.0, 1.0)
        check_range("PPOConfig.clip_ratio", self.clip_ratio, 0.0, 1.0, lo_open=True)
        check_range("PPOConfig.value_loss_coef", self.value_loss_coef, 0.0, None)
        check_range("PPOConfig.entropy_coef", self.entropy_coef, 0.0, None)
        check_range("PPOConfig.saturation_coef", self.saturation_coef, 0.0, None)
        check_range("PPOConfig.logit_floor", self.logit_floor, -50.0, 50.0)
        check_range("PPOConfig.learning_rate", self.learning_rate, 0.0, 1.0, lo_open=True)
        if self.lr_schedule not in ("adaptive", "fixed"):
            raise ValueError(f"PPOConfig.lr_schedule={self.lr_schedule!r} must be 'adaptive' or 'fixed'")
        check_range("PPOConfig.desired_kl", self.desired_kl, 0.0, None, lo_open=True)
        check_range("PPOConfig.lr_min", self.lr_min, 0.0, 1.0, lo_open=True)
        check_range("PPOConfig.lr_max", self.lr_max, self.lr_min, 1.0)
        if self.lr_schedule == "adaptive":
            check_range("PPOConfig.learning_rate", self.learning_rate, self.lr_min, self.lr_max)
        check_range("PPOConfig.max_grad_norm", self.max_grad_norm, 0.0, None, lo_open=True)
        check_range("PPOConfig.adam_eps", self.adam_eps, 0.0, 1.0, lo_open=True)
        check_int("PPOConfig.gradient_chunk", self.gradient_chunk, 1, 10_000_000)


@dataclasses.dataclass(frozen=True)
class StageConfig:
    """The staged curriculum (:mod:`marladona.train.curriculum`): when the training games' win rate reaches
    ``trigger_win_rate``, the run moves to its next stage, whose team sizes and dense-reward multiplier replace
    the EnvParams ones. Stage k (k >= 1) uses element k-1 of each tuple; empty tuples turn the trigger off."""

    trigger_win_rate: float = 0.6
    """Win rate of the training games (all of them, static red teams included) over the last ``window``
    iterations that moves the run to its next stage (docs/performance.md, "Time to skill", says why 0.6)."""
    window: int = 20
    """Iterations whose finished training games the trigger's win rate covers (only the current stage's)."""
    min_iterations: int = 50
    """Fewest iterations a stage runs before the trigger may fire again (the public code's gap: 100)."""
    max_iterations: int = 600
    """Most iterations a stage (other than the last) runs: when the trigger has not fired by then, the run moves
    to the next stage anyway; 0 waits for the trigger forever. A stage the trainee cannot win at the trigger's
    rate would otherwise hold the run for good (docs/performance.md, "Time to skill", says why 600)."""
    team_size_min: tuple[int, ...] = (1, 3)
    """EnvParams.team_size_min of stages 1, 2, ...: the default keeps 1-3 players per team in stage 1 (the
    first games against the bot) and plays 3v3 only from the second trigger on."""
    team_size_max: tuple[int, ...] = (3, 3)
    """EnvParams.team_size_max of stages 1, 2, ..."""
    dense_scale: tuple[float, ...] = (1.0, 1.0)
    """EnvParams.dense_scale of stages 1, 2, ... (0 removes the dense reward terms, as the paper does at a
    75 % win rate)."""
    static_share: tuple[float, ...] = (0.25, 0.25)
    """TrainConfig.static_share of stages 1, 2, ... (the share of the games whose red team stands still);
    empty: every stage keeps TrainConfig.static_share. Default: stage 0 plays standing red teams only
    (TrainConfig.static_share 1), so the trainee learns to score before it meets the bot; from stage 1 on a
    quarter of the games stay static."""

    @classmethod
    def off(cls) -> StageConfig:
        """No stages: the run plays its EnvParams throughout."""
        return cls(team_size_min=(), team_size_max=(), dense_scale=(), static_share=(), max_iterations=0)

    @property
    def num_stages(self) -> int:
        """Stages after stage 0."""
        return len(self.team_size_min)

    def static_shares(self, base: float) -> tuple[float, ...]:
        """The share of standing red teams in stages 0, 1, ...: ``base`` (TrainConfig.static_share) in stage 0,
        then ``static_share`` (``base`` in every stage when that is empty). The one statement of the rule."""
        return (base, *self.static_share) if self.static_share else (base,) * (self.num_stages + 1)

    def __post_init__(self) -> None:
        check_range("StageConfig.trigger_win_rate", self.trigger_win_rate, 0.0, 1.0, lo_open=True)
        check_int("StageConfig.window", self.window, 1, 100_000)
        check_int("StageConfig.min_iterations", self.min_iterations, 0, 100_000_000)
        check_int("StageConfig.max_iterations", self.max_iterations, 0, 100_000_000)
        least = max(self.window, self.min_iterations)
        if 0 < self.max_iterations < least:
            raise ValueError(f"StageConfig.max_iterations={self.max_iterations} must be 0 (no limit) or at least "
                             f"{least}, the iterations the trigger needs (StageConfig.window={self.window}, "
                             f"StageConfig.min_iterations={self.min_iterations})")
        for name in ("team_size_max", "dense_scale"):
            if len(getattr(self, name)) != self.num_stages:
                raise ValueError(f"StageConfig.{name}={getattr(self, name)!r} has {len(getattr(self, name))} "
                                 f"entries; StageConfig.team_size_min={self.team_size_min!r} has "
                                 f"{self.num_stages} (one per stage)")
        for k, (lo, hi, dense) in enumerate(zip(self.team_size_min, self.team_size_max, self.dense_scale,
                                                strict=True)):
            check_int(f"StageConfig.team_size_min[{k}]", lo, 1, 10_000)
            check_int(f"StageConfig.team_size_max[{k}]", hi, lo, 10_000)
            check_range(f"StageConfig.dense_scale[{k}]", dense, 0.0, None)
        if self.static_share and len(self.static_share) != self.num_stages:
            raise ValueError(f"StageConfig.static_share={self.static_share!r} has {len(self.static_share)} "
                             f"entries; StageConfig.team_size_min={self.team_size_min!r} has {self.num_stages} "
                             "(one per stage, or none to keep TrainConfig.static_share)")
        for k, share in enumerate(self.static_share):
            check_range(f"StageConfig.static_share[{k}]", share, 0.0, 1.0)

    def validate(self, env: EnvConfig) -> None:
        """Check the stages' team sizes against the static shapes."""
        for k, hi in enumerate(self.team_size_max):
            check_int(f"StageConfig.team_size_max[{k}]", hi, 1, env.max_team_size)


@dataclasses.dataclass(frozen=True)
class SelfPlayConfig:
    """Self-play (:mod:`marladona.train.selfplay`): a buffer of frozen past policies that play a share of the red
    teams, filled when the trainee's average win rate against its adversaries reaches ``trigger_win_rate``."""

    buffer_size: int = 8
    """Frozen past policies held at most (the paper's 8); 0 turns self-play and its trigger off."""
    trigger_win_rate: float = 0.75
    """Average (over the adversaries met: the bot, each buffer entry, standing teams with ``count_static``) of the
    trainee's win rate over the last ``window`` iterations at which the current policy is added to the buffer
    (the paper's 75 %; 0 adds it every ``min_iterations``)."""
    window: int = 20
    """Iterations whose finished games the trigger's win rates cover (since the last addition)."""
    min_iterations: int = 50
    """Fewest iterations between two additions."""
    share: tuple[float, ...] = (0.0, 0.0, 0.25)
    """Share of the games played against the buffer in stage 0, 1, ... (the last value holds for the later
    stages). These games follow the standing ones in the batch; the rest play TrainConfig.adversary, which also
    plays the buffer's games while the buffer is empty."""
    count_static: bool = False
    """The standing red teams count as one of the adversaries the trigger averages over. Off: only the bot and
    the buffer entries count. Standing teams are a curriculum device that a trainee soon beats in nearly every
    game, so counting them lets the average reach 75 % while the trainee wins only half of its games against the
    bot."""
    start_stage: int = 1
    """First curriculum stage in which the trigger may fire (stage 0 of the default recipe plays standing red
    teams only, whose defeat says little)."""
    replacement: Literal["oldest", "easiest"] = "oldest"
    """Entry a full buffer drops for a new policy: 'oldest' (first in, first out) or 'easiest' (the entry the
    trainee beat at the highest rate in the trigger's window)."""
    remove_dense: bool = True
    """The first time the trigger fires, the dense reward terms are removed for the rest of the run (the paper;
    EnvParams.dense_scale becomes 0 in every stage)."""
    sparse_desired_kl: float | None = 0.003
    """PPOConfig.desired_kl once the dense rewards are removed (None: unchanged). With the game's outcome as the
    only reward, most samples' advantages are noise; a step of the same KL as before is then mostly a random
    one, and the policy drifts from what it had learned. The lower target takes smaller steps."""
    initial_policies: tuple[str, ...] = ()
    """Checkpoints (directories, or run directories for their newest checkpoint) whose actors fill the first
    entries of a fresh run's buffer, in this order; at most ``buffer_size``. They count as added policies, so the
    trigger averages over them from the first iteration. Empty: the buffer starts empty (the paper)."""

    def __post_init__(self) -> None:
        check_int("SelfPlayConfig.buffer_size", self.buffer_size, 0, 1024)
        check_range("SelfPlayConfig.trigger_win_rate", self.trigger_win_rate, 0.0, 1.0)
        check_int("SelfPlayConfig.window", self.window, 1, 100_000)
        check_int("SelfPlayConfig.min_iterations", self.min_iterations, 0, 100_000_000)
        if not self.share:
            raise ValueError("SelfPlayConfig.share=() needs at least one entry (the share of stage 0)")
        for k, share in enumerate(self.share):
            check_range(f"SelfPlayConfig.share[{k}]", share, 0.0, 1.0)
        check_int("SelfPlayConfig.start_stage", self.start_stage, 0, 10_000)
        if self.sparse_desired_kl is not None:
            check_range("SelfPlayConfig.sparse_desired_kl", self.sparse_desired_kl, 0.0, None, lo_open=True)
        if len(self.initial_policies) > self.buffer_size:
            raise ValueError(f"SelfPlayConfig.initial_policies has {len(self.initial_policies)} entries but "
                             f"buffer_size={self.buffer_size}; give at most buffer_size checkpoints")
        for k, path in enumerate(self.initial_policies):
            if not isinstance(path, str) or not path:
                raise ValueError(f"SelfPlayConfig.initial_policies[{k}]={path!r} must be a checkpoint path")
        if self.replacement not in ("oldest", "easiest"):
            raise ValueError(f"SelfPlayConfig.replacement={self.replacement!r} must be 'oldest' or 'easiest'")

    @classmethod
    def off(cls) -> SelfPlayConfig:
        """No buffer, no trigger, dense rewards kept."""
        return cls(buffer_size=0, share=(0.0,), remove_dense=False)

    def share_of(self, stage: int) -> float:
        """The buffer's share of the games in ``stage``."""
        return self.share[min(stage, len(self.share) - 1)]


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A training run: blue (the trainee) plays red (the adversary) in ``num_envs`` parallel games."""

    run_dir: str | None = None
    """Run directory for config, logs and checkpoints (default: runs/<date>-<time>)."""
    resume: str | None = None
    """Continue the run in this directory exactly where its latest checkpoint stopped. Its saved config is used;
    only checkpoint_every, iterations, keep_checkpoints and progress may be given other values (other given
    values must equal the run's). On the command line it may also name a checkpoint with a train state (a run
    packed by ``marladona.train.runner.pack_run``, to move it between machines): the run is then rebuilt in
    ``--run-dir`` (``restore_run``) and continues there."""
    init_from: str | None = None
    """Checkpoint (or run) directory whose policy parameters (actor and critic) start a fresh run instead of
    drawn ones: fine-tuning, e.g. on other physics or with another recipe. Its network and observation shapes
    must equal this run's; the optimiser, curricula and self-play buffer start fresh. A resume ignores it (the
    run's checkpoint holds the parameters)."""
    iterations: int = 1000
    """Total training iterations (one rollout of ppo.num_steps per game, then the PPO update)."""
    seed: int = 0
    """Seed of every random draw of the run (initial parameters, games, actions, minibatches)."""
    num_envs: int = 512
    """Parallel games."""
    devices: int = 0
    """Devices the games and the update are split over (data-parallel PPO: each device plays ``num_envs /
    devices`` games and the devices' gradients are summed); 0 = every local device (as many as divide
    ``num_envs``): all GPUs, or on a CPU one XLA device per core (``marladona train`` splits the host first).
    The numbers depend on the count (each device draws its own games), so the run records it and a resume
    keeps it; pass 1 for results that do not depend on the machine's core count."""
    adversary: str = "bot"
    """Policy of the red team: 'bot' (the pressing heuristic bot), 'formation' (the bot holding a line, as HELIOS
    does), 'static' (red stands still and never kicks), or several joined with '+' ('bot+formation': the games
    alternate between them, each game one of them throughout)."""
    static_share: float = 1.0
    """Share of the games (the first ones of the batch) whose red team stands still instead of playing
    ``adversary``, in stage 0 (``stages.static_share`` sets it for the later stages): easy games in which the
    trainee meets the scoring reward early (0 turns it off; the public code's red team, the untrained initial
    policy, is close to static). Default 1: the run starts against standing red teams only."""
    initial_field_level: int | None = 0
    """Field level of every game's first reset (None: drawn uniformly in ``[env_params.field_level_min,
    field_level_max]``). With the field curriculum a draw keeps a game's level, so the games against a standing
    red team (which end in a win or a draw) stay where they start until blue scores; 0 starts them all on the
    smallest field and widest goal (legged_gym's ``max_init_terrain_level``). A level outside the params'
    range is clipped into it."""
    initial_ball_level: int | None = 10
    """Ball-spawn level of every game's first reset (None: drawn uniformly in ``[env_params.ball_level_min,
    ball_level_max]``). Default 10, the centre: against a standing red team the ball is nearest its goal there
    (the low levels, deep in blue's half, help blue win the ball from an active red team)."""
    initial_stage: int = 0
    """Curriculum stage (``stages``) a fresh run starts in, 0 to ``stages.num_stages``: a fine-tuned run
    (``init_from``) that already beats standing teams may start in a later one."""
    checkpoint_every: int = 50
    """Write a checkpoint every this many iterations (and always after the last one)."""
    keep_checkpoints: int = 5
    """Keep only the newest this many checkpoints (0 keeps all)."""
    progress: bool = True
    """Show a live progress bar (a plain log line per iteration when off)."""
    network: NetworkConfig = NetworkConfig()
    """Actor and critic layer sizes."""
    ppo: PPOConfig = PPOConfig()
    """PPO settings."""
    env: EnvConfig = EnvConfig()
    """Static environment shapes."""
    env_params: EnvParams = EnvParams(field_curriculum=True, ball_curriculum=True, ball_level_min=0,
                                      field_top_stay=1.0)
    """Numeric environment parameters. Training defaults: the field and ball-spawn curricula on, ball levels
    0 (deep in blue's half) to 10 (the centre), and a game won at the top field level stays there
    (``field_top_stay`` 1: it leaves the full field only by a loss); evaluation plays the top levels of both."""
    stages: StageConfig = StageConfig()
    """The staged curriculum: team sizes and dense rewards that change at a training win rate."""
    selfplay: SelfPlayConfig = SelfPlayConfig()
    """Self-play: frozen past policies as red teams, added at a win rate; removes the dense rewards."""

    def __post_init__(self) -> None:
        check_int("TrainConfig.iterations", self.iterations, 0, 100_000_000)
        check_int("TrainConfig.seed", self.seed, 0, 2**31 - 1)
        check_int("TrainConfig.num_envs", self.num_envs, 1, 10_000_000)
        check_int("TrainConfig.devices", self.devices, 0, 4096)
        if self.devices and self.num_envs % self.devices:
            raise ValueError(f"TrainConfig.num_envs={self.num_envs} is not a multiple of TrainConfig.devices="
                             f"{self.devices}; every device must get as many games")
        check_range("TrainConfig.static_share", self.static_share, 0.0, 1.0)
        if self.initial_field_level is not None:
            check_int("TrainConfig.initial_field_level", self.initial_field_level, 0,
                      self.env_params.num_levels - 1)
        if self.initial_ball_level is not None:
            check_int("TrainConfig.initial_ball_level", self.initial_ball_level, 0,
                      len(self.env_params.ball_spawn) - 1)
        check_int("TrainConfig.initial_stage", self.initial_stage, 0, self.stages.num_stages)
        check_int("TrainConfig.checkpoint_every", self.checkpoint_every, 1, 100_000_000)
        check_int("TrainConfig.keep_checkpoints", self.keep_checkpoints, 0, 100_000)
        from marladona.train.adversary import ADVERSARIES, is_adversary

        if not is_adversary(self.adversary):
            raise ValueError(f"TrainConfig.adversary={self.adversary!r} is not one of {sorted(ADVERSARIES)} or "
                             f"several of them joined with '+'")
        samples = self.num_envs * self.env.max_team_size * self.ppo.num_steps
        if self.ppo.num_minibatches > samples:
            raise ValueError(f"PPOConfig.num_minibatches={self.ppo.num_minibatches} exceeds the {samples} agent "
                             "slots of one iteration (num_envs * max_team_size * num_steps)")
        self.env_params.validate(self.env)
        self.stages.validate(self.env)
        for k in range(self.stages.num_stages + 1):
            static = self.stages.static_shares(self.static_share)[k]
            if static + self.selfplay.share_of(k) > 1.0 + 1e-9:
                raise ValueError(f"stage {k}: the static share {static} plus SelfPlayConfig.share "
                                 f"{self.selfplay.share_of(k)} exceed 1")

    @property
    def expected_active_samples(self) -> float:
        """Expected active blue agent-steps per iteration in stage 0 (team sizes uniform in the params' range)."""
        return self._expected_active(self.env_params.team_size_min, self.env_params.team_size_max)

    def _expected_active(self, team_size_min: int, team_size_max: int) -> float:
        return self.num_envs * self.ppo.num_steps * (0.5 * (team_size_min + team_size_max))

    def _minibatch_rows(self, expected_active: float) -> int:
        per = math.ceil(1.03 * expected_active / self.ppo.num_minibatches)
        return min(per, math.ceil(self.samples_per_iteration / self.ppo.num_minibatches))

    @property
    def minibatch_size(self) -> int:
        """Rows computed per minibatch step in stage 0 (:attr:`minibatch_sizes`)."""
        return self.minibatch_sizes[0]

    @property
    def minibatch_sizes(self) -> tuple[int, ...]:
        """Rows computed per minibatch step in each curriculum stage (stage 0 first): the expected active
        samples per minibatch of that stage's team sizes plus 3 %, so that an epoch is usually exactly
        ``ppo.num_minibatches`` steps in every stage while the inactive slots are skipped."""
        ranges = [(self.env_params.team_size_min, self.env_params.team_size_max),
                  *zip(self.stages.team_size_min, self.stages.team_size_max, strict=True)]
        return tuple(self._minibatch_rows(self._expected_active(lo, hi)) for lo, hi in ranges)

    @property
    def samples_per_iteration(self) -> int:
        """Blue agent slots per iteration (active or not): ``num_envs * max_team_size * num_steps``."""
        return self.num_envs * self.env.max_team_size * self.ppo.num_steps


# ---------------------------------------------------------------------------------------------------------
def config_to_dict(config: Any) -> Any:
    """A JSON-ready dict of a (nested) config dataclass; tuples become lists."""
    if dataclasses.is_dataclass(config):
        return {f.name: config_to_dict(getattr(config, f.name)) for f in dataclasses.fields(config)}
    if isinstance(config, (tuple, list)):
        return [config_to_dict(v) for v in config]
    return config


def _tuplify(value: Any) -> Any:
    return tuple(_tuplify(v) for v in value) if isinstance(value, list) else value


def config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """Inverse of :func:`config_to_dict` for the dataclass ``cls`` (unknown keys are an error)."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown config keys {sorted(unknown)}")
    kwargs = {}
    for name, value in data.items():
        hint = hints[name]
        if dataclasses.is_dataclass(hint) and isinstance(value, dict):
            kwargs[name] = config_from_dict(hint, value)
        else:
            kwargs[name] = _tuplify(value)
    return cls(**kwargs)
