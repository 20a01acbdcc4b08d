"""The outer training loop: run directory, jitted epochs, progress, logs, checkpoints, exact resume.

A run directory holds::

    config.json      the resolved TrainConfig, {"format": N, "config": ...} (see marladona.train.migrations)
    git.json         commit of the code that ran (and git.diff when the tree had changes)
    metrics.jsonl    one JSON object per iteration, namespaced keys (train/, loss/, perf/, reward/<term>, game/,
                     curriculum/, selfplay/)
    tb/              TensorBoard event files (the same scalars)
    checkpoints/iter_<N>/   see marladona.train.checkpoint

SIGINT (Ctrl-C) and SIGTERM (a scheduler's preemption) stop a run at the end of its current iteration: it writes
that iteration's checkpoint and returns as if its iterations were done, so ``--resume`` continues it exactly. A
second Ctrl-C stops at once and loses the unfinished iteration (:class:`StopSignals`).

A run moves to another machine as one packed checkpoint (:func:`pack_run`: the newest checkpoint with its train
state and the run's history beside it, a few MB) from which :func:`restore_run` rebuilds a run directory that
resumes exactly (``marladona train --resume PACKED --run-dir NEW``).

Everything a run carries between iterations lives in the jitted :class:`~marladona.train.ppo.TrainState`, so
resuming from a checkpoint continues the exact same computation.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from marladona.env.soccer import SoccerEnv
from marladona.policy.gee import ActorCritic
from marladona.train import checkpoint as ckpt_lib
from marladona.train import migrations, ppo, selfplay
from marladona.train.adversary import get_adversary
from marladona.train.config import TrainConfig, config_to_dict
from marladona.train.task import SoccerTask

RESUME_MUTABLE = frozenset({"iterations", "checkpoint_every", "keep_checkpoints", "progress"})
"""TrainConfig fields that may differ between a run and its resumption (they do not change the computation)."""

Hook = Callable[[Path, int, Any, dict], None]

WINDOW_ITERATIONS = 20
"""The progress bar's win / draw / loss counts cover the games finished in this many last iterations."""


# ---------------------------------------------------------------------------------------------------------
def git_info() -> dict[str, Any]:
    """Commit and dirtiness of the source tree this package runs from (``None`` values outside git)."""
    src = Path(__file__).resolve().parent

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", *args], cwd=src, capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    diff = git("diff", "HEAD") if commit else None
    return {"commit": commit.strip() if commit else None, "dirty": bool(diff), "diff": diff or ""}


def resolve_config(config: TrainConfig) -> TrainConfig:
    """For ``config.resume``: ``config`` checked against the saved config of that run
    (:func:`merge_resume_config`), else ``config`` as it is."""
    if config.resume is None:
        return config
    return merge_resume_config(load_run_config(config.resume), resolve_devices(config))


def load_run_config(run_dir: str | Path) -> TrainConfig:
    """The saved ``config.json`` of a run directory, read through :mod:`marladona.train.migrations`."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"no config.json in {run_dir} (not a run directory)")
    version, data = migrations.read_config_record(json.loads(path.read_text()), str(path))
    return migrations.config_from_saved(data, version, str(path))


def merge_resume_config(saved: TrainConfig, given: TrainConfig) -> TrainConfig:
    """The config that resumes the run of ``saved`` in the directory ``given.resume``: ``given`` must equal
    ``saved`` except in :data:`RESUME_MUTABLE` (whose values it sets), ``resume`` and ``run_dir`` (unset, the
    run's saved directory or the resumed one); any other difference is a ``ValueError`` naming the field. Start
    from the saved config, ``dataclasses.replace(load_run_config(run), resume=run, iterations=...)``, to
    change only some fields (``marladona train --resume`` does so)."""
    allowed = ", ".join(sorted(RESUME_MUTABLE))
    for field in dataclasses.fields(TrainConfig):
        name = field.name
        if name in RESUME_MUTABLE or name == "resume":
            continue
        mine, theirs = getattr(given, name), getattr(saved, name)
        if mine == theirs or name == "run_dir" and (mine is None or Path(mine) == Path(given.resume)):
            continue
        path, mine, theirs = _first_difference(f"TrainConfig.{name}", mine, theirs)
        raise ValueError(f"--resume {given.resume}: {path}={mine!r} differs from the run's {theirs!r}; only "
                         f"{allowed} may change when resuming")
    return dataclasses.replace(saved, **{k: getattr(given, k) for k in RESUME_MUTABLE}, resume=given.resume,
                               run_dir=given.resume)


def _first_difference(path: str, a: Any, b: Any) -> tuple[str, Any, Any]:
    """The dotted path and values of the first field in which the unequal values ``a`` and ``b`` differ,
    descending into nested config dataclasses of the same type."""
    if dataclasses.is_dataclass(a) and type(a) is type(b):
        for field in dataclasses.fields(a):
            x, y = getattr(a, field.name), getattr(b, field.name)
            if x != y:
                return _first_difference(f"{path}.{field.name}", x, y)
    return path, a, b


def resolve_devices(config: TrainConfig) -> TrainConfig:
    """``config`` with ``devices = 0`` replaced by the number of local devices in use: the largest count up to
    ``len(jax.local_devices())`` that divides ``num_envs``. An explicit count above the local devices is an
    error that says how to get more."""
    have = len(jax.local_devices())
    if config.devices == 0:
        count = max(n for n in range(1, have + 1) if config.num_envs % n == 0)
        return dataclasses.replace(config, devices=count)
    if config.devices > have:
        raise ValueError(f"TrainConfig.devices={config.devices} but this process has {have} local device(s) "
                         f"({jax.default_backend()}); on a CPU, `marladona train` makes one per core, and in "
                         "Python marladona.parallel.use_host_devices(n) must run before JAX's first computation")
    return config


def default_run_dir() -> str:
    return str(Path("runs") / time.strftime("%Y%m%d-%H%M%S"))


# ---------------------------------------------------------------------------------------------------------
class Trainer:
    """Static parts of a run (env, network, adversary, the jitted epoch) built from a :class:`TrainConfig`."""

    def __init__(self, config: TrainConfig):
        self.config = config
        self.env = SoccerEnv(config.env)
        self.env_params = config.env_params
        self.network = ActorCritic(config.network)
        self.task = SoccerTask(get_adversary(config.adversary), config.stages, config.static_share, config.selfplay,
                               self.network, config.initial_stage)
        self.devices = resolve_devices(config).devices
        self.train_epoch = ppo.make_train_epoch(self.env, self.network, self.task, config.ppo,
                                                config.minibatch_sizes, self.devices)

    def init_state(self, policy: Any = None) -> ppo.TrainState:
        """The run's initial state, drawn from ``config.seed`` (``policy``: the parameters to start from instead
        of drawn ones, e.g. :meth:`initial_params`), its self-play buffer filled with
        ``SelfPlayConfig.initial_policies``."""
        state = self._drawn_state(policy)
        actors = [self._checked_params(path, f"SelfPlayConfig.initial_policies[{k}]={path!r}")["actor"]
                  for k, path in enumerate(self.config.selfplay.initial_policies)]
        if not actors:
            return state
        sp = selfplay.fill_buffer(state.task.selfplay, actors)
        # The first games already play the seeded entries (later games draw when they start).
        run_key, draw_key = jax.random.split(state.key)
        sp = selfplay.draw_opponents(sp, draw_key, jnp.ones(sp.opponent.shape, bool))
        return state.replace(key=run_key, task=state.task.replace(selfplay=sp))

    def _drawn_state(self, policy: Any = None) -> ppo.TrainState:
        config, params = self.config, self.env_params

        def level(value, lo, hi):
            return None if value is None else jnp.full((config.num_envs,), jnp.clip(value, lo, hi), jnp.int32)

        reset_kwargs = {
            "field_level": level(config.initial_field_level, params.field_level_min, params.field_level_max),
            "ball_level": level(config.initial_ball_level, params.ball_level_min, params.ball_level_max)}
        return ppo.init_train_state(jax.random.PRNGKey(config.seed), self.env, params, self.network, config.ppo,
                                    config.num_envs, self.task, reset_kwargs, policy)

    def initial_params(self) -> Any:
        """The parameters of ``config.init_from`` (``None`` without it), checked against this run's network:
        a ``ValueError`` names the first parameter whose shape differs (or the network field)."""
        if self.config.init_from is None:
            return None
        return self._checked_params(self.config.init_from, f"TrainConfig.init_from={self.config.init_from!r}")

    def _checked_params(self, path: str, where: str) -> Any:
        """The parameters of the checkpoint at ``path``, checked against this run's network and observation
        shapes: a ``ValueError`` that starts with ``where`` names the first difference."""
        ckpt = ckpt_lib.load_checkpoint(path)
        if ckpt.config.network != self.config.network:
            field, mine, theirs = _first_difference("network", self.config.network, ckpt.config.network)
            raise ValueError(f"{where}: {field}={theirs!r} there, {mine!r} in this run; the networks must be equal")
        fresh = self._param_template
        ckpt_lib.check_like(fresh, ckpt.params, f"{where}: the observation shapes (env.history, "
                            "env.num_neighbours) must match; parameter", dtypes=False)
        return jax.tree.map(lambda ref, x: jnp.asarray(x, ref.dtype), fresh, ckpt.params)

    @functools.cached_property
    def _param_template(self) -> Any:
        """Shapes and dtypes of this run's network parameters (traced once, nothing computed)."""
        return jax.eval_shape(lambda: self._drawn_state().params)

    def state_template(self) -> Any:
        """Shapes and dtypes of the training state (nothing computed)."""
        return jax.eval_shape(self._drawn_state)  # the buffer's contents do not change its shapes


def _scalars(raw: dict[str, Any], seconds: float, control_dt: float) -> dict[str, float]:
    """Namespaced per-iteration scalars from the epoch's sums."""
    m = {k: float(v) for k, v in raw.items() if np.ndim(v) == 0}  # non-scalar stats are not logged
    games, steps = m.pop("games"), m.pop("agent_steps")
    out: dict[str, float] = {}
    out["game/games"] = games
    per_game = lambda x: x / games if games else math.nan
    for name, key in (("win", "wins"), ("draw", "draws"), ("loss", "losses")):
        out[f"game/{key}"] = m.pop(key)
        out[f"game/{name}_rate"] = per_game(out[f"game/{key}"])
    for key in ("goals_for", "goals_against", "ownership", "passes", "ownership_losses", "catches_for",
                "catches_against"):
        out[f"game/{key}"] = per_game(m.pop(key))
    out["game/length_s"] = per_game(m.pop("game_steps") * control_dt)
    out["reward/total"] = m.pop("reward") / max(steps, 1.0)
    for key in [k for k in m if k.startswith("reward/")]:
        out[key] = m.pop(key) / max(steps, 1.0)
    out["train/agent_steps"] = steps
    out.update(m)  # loss/*, train/* and curriculum/*
    out["perf/iteration_s"] = seconds
    out["perf/agent_steps_per_s"] = steps / seconds
    return out


class _Progress:
    """A rich live progress bar on a terminal, else (or with ``--no-progress``) one plain line per iteration."""

    def __init__(self, enabled: bool, start: int, total: int, adversary: str):
        self.enabled = enabled and sys.stdout.isatty()
        self.adversary = adversary
        self.total = total
        self.window: collections.deque = collections.deque(maxlen=WINDOW_ITERATIONS)
        if enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("[bold]train"), BarColumn(), MofNCompleteColumn(),
                                TextColumn("{task.fields[rate]}"), TextColumn("{task.fields[games]}"),
                                TextColumn("ETA"), TimeRemainingColumn())
            self.task = self.bar.add_task("train", total=total, completed=start, rate="", games="")
            self.bar.start()

    def update(self, iteration: int, s: dict[str, float]) -> None:
        self.window.append((s["game/wins"], s["game/draws"], s["game/losses"]))
        w, d, lo = (sum(x) for x in zip(*self.window, strict=True))
        n = w + d + lo
        rate = f"{s['perf/agent_steps_per_s']:,.0f} agent-steps/s"
        pct = lambda x: 100 * x / max(n, 1)
        share = s.get("curriculum/static_share", 0.0)
        buffer = s.get("selfplay/share", 0.0)
        standing = share >= 1.0 or self.adversary == "static"
        parts = [f"{100 * share:.0f} % static"] if share and not standing else []
        parts += [f"{100 * buffer:.0f} % buffer of {s['selfplay/buffer_size']:.0f}"] if buffer else []
        mixed = f" ({', '.join(parts)})" if parts else ""
        red = "standing teams" if standing else self.adversary
        games = (f"W/D/L {pct(w):.0f}/{pct(d):.0f}/{pct(lo):.0f} % of {int(n)} games vs {red}{mixed}  "
                 f"levels field {s['curriculum/field_level']:.1f} ball {s['curriculum/ball_level']:.1f}  "
                 f"stage {s['curriculum/stage']:.0f}")
        if self.enabled:
            self.bar.update(self.task, completed=iteration, rate=rate, games=games)
        else:
            print(f"iteration {iteration}/{self.total}  {rate}  {games}  lr {s['train/learning_rate']:.2e}  "
                  f"reward {s['reward/total']:+.4f}", flush=True)

    def note(self, text: str) -> None:
        """A log line (above the bar when one is shown)."""
        if self.enabled:
            self.bar.console.print(text)
        else:
            print(text, flush=True)

    def close(self) -> None:
        if self.enabled:
            self.bar.stop()


def start_line(config: TrainConfig, run_dir: Path, start: int) -> str:
    """The line a run prints before its first iteration: where it writes, what one iteration is, and that the
    first one waits for XLA to compile the training program."""
    what = f"resuming {run_dir} after iteration {start}" if start else f"training into {run_dir}"
    if start >= config.iterations:
        return f"{what}: nothing to do, iterations={config.iterations} are done"
    platform = jax.devices()[0].platform
    return (f"{what}: iterations {start + 1}-{config.iterations}, each {config.num_envs} games x "
            f"{config.ppo.num_steps} steps then {config.ppo.num_epochs} PPO epochs, on {config.devices} "
            f"{platform} device{'s' if config.devices != 1 else ''}; the first iteration waits for XLA to compile "
            f"the training program (a minute or more on a CPU)")


def trigger_events(iteration: int, scalars: dict[str, float], previous: dict[str, float] | None) -> list[str]:
    """Log lines for the triggers that fired in this iteration (``previous``: the last iteration's scalars)."""
    events = []
    if scalars.get("selfplay/added", 0.0) >= 1.0:
        events.append(f"iteration {iteration}: the current policy joins the self-play buffer "
                      f"({scalars['selfplay/buffer_size']:.0f} entries; average win rate "
                      f"{scalars['selfplay/win_rate']:.2f})")
    if scalars.get("selfplay/dense_removed_now", 0.0) >= 1.0:
        events.append(f"iteration {iteration}: dense rewards removed for the rest of the run")
    if previous is not None and scalars["curriculum/stage"] != previous["curriculum/stage"]:
        why = (" (the stage limit, StageConfig.max_iterations, ended the last stage without its trigger)"
               if previous.get("curriculum/stage_limit", 0.0) >= 1.0 else "")
        events.append(f"iteration {iteration}: curriculum stage {scalars['curriculum/stage']:.0f} begins{why}")
    return events


class StopSignals:
    """While entered, SIGINT and SIGTERM ask the run to stop after its current iteration (``received`` names the
    first). A later SIGINT (Ctrl-C pressed again) at least ``REPEAT_S`` seconds after the first signal restores
    the previous handlers and raises :class:`KeyboardInterrupt` at once; other repeats are ignored, since senders
    such as ``timeout`` deliver SIGTERM twice (to the process and to its group) and escalate with SIGKILL when
    they mean it. Outside the main thread (where Python cannot install handlers) it does nothing, and a signal
    that is ignored stays ignored. The previous handlers come back on exit."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)
    REPEAT_S = 1.0
    """A second SIGINT sooner than this after the first signal is taken for the same request."""

    def __init__(self, enabled: bool = True):
        self.enabled = enabled and threading.current_thread() is threading.main_thread()
        self.received: str | None = None
        self._at = 0.0
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopSignals:
        if self.enabled:  # a signal the process was started to ignore (nohup ... &: SIGINT) stays ignored
            self._previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS
                              if signal.getsignal(s) is not signal.SIG_IGN}
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous = {}

    def _handle(self, signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        if self.received is not None:
            if signum == signal.SIGINT and time.monotonic() - self._at >= self.REPEAT_S:
                self.__exit__()
                raise KeyboardInterrupt(f"{name} again: stopped at once, the unfinished iteration is lost")
            return
        self.received, self._at = name, time.monotonic()
        try:  # os.write to standard error, not print: a handler may interrupt a print in progress
            os.write(2, f"\n{name} received: the run stops after the current iteration and writes its checkpoint; "
                     "press Ctrl-C again to stop at once\n".encode())
        except OSError:
            pass


# ---------------------------------------------------------------------------------------------------------
def _truncate_metrics(path: Path, last_iteration: int) -> None:
    """Drop lines of iterations after ``last_iteration`` (logged after the checkpoint a resume starts from)."""
    if path.is_file():
        ckpt_lib.atomic_write_bytes(path, _jsonl(_lines_up_to(path.read_text(), last_iteration, str(path))))


def train(config: TrainConfig, hooks: Sequence[Hook] = (),
          stop_on_signals: bool = True) -> tuple[ppo.TrainState, Path]:
    """Run (or resume) training as configured; returns the final state and the run directory.

    Each hook is called after every iteration (and its checkpoint) as ``hook(run_dir, iteration, state,
    scalars)``; benchmarks use it for periodic evaluation. With ``stop_on_signals`` (and in the main thread),
    SIGINT and SIGTERM end the run after the current iteration and its hooks, with that iteration's checkpoint
    written (:class:`StopSignals`); the returned state is that iteration's.
    """
    config = resolve_devices(resolve_config(config))
    run_dir = Path(config.run_dir or default_run_dir())
    if config.resume is None and ckpt_lib.list_checkpoints(run_dir):
        raise FileExistsError(f"{run_dir} already holds checkpoints; pass --resume {run_dir} to continue it or "
                              "choose another --run-dir")
    run_dir.mkdir(parents=True, exist_ok=True)
    config = dataclasses.replace(config, run_dir=str(run_dir))
    trainer = Trainer(config)

    if config.resume is not None:
        state, start = ckpt_lib.load_train_state(run_dir, trainer.state_template())
        _truncate_metrics(run_dir / "metrics.jsonl", start)
    else:
        state, start = trainer.init_state(trainer.initial_params()), 0
    ckpt_lib.atomic_write_json(run_dir / "config.json", migrations.config_record(config_to_dict(config)))
    info = git_info()
    ckpt_lib.atomic_write_json(run_dir / "git.json", {"commit": info["commit"], "dirty": info["dirty"]})
    if info["diff"]:
        ckpt_lib.atomic_write_bytes(run_dir / "git.diff", info["diff"].encode())

    from tensorboardX import SummaryWriter

    writer = SummaryWriter(str(run_dir / "tb"), purge_step=start + 1 if start else None)
    control_dt = trainer.env.control_dt(trainer.env_params)
    progress = _Progress(config.progress, start, config.iterations, config.adversary)
    progress.note(start_line(config, run_dir, start))
    previous = None
    try:
        with StopSignals(stop_on_signals) as stop, open(run_dir / "metrics.jsonl", "a") as log:
            for iteration in range(start + 1, config.iterations + 1):
                t0 = time.perf_counter()
                state, raw = trainer.train_epoch(state, trainer.env_params)
                raw = jax.device_get(raw)
                scalars = _scalars(raw, time.perf_counter() - t0, control_dt)
                scalars["train/iteration"] = iteration
                log.write(json.dumps({k: _json_number(v) for k, v in scalars.items()}) + "\n")
                log.flush()
                for key, value in scalars.items():
                    if math.isfinite(value):
                        writer.add_scalar(key, value, iteration)
                progress.update(iteration, scalars)
                for line in trigger_events(iteration, scalars, previous):
                    progress.note(line)
                previous = scalars
                if iteration % config.checkpoint_every == 0 or iteration == config.iterations:
                    save_run_checkpoint(run_dir, config, state, iteration)
                for hook in hooks:
                    hook(run_dir, iteration, state, scalars)
                if stop.received is not None:
                    here = run_dir / ckpt_lib.CHECKPOINT_DIR / ckpt_lib.checkpoint_name(iteration)
                    if not ckpt_lib.is_checkpoint(here):  # unless the schedule or a hook wrote it
                        save_run_checkpoint(run_dir, config, state, iteration)
                    progress.note(f"iteration {iteration}: stopped on {stop.received}, checkpoint written; "
                                  f"continue with --resume {run_dir}")
                    break
    finally:
        progress.close()
        writer.close()
    return state, run_dir


def _json_number(v: float) -> float | None:
    return v if math.isfinite(v) else None


def save_run_checkpoint(run_dir: Path, config: TrainConfig, state: ppo.TrainState, iteration: int) -> Path:
    """Write ``checkpoints/iter_<N>`` and prune old ones beyond ``config.keep_checkpoints``."""
    path = ckpt_lib.save_checkpoint(run_dir / ckpt_lib.CHECKPOINT_DIR / ckpt_lib.checkpoint_name(iteration),
                                    state.params, config, iteration, train_state=state)
    if config.keep_checkpoints:
        import shutil

        for old in ckpt_lib.list_checkpoints(run_dir)[:-config.keep_checkpoints]:
            shutil.rmtree(old, ignore_errors=True)
    return path


def read_metrics(run_dir: str | Path) -> list[dict[str, Any]]:
    """The parsed ``metrics.jsonl`` of a run."""
    path = Path(run_dir) / "metrics.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


CARRIED_METRICS = ("train/iteration", "perf/iteration_s", "perf/agent_steps_per_s", "game/win_rate",
                   "curriculum/stage", "curriculum/field_level", "selfplay/buffer_size", "selfplay/added",
                   "selfplay/dense_removed_now")
"""The ``metrics.jsonl`` keys a packed run carries (:func:`pack_run`): the training clock and the columns of
:func:`marladona.viz.curves.run_curve`."""


def _lines_up_to(text: str, iteration: int, where: str) -> list[dict[str, Any]]:
    """The JSON lines of ``text`` whose ``iteration`` (or ``train/iteration``) is at most ``iteration``."""
    rows = []
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        row = json.loads(line)
        at = row.get("iteration", row.get("train/iteration")) if isinstance(row, dict) else None
        if not isinstance(at, int | float):
            raise ValueError(f"{where}: line {number} has no iteration (an 'iteration' or 'train/iteration' key)")
        if at <= iteration:
            rows.append(row)
    return rows


def _jsonl(rows: list[dict[str, Any]]) -> bytes:
    return "".join(json.dumps(r) + "\n" for r in rows).encode()


def pack_run(run_dir: str | Path, dest: str | Path, logs: Sequence[str] = ()) -> Path:
    """Write the newest checkpoint of ``run_dir``, with its train state, to the checkpoint directory ``dest``,
    the run's history up to its iteration beside it: ``metrics.jsonl`` thinned to :data:`CARRIED_METRICS`, and
    the run directory's JSON-lines files ``logs`` (e.g. a benchmark's evaluations, each line with an
    ``iteration``). ``dest`` loads, plays and evaluates as any checkpoint; :func:`restore_run` makes a run
    directory of it that resumes the run exactly. Written atomically; returns ``dest``."""
    run_dir = Path(run_dir)
    found = ckpt_lib.list_checkpoints(run_dir)
    if not found:
        raise FileNotFoundError(f"pack_run: {run_dir} holds no checkpoints (not a run directory)")
    ckpt = found[-1]
    if not ckpt_lib.has_train_state(ckpt):
        raise FileNotFoundError(f"pack_run: the newest checkpoint {ckpt} holds no train state; it cannot be resumed")
    iteration = int(ckpt_lib.read_meta(ckpt)["iteration"])
    files = {}
    metrics = run_dir / "metrics.jsonl"
    if metrics.is_file():
        rows = _lines_up_to(metrics.read_text(), iteration, str(metrics))
        files["metrics.jsonl"] = _jsonl([{k: m[k] for k in CARRIED_METRICS if k in m} for m in rows])
    for name in logs:
        if (run_dir / name).is_file():
            files[name] = _jsonl(_lines_up_to((run_dir / name).read_text(), iteration, str(run_dir / name)))
    return ckpt_lib.copy_checkpoint(ckpt, dest, files=files)


def restore_run(checkpoint: str | Path, run_dir: str | Path) -> Path:
    """Make ``run_dir`` a run directory that resumes from ``checkpoint`` (one with a train state, e.g. written by
    :func:`pack_run`): ``config.json`` (the checkpoint's config, in ``run_dir``), the checkpoint as
    ``checkpoints/iter_<N>``, and the JSON-lines files beside it (its carried history) with their lines up to
    iteration N. ``run_dir`` must not hold checkpoints or a ``config.json``. Returns ``run_dir``; resume it with
    ``train(dataclasses.replace(load_run_config(run_dir), resume=run_dir, iterations=...))``."""
    checkpoint, run_dir = Path(checkpoint), Path(run_dir)
    if not ckpt_lib.has_train_state(checkpoint):
        raise FileNotFoundError(f"{checkpoint} is not a checkpoint with a train state; it cannot be resumed")
    if ckpt_lib.list_checkpoints(run_dir) or (run_dir / "config.json").exists():
        raise FileExistsError(f"{run_dir} already holds a run; resume it with --resume {run_dir}, or choose "
                              "another --run-dir")
    iteration = int(ckpt_lib.read_meta(checkpoint)["iteration"])
    config = dataclasses.replace(ckpt_lib.read_config(checkpoint), run_dir=str(run_dir), resume=None)
    run_dir.mkdir(parents=True, exist_ok=True)
    for log in sorted(checkpoint.glob("*.jsonl")):
        ckpt_lib.atomic_write_bytes(run_dir / log.name, _jsonl(_lines_up_to(log.read_text(), iteration, str(log))))
    ckpt_lib.copy_checkpoint(checkpoint, run_dir / ckpt_lib.CHECKPOINT_DIR / ckpt_lib.checkpoint_name(iteration),
                             run_dir=str(run_dir))
    ckpt_lib.atomic_write_json(run_dir / "config.json", migrations.config_record(config_to_dict(config)))
    return run_dir
