"""ONNX export of the GEE actor: onnxruntime against the JAX policy on real observations (absent neighbours
included) for team sizes 1, 3 and 11, the metadata, the CLI and the example that runs without JAX."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import onnx  # the test extra includes the onnx extra: a missing package fails, it does not skip
import onnxruntime as ort
import pytest

from marladona.config import EnvConfig
from marladona.env.soccer import SoccerEnv
from marladona.export import (
    _distribution,
    build_actor_model,
    compare,
    export_checkpoint,
    model_metadata,
    observation_layout,
    sample_observations,
)
from marladona.policy.gee import ActorCritic, NetworkConfig
from marladona.train.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "pretrained" / "3v3"
TOL = 1e-5


@pytest.fixture(scope="module")
def ckpt():
    return load_checkpoint(PRETRAINED)


@pytest.fixture(scope="module")
def exported(ckpt, tmp_path_factory):
    path = tmp_path_factory.mktemp("onnx") / "policy.onnx"
    model = export_checkpoint(PRETRAINED, path, beta_params=True)
    return path, model


def _check(result):
    assert result["max_abs_diff"] <= TOL, result
    for name, out in result["outputs"].items():
        assert out["max_rel_diff"] <= TOL, (name, out)


# One 3v3 environment shape (the checkpoint's) for sizes 1 and 3; 11v11 observes 5 neighbours of each type,
# more than the 3 the checkpoint was trained with: the file has dynamic neighbour axes.
CASES = {
    "1v1": (EnvConfig(max_team_size=3), [(1, 1)]),
    "3v3": (EnvConfig(max_team_size=3), [(3, 3), (3, 2)]),
    "11v11": (EnvConfig(max_team_size=11, num_neighbours=5), [(11, 11), (11, 4), (3, 11)]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_onnx_matches_jax(case, ckpt, exported):
    env_config, sizes = CASES[case]
    obs = sample_observations(SoccerEnv(env_config), ckpt.config.env_params, team_sizes=sizes, games=4, steps=0,
                              seed=1)
    result = compare(exported[0].read_bytes(), ckpt.network(), ckpt.params, obs)
    _check(result)
    n = env_config.num_neighbours
    assert result["inputs"]["mates"][1:] == [n, 4 * env_config.history]
    assert set(result["outputs"]) == {"action", "alpha", "beta"}
    assert result["absent_neighbours"] > 0
    if case == "1v1":  # alone in its team: no teammate is ever present, the learned empty code is used
        assert not np.asarray(obs.mates_mask).any()


def test_random_network_of_other_sizes(ckpt):
    """A randomly initialised network with other layer sizes (three encoder layers, one MLP layer): the graph
    follows the layers found in the parameters."""
    net = ActorCritic(NetworkConfig(encoder_hidden=(24, 12, 6), encoder_features=5, mlp_hidden=(40,)))
    env = SoccerEnv(EnvConfig(max_team_size=3))
    obs = sample_observations(env, ckpt.config.env_params, team_sizes=[(3, 3), (3, 2)], games=4, steps=0, seed=2)
    shapes = jax.eval_shape(net.init, jax.random.key(0), obs)  # traced only: no compilation
    rng = np.random.default_rng(3)
    params = jax.tree.map(lambda s: (rng.normal(size=s.shape) / np.sqrt(s.shape[0])).astype(np.float32), shapes)
    model = build_actor_model(params["actor"])
    result = compare(model.SerializeToString(), net, params, obs)
    _check(result)
    assert set(result["outputs"]) == {"action"}
    action = np.asarray(_distribution(net, params, obs).mean())
    assert float(np.abs(action).max()) > 0.05  # not a trivial output


def test_metadata_and_dynamic_axes(exported, ckpt):
    path, _ = exported
    model = onnx.load(str(path))
    meta = {p.key: p.value for p in model.metadata_props}
    layout = json.loads(meta["marladona.observation_layout"])
    assert layout == observation_layout(ckpt.config.env, ckpt.config.env_params)
    iteration = json.loads((PRETRAINED / "checkpoint.json").read_text())["iteration"]
    assert meta == model_metadata(ckpt.config, beta_params=True, iteration=iteration)
    assert set(json.loads(meta["marladona.outputs"])) == {"action", "alpha", "beta"}
    stops = [(f["start"], f["stop"]) for f in layout["local"]["fields"]]
    assert stops[0][0] == 0 and stops[-1][1] == layout["local"]["width"] == 18
    assert all(a[1] == b[0] for a, b in zip(stops, stops[1:], strict=False))
    mates = layout["mates"]
    assert mates["width"] == 4 * ckpt.config.env.history == sum(e["width"] for e in mates["entries"])
    assert layout["normalisation"]["count_cap"] == ckpt.config.env_params.count_cap
    dims = {i.name: [d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim] for i in model.graph.input}
    assert dims["mates"] == ["batch", "num_mates", 8] and dims["opps_mask"] == ["batch", "num_opps"]
    session = ort.InferenceSession(str(path))
    assert json.loads(session.get_modelmeta().custom_metadata_map["marladona.observation_layout"]) == layout
    # Zero neighbours (an empty axis) act as all-absent ones: the learned empty code.
    rng = np.random.default_rng(0)
    feed = {"local": rng.normal(size=(2, 18)).astype(np.float32), "mates": np.zeros((2, 0, 8), np.float32),
            "mates_mask": np.zeros((2, 0), bool), "opps": rng.normal(size=(2, 4, 8)).astype(np.float32),
            "opps_mask": np.array([[True, False, True, False], [False] * 4])}
    empty = session.run(["action"], feed)[0]
    feed.update(mates=np.ones((2, 3, 8), np.float32), mates_mask=np.zeros((2, 3), bool))
    np.testing.assert_array_equal(session.run(["action"], feed)[0], empty)


def test_cli_export_verify(tmp_path, capsys, monkeypatch):
    from marladona.cli import main
    from marladona.train import checkpoint as ckpt_lib

    loads = []
    real_load = ckpt_lib.load_checkpoint
    monkeypatch.setattr(ckpt_lib, "load_checkpoint", lambda *a, **k: loads.append(a) or real_load(*a, **k))
    out = tmp_path / "team.onnx"
    assert main(["export", "--checkpoint", str(PRETRAINED), "--out", str(out), "--verify", "--verify-games", "4",
                 "--verify-steps", "0"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["max_abs_diff"] <= TOL
    assert line["inputs"]["local"][1] == 18 and list(line["outputs"]) == ["action"]
    assert line["absent_neighbours"] > 0
    assert len(loads) == 1  # the model and the check come from one load
    onnx.checker.check_model(onnx.load(str(out)))
    assert main(["export", "--checkpoint", str(tmp_path / "missing"), "--out", str(out)]) == 2
    assert "neither a checkpoint directory" in capsys.readouterr().err


def test_example_matches_env_and_runs_without_jax(exported, ckpt):
    """The example's hand-built observation is the environment's (noise-free) observation of its scene, and it
    runs with onnxruntime and NumPy alone: in an isolated interpreter, jax is never imported."""
    import runpy

    path, _ = exported
    example = ROOT / "examples" / "onnx_policy.py"
    argv = sys.argv
    try:
        sys.argv = [str(example), str(path)]
        ns = runpy.run_path(str(example), run_name="__main__")
    finally:
        sys.argv = argv
    env = SoccerEnv(ckpt.config.env)
    params = ckpt.config.env_params.replace(noise_pos_actor=0.0, noise_vel_actor=0.0)
    level = len(params.field_lengths) - 1
    state = env.make_state(np.concatenate([ns["blue"], ns["red"]])[None], ns["ball"][None], [[3, 3]],
                           field_level=level, params=params)
    obs = jax.jit(env.observe)(jax.random.split(jax.random.key(0), 1), state, params).actor
    want = np.asarray(_distribution(ckpt.network(), ckpt.params, jax.tree.map(lambda x: x[0, :3], obs)).mean())
    np.testing.assert_allclose(ns["local"], np.asarray(obs.local[0, :3]), atol=1e-6)
    np.testing.assert_allclose(ns["action"], want, atol=TOL)

    code = ("import runpy, sys; sys.argv = sys.argv[1:]; runpy.run_path(sys.argv[0], run_name='__main__'); "
            "assert 'jax' not in sys.modules and 'marladona' not in sys.modules, 'jax imported'")
    env_vars = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = subprocess.run([sys.executable, "-I", "-c", code, str(example), str(path)], capture_output=True,
                         text=True, timeout=120, env=env_vars, cwd=str(ROOT))
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    assert [ln.split(":")[0] for ln in lines] == ["blue_0", "blue_1", "blue_2"]
    printed = np.array([[float(x) for x in re.findall(r"[+-]\d\.\d{3}", ln)] for ln in lines])
    np.testing.assert_allclose(printed, want, atol=6e-4)
