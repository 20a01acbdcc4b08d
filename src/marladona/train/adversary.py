"""Registry of the scripted adversaries that can drive the red team.

An adversary is a policy (:mod:`marladona.policy.interface`): ``(key, obs, env_params) -> actions
[B, A, ACTION_SIZE]`` over the actor observation of *all* slots (each slot in its own team frame); training and
evaluation use the red rows ``[M, 2M)``. Adding one is one :func:`register_adversary` call.
"""

from __future__ import annotations

from marladona.policy.bot import bot_policy
from marladona.policy.interface import Policy, static_policy

ADVERSARIES: dict[str, Policy] = {}
"""Name -> adversary policy."""


def register_adversary(name: str, fn: Policy) -> Policy:
    """Add ``fn`` under ``name`` (names are unique)."""
    if name in ADVERSARIES:
        raise ValueError(f"adversary {name!r} is already registered")
    ADVERSARIES[name] = fn
    return fn


def get_adversary(name: str) -> Policy:
    """The adversary registered under ``name``; the error lists the known names."""
    try:
        return ADVERSARIES[name]
    except KeyError:
        raise ValueError(f"unknown adversary {name!r}; known: {sorted(ADVERSARIES)}") from None


register_adversary("static", static_policy)
register_adversary("bot", bot_policy)
