"""Run a batch of games on every CPU core: split the host into several XLA devices and shard the batch axis.

XLA runs one CPU computation of this environment on one core (its loops are too small to be split across
threads), so on a CPU a batch of games uses one core however many there are. Splitting the host into ``n`` XLA
devices and running each device's share of the batch with ``jax.shard_map`` uses ``n`` cores; games are
independent, so the result equals the unsharded call (tested). On a GPU there is nothing to gain: use the
functions unsharded.

    import marladona.parallel as par
    par.use_host_devices()                     # before the first JAX computation: one device per core
    step = jax.jit(par.over_devices(env.step, batched=(0, 1, 2)))   # keys, state, actions sharded; params not
    state, obs, reward, terminated, truncated, info = step(keys, state, actions, params)

The batch size must be a multiple of the device count.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence
from typing import Any

import jax
from jax.sharding import Mesh, PartitionSpec

_FLAG = "--xla_force_host_platform_device_count"
BATCH_AXIS = "batch"


def use_host_devices(count: int | None = None) -> int:
    """Make the CPU appear as ``count`` XLA devices (default: the cores this process may run on).

    Must be called before JAX runs its first computation; returns the device count that will be used. Raises
    ``RuntimeError`` when JAX is already initialised with a different count and ``ValueError`` for a count
    below 1. When ``XLA_FLAGS`` already sets the count, that setting wins and is returned."""
    if count is None:
        count = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"use_host_devices: count={count!r} must be an integer >= 1")
    match = re.search(_FLAG + r"=(\d+)", os.environ.get("XLA_FLAGS", ""))
    want = int(match.group(1)) if match else count
    try:
        jax.config.update("jax_num_cpu_devices", want)  # refused once JAX's backends are initialised
    except RuntimeError:
        have = len(jax.local_devices(backend="cpu"))
        if have != want:
            raise RuntimeError(f"use_host_devices({want}) must run before JAX's first computation; JAX is "
                               f"already running with {have} CPU device(s)") from None
        return have
    return want


def device_mesh(devices: Sequence[Any] | None = None) -> Mesh:
    """A one-axis mesh (axis ``"batch"``) over ``devices`` (default: all local devices)."""
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("device_mesh: no devices given")
    return Mesh(devices, (BATCH_AXIS,))


def over_devices(fn: Callable, batched: Sequence[int], mesh: Mesh | None = None) -> Callable:
    """``fn`` with the leading (batch) axis of the positional arguments ``batched`` split across the devices of
    ``mesh``; the other arguments (e.g. ``EnvParams``) are replicated. Every output leaf must have the batch
    axis leading (``SoccerEnv.reset``, ``step`` and ``observe`` qualify). With one device ``fn`` is returned as
    is. Each device gets an equal contiguous share of every batched leaf, so leading sizes must be multiples
    of the device count (``ValueError`` naming the argument, shape and count otherwise)."""
    mesh = device_mesh() if mesh is None else mesh
    n = mesh.devices.size
    if n == 1:
        return fn
    batched = tuple(batched)

    def wrapped(*args):
        for i in batched:
            for leaf in jax.tree.leaves(args[i]):
                if not leaf.ndim or leaf.shape[0] % n:
                    raise ValueError(f"over_devices: argument {i} has a leaf of shape {tuple(leaf.shape)}; its "
                                     f"leading (batch) axis must be a multiple of the {n} devices of the mesh")
        specs = tuple(jax.tree.map(lambda _: PartitionSpec(BATCH_AXIS), a) if i in batched
                      else jax.tree.map(lambda _: PartitionSpec(), a) for i, a in enumerate(args))
        sharded = jax.shard_map(fn, mesh=mesh, in_specs=specs, out_specs=PartitionSpec(BATCH_AXIS),
                                check_vma=False)
        return sharded(*args)

    return wrapped
