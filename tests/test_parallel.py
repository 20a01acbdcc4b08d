"""marladona.parallel: the batch split over several XLA CPU devices gives the unsharded result."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import jax
import pytest

import marladona
import marladona.parallel as par

SHARDED_SCRIPT = textwrap.dedent("""
    import marladona.parallel as par
    assert par.use_host_devices(2) == 2          # before JAX's first computation
    import jax, numpy as np
    import marladona
    assert jax.local_device_count() == 2
    env = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=2))
    params = env.default_params.replace(field_curriculum=True, ball_curriculum=True, ball_level_min=0)
    keys = jax.random.split(jax.random.key(0), 8)
    reset = jax.jit(par.over_devices(env.reset, batched=(0,)))
    step = jax.jit(par.over_devices(env.step, batched=(0, 1, 2)))
    s_sh, o_sh = reset(keys, params)
    s_1, o_1 = jax.jit(env.reset)(keys, params)
    ending = np.array([0, 5, 6])                  # games on both devices end (auto-reset inside the step)
    end = lambda s: s.replace(time=s.time.at[ending].set(env.max_steps(params) - 1))
    act = jax.random.uniform(jax.random.key(1), (8, 4, 5), minval=-1, maxval=1)
    k2 = jax.random.split(jax.random.key(2), 8)
    out_sh = step(k2, end(s_sh), act, params)
    out_1 = jax.jit(env.step)(k2, end(s_1), act, params)
    assert out_sh[2].sharding.spec[0] == "batch" and len(out_sh[2].sharding.device_set) == 2
    assert np.flatnonzero(np.asarray(out_sh[4])).tolist() == ending.tolist()
    for a, b in zip(jax.tree.leaves((s_sh, o_sh, out_sh)), jax.tree.leaves((s_1, o_1, out_1)), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-6)
    try:
        step(jax.random.split(k2[0], 3), s_1, act, params)
    except ValueError as e:
        assert "multiple of the 2 devices" in str(e), e
    else:
        raise AssertionError("an odd batch was accepted")
    try:
        par.use_host_devices(3)
    except RuntimeError as e:
        assert "before JAX's first computation" in str(e), e
    else:
        raise AssertionError("use_host_devices after initialisation did not raise")
    print("OK")
""")


def test_sharded_reset_and_step_equal_the_unsharded_ones():
    run = subprocess.run([sys.executable, "-c", SHARDED_SCRIPT], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "XLA_FLAGS": "", "JAX_PLATFORMS": "cpu"})
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.strip().endswith("OK")


def test_one_device_mesh_returns_the_function_and_bad_counts_are_named():
    env = marladona.SoccerEnv()
    mesh = par.device_mesh(jax.local_devices()[:1])
    step = env.step
    assert par.over_devices(step, batched=(0, 1, 2), mesh=mesh) is step
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="count="):
            par.use_host_devices(bad)
    with pytest.raises(ValueError, match="no devices"):
        par.device_mesh([])
