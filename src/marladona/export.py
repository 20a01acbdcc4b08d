"""ONNX export of the GEE actor: ``marladona export --checkpoint C --out policy.onnx [--beta-params] [--verify]``.

The graph is built node by node with ``onnx.helper`` from the actor's parameters and computes exactly what
:meth:`marladona.policy.gee.ActorCritic.distribution` computes: per entity type, the encoder's first layer as
``W_n n + (W_l l + b)``, ELU hidden layers, the output layer, masked max-pooling over the neighbours (the learned
``empty_code`` where none is present), then the MLP on ``local ++ mate code ++ opponent code``, and
``alpha, beta = softplus(z) + 1``. Its outputs are the deterministic action, the Beta mean
``2 alpha / (alpha + beta) - 1`` (``action [batch, 5]``), and with ``--beta-params`` also ``alpha`` and ``beta``.

Inputs (one row per agent, each in its own team frame): ``local [batch, 18]``, ``mates [batch, num_mates, 4H]``,
``mates_mask [batch, num_mates]`` (bool), ``opps [batch, num_opps, 4H]``, ``opps_mask [batch, num_opps]``. The
batch and both neighbour counts are dynamic axes: the network's parameters do not depend on the number of
neighbours, so one file drives every team size. The observation layout is written into the model's
``metadata_props`` (key ``marladona.observation_layout``, JSON; see :func:`observation_layout`).

Needs the ``onnx`` extra (``pip install 'marladona[onnx]'``: ``onnx``, ``onnxruntime`` for ``--verify``).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import re
import sys
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from marladona._extras import require
from marladona.train.adversary import get_adversary

OPSET = 17
"""ONNX opset of the exported graph (``ReduceMax`` still takes its axes as an attribute there)."""
IR_VERSION = 8
"""ONNX IR version of the file (the one that goes with opset 17, readable by older runtimes)."""
INPUT_NAMES = ("local", "mates", "mates_mask", "opps", "opps_mask")
"""Graph inputs, in the order of :class:`marladona.env.state.AgentObs`'s fields."""

def observation_layout(env_config: Any, env_params: Any) -> dict[str, Any]:
    """The actor observation layout that an exported file expects, as a JSON-ready description: the fields of
    ``local`` with their entries and slices, the neighbour features per history step, frames, normalisation
    constants and masks. Built from the observation layout table (:mod:`marladona.env.layout`)."""
    from marladona.env.layout import (
        ACTION_SIZE,
        LOCAL_LAYOUT,
        LOCAL_SIZE,
        NEIGHBOUR_LAYOUT,
        layout_slices,
    )

    slices = layout_slices(LOCAL_LAYOUT)
    local = [{"name": e.name, "start": slices[e.name].start, "stop": slices[e.name].stop, "meaning": e.meaning,
              "units": e.units} for e in LOCAL_LAYOUT]
    h = env_config.history
    neighbour = {"width": sum(e.width for e in NEIGHBOUR_LAYOUT) * h, "history": h,
                 "entries": [{"h": k, "name": e.name, "width": e.width, "meaning": e.meaning, "units": e.units}
                             for k in range(h) for e in NEIGHBOUR_LAYOUT],
                 "order": "closest first (distance to the observer); h=0 is now, h=k is k control steps ago",
                 "absent": "all zeros, mask False"}
    return {
        "frame": "team frame of the observing agent: own goal at -x, opponent goal at +x; red observes the point "
                 "reflection of the world (positions, sin / cos yaw and linear velocities change sign, yaw rates "
                 "do not); velocities in the world axes of that frame",
        "local": {"width": LOCAL_SIZE, "fields": local},
        "mates": dict(neighbour, who="closest active teammates, self excluded"),
        "opps": dict(neighbour, who="closest active opponents"),
        "mask": "bool, True = neighbour present",
        "num_neighbours_trained": env_config.num_neighbours,
        "normalisation": {"hl": "half field length (m)", "hw": "half field width (m)",
                          "ghw": "half goal width (m)",
                          "ref_half_length": float(env_params.ref_half_length),
                          "ref_half_width": float(env_params.ref_half_width),
                          "count_cap": int(env_params.count_cap)},
        "fields": {"field_lengths": [float(x) for x in env_params.field_lengths],
                   "goal_widths": [float(x) for x in env_params.goal_widths],
                   "field_width": float(env_params.field_width)},
        "action": {"width": ACTION_SIZE, "entries": ["v_x", "v_y", "v_theta", "k_x", "k_y"],
                   "range": [-1.0, 1.0], "frame": "agent body frame (x forward, y left)"},
    }


# --------------------------------------------------------------------------------------------------------------
class _Graph:
    """A small builder: constants become initializers, every op one node with a fresh output name."""

    def __init__(self, onnx: Any):
        self.onnx = onnx
        self.nodes: list[Any] = []
        self.inits: list[Any] = []
        self._count = 0

    def name(self, hint: str) -> str:
        self._count += 1
        return f"{hint}_{self._count}"

    def const(self, hint: str, value: Any, dtype=np.float32) -> str:
        name = self.name(hint)
        self.inits.append(self.onnx.numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    def op(self, op_type: str, *inputs: str, out: str | None = None, **attrs: Any) -> str:
        out = out or self.name(op_type.lower())
        self.nodes.append(self.onnx.helper.make_node(op_type, list(inputs), [out], **attrs))
        return out

    def dense(self, x: str, layer: dict[str, Any], hint: str) -> str:
        y = self.op("MatMul", x, self.const(f"{hint}.kernel", layer["kernel"]))
        return self.op("Add", y, self.const(f"{hint}.bias", layer["bias"])) if "bias" in layer else y


def _numbered(tree: dict[str, Any], prefix: str) -> list[str]:
    keys = [k for k in tree if re.fullmatch(rf"{prefix}_\d+", k)]
    return sorted(keys, key=lambda k: int(k.rsplit("_", 1)[1]))


def _encoder(g: _Graph, p: dict[str, Any], hint: str, neighbours: str, mask: str, local: str) -> str:
    local_part = g.op("Unsqueeze", g.dense(local, p["local_in"], f"{hint}.local_in"), g.const("axis1", [1], np.int64))
    h = g.op("Elu", g.op("Add", g.dense(neighbours, p["neighbour_in"], f"{hint}.neighbour_in"), local_part))
    for layer in _numbered(p, "hidden"):
        h = g.op("Elu", g.dense(h, p[layer], f"{hint}.{layer}"))
    code = g.dense(h, p["out"], f"{hint}.out")
    present = g.op("Unsqueeze", mask, g.const("axis2", [2], np.int64))
    lowest = g.const("float_min", np.finfo(np.float32).min)
    pooled = g.op("ReduceMax", g.op("Where", present, code, lowest), axes=[1], keepdims=0)
    as_float = g.op("Cast", mask, to=g.onnx.TensorProto.FLOAT)
    any_present = g.op("Greater", g.op("ReduceMax", as_float, axes=[1], keepdims=1), g.const("zero", 0.0))
    return g.op("Where", any_present, pooled, g.const(f"{hint}.empty_code", p["empty_code"]))


def build_actor_model(actor_params: dict[str, Any], *, beta_params: bool = False,
                      metadata: dict[str, str] | None = None) -> Any:
    """The ONNX ``ModelProto`` of a GEE actor from its parameters (``params["actor"]``).

    Layer sizes are read from the parameters, so any :class:`~marladona.policy.gee.NetworkConfig` exports."""
    onnx = require("onnx", "onnx", "ONNX export")
    from onnx import TensorProto, helper

    p = _to_numpy(actor_params)
    local_dim = p["mates_encoder"]["local_in"]["kernel"].shape[0]
    feat = p["mates_encoder"]["neighbour_in"]["kernel"].shape[0]
    outputs = p["head"]["kernel"].shape[1]
    if outputs % 2:
        raise ValueError(f"actor head has {outputs} outputs; expected 2 per action (alpha, beta)")
    num_actions = outputs // 2
    g = _Graph(onnx)
    mate_code = _encoder(g, p["mates_encoder"], "mates_encoder", "mates", "mates_mask", "local")
    opp_code = _encoder(g, p["opps_encoder"], "opps_encoder", "opps", "opps_mask", "local")
    x = g.op("Concat", "local", mate_code, opp_code, axis=1)
    for layer in _numbered(p, "mlp"):
        x = g.op("Elu", g.dense(x, p[layer], layer))
    conc = g.op("Add", g.op("Softplus", g.dense(x, p["head"], "head")), g.const("one", 1.0))
    axes = g.const("axis_last", [1], np.int64)
    cut = [g.const(f"at_{i}", [i], np.int64) for i in (0, num_actions, outputs)]
    alpha = g.op("Slice", conc, cut[0], cut[1], axes, out="alpha" if beta_params else None)
    beta = g.op("Slice", conc, cut[1], cut[2], axes, out="beta" if beta_params else None)
    ratio = g.op("Div", g.op("Mul", g.const("two", 2.0), alpha), g.op("Add", alpha, beta))
    g.op("Sub", ratio, g.const("one", 1.0), out="action")

    f32, b8 = TensorProto.FLOAT, TensorProto.BOOL
    inputs = [helper.make_tensor_value_info("local", f32, ["batch", local_dim]),
              helper.make_tensor_value_info("mates", f32, ["batch", "num_mates", feat]),
              helper.make_tensor_value_info("mates_mask", b8, ["batch", "num_mates"]),
              helper.make_tensor_value_info("opps", f32, ["batch", "num_opps", feat]),
              helper.make_tensor_value_info("opps_mask", b8, ["batch", "num_opps"])]
    outs = [helper.make_tensor_value_info("action", f32, ["batch", num_actions])]
    if beta_params:
        outs += [helper.make_tensor_value_info(n, f32, ["batch", num_actions]) for n in ("alpha", "beta")]
    graph = helper.make_graph(g.nodes, "marladona_gee_actor", inputs, outs, g.inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="marladona",
                              doc_string="GEE actor of a marladona team: deterministic action (Beta mean) per agent")
    model.ir_version = IR_VERSION
    from marladona import __version__

    model.producer_version = __version__
    helper.set_model_props(model, dict(metadata or {}))
    onnx.checker.check_model(model)
    return model


def _to_numpy(tree: Any) -> Any:
    if isinstance(tree, dict):
        return {k: _to_numpy(v) for k, v in tree.items()}
    return np.asarray(tree, np.float32)


def model_metadata(config: Any, *, beta_params: bool = False, iteration: int | None = None) -> dict[str, str]:
    """``metadata_props`` of an exported actor: the observation layout, the input / output contract and the
    network and environment settings it was trained with (values are JSON strings)."""
    from marladona.env.layout import LOCAL_SIZE
    from marladona.train.config import config_to_dict

    saved = config_to_dict(config)
    feat = 4 * config.env.history
    outputs = {"action": "[batch, 5] deterministic action in [-1, 1]: the Beta mean 2 alpha / (alpha + beta) - 1"}
    if beta_params:
        outputs.update(alpha="[batch, 5] Beta concentration alpha (>= 1)", beta="[batch, 5] Beta concentration "
                       "beta (>= 1)")
    meta = {
        "marladona.observation_layout": json.dumps(observation_layout(config.env, config.env_params)),
        "marladona.inputs": json.dumps({
            "local": f"[batch, {LOCAL_SIZE}] float32", "mates": f"[batch, num_mates, {feat}] float32",
            "mates_mask": "[batch, num_mates] bool", "opps": f"[batch, num_opps, {feat}] float32",
            "opps_mask": "[batch, num_opps] bool", "batch": "one row per agent, each in its own team frame"}),
        "marladona.outputs": json.dumps(outputs),
        "marladona.network": json.dumps(saved.get("network")),
        "marladona.env_config": json.dumps(saved.get("env")),
    }
    if iteration is not None:
        meta["marladona.iteration"] = str(int(iteration))
    return meta


def export_checkpoint(checkpoint: str | Path, out: str | Path, *, beta_params: bool = False) -> Any:
    """Write the actor of ``checkpoint`` (a checkpoint or run directory) to ``out`` (atomically); returns the
    model."""
    from marladona.train.checkpoint import load_checkpoint, read_meta

    return write_actor_model(load_checkpoint(checkpoint), out, beta_params=beta_params,
                             iteration=read_meta(checkpoint).get("iteration"))


def write_actor_model(ckpt: Any, out: str | Path, *, beta_params: bool = False, iteration: int | None = None) -> Any:
    """Write the actor of a loaded checkpoint (``load_checkpoint``'s result) to ``out`` (atomically); returns the
    model."""
    from marladona.train.checkpoint import atomic_write_bytes

    model = build_actor_model(ckpt.params["actor"], beta_params=beta_params,
                              metadata=model_metadata(ckpt.config, beta_params=beta_params, iteration=iteration))
    atomic_write_bytes(out, model.SerializeToString())
    return model


# --------------------------------------------------------------------------------------------------------------
def sample_observations(env: Any, env_params: Any, *, team_sizes: list[tuple[int, int]], games: int, steps: int,
                        seed: int = 0) -> Any:
    """Real actor observations for checking an export: ``games`` games (team sizes cycled from ``team_sizes``,
    so absent neighbours and inactive slots occur), reset and played ``steps`` steps by the heuristic bot on
    both sides; every slot of every step, flattened to one agent axis (an ``AgentObs`` with leading ``[K]``)."""
    for pair in team_sizes:
        if min(pair) < 1 or max(pair) > env.max_team_size:
            raise ValueError(f"team_sizes entry {pair} is out of range; allowed 1..{env.max_team_size}")
    sizes = jnp.asarray([team_sizes[i % len(team_sizes)] for i in range(games)], jnp.int32)
    # Games that end keep running without a reset: the same observations, and a much smaller program.
    env = type(env)(dataclasses.replace(env.config, auto_reset=False))
    return _play_bot(jax.random.key(seed), sizes, env_params, env=env, steps=steps)


@functools.partial(jax.jit, static_argnames=("env", "steps"))
def _play_bot(key: jax.Array, sizes: jax.Array, env_params: Any, *, env: Any, steps: int) -> Any:
    games = sizes.shape[0]
    k_reset, k_run = jax.random.split(key)
    state, obs = env.reset(jax.random.split(k_reset, games), env_params, team_size=sizes)
    every = jax.tree.map(lambda x: x[None], obs.actor)
    if steps:
        def step(carry, k):
            state, obs = carry
            k_bot, k_env = jax.random.split(k)
            actions = get_adversary("bot")(k_bot, obs.actor, env_params)
            state, obs, *_ = env.step(jax.random.split(k_env, games), state, actions, env_params)
            return (state, obs), obs.actor

        _, seen = jax.lax.scan(step, (state, obs), jax.random.split(k_run, steps))
        every = jax.tree.map(lambda first, rest: jnp.concatenate([first, rest]), every, seen)
    return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[3:]), every)


def onnx_inputs(obs: Any) -> dict[str, np.ndarray]:
    """The graph's input feed from an ``AgentObs`` with one leading agent axis."""
    feed = {name: np.asarray(getattr(obs, name)) for name in INPUT_NAMES}
    for name in INPUT_NAMES:
        feed[name] = feed[name].astype(bool if name.endswith("_mask") else np.float32)
    return feed


@functools.partial(jax.jit, static_argnames=("network",))
def _distribution(network: Any, params: dict[str, Any], obs: Any) -> Any:
    return network.distribution(params, obs)


def compare(model_bytes: bytes, network: Any, params: dict[str, Any], obs: Any) -> dict[str, Any]:
    """Run the exported model with ``onnxruntime`` on ``obs`` (``AgentObs [K, ...]``) and compare every output
    with the JAX policy. Returns ``{"max_abs_diff", "inputs", "outputs", "agents", "absent_neighbours"}``:
    ``max_abs_diff`` of the action, the input shapes, and per output its shape, largest absolute difference and
    largest difference relative to ``max(|JAX value|, 1)`` (the Beta concentrations can be large)."""
    ort = require("onnxruntime", "onnx", "Checking an ONNX export")
    session = ort.InferenceSession(model_bytes, providers=["CPUExecutionProvider"])
    feed = onnx_inputs(obs)
    names = [o.name for o in session.get_outputs()]
    got = dict(zip(names, session.run(names, feed), strict=True))
    dist = _distribution(network, params, obs)
    want = {"action": np.asarray(dist.mean()), "alpha": np.asarray(dist.alpha), "beta": np.asarray(dist.beta)}
    outputs = {}
    for n in names:
        err = np.abs(got[n] - want[n])
        outputs[n] = {"shape": list(got[n].shape), "max_abs_diff": float(err.max()),
                      "max_rel_diff": float(np.max(err / np.maximum(np.abs(want[n]), 1.0)))}
    absent = int((~feed["mates_mask"]).sum() + (~feed["opps_mask"]).sum())
    return {"max_abs_diff": outputs["action"]["max_abs_diff"], "inputs": {k: list(v.shape) for k, v in feed.items()},
            "outputs": outputs, "agents": int(feed["local"].shape[0]), "absent_neighbours": absent}


@dataclasses.dataclass(frozen=True)
class ExportArgs:
    """Export the actor of a trained checkpoint to ONNX (deterministic action, optionally the Beta parameters)."""

    checkpoint: str
    """Checkpoint directory, or a run directory (its newest checkpoint)."""
    out: str = "policy.onnx"
    """Path of the ONNX file to write."""
    beta_params: bool = False
    """Also output the Beta concentrations ``alpha`` and ``beta`` ([batch, 5] each)."""
    verify: bool = False
    """Run onnxruntime on real observations (absent neighbours included) and print one JSON line
    {"max_abs_diff": ..., "inputs": {...}, "outputs": {...}} comparing it with the JAX policy."""
    verify_games: int = 9
    """--verify: games played (team sizes cycle over all blue / red pairs up to the trained maximum)."""
    verify_steps: int = 4
    """--verify: control steps per game after the reset (every step's observations are compared)."""
    seed: int = 0
    """--verify: seed of the games."""

    def __post_init__(self) -> None:
        from marladona.config import check_int

        check_int("ExportArgs.verify_games", self.verify_games, 1, 4096)
        check_int("ExportArgs.verify_steps", self.verify_steps, 0, 10000)


def main(argv: list[str] | None = None) -> int:
    import tyro

    from marladona.train.checkpoint import load_checkpoint, read_meta

    args = tyro.cli(ExportArgs, args=list(sys.argv[1:] if argv is None else argv), prog="marladona export")
    try:
        ckpt = load_checkpoint(args.checkpoint)  # loaded once, for the model and for --verify
        model = write_actor_model(ckpt, args.out, beta_params=args.beta_params,
                                  iteration=read_meta(args.checkpoint).get("iteration"))
    except (FileNotFoundError, ValueError, ImportError) as exc:
        print(f"marladona export: {exc}", file=sys.stderr)
        return 2
    if not args.verify:
        print(f"wrote {args.out}")
        return 0
    from marladona.env.soccer import SoccerEnv

    env = SoccerEnv(ckpt.config.env)
    m = env.max_team_size
    obs = sample_observations(env, ckpt.config.env_params, team_sizes=[(b, r) for b in range(1, m + 1)
                                                                       for r in range(1, m + 1)],
                              games=args.verify_games, steps=args.verify_steps, seed=args.seed)
    print(json.dumps(compare(model.SerializeToString(), ckpt.network(), ckpt.params, obs)))
    return 0
