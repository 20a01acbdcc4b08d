"""PPO for the blue team: rollout, GAE, clipped loss, KL-adaptive learning rate, and the jitted training epoch.

The pieces are small top-level functions, each testable alone:

* :func:`rollout`: ``lax.scan`` over ``num_steps`` control steps; the trainee samples from the GEE actor, the
  opponents act as the task says; stores the trainee's transitions and sums the task's step statistics.
* :func:`compute_gae`: GAE that bootstraps on truncation (from the value of ``info["final_obs"]``) and not on
  termination.
* :func:`ppo_loss`: clipped surrogate + clipped value loss - entropy bonus + saturation penalty, masked to active
  agents.
* :func:`update_minibatch` / :func:`update_epoch`: one Adam step (learning rate adapted from the minibatch's KL
  first, rsl_rl's rule) / one pass over the shuffled minibatches.
* :func:`train_epoch`: rollout, GAE and all update epochs; :func:`make_train_epoch` jits it into one XLA program.

PPO knows nothing of soccer: it sees an environment, a network and a :class:`~marladona.train.task.Task` (the
curriculum, the opponents and what is counted of the games), whose state is ``TrainState.task``. The
environment provides ``num_agents``, ``reset(keys, env_params, **reset_kwargs) -> (state, obs)`` and
``step(keys, state, actions, env_params) -> (state, obs, reward, terminated, truncated, info)`` with
``info["final_obs"]`` (the observation before an automatic reset); ``state.active [B, A]`` marks the slots
that play, ``obs.actor`` / ``obs.critic`` are the network's inputs.

Only the trainee's agents (slots ``[0, M)``, ``M = num_agents // 2``; blue in soccer) are trained; inactive
slots are masked out of every loss and statistic. Array layout: time-major ``[T, B, M, ...]`` (T steps, B games,
M trainee slots) until the update flattens it to samples.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from marladona.policy.distribution import Beta
from marladona.policy.gee import ActorCritic
from marladona.policy.interface import join_teams
from marladona.train.config import PPOConfig

Params = Any


# ---------------------------------------------------------------------------------------------------------
# Pytrees
@struct.dataclass
class Transitions:
    """Blue's transitions of one rollout, ``[T, B, M, ...]`` (``terminated`` / ``truncated``: ``[T, B]``)."""

    actor_obs: Any
    """Actor ``AgentObs`` of the blue slots."""
    critic_obs: Any
    """Critic ``AgentObs`` of the blue slots."""
    action: jax.Array
    """Sampled action in [-1, 1], ``[..., K]``."""
    log_prob: jax.Array
    """Joint log-probability of ``action`` under the rollout policy."""
    alpha: jax.Array
    """Rollout policy's Beta alpha, ``[..., K]`` (for the KL)."""
    beta: jax.Array
    """Rollout policy's Beta beta, ``[..., K]``."""
    value: jax.Array
    """V(observation) under the rollout critic."""
    next_value: jax.Array
    """V(info["final_obs"]): the value of the state the step led to, before any auto-reset."""
    reward: jax.Array
    """Reward of the step."""
    terminated: jax.Array
    """The game ended by a goal at this step (bool)."""
    truncated: jax.Array
    """The game hit its time limit at this step (bool)."""
    mask: jax.Array
    """The slot was an active player of the game this step belongs to (bool)."""


@struct.dataclass
class Batch:
    """PPO samples, ``[S, ...]`` (or ``[num_minibatches, S / num_minibatches, ...]``)."""

    actor_obs: Any
    critic_obs: Any
    action: jax.Array
    log_prob: jax.Array
    alpha: jax.Array
    beta: jax.Array
    value: jax.Array
    advantage: jax.Array
    returns: jax.Array
    mask: jax.Array
    """Loss weight: 1 for active samples, 0 for inactive slots and padding (float)."""


@struct.dataclass
class TrainState:
    """Everything a training run carries from one iteration to the next (checkpointed whole)."""

    params: Params
    """``{"actor": ..., "critic": ...}``."""
    opt_state: Any
    """Optimizer state (gradient clipping + Adam moments)."""
    learning_rate: jax.Array
    """Current learning rate, float32 scalar."""
    env_state: Any
    """The environment state of the B running games."""
    obs: Any
    """Their current ``Observation``."""
    key: jax.Array
    """Run key (raw uint32 ``[2]``); every iteration splits its keys from it."""
    iteration: jax.Array
    """Completed iterations, int32 scalar."""
    task: Any
    """The task's state (:class:`~marladona.train.task.Task`; for soccer the curriculum stage, the self-play
    buffer and the dense-reward switch)."""


# ---------------------------------------------------------------------------------------------------------
def make_optimizer(config: PPOConfig) -> optax.GradientTransformation:
    """Global-norm clipping then Adam's scaling; the (adaptive) learning rate is applied by the caller."""
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.scale_by_adam(eps=config.adam_eps))


def blue_slots(tree: Any, num_blue: int) -> Any:
    """Slice every leaf ``[B, A, ...]`` to the blue slots ``[B, M, ...]``."""
    return jax.tree.map(lambda x: x[:, :num_blue], tree)


def psum(x: Any, axis_name: str | None) -> Any:
    """``x`` summed over the devices of ``axis_name`` (data-parallel training); ``x`` itself without one."""
    return x if axis_name is None else jax.lax.psum(x, axis_name)


def masked_mean(x: jax.Array, weight: jax.Array, axis_name: str | None = None) -> jax.Array:
    """``sum(x * w) / max(sum(w), 1)`` over all elements (of every device of ``axis_name``)."""
    return psum(jnp.sum(x * weight), axis_name) / jnp.maximum(psum(jnp.sum(weight), axis_name), 1.0)


# ---------------------------------------------------------------------------------------------------------
# Rollout
def rollout(key_rollout: jax.Array, params: Params, task_state: Any, env_state: Any, obs: Any, env_params: Any, *,
            env: Any, network: ActorCritic, task: Any, num_steps: int
            ) -> tuple[Any, Any, Any, Transitions, dict[str, jax.Array]]:
    """Play ``num_steps`` control steps in every game: the trainee samples from the actor, the opponents act as
    ``task`` says (``task.act_opponents``).

    Returns the final ``(task_state, env_state, obs)``, the trainee's :class:`Transitions` ``[T, B, M, ...]`` and
    the rollout's summed statistics: the task's (``task.observe_step``) and those of the active trainee
    agent-steps (``agent_steps``, ``reward``).
    """
    num_blue = env.num_agents // 2
    num_games = env_state.active.shape[0]

    def step(carry, key_step):
        task_state, env_state, obs = carry
        key_action, key_adversary, key_env, key_task = jax.random.split(key_step, 4)
        actor_obs = blue_slots(obs.actor, num_blue)
        critic_obs = blue_slots(obs.critic, num_blue)
        dist = network.distribution(params, actor_obs)
        action = dist.sample(key_action)
        red_action = task.act_opponents(task_state, key_adversary, obs.actor, env_params)
        mask = env_state.active[:, :num_blue]
        env_state, next_obs, reward, terminated, truncated, info = env.step(
            jax.random.split(key_env, num_games), env_state, join_teams(action, red_action), env_params)
        # Both critic evaluations in one call: V(obs_t) and V(final_obs_t).
        final_obs = blue_slots(info["final_obs"], num_blue)
        both = jax.tree.map(lambda a, b: jnp.concatenate([a, b], axis=0), critic_obs, final_obs)
        value, next_value = jnp.split(network.value(params, both), 2, axis=0)
        reward = reward[:, :num_blue]
        transition = Transitions(
            actor_obs=actor_obs, critic_obs=critic_obs, action=action, log_prob=dist.log_prob_sum(action),
            alpha=dist.alpha, beta=dist.beta, value=value, next_value=next_value, reward=reward,
            terminated=terminated, truncated=truncated, mask=mask)
        task_state, stats = task.observe_step(task_state, key_task, info, terminated | truncated, mask)
        maskf = mask.astype(jnp.float32)
        stats = dict(stats, agent_steps=jnp.sum(maskf), reward=jnp.sum(reward * maskf))
        return (task_state, env_state, next_obs), (transition, stats)

    (task_state, env_state, obs), (transitions, stats) = jax.lax.scan(
        step, (task_state, env_state, obs), jax.random.split(key_rollout, num_steps))
    return task_state, env_state, obs, transitions, jax.tree.map(lambda x: jnp.sum(x, axis=0), stats)


# ---------------------------------------------------------------------------------------------------------
# Advantages
def compute_gae(reward: jax.Array, value: jax.Array, next_value: jax.Array, terminated: jax.Array,
                truncated: jax.Array, gamma: float, gae_lambda: float) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimation over a time-major rollout.

    ``reward``, ``value``, ``next_value``: ``[T, ...]``; ``terminated``, ``truncated``: ``[T, ...]`` bool,
    broadcastable to them (e.g. ``[T, B, 1]``). ``next_value[t]`` is the value of the state step t led to before
    any reset (``V(final_obs)``); at the last step it is the rollout's bootstrap value.

    ``delta_t = r_t + gamma (1 - terminated_t) next_value_t - value_t``: a truncated game bootstraps from its
    final state, a terminated one does not. ``A_t = delta_t + gamma lambda (1 - done_t) A_{t+1}`` with
    ``done = terminated | truncated``: no advantage flows across a reset. Returns ``(advantages, returns)``
    with ``returns = advantages + value``.
    """
    not_terminal = 1.0 - terminated.astype(reward.dtype)
    not_done = 1.0 - (terminated | truncated).astype(reward.dtype)
    delta = reward + gamma * not_terminal * next_value - value

    def backward(carry, inputs):
        delta_t, not_done_t = inputs
        advantage = delta_t + gamma * gae_lambda * not_done_t * carry
        return advantage, advantage

    not_done = jnp.broadcast_to(not_done, delta.shape)
    _, advantages = jax.lax.scan(backward, jnp.zeros_like(delta[0]), (delta, not_done), reverse=True)
    return advantages, advantages + value


# ---------------------------------------------------------------------------------------------------------
# Loss and updates
def ppo_loss(params: Params, batch: Batch, *, network: ActorCritic, config: PPOConfig,
             kl_weight: jax.Array | None = None, norm: jax.Array | None = None,
             kl_norm: jax.Array | None = None) -> tuple[jax.Array, dict[str, jax.Array]]:
    """rsl_rl's PPO loss on a minibatch, weighted by ``batch.mask``.

    ``loss = surrogate + value_loss_coef * value_loss - entropy_coef * entropy + saturation_coef * saturation``
    where, with ``ratio = exp(log_prob - old_log_prob)`` and advantage ``A``:
    ``surrogate = mean(max(-A ratio, -A clip(ratio, 1 - c, 1 + c)))``,
    ``value_loss = mean(max((V - R)^2, (V_old + clip(V - V_old, -c, c) - R)^2))`` (``mean((V - R)^2)`` when
    unclipped), ``entropy`` the mean joint entropy and ``saturation = mean(sum(relu(logit_floor - z)))``
    over the actor's logits ``z`` (:meth:`ActorCritic.logits`). ``aux`` holds the four terms, ``kl`` (mean
    KL(old || new) weighted by ``kl_weight``, default the mask), ``clip_fraction`` and ``saturated_fraction``
    (the share of logits below the floor).

    Means are weighted sums divided by ``norm`` (``kl_norm`` for the KL), by default this batch's total weight.
    Passing a whole minibatch's totals makes the losses of its chunks add up to the minibatch loss, which is
    how :func:`update_minibatch` accumulates gradients chunk by chunk.
    """
    w = batch.mask
    kl_w = w if kl_weight is None else kl_weight
    norm = jnp.maximum(jnp.sum(w), 1.0) if norm is None else norm
    kl_norm = jnp.maximum(jnp.sum(kl_w), 1.0) if kl_norm is None else kl_norm
    mean = lambda x: jnp.sum(x * w) / norm

    logits = network.logits(params, batch.actor_obs)
    dist = network.beta_from_logits(logits)
    ratio = jnp.exp(dist.log_prob_sum(batch.action) - batch.log_prob)
    clipped_ratio = jnp.clip(ratio, 1.0 - config.clip_ratio, 1.0 + config.clip_ratio)
    surrogate = mean(jnp.maximum(-batch.advantage * ratio, -batch.advantage * clipped_ratio))

    value = network.value(params, batch.critic_obs)
    value_error = jnp.square(value - batch.returns)
    if config.clip_value_loss:
        value_clipped = batch.value + jnp.clip(value - batch.value, -config.clip_ratio, config.clip_ratio)
        value_error = jnp.maximum(value_error, jnp.square(value_clipped - batch.returns))
    value_loss = mean(value_error)

    entropy = mean(dist.entropy_sum())
    saturation = mean(jnp.sum(jax.nn.relu(config.logit_floor - logits), -1))
    loss = (surrogate + config.value_loss_coef * value_loss - config.entropy_coef * entropy
            + config.saturation_coef * saturation)
    kl = jax.lax.stop_gradient(Beta(batch.alpha, batch.beta).kl_sum(dist))
    aux = {
        "surrogate": surrogate,
        "value": value_loss,
        "entropy": entropy,
        "kl": jnp.sum(kl * kl_w) / kl_norm,
        "clip_fraction": mean((jnp.abs(ratio - 1.0) > config.clip_ratio).astype(jnp.float32)),
        "saturation": saturation,
        "saturated_fraction": mean(jnp.mean((logits < config.logit_floor).astype(jnp.float32), -1)),
    }
    return loss, aux


def adapt_learning_rate(learning_rate: jax.Array, kl: jax.Array, config: PPOConfig,
                        desired_kl: jax.Array | float | None = None) -> jax.Array:
    """rsl_rl's adaptive rule: ``/1.5`` if ``kl > 2 desired_kl``, ``*1.5`` if ``0 < kl < desired_kl / 2``
    (``desired_kl``: ``config.desired_kl`` unless given, e.g. traced from the task's state)."""
    if config.lr_schedule != "adaptive":
        return learning_rate
    desired_kl = config.desired_kl if desired_kl is None else desired_kl
    lower = jnp.maximum(config.lr_min, learning_rate / 1.5)
    higher = jnp.minimum(config.lr_max, learning_rate * 1.5)
    return jnp.where(kl > 2.0 * desired_kl, lower,
                     jnp.where((kl < 0.5 * desired_kl) & (kl > 0.0), higher, learning_rate))


def mirror_batch(batch: Batch) -> Batch:
    """``batch`` followed by its y-mirrored copy (obs and actions mirrored; old log-prob, values, advantages and
    returns reused: the mirrored transition is what the mirrored rollout policy would have produced)."""
    from marladona.env.frames import mirror_actions_y, mirror_obs_y

    mirrored = batch.replace(actor_obs=mirror_obs_y(batch.actor_obs), critic_obs=mirror_obs_y(batch.critic_obs),
                             action=mirror_actions_y(batch.action))
    return jax.tree.map(lambda a, b: jnp.concatenate([a, b], axis=0), batch, mirrored)


def update_minibatch(params: Params, opt_state: Any, learning_rate: jax.Array, batch: Batch, *,
                     network: ActorCritic, optimizer: optax.GradientTransformation, config: PPOConfig,
                     chunk_rows: int | None = None, axis_name: str | None = None,
                     desired_kl: jax.Array | float | None = None
                     ) -> tuple[Params, Any, jax.Array, dict[str, jax.Array]]:
    """One gradient step: loss and gradient, learning rate adapted from this minibatch's KL (to ``desired_kl``,
    :func:`adapt_learning_rate`), Adam step.

    The minibatch (after mirroring, when on) is processed in chunks of ``chunk_rows`` rows (which must divide
    it) whose gradients are summed: the same gradient as one pass, with a working set that stays in the CPU
    caches. With ``axis_name`` (inside ``shard_map``) each device holds its share of the minibatch: the
    weights' totals, the gradient and the statistics are summed over the devices, so every device takes the
    same step, the one of the whole minibatch.
    """
    kl_weight = batch.mask
    if config.mirror_augmentation:
        kl_weight = jnp.concatenate([batch.mask, jnp.zeros_like(batch.mask)])
        batch = mirror_batch(batch)
    rows = batch.mask.shape[0]
    chunk_rows = rows if chunk_rows is None else chunk_rows
    if rows % chunk_rows:
        raise ValueError(f"chunk_rows={chunk_rows} does not divide the minibatch's {rows} rows")
    loss_fn = functools.partial(ppo_loss, network=network, config=config,
                                norm=jnp.maximum(psum(jnp.sum(batch.mask), axis_name), 1.0),
                                kl_norm=jnp.maximum(psum(jnp.sum(kl_weight), axis_name), 1.0))
    grad_fn = jax.value_and_grad(lambda p, c: loss_fn(p, c[0], kl_weight=c[1]), has_aux=True)
    chunks = jax.tree.map(lambda x: x.reshape((rows // chunk_rows, chunk_rows) + x.shape[1:]),
                          (batch, kl_weight))

    def accumulate(total, chunk):
        return jax.tree.map(jnp.add, total, grad_fn(params, chunk)), None

    first = grad_fn(params, jax.tree.map(lambda x: x[0], chunks))
    (loss, aux), grads = jax.lax.scan(accumulate, first, jax.tree.map(lambda x: x[1:], chunks))[0]
    (loss, aux), grads = psum(((loss, aux), grads), axis_name)
    learning_rate = adapt_learning_rate(learning_rate, aux["kl"], config, desired_kl)
    updates, opt_state = optimizer.update(grads, opt_state, params)
    params = optax.apply_updates(params, jax.tree.map(lambda u: -learning_rate * u, updates))
    aux = dict(aux, total=loss, grad_norm=optax.tree.norm(grads), samples=psum(jnp.sum(kl_weight), axis_name))
    return params, opt_state, learning_rate, aux


def minibatch_layout(rows: int, chunk_target: int) -> tuple[int, int]:
    """``(rows_padded, chunk_rows)``: at least ``rows`` rows split into equal chunks of at most about
    ``chunk_target`` rows."""
    n_chunks = max(1, -(-rows // chunk_target))
    chunk_rows = -(-rows // n_chunks)
    return n_chunks * chunk_rows, chunk_rows


def update_epoch(key_shuffle: jax.Array, params: Params, opt_state: Any, learning_rate: jax.Array,
                 batch: Batch, *, network: ActorCritic, optimizer: optax.GradientTransformation,
                 config: PPOConfig, minibatch_size: int | None = None, axis_name: str | None = None,
                 desired_kl: jax.Array | float | None = None
                 ) -> tuple[Params, Any, jax.Array, dict[str, jax.Array]]:
    """One pass over the active samples of ``batch`` ``[S, ...]`` in freshly shuffled minibatches
    (``desired_kl``: :func:`update_minibatch`'s).

    Inactive slots are skipped, not just masked: the active samples are put first in a random order and split
    into ``n = max(num_minibatches, ceil(n_active / minibatch_size))`` equal minibatches, each computed on
    ``minibatch_size`` rows (the rows beyond its share get weight 0). ``minibatch_size`` is static; by default
    ``ceil(S / num_minibatches)``, which always gives exactly ``num_minibatches`` steps. The trainer passes the
    expected number of active samples per minibatch (plus a small margin), so that the usual ``n`` is still
    ``num_minibatches`` while about a third less is computed for the default 1-3 player teams.

    With ``axis_name`` every device shuffles and splits its own samples; the devices take the same number of
    steps (the largest ``n`` of any device), each step on the union of their minibatches
    (:func:`update_minibatch`).

    Returns the new ``(params, opt_state, learning_rate)`` and the mean statistics of the minibatch steps
    (``minibatches`` and ``samples``, the summed weight of the minibatches, are totals).
    """
    size = batch.mask.shape[0]
    rows, chunk_rows = minibatch_layout(minibatch_size or -(-size // config.num_minibatches),
                                        config.gradient_chunk)
    active = batch.mask > 0
    order = jnp.argsort(jnp.where(active, jax.random.uniform(key_shuffle, (size,)), 2.0))
    size_total = max(size, rows)
    shuffled = jax.tree.map(lambda x: jnp.take(x, order, axis=0), batch)
    if size_total > size:  # pad with weight-0 rows so that every minibatch slice is in bounds
        shuffled = jax.tree.map(lambda x: jnp.concatenate(
            [x, jnp.zeros((size_total - size,) + x.shape[1:], x.dtype)]), shuffled)
    n_active = jnp.sum(active.astype(jnp.int32))
    n_minibatches = jnp.maximum(config.num_minibatches, -(-n_active // rows))
    if axis_name is not None:
        n_minibatches = jax.lax.pmax(n_minibatches, axis_name)
    share = -(-n_active // n_minibatches)

    def body(carry):
        i, params, opt_state, learning_rate, sums = carry
        first = i * share
        start = jnp.clip(first, 0, size_total - rows)
        minibatch = jax.tree.map(lambda x: jax.lax.dynamic_slice_in_dim(x, start, rows, axis=0), shuffled)
        row = start + jnp.arange(rows)
        mine = ((row >= first) & (row < first + share)).astype(minibatch.mask.dtype)
        minibatch = minibatch.replace(mask=minibatch.mask * mine)
        params, opt_state, learning_rate, aux = update_minibatch(
            params, opt_state, learning_rate, minibatch, network=network, optimizer=optimizer, config=config,
            chunk_rows=chunk_rows, axis_name=axis_name, desired_kl=desired_kl)
        sums = jax.tree.map(jnp.add, sums, aux)
        return i + 1, params, opt_state, learning_rate, sums

    zeros = {k: jnp.zeros((), jnp.float32) for k in _AUX_KEYS}
    _, params, opt_state, learning_rate, sums = jax.lax.while_loop(
        lambda c: c[0] < n_minibatches, body, (jnp.asarray(0, n_active.dtype), params, opt_state,
                                               learning_rate, zeros))
    aux = {k: v if k == "samples" else v / n_minibatches for k, v in sums.items()}
    aux["minibatches"] = n_minibatches.astype(jnp.float32)
    return params, opt_state, learning_rate, aux


_AUX_KEYS = ("surrogate", "value", "entropy", "kl", "clip_fraction", "saturation", "saturated_fraction", "total",
             "grad_norm", "samples")


def make_batch(transitions: Transitions, config: PPOConfig, axis_name: str | None = None) -> Batch:
    """GAE over the rollout, advantage normalisation over the active samples (of every device of
    ``axis_name``), and flattening to samples."""
    done_shape = transitions.terminated.shape + (1,) * (transitions.reward.ndim - transitions.terminated.ndim)
    advantages, returns = compute_gae(
        transitions.reward, transitions.value, transitions.next_value,
        transitions.terminated.reshape(done_shape), transitions.truncated.reshape(done_shape),
        config.gamma, config.gae_lambda)
    weight = transitions.mask.astype(jnp.float32)
    if config.normalize_advantages:
        mean = masked_mean(advantages, weight, axis_name)
        std = jnp.sqrt(masked_mean(jnp.square(advantages - mean), weight, axis_name))
        advantages = (advantages - mean) / (std + 1e-8)
    lead = transitions.mask.ndim
    flat = lambda x: x.reshape((-1,) + x.shape[lead:])
    return Batch(
        actor_obs=jax.tree.map(flat, transitions.actor_obs), critic_obs=jax.tree.map(flat, transitions.critic_obs),
        action=flat(transitions.action), log_prob=flat(transitions.log_prob), alpha=flat(transitions.alpha),
        beta=flat(transitions.beta), value=flat(transitions.value), advantage=flat(advantages * weight),
        returns=flat(returns), mask=flat(weight))


# ---------------------------------------------------------------------------------------------------------
# The training epoch
def init_train_state(key_run: jax.Array, env: Any, env_params: Any, network: ActorCritic, config: PPOConfig,
                     num_envs: int, task: Any, reset_kwargs: dict[str, Any] | None = None,
                     params: Any = None) -> TrainState:
    """Fresh parameters (or the given ``params``), optimizer state, task state and ``num_envs`` games
    (``env.reset(keys, env_params, **reset_kwargs)``), all drawn from ``key_run``."""
    key_init, key_reset, key_next = jax.random.split(key_run, 3)
    env_state, obs = env.reset(jax.random.split(key_reset, num_envs), env_params, **(reset_kwargs or {}))
    if params is None:
        params = network.init(key_init, blue_slots(obs.actor, env.num_agents // 2))
    return TrainState(params=params, opt_state=make_optimizer(config).init(params),
                      learning_rate=jnp.asarray(config.learning_rate, jnp.float32), env_state=env_state, obs=obs,
                      key=key_next, iteration=jnp.asarray(0, jnp.int32), task=task.init_state(params, num_envs))


def train_epoch(state: TrainState, env_params: Any, *, env: Any, network: ActorCritic, task: Any,
                config: PPOConfig, minibatch_sizes: tuple[int | None, ...] = (None,),
                axis_name: str | None = None) -> tuple[TrainState, dict[str, jax.Array]]:
    """One training iteration: rollout, GAE, ``num_epochs`` update epochs, then the task's update. Returns the
    new state and metrics (the rollout's sums, ``loss/*`` means over all minibatch steps, ``train/*`` and the
    task's metrics).

    With ``axis_name`` it runs inside ``shard_map`` (:func:`make_train_epoch` with ``devices > 1``): every
    device plays its share of the games with its own rollout and shuffle keys (the run key folded with the
    device index), and the update sums gradients over the devices, so the parameters stay identical on all;
    the task sees the rollout sums of all devices, so its state stays identical too.

    The games play ``task.env_params(state.task, env_params)``; the learning rate adapts to the KL target
    ``task.desired_kl(state.task, config.desired_kl)``. ``minibatch_sizes``: the static rows per
    minibatch step (:func:`update_epoch`) for each value of ``task.minibatch_choice`` (e.g. one per curriculum
    stage, sized from its team sizes, so that every stage takes ``num_minibatches`` steps per epoch); one
    compiled branch per distinct size, the iteration runs the chosen one."""
    env_params = task.env_params(state.task, env_params)
    optimizer = make_optimizer(config)
    key, key_rollout, key_update = jax.random.split(state.key, 3)
    if axis_name is not None:
        device = jax.lax.axis_index(axis_name)
        key_rollout, key_update = jax.random.fold_in(key_rollout, device), jax.random.fold_in(key_update, device)
    task_state, env_state, obs, transitions, stats = rollout(
        key_rollout, state.params, state.task, state.env_state, state.obs, env_params, env=env, network=network,
        task=task, num_steps=config.num_steps)
    batch = make_batch(transitions, config, axis_name)
    desired_kl = jnp.asarray(task.desired_kl(state.task, config.desired_kl), jnp.float32)

    def epochs(minibatch_size, params, opt_state, learning_rate):
        def epoch(carry, key_shuffle):
            params, opt_state, learning_rate = carry
            params, opt_state, learning_rate, aux = update_epoch(
                key_shuffle, params, opt_state, learning_rate, batch, network=network, optimizer=optimizer,
                config=config, minibatch_size=minibatch_size, axis_name=axis_name, desired_kl=desired_kl)
            return (params, opt_state, learning_rate), aux

        return jax.lax.scan(epoch, (params, opt_state, learning_rate),
                            jax.random.split(key_update, config.num_epochs))

    sizes = tuple(dict.fromkeys(minibatch_sizes))
    carry = (state.params, state.opt_state, state.learning_rate)
    if len(sizes) == 1:
        (params, opt_state, learning_rate), aux = epochs(sizes[0], *carry)
    else:
        branch = jnp.asarray([sizes.index(size) for size in minibatch_sizes], jnp.int32)[
            jnp.clip(task.minibatch_choice(state.task), 0, len(minibatch_sizes) - 1)]
        (params, opt_state, learning_rate), aux = jax.lax.switch(
            branch, [functools.partial(epochs, size) for size in sizes], *carry)
    metrics = psum(dict(stats), axis_name)
    metrics["train/minibatches"] = jnp.sum(aux.pop("minibatches"))
    metrics["train/update_samples"] = jnp.mean(aux.pop("samples"))
    metrics.update({f"loss/{k}": jnp.mean(v) for k, v in aux.items()})
    metrics["train/learning_rate"] = learning_rate
    metrics["train/desired_kl"] = desired_kl
    metrics["train/value_mean"] = masked_mean(transitions.value, transitions.mask.astype(jnp.float32), axis_name)
    task_state, task_metrics = task.update(task_state, metrics, params, env_state, env_params)
    if axis_name is not None:
        task_metrics = jax.lax.pmean(task_metrics, axis_name)
    metrics.update(task_metrics)
    new_state = TrainState(params=params, opt_state=opt_state, learning_rate=learning_rate, env_state=env_state,
                           obs=obs, key=key, iteration=state.iteration + 1, task=task_state)
    return new_state, metrics


@functools.lru_cache(maxsize=16)
def make_train_epoch(env: Any, network: ActorCritic, task: Any, config: PPOConfig,
                     minibatch_sizes: tuple[int | None, ...] = (None,), devices: int = 1):
    """``jit(train_epoch)`` for fixed static parts: ``(state, env_params) -> (state, metrics)`` (cached, so
    equal static parts share one compiled program).

    ``devices > 1``: data-parallel over the first ``devices`` local devices (``jax.shard_map``): the games
    (``state.env_state``, ``state.obs``) are split evenly across them, parameters, optimizer state and keys
    are replicated, and every minibatch step sums the devices' gradients. On a CPU split into one XLA device
    per core (:func:`marladona.parallel.use_host_devices`) this runs the rollout's network and environment,
    and the update's element-wise work, on every core. Each of ``minibatch_sizes`` is a whole minibatch; each
    device computes its share. The result is the same kind of step as on one device, not the same numbers: the
    games of each device draw from their own keys."""
    if devices == 1:
        return jax.jit(functools.partial(train_epoch, env=env, network=network, task=task, config=config,
                                         minibatch_sizes=minibatch_sizes))
    from jax.sharding import NamedSharding, PartitionSpec

    from marladona.parallel import BATCH_AXIS, device_mesh

    local = jax.local_devices()
    if devices > len(local):
        raise ValueError(f"make_train_epoch: devices={devices} but this process has {len(local)} local device(s); "
                         "on a CPU call marladona.parallel.use_host_devices() before JAX's first computation")
    per_device = tuple(None if size is None else -(-size // devices) for size in minibatch_sizes)
    fn = functools.partial(train_epoch, env=env, network=network, task=task, config=config,
                           minibatch_sizes=per_device, axis_name=BATCH_AXIS)
    whole, split = PartitionSpec(), PartitionSpec(BATCH_AXIS)
    task_spec = task.shard_spec(split, whole)  # per-game arrays split with the games, the rest replicated
    state_spec = TrainState(params=whole, opt_state=whole, learning_rate=whole, env_state=split, obs=split,
                            key=whole, iteration=whole, task=task_spec)
    mesh = device_mesh(local[:devices])
    sharded = jax.shard_map(fn, mesh=mesh, in_specs=(state_spec, whole), out_specs=(state_spec, whole),
                            check_vma=False)
    jitted = jax.jit(sharded)
    placed = jax.tree.map(lambda spec: NamedSharding(mesh, spec), state_spec)

    def run(state: TrainState, env_params: Any) -> tuple[TrainState, dict[str, jax.Array]]:
        # A state from one device (a fresh or loaded run) is first moved onto the mesh, as the epoch's own
        # output is, so that one program serves every call (a no-op from the second iteration on).
        return jitted(jax.device_put(state, placed), env_params)

    return run
