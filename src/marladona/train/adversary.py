"""Registry of the scripted adversaries that can drive the red team.

An adversary is a policy (:mod:`marladona.policy.interface`): ``(key, obs, env_params) -> actions
[B, A, ACTION_SIZE]`` over the actor observation of *all* slots (each slot in its own team frame); training and
evaluation use the red rows ``[M, 2M)``. Adding one is one :func:`register_adversary` call.

A name joining registered names with ``+`` (``"bot+formation"``) is their mixture (:func:`mixture`): game ``b``
of the batch plays the ``b % n``-th of the ``n`` names for the whole game, so a team never mixes policies.
"""

from __future__ import annotations

import jax.numpy as jnp

from marladona.policy.bot import bot_policy, formation_policy
from marladona.policy.interface import Policy, static_policy

MIXTURE_SEPARATOR = "+"

ADVERSARIES: dict[str, Policy] = {}
"""Name -> adversary policy."""


def register_adversary(name: str, fn: Policy) -> Policy:
    """Add ``fn`` under ``name`` (names are unique)."""
    if name in ADVERSARIES:
        raise ValueError(f"adversary {name!r} is already registered")
    ADVERSARIES[name] = fn
    return fn


def is_adversary(name: str) -> bool:
    """``name`` is a registered adversary or a ``+``-joined mixture of registered ones."""
    return all(part in ADVERSARIES for part in name.split(MIXTURE_SEPARATOR))


def get_adversary(name: str) -> Policy:
    """The adversary registered under ``name``, or the mixture of the ``+``-joined registered names; the error
    lists the known names."""
    parts = name.split(MIXTURE_SEPARATOR)
    unknown = [part for part in parts if part not in ADVERSARIES]
    if unknown:
        raise ValueError(f"unknown adversary {unknown[0]!r} in {name!r}; known: {sorted(ADVERSARIES)}, or "
                         f"several of them joined with {MIXTURE_SEPARATOR!r}")
    return ADVERSARIES[name] if len(parts) == 1 else mixture(tuple(ADVERSARIES[part] for part in parts))


def mixture(policies: tuple[Policy, ...]) -> Policy:
    """A policy in which game ``b`` of the batch ``[B, A, ...]`` plays ``policies[b % len(policies)]``."""

    def act(key, obs, env_params):
        acts = [policy(key, obs, env_params) for policy in policies]
        which = jnp.arange(acts[0].shape[0]) % len(policies)
        out = acts[0]
        for i, a in enumerate(acts[1:], start=1):
            out = jnp.where((which == i)[:, None, None], a, out)
        return out

    return act


register_adversary("static", static_policy)
register_adversary("bot", bot_policy)
register_adversary("formation", formation_policy)
