"""GEE actor-critic: shapes, permutation invariance, mask handling, the exact expanded-observation layer."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from obs_factory import synthetic_obs as make_obs

from marladona.policy.gee import ActorCritic, NetworkConfig


def _net_and_params(n=3):
    net = ActorCritic()
    params = net.init(jax.random.PRNGKey(0), make_obs(jax.random.PRNGKey(1), (2, 3), num_neighbours=n))
    return net, params


def test_layer_shapes_match_the_paper():
    _, params = _net_and_params()
    enc = params["actor"]["mates_encoder"]
    # 8 neighbour values ++ 18 local values -> 64 -> 32 -> 16 (first layer split into its two blocks).
    assert enc["neighbour_in"]["kernel"].shape == (8, 64)
    assert enc["local_in"]["kernel"].shape == (18, 64)
    assert enc["hidden_1"]["kernel"].shape == (64, 32)
    assert enc["out"]["kernel"].shape == (32, 16)
    assert params["actor"]["mlp_0"]["kernel"].shape == (18 + 16 + 16, 128)
    assert params["actor"]["head"]["kernel"].shape == (128, 10)
    assert params["critic"]["head"]["kernel"].shape == (128, 1)
    assert set(params["critic"]) == set(params["actor"])  # same architecture, separate weights


def test_outputs_shapes_and_concentrations():
    net, params = _net_and_params()
    obs = make_obs(jax.random.PRNGKey(2), (4, 3))
    dist = net.distribution(params, obs)
    assert dist.alpha.shape == (4, 3, 5) and dist.beta.shape == (4, 3, 5)
    assert float(jnp.min(dist.alpha)) >= 1.0 and float(jnp.min(dist.beta)) >= 1.0
    assert net.value(params, obs).shape == (4, 3)
    action, logp = net.act(params, obs, jax.random.PRNGKey(3))
    assert action.shape == (4, 3, 5) and logp.shape == (4, 3)
    assert float(jnp.max(jnp.abs(action))) <= 1.0
    np.testing.assert_allclose(np.asarray(logp), np.asarray(dist.log_prob_sum(action)), rtol=1e-6)


def _perturb_params(params, key):
    leaves, tree = jax.tree.flatten(params)
    keys = jax.random.split(key, len(leaves))
    return jax.tree.unflatten(tree, [
        x + 0.3 * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys, strict=True)])


def test_permutation_invariance():
    net, params = _net_and_params()
    params = _perturb_params(params, jax.random.PRNGKey(9))  # a generic, non-symmetric network
    obs = make_obs(jax.random.PRNGKey(4), (16,), num_neighbours=5)
    perm_m, perm_o = np.array([3, 0, 4, 1, 2]), np.array([1, 4, 2, 0, 3])
    shuffled = obs.replace(mates=obs.mates[:, perm_m], mates_mask=obs.mates_mask[:, perm_m],
                           opps=obs.opps[:, perm_o], opps_mask=obs.opps_mask[:, perm_o])
    for fn in (lambda o: net.distribution(params, o).alpha, lambda o: net.value(params, o)):
        np.testing.assert_allclose(np.asarray(fn(obs)), np.asarray(fn(shuffled)), rtol=1e-5, atol=1e-6)
    # ... but it is not blind to which entity type a neighbour belongs to.
    swapped = obs.replace(mates=obs.opps, mates_mask=obs.opps_mask, opps=obs.mates, opps_mask=obs.mates_mask)
    assert not np.allclose(np.asarray(net.value(params, obs)), np.asarray(net.value(params, swapped)))


def test_masked_neighbours_are_ignored_and_slot_count_does_not_matter():
    net, params = _net_and_params()
    params = _perturb_params(params, jax.random.PRNGKey(8))
    obs = make_obs(jax.random.PRNGKey(5), (32,), num_neighbours=3)
    # Garbage (even huge values) in absent slots changes nothing.
    noisy = obs.replace(mates=jnp.where(obs.mates_mask[..., None], obs.mates, 1e6),
                        opps=jnp.where(obs.opps_mask[..., None], obs.opps, -1e6))
    # Two extra absent slots: the same agents with N = 5 slots.
    pad = lambda x, v: jnp.concatenate([x, jnp.full(x.shape[:1] + (2,) + x.shape[2:], v, x.dtype)], axis=1)
    wider = obs.replace(mates=pad(obs.mates, 0.0), mates_mask=pad(obs.mates_mask, False),
                        opps=pad(obs.opps, 0.0), opps_mask=pad(obs.opps_mask, False))
    ref = np.asarray(net.distribution(params, obs).alpha)
    for other in (noisy, wider):
        got = np.asarray(net.distribution(params, other).alpha)
        np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-6)
    # A present neighbour does change the output.
    moved = obs.replace(opps=obs.opps + 0.5 * obs.opps_mask[..., None])
    assert not np.allclose(np.asarray(net.distribution(params, moved).alpha), ref)


def test_no_neighbours_gives_finite_outputs_and_gradients():
    net, params = _net_and_params()
    obs = make_obs(jax.random.PRNGKey(6), (8,), p_present=0.0)
    assert not bool(jnp.any(obs.mates_mask)) and not bool(jnp.any(obs.opps_mask))

    def loss(p):
        d = net.distribution(p, obs)
        return jnp.sum(d.alpha) + jnp.sum(d.beta) + jnp.sum(net.value(p, obs))

    grads = jax.grad(loss)(params)
    assert all(bool(jnp.all(jnp.isfinite(g))) for g in jax.tree.leaves(grads))
    # The learned empty code receives the gradient instead of the (absent) neighbours.
    assert float(jnp.max(jnp.abs(grads["actor"]["opps_encoder"]["empty_code"]))) > 0
    assert float(jnp.max(jnp.abs(grads["actor"]["opps_encoder"]["neighbour_in"]["kernel"]))) == 0


def test_split_first_layer_equals_dense_on_the_expanded_observation():
    net, params = _net_and_params()
    params = _perturb_params(params, jax.random.PRNGKey(7))
    obs = make_obs(jax.random.PRNGKey(10), (5,), p_present=1.0)
    enc = params["critic"]["mates_encoder"]
    w = jnp.concatenate([enc["neighbour_in"]["kernel"], enc["local_in"]["kernel"]], axis=0)  # [26, 64]
    expanded = jnp.concatenate([obs.mates, jnp.broadcast_to(obs.local[:, None], (5, 3, 18))], axis=-1)
    h = jax.nn.elu(expanded @ w + enc["local_in"]["bias"])
    h = jax.nn.elu(h @ enc["hidden_1"]["kernel"] + enc["hidden_1"]["bias"])
    mate_code = jnp.max(h @ enc["out"]["kernel"] + enc["out"]["bias"], axis=1)
    from marladona.policy.gee import EntityEncoder
    got = EntityEncoder((64, 32), 16).apply({"params": enc}, obs.mates, obs.mates_mask, obs.local)
    np.testing.assert_allclose(np.asarray(got), np.asarray(mate_code), rtol=1e-5, atol=1e-5)


def test_initial_policy_is_broad_and_centred():
    net, params = _net_and_params()
    dist = net.distribution(params, make_obs(jax.random.PRNGKey(11), (64,)))
    assert float(jnp.max(jnp.abs(dist.mean()))) < 0.05
    # softplus(0) + 1 = 1.693...: close to it for every action
    np.testing.assert_allclose(np.asarray(dist.alpha), 1.0 + np.log(2.0), atol=0.05)


def test_config_validation_names_the_field():
    import pytest

    with pytest.raises(ValueError, match="NetworkConfig.encoder_features"):
        NetworkConfig(encoder_features=0)
    with pytest.raises(ValueError, match="NetworkConfig.encoder_hidden"):
        NetworkConfig(encoder_hidden=())
