"""Checkpoints without pickle: msgpack (``flax.serialization``) for arrays, JSON for everything else.

A checkpoint is a directory::

    checkpoint.json      {"format": 3, "iteration": N, "config": <TrainConfig as JSON>}
    policy.msgpack       the network parameters {"actor": ..., "critic": ...}
    train_state.msgpack  (optional) the whole TrainState: parameters, optimizer state, learning rate, games,
                         observations, RNG key, iteration, task state (curriculum stage, self-play buffer,
                         dense-reward switch); what ``--resume`` needs

It is written into a temporary sibling directory and renamed into place, so a crash never leaves a partial
checkpoint behind; ``checkpoint.json`` is written last inside it. A run directory keeps its checkpoints in
``checkpoints/iter_<N>/``. ``format`` is the version of the saved layout; checkpoints of earlier versions
are read through :mod:`marladona.train.migrations`.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np
from flax import serialization

from marladona.train import migrations
from marladona.train.config import TrainConfig, config_to_dict
from marladona.train.migrations import FORMAT_VERSION

CHECKPOINT_DIR = "checkpoints"
_META = "checkpoint.json"
_POLICY = "policy.msgpack"
_STATE = "train_state.msgpack"


def _umasked(mode: int) -> int:
    umask = os.umask(0)
    os.umask(umask)
    return mode & ~umask


_FILE_MODE = _umasked(0o666)
_DIR_MODE = _umasked(0o777)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, _FILE_MODE)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    """JSON version of :func:`atomic_write_bytes` (indented, sorted keys)."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def _to_host(tree: Any) -> Any:
    return jax.tree.map(np.asarray, jax.device_get(tree))


def save_checkpoint(path: str | os.PathLike, params: Any, config: TrainConfig, iteration: int,
                    train_state: Any | None = None, files: dict[str, bytes] | None = None) -> Path:
    """Write a checkpoint directory at ``path`` and return its path; ``files`` (name: contents) are written into
    it with the rest, in the same atomic step.

    An existing checkpoint there is replaced; files of its own that are not the checkpoint's (a README, say) are
    kept, unless ``files`` names them. Any other existing path is refused: a run directory or a folder of other
    files is never deleted."""
    blobs = {_POLICY: serialization.to_bytes(_to_host(params))}
    if train_state is not None:
        blobs[_STATE] = serialization.to_bytes(_to_host(train_state))
    meta = {"format": FORMAT_VERSION, "iteration": int(iteration), "config": config_to_dict(config)}
    return _write_checkpoint(Path(path), blobs, meta, dict(files or {}))


def copy_checkpoint(src: str | os.PathLike, dest: str | os.PathLike, run_dir: str | None = None,
                    files: dict[str, bytes] | None = None) -> Path:
    """Copy the checkpoint ``src`` to ``dest`` as :func:`save_checkpoint` writes one: its parameters and train
    state byte for byte and its format kept (an older one is read through the migrations as before), its config's
    ``run_dir`` set to ``run_dir`` and ``resume`` cleared, ``files`` beside them. Returns ``dest``."""
    src = resolve_checkpoint(src)
    meta = read_meta(src)
    meta["config"] = {**meta["config"], "run_dir": run_dir, "resume": None}
    blobs = {name: (src / name).read_bytes() for name in (_POLICY, _STATE) if (src / name).is_file()}
    return _write_checkpoint(Path(dest), blobs, meta, dict(files or {}))


def _write_checkpoint(path: Path, blobs: dict[str, bytes], meta: dict[str, Any], files: dict[str, bytes]) -> Path:
    for name in files:
        if name in (_POLICY, _STATE, _META) or Path(name).name != name or name.startswith("."):
            raise ValueError(f"save_checkpoint: files may not name {name!r} (a plain file name other than "
                             f"{_POLICY}, {_STATE} and {_META})")
    if path.exists() and not (path.is_dir() and ((path / _META).is_file() or not any(path.iterdir()))):
        raise FileExistsError(f"save_checkpoint: {path} exists and is not a checkpoint directory (no {_META}); "
                              "refusing to replace it: choose another path")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        os.chmod(tmp, _DIR_MODE)
        if path.is_dir():  # the old checkpoint's other files stay with the new one
            for f in path.iterdir():
                if f.name not in (_POLICY, _STATE, _META, *files):
                    (shutil.copytree if f.is_dir() else shutil.copy2)(f, tmp / f.name)
        for name, data in {**files, **blobs}.items():
            (tmp / name).write_bytes(data)
        (tmp / _META).write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")  # last: marks it complete
        for name in (*files, *blobs, _META):
            os.chmod(tmp / name, _FILE_MODE)
            with open(tmp / name, "rb") as fh:
                os.fsync(fh.fileno())
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return path


def checkpoint_name(iteration: int) -> str:
    return f"iter_{iteration:08d}"


def list_checkpoints(run_dir: str | os.PathLike) -> list[Path]:
    """Complete checkpoints of a run, oldest first."""
    root = Path(run_dir) / CHECKPOINT_DIR
    if not root.is_dir():
        return []
    found = [p for p in root.iterdir() if p.is_dir() and p.name.startswith("iter_") and (p / _META).is_file()]
    return sorted(found, key=lambda p: p.name)


def resolve_checkpoint(path: str | os.PathLike) -> Path:
    """A checkpoint directory from a checkpoint directory or a run directory (its newest checkpoint)."""
    path = Path(path)
    if is_checkpoint(path):
        return path
    found = list_checkpoints(path)
    if found:
        return found[-1]
    raise FileNotFoundError(f"{path} is neither a checkpoint directory (no {_META}) nor a run directory with "
                            f"checkpoints in {CHECKPOINT_DIR}/")


def is_checkpoint(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a checkpoint directory (rather than a run directory)."""
    return (Path(path) / _META).is_file()


def has_train_state(path: str | os.PathLike) -> bool:
    """Whether the checkpoint directory ``path`` holds the train state a resume needs."""
    return (Path(path) / _STATE).is_file()


def read_meta(path: str | os.PathLike) -> dict[str, Any]:
    """The parsed ``checkpoint.json`` of a checkpoint (or run) directory."""
    ckpt = resolve_checkpoint(path)
    meta = json.loads((ckpt / _META).read_text())
    migrations.check_format(meta.get("format"), str(ckpt / _META))
    return meta


class Checkpoint(NamedTuple):
    """A loaded checkpoint: unpacks as ``params, config = load_checkpoint(path)``."""

    params: Any
    """Network parameters ``{"actor": ..., "critic": ...}``."""
    config: TrainConfig
    """The run's configuration."""

    @property
    def env_config(self):
        """The static environment shapes the policy was trained with."""
        return self.config.env

    def network(self):
        """The :class:`~marladona.policy.gee.ActorCritic` these parameters belong to."""
        from marladona.policy.gee import ActorCritic

        return ActorCritic(self.config.network)

    def policy(self, key: jax.Array | None, obs: Any, env_params: Any = None) -> jax.Array:
        """Deterministic actions (the Beta means) ``[..., ACTION_SIZE]`` for every agent of ``obs`` (an
        ``AgentObs``, each slot in its own team frame): the common policy signature
        (:mod:`marladona.policy.interface`); ``key`` and ``env_params`` are unused."""
        del key, env_params
        return self.network().deterministic_action(self.params, obs)


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Policy parameters ``{"actor": ..., "critic": ...}`` and the :class:`TrainConfig` of a checkpoint.

    ``path`` is a checkpoint directory or a run directory (then its newest checkpoint is used).
    """
    ckpt = resolve_checkpoint(path)
    params = serialization.msgpack_restore((ckpt / _POLICY).read_bytes())
    params = jax.tree.map(jax.numpy.asarray, params)
    return Checkpoint(params, read_config(ckpt))


def read_config(path: str | os.PathLike) -> TrainConfig:
    """The :class:`TrainConfig` of a checkpoint (or run) directory, read without JAX: a process may still choose
    its devices after it (``marladona.parallel.use_host_devices``)."""
    ckpt = resolve_checkpoint(path)
    meta = read_meta(ckpt)
    return migrations.config_from_saved(meta["config"], meta["format"], str(ckpt / _META))


def load_train_state(path: str | os.PathLike, template: Any) -> tuple[Any, int]:
    """Restore the full training state saved in a checkpoint into the structure of ``template`` (e.g. from
    ``jax.eval_shape``); returns ``(state, iteration)``."""
    ckpt = resolve_checkpoint(path)
    meta = read_meta(ckpt)
    if not has_train_state(ckpt):
        raise FileNotFoundError(f"{ckpt} holds only policy parameters (no {_STATE}); it cannot be resumed")
    host_template = jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), template)
    saved = serialization.msgpack_restore((ckpt / _STATE).read_bytes())
    if isinstance(saved, dict):
        saved = migrations.upgrade_state(saved, meta["format"], serialization.to_state_dict(host_template))
    state = serialization.from_state_dict(host_template, saved)
    check_like(host_template, state, f"{ckpt / _STATE} does not match this configuration:")
    return jax.tree.map(jax.numpy.asarray, state), int(meta["iteration"])


def check_like(template: Any, tree: Any, where: str, *, dtypes: bool = True) -> None:
    """A ``ValueError`` starting with ``where`` unless ``tree`` has the leaves of ``template`` (by key path) with
    their shapes (and dtypes): it names the first leaf that is missing, extra or different."""
    want = dict(jax.tree_util.tree_flatten_with_path(template)[0])
    got = dict(jax.tree_util.tree_flatten_with_path(tree)[0])
    describe = lambda x: "absent" if x is None else f"{np.shape(x)} {np.asarray(x).dtype if dtypes else ''}".strip()
    for path in sorted(set(want) | set(got), key=str):
        a, b = want.get(path), got.get(path)
        if a is None or b is None or np.shape(a) != np.shape(b) or dtypes and np.asarray(b).dtype != a.dtype:
            raise ValueError(f"{where} {jax.tree_util.keystr(path)} is {describe(b)} there, {describe(a)} "
                             "in this run")
