"""Adapters to the interfaces of other libraries (optional extra ``marladona[adapters]``).

* :mod:`marladona.adapters.pettingzoo`: one game as a PettingZoo ``ParallelEnv`` (``parallel_env(...)``).
* :mod:`marladona.adapters.gymnasium`: the blue team against a scripted adversary as a Gymnasium ``Env`` (one
  game) and ``VectorEnv`` (a batch of games).

Importing :mod:`marladona` imports none of them; each imports its library when it is imported itself.
"""
