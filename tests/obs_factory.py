"""Random observations with the environment's ``AgentObs`` layout, for network and PPO unit tests."""

from __future__ import annotations

import jax

from marladona import AgentObs


def synthetic_obs(key: jax.Array, lead: tuple[int, ...], num_neighbours: int = 3, history: int = 2,
                  p_present: float = 0.7) -> AgentObs:
    """``local [*lead, 18]``, neighbours ``[*lead, N, 4H]`` with random presence; absent neighbours are zeros
    (as the environment writes them)."""
    k = jax.random.split(key, 5)
    feat = 4 * history
    mates_mask = jax.random.bernoulli(k[0], p_present, lead + (num_neighbours,))
    opps_mask = jax.random.bernoulli(k[1], p_present, lead + (num_neighbours,))
    mates = jax.random.uniform(k[2], lead + (num_neighbours, feat), minval=-1, maxval=1) * mates_mask[..., None]
    opps = jax.random.uniform(k[3], lead + (num_neighbours, feat), minval=-1, maxval=1) * opps_mask[..., None]
    local = jax.random.uniform(k[4], lead + (18,), minval=-1, maxval=1)
    return AgentObs(local=local, mates=mates, mates_mask=mates_mask, opps=opps, opps_mask=opps_mask)
