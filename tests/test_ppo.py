"""GAE and the PPO loss against hand-computed numbers; the learning-rate rule; minibatch partition, chunked
gradients and masking of the update."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct
from obs_factory import synthetic_obs
from scipy import integrate, stats

from marladona.env.state import AgentObs, Observation
from marladona.policy.distribution import Beta
from marladona.policy.gee import ActorCritic, NetworkConfig
from marladona.train import ppo
from marladona.train.config import PPOConfig

# ---------------------------------------------------------------------------------------------------------
# GAE: one game, three steps, gamma 0.9, lambda 0.8. value[2] = 7 is the value of a freshly reset state, so a
# wrong bootstrap across a reset shows up in the numbers.
R = np.array([1.0, 2.0, 3.0])
V = np.array([0.5, 1.0, 7.0])
V_NEXT = np.array([1.0, 1.5, 2.0])  # V(final_obs): the state each step led to, before any reset


def _gae(terminated, truncated):
    adv, ret = ppo.compute_gae(jnp.asarray(R), jnp.asarray(V), jnp.asarray(V_NEXT),
                               jnp.asarray(terminated), jnp.asarray(truncated), 0.9, 0.8)
    return np.asarray(adv), np.asarray(ret)


def test_gae_without_reset():
    # delta = r + 0.9 V_next - V = [1.4, 2.35, -2.2]; A2 = -2.2, A1 = 2.35 + 0.72 A2, A0 = 1.4 + 0.72 A1
    adv, ret = _gae([False, False, False], [False, False, False])
    np.testing.assert_allclose(adv, [1.95152, 0.766, -2.2], rtol=1e-6)
    np.testing.assert_allclose(ret, adv + V, rtol=1e-6)


def test_gae_termination_does_not_bootstrap():
    # goal at t=1: delta1 = 2 - 1 = 1 (no 0.9 * 1.5), nothing flows back from t=2
    adv, _ = _gae([False, True, False], [False, False, False])
    np.testing.assert_allclose(adv, [2.12, 1.0, -2.2], rtol=1e-6)


def test_gae_truncation_bootstraps_from_final_obs():
    # time limit at t=1: delta1 = 2 + 0.9 * 1.5 - 1 = 2.35 (bootstrapped), nothing flows back from t=2
    adv, _ = _gae([False, False, False], [False, True, False])
    np.testing.assert_allclose(adv, [3.092, 2.35, -2.2], rtol=1e-6)


def test_gae_broadcasts_done_over_agents():
    rew = jnp.stack([jnp.asarray(R), 2 * jnp.asarray(R)], axis=-1)[:, None, :]  # [T, B=1, M=2]
    val = jnp.stack([jnp.asarray(V)] * 2, -1)[:, None, :]
    nxt = jnp.stack([jnp.asarray(V_NEXT)] * 2, -1)[:, None, :]
    term = jnp.asarray([False, True, False])[:, None, None]
    adv, _ = ppo.compute_gae(rew, val, nxt, term, jnp.zeros_like(term), 0.9, 0.8)
    np.testing.assert_allclose(np.asarray(adv[:, 0, 0]), [2.12, 1.0, -2.2], rtol=1e-6)
    assert float(adv[1, 0, 1]) == pytest.approx(4.0 - 1.0)


# ---------------------------------------------------------------------------------------------------------
# PPO loss with a fake network whose outputs are read from the observation, so every number is known.
class FakeNetwork:
    """distribution: Beta(obs["alpha"] * params["a"], obs["beta"]) (its logits are the concentrations, the link is
    the identity); value: obs * params["v"]."""

    def logits(self, params, obs):
        return jnp.concatenate([obs["alpha"] * params["a"], obs["beta"]], -1)

    def beta_from_logits(self, z):
        return Beta(z[..., :1], z[..., 1:])

    def distribution(self, params, obs):
        return self.beta_from_logits(self.logits(params, obs))

    def value(self, params, obs):
        return obs * params["v"]


def _loss_batch():
    alpha = np.array([[2.0], [1.5], [3.0]])
    beta = np.array([[3.0], [1.2], [1.0]])
    action = np.array([[0.2], [-0.4], [0.9]])
    new_logp = np.array([_scipy_beta(a[0], b[0]).logpdf(x[0]) for a, b, x in zip(alpha, beta, action, strict=True)])
    ratio = np.array([1.5, 0.5, 1.0])
    old_alpha, old_beta = np.array([[2.5], [1.5], [3.0]]), np.array([[3.0], [2.0], [1.0]])
    batch = ppo.Batch(
        actor_obs={"alpha": jnp.asarray(alpha), "beta": jnp.asarray(beta)},
        critic_obs=jnp.asarray([2.0, 0.0, 99.0]),  # V = 2, 0 (and garbage for the inactive third sample)
        action=jnp.asarray(action), log_prob=jnp.asarray(new_logp - np.log(ratio)),
        alpha=jnp.asarray(old_alpha), beta=jnp.asarray(old_beta), value=jnp.asarray([1.5, 0.1, -50.0]),
        advantage=jnp.asarray([1.0, 2.0, 100.0]), returns=jnp.asarray([3.0, -1.0, 1e3]),
        mask=jnp.asarray([1.0, 1.0, 0.0]))
    return batch, alpha, beta, old_alpha, old_beta


def _scipy_beta(a, b):
    return stats.beta(a, b, loc=-1.0, scale=2.0)


def test_ppo_loss_hand_computed():
    batch, alpha, beta, old_alpha, old_beta = _loss_batch()
    config = PPOConfig()
    loss, aux = ppo.ppo_loss({"a": jnp.asarray(1.0), "v": jnp.asarray(1.0)}, batch, network=FakeNetwork(),
                             config=config)
    # surrogate: sample 0: ratio 1.5, A=1 -> max(-1.5, -1.2) = -1.2 (clipped); sample 1: ratio 0.5, A=2 ->
    # max(-1.0, -1.6) = -1.0; mean -1.1.
    assert float(aux["surrogate"]) == pytest.approx(-1.1, rel=1e-5)
    # value: sample 0: V=2, V_old=1.5, R=3: max((2-3)^2, (1.7-3)^2) = 1.69; sample 1: V=0, V_old=0.1, R=-1:
    # max(1, (0-(-1))^2) = 1; mean 1.345.
    assert float(aux["value"]) == pytest.approx(1.345, rel=1e-5)
    entropy = np.mean([_scipy_beta(alpha[i, 0], beta[i, 0]).entropy() for i in range(2)])
    assert float(aux["entropy"]) == pytest.approx(entropy, rel=1e-4)
    assert float(loss) == pytest.approx(-1.1 + 1.345 - 0.003 * entropy, rel=1e-5)
    assert float(aux["clip_fraction"]) == pytest.approx(1.0)  # both |ratio - 1| > 0.2
    assert float(aux["saturation"]) == 0.0 and float(aux["saturated_fraction"]) == 0.0  # logits >= 1 > floor

    def kl(i):
        p, q = _scipy_beta(old_alpha[i, 0], old_beta[i, 0]), _scipy_beta(alpha[i, 0], beta[i, 0])
        return integrate.quad(lambda x: p.pdf(x) * (p.logpdf(x) - q.logpdf(x)), -1, 1)[0]

    assert float(aux["kl"]) == pytest.approx(np.mean([kl(0), kl(1)]), rel=1e-4)


def test_ppo_loss_unclipped_value_and_gradient_mask():
    batch, *_ = _loss_batch()
    config = PPOConfig(clip_value_loss=False)
    params = {"a": jnp.asarray(1.0), "v": jnp.asarray(1.0)}
    _, aux = ppo.ppo_loss(params, batch, network=FakeNetwork(), config=config)
    assert float(aux["value"]) == pytest.approx((1.0 + 1.0) / 2, rel=1e-5)
    # The inactive sample (weight 0, huge advantage / return) has no influence on loss or gradient.
    grad = jax.grad(lambda p, b: ppo.ppo_loss(p, b, network=FakeNetwork(), config=config)[0])
    other = batch.replace(advantage=batch.advantage.at[2].set(-1e4), returns=batch.returns.at[2].set(-1e4))
    g1, g2 = grad(params, batch), grad(params, other)
    for k in params:
        assert float(g1[k]) == pytest.approx(float(g2[k]), rel=1e-6)
    assert float(g1["v"]) != 0.0


def test_adaptive_learning_rate_rule():
    c = PPOConfig()
    lr = jnp.asarray(1e-3)
    assert float(ppo.adapt_learning_rate(lr, jnp.asarray(0.03), c)) == pytest.approx(1e-3 / 1.5)
    assert float(ppo.adapt_learning_rate(lr, jnp.asarray(0.001), c)) == pytest.approx(1.5e-3)
    assert float(ppo.adapt_learning_rate(lr, jnp.asarray(0.01), c)) == pytest.approx(1e-3)
    assert float(ppo.adapt_learning_rate(lr, jnp.asarray(0.0), c)) == pytest.approx(1e-3)  # KL 0: unchanged
    # A given target (the task's, traced) replaces the config's: KL 0.01 is above twice 0.003.
    lowered = jax.jit(lambda kl: ppo.adapt_learning_rate(lr, jnp.asarray(0.01), c, kl))
    assert float(lowered(jnp.asarray(0.003))) == pytest.approx(1e-3 / 1.5)
    assert float(lowered(jnp.asarray(0.01))) == pytest.approx(1e-3)
    assert float(ppo.adapt_learning_rate(jnp.asarray(1e-5), jnp.asarray(1.0), c)) == pytest.approx(1e-5)
    assert float(ppo.adapt_learning_rate(jnp.asarray(1e-2), jnp.asarray(1e-4), c)) == pytest.approx(1e-2)
    fixed = PPOConfig(lr_schedule="fixed")
    assert float(ppo.adapt_learning_rate(lr, jnp.asarray(1.0), fixed)) == pytest.approx(1e-3)


# ---------------------------------------------------------------------------------------------------------
# The update on the real network.
def _real_batch(size, p_active=0.6, seed=0):
    net = ActorCritic()
    obs = synthetic_obs(jax.random.PRNGKey(seed), (size,))
    params = net.init(jax.random.PRNGKey(seed + 1), obs)
    dist = net.distribution(params, obs)
    action = dist.sample(jax.random.PRNGKey(seed + 2))
    mask = jax.random.bernoulli(jax.random.PRNGKey(seed + 3), p_active, (size,)).astype(jnp.float32)
    batch = ppo.Batch(actor_obs=obs, critic_obs=obs, action=action, log_prob=dist.log_prob_sum(action),
                      alpha=dist.alpha, beta=dist.beta, value=net.value(params, obs),
                      advantage=jax.random.normal(jax.random.PRNGKey(seed + 4), (size,)) * mask,
                      returns=jax.random.normal(jax.random.PRNGKey(seed + 5), (size,)), mask=mask)
    return net, params, batch


def test_saturation_penalty_brings_back_logits_of_a_flat_beta():
    """Actor logits far below the floor (every Beta flat: alpha = beta = 1, mean action 0) get no gradient from
    the surrogate or the entropy (softplus's slope vanishes there); the saturation penalty gives each logit
    ``-coef`` (below the floor only), which a descent step turns into a rise, and is off with ``saturation_coef`` 0."""
    net, params, batch = _real_batch(64)
    head = params["actor"]["head"]
    flat = {**params, "actor": {**params["actor"], "head": {"kernel": jnp.zeros_like(head["kernel"]),
                                                             "bias": jnp.full_like(head["bias"], -12.0)}}}
    dist = net.distribution(flat, batch.actor_obs)
    np.testing.assert_allclose(np.asarray(dist.mean()), 0.0, atol=1e-5)  # flat: the agent stands still
    batch = batch.replace(alpha=dist.alpha, beta=dist.beta, log_prob=dist.log_prob_sum(batch.action))

    def bias_grad(config):
        grad = jax.grad(lambda p: ppo.ppo_loss(p, batch, network=net, config=config)[0])(flat)
        return np.asarray(grad["actor"]["head"]["bias"])

    config = PPOConfig(saturation_coef=1e-3, logit_floor=-3.0)
    _, aux = ppo.ppo_loss(flat, batch, network=net, config=config)
    assert float(aux["saturation"]) == pytest.approx(10 * 9.0, rel=1e-5)  # 10 logits, each 9 below
    assert float(aux["saturated_fraction"]) == pytest.approx(1.0)
    without = bias_grad(PPOConfig(saturation_coef=0.0, entropy_coef=0.003))
    assert np.abs(without).max() < 1e-4  # dead: the surrogate and the entropy no longer reach the logits
    np.testing.assert_allclose(bias_grad(config), -1e-3, rtol=1e-2)  # the penalty lifts every logit
    np.testing.assert_allclose(bias_grad(dataclasses.replace(config, logit_floor=-13.0)), 0.0, atol=1e-4)
    assert float(ppo.ppo_loss(params, batch, network=net, config=config)[1]["saturation"]) == 0.0  # fresh net


def test_chunked_gradient_equals_single_pass():
    net, params, batch = _real_batch(256)
    config = PPOConfig()
    opt = ppo.make_optimizer(config)
    step = jax.jit(functools.partial(ppo.update_minibatch, network=net, optimizer=opt, config=config),
                   static_argnames=("chunk_rows",))
    one = step(params, opt.init(params), jnp.asarray(1e-3), batch)
    chunked = step(params, opt.init(params), jnp.asarray(1e-3), batch, chunk_rows=64)
    for a, b in zip(jax.tree.leaves(one[0]), jax.tree.leaves(chunked[0]), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-6)  # Adam: step ~ lr
    for k in ("surrogate", "value", "entropy", "kl", "grad_norm"):
        assert float(one[3][k]) == pytest.approx(float(chunked[3][k]), rel=1e-4, abs=1e-7)
    with pytest.raises(ValueError, match="chunk_rows"):
        step(params, opt.init(params), jnp.asarray(1e-3), batch, chunk_rows=100)


@pytest.mark.parametrize("minibatch_size", [None, 40])
def test_update_epoch_uses_every_active_sample_once(minibatch_size):
    net, params, batch = _real_batch(200)
    config = PPOConfig(num_minibatches=4, gradient_chunk=16)
    opt = ppo.make_optimizer(config)
    new_params, _, _, aux = ppo.update_epoch(jax.random.PRNGKey(7), params, opt.init(params), jnp.asarray(1e-3),
                                             batch, network=net, optimizer=opt, config=config,
                                             minibatch_size=minibatch_size)
    n_active = float(jnp.sum(batch.mask))
    assert float(aux["samples"]) == n_active  # the minibatches' weights add up to the active samples
    expected_minibatches = 4 if minibatch_size is None else max(4, int(np.ceil(n_active / minibatch_size)))
    assert float(aux["minibatches"]) == expected_minibatches
    changed = [not np.allclose(a, b) for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(new_params),
                                                     strict=True)]
    assert any(changed)
    # A given KL target reaches every minibatch step's rate rule: far above the KL the rate only grows, far
    # below it the rate only shrinks (to lr_min at most).
    rates = [float(ppo.update_epoch(jax.random.PRNGKey(7), params, opt.init(params), jnp.asarray(1e-3), batch,
                                    network=net, optimizer=opt, config=config, minibatch_size=minibatch_size,
                                    desired_kl=jnp.asarray(kl))[2]) for kl in (1e3, 1e-12)]
    assert rates[0] > 1e-3 > rates[1], rates


def test_inactive_samples_do_not_change_the_update():
    net, params, batch = _real_batch(128)
    config = PPOConfig()
    opt = ppo.make_optimizer(config)
    inactive = batch.mask == 0
    garbage = batch.replace(
        returns=jnp.where(inactive, 1e3, batch.returns), value=jnp.where(inactive, -1e3, batch.value),
        log_prob=jnp.where(inactive, 50.0, batch.log_prob))
    step = functools.partial(ppo.update_minibatch, network=net, optimizer=opt, config=config)
    a = step(params, opt.init(params), jnp.asarray(1e-3), batch)[0]
    b = step(params, opt.init(params), jnp.asarray(1e-3), garbage)[0]
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-8)


def test_mirror_augmentation_doubles_the_batch_and_keeps_kl_on_the_original():
    net, params, batch = _real_batch(64, p_active=1.0)
    mirrored = ppo.mirror_batch(batch)
    assert mirrored.mask.shape[0] == 128
    np.testing.assert_allclose(np.asarray(mirrored.action[64:, 1]), -np.asarray(batch.action[:, 1]))
    np.testing.assert_allclose(np.asarray(mirrored.log_prob[64:]), np.asarray(batch.log_prob))
    config = PPOConfig(mirror_augmentation=True)
    opt = ppo.make_optimizer(config)
    _, _, _, aux = ppo.update_minibatch(params, opt.init(params), jnp.asarray(1e-3), batch, network=net,
                                        optimizer=opt, config=config)
    # Parameters equal the rollout's: the KL over the original half is 0, the mirrored half's is not.
    assert float(aux["kl"]) == pytest.approx(0.0, abs=1e-6)
    assert float(aux["samples"]) == 64.0


def test_make_batch_normalises_over_active_samples_only():
    t, b, m = 4, 3, 2
    key = jax.random.PRNGKey(0)
    mask = jax.random.bernoulli(key, 0.5, (t, b, m)).at[0, 0, 0].set(True)
    obs = synthetic_obs(key, (t, b, m))
    z = jnp.zeros((t, b, m))
    tr = ppo.Transitions(actor_obs=obs, critic_obs=obs, action=jnp.zeros((t, b, m, 5)), log_prob=z,
                         alpha=jnp.ones((t, b, m, 5)), beta=jnp.ones((t, b, m, 5)), value=z, next_value=z,
                         reward=jax.random.normal(key, (t, b, m)) + 5.0 * ~mask,
                         terminated=jnp.zeros((t, b), bool), truncated=jnp.zeros((t, b), bool), mask=mask)
    batch = ppo.make_batch(tr, PPOConfig())
    w = np.asarray(batch.mask)
    adv = np.asarray(batch.advantage)[w > 0]
    assert batch.mask.shape == (t * b * m,) and batch.actor_obs.mates.shape == (t * b * m, 3, 8)
    assert abs(adv.mean()) < 1e-5 and abs(adv.std() - 1.0) < 1e-3
    assert np.all(np.asarray(batch.advantage)[w == 0] == 0.0)


# ---------------------------------------------------------------------------------------------------------
# train_epoch on a tiny environment that is not soccer: PPO sees only the env, the network and the task.
@struct.dataclass
class _TargetState:
    target: jax.Array  # [B] the value the trainee must command
    active: jax.Array  # [B, 2] slot 0 is the trainee, slot 1 an idle opponent


class TargetEnv:
    """One-step games: the trainee observes a target in {-0.5, 0.5} and is rewarded ``-(action - target)^2``."""

    num_agents = 2

    def _obs(self, state: _TargetState) -> Observation:
        b = state.target.shape[0]
        local = jnp.stack([state.target, jnp.ones_like(state.target)], -1)[:, None].repeat(2, axis=1)
        none = jnp.zeros((b, 2, 1, 2))
        agent = AgentObs(local=local, mates=none, mates_mask=jnp.zeros((b, 2, 1), bool), opps=none,
                         opps_mask=jnp.zeros((b, 2, 1), bool))
        return Observation(actor=agent, critic=agent)

    def reset(self, keys, params):
        del params
        target = jax.vmap(lambda k: jnp.where(jax.random.bernoulli(k), 0.5, -0.5))(keys)
        state = _TargetState(target=target, active=jnp.ones((keys.shape[0], 2), bool))
        return state, self._obs(state)

    def step(self, keys, state, actions, params):
        reward = -jnp.square(actions[..., 0] - state.target[:, None])
        done = jnp.ones(state.target.shape, bool)
        next_state, next_obs = self.reset(keys, params)
        info = {"final_obs": self._obs(state).critic}
        return next_state, next_obs, reward, done, jnp.zeros_like(done), info


class CountingTask:
    """No opponent; the task counts its iterations and the games, and picks minibatch size ``iteration % 2``."""

    def init_state(self, params, num_games):
        return jnp.zeros((), jnp.int32)

    def env_params(self, state, env_params):
        return env_params

    def act_opponents(self, state, key, obs, env_params):
        return jnp.zeros(obs.local.shape[:-1] + (1,))

    def observe_step(self, state, key, info, done, mask):
        return state, {"games": jnp.sum(done.astype(jnp.float32))}

    def update(self, state, stats, params, env_state, env_params):
        return state + 1, {"task/iterations": (state + 1).astype(jnp.float32)}

    def minibatch_choice(self, state):
        return state % 2

    def desired_kl(self, state, kl):
        return kl

    def shard_spec(self, split, whole):
        return whole


TARGET_NET = ActorCritic(NetworkConfig(encoder_hidden=(8,), encoder_features=4, mlp_hidden=(32,)), action_size=1)
TARGET_PPO = PPOConfig(num_steps=4, num_epochs=4, num_minibatches=2, learning_rate=3e-3, gradient_chunk=64,
                       entropy_coef=0.0)


def test_train_epoch_learns_a_task_that_is_not_soccer():
    """40 iterations on :class:`TargetEnv`; the task alternates the minibatch rows between 64 (4 steps for the
    256 samples of an iteration) and 128 (the configured 2)."""
    env, task = TargetEnv(), CountingTask()
    epoch = ppo.make_train_epoch(env, TARGET_NET, task, TARGET_PPO, (64, 128))
    state = ppo.init_train_state(jax.random.PRNGKey(0), env, None, TARGET_NET, TARGET_PPO, 64, task)
    rewards, steps = [], []
    for _ in range(40):
        state, metrics = epoch(state, None)
        rewards.append(float(metrics["reward"] / metrics["agent_steps"]))
        steps.append(float(metrics["train/minibatches"]))
    assert int(state.task) == 40 and float(metrics["task/iterations"]) == 40  # the task's state and metrics
    assert float(metrics["games"]) == 64 * 4 and float(metrics["agent_steps"]) == 64 * 4  # one trainee per game
    assert steps[:4] == [4 * 4, 4 * 2, 4 * 4, 4 * 2]
    # A broad Beta around 0 scores about -(0.25 + its variance); the trained policy follows the target.
    assert np.mean(rewards[:3]) < -0.3, rewards[:3]
    assert np.mean(rewards[-3:]) > -0.1, rewards[-3:]
