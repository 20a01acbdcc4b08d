"""Time to skill: train the default 3v3 configuration against the bot from scratch and log the win rate against
wall time.

Every ``--eval-every`` iterations the current policy plays ``--eval-games`` deterministic 3v3 games against the
bot (or ``--eval-opponent``, e.g. ``formation``) on the full-size field (the highest field level); the result
is appended to ``<run-dir>/time_to_skill.jsonl`` together with the training wall time so far (the sum of the
iterations' times, evaluations excluded). The run is an ordinary training run (checkpoints, metrics,
TensorBoard), so it can be resumed with ``--resume``. At the end (or with ``--export-only``) the checkpoint with
the best evaluation is exported, policy only, to ``--export`` (default ``pretrained/3v3``). With
``--helios-every N`` the checkpoint of every N-th iteration also plays HELIOS through ``bench/helios_eval.py``
(``--helios-args``), logged to ``<run-dir>/helios.jsonl``. Ctrl-C or SIGTERM (``kill PID``) ends the run after
its current iteration with that iteration's checkpoint, and the export (and ``--pack``) still follow.

    nohup python bench/time_to_skill.py --run-dir runs/time_to_skill --hours 2 > runs/time_to_skill.log &
    python bench/time_to_skill.py --resume runs/time_to_skill --hours 3      # continue it
    python bench/time_to_skill.py --export-only runs/time_to_skill           # export the best so far
    python bench/time_to_skill.py --export-only runs/a --pack packed/a       # pack it to move it elsewhere
    python bench/time_to_skill.py --resume packed/a --run-dir runs/a --hours 4   # and continue it there
    python bench/time_to_skill.py --plot runs/a runs/b --plot-out curves.png # draw runs' curves
    python bench/time_to_skill.py --run-dir runs/long --hours 3 --helios-every 250   # and play HELIOS

The last line is JSON: ``{"best_win_rate": ..., "best_at_train_s": ..., "reached_80_at_train_s": ..., ...}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

import marladona.parallel as par
from marladona.env.params import TEAM_CHOICES
from marladona.evaluate.games import evaluate_policy
from marladona.sim2d.bridge import Scales
from marladona.train import checkpoint as ckpt_lib
from marladona.train.config import StageConfig, TrainConfig
from marladona.train.runner import (
    load_run_config,
    pack_run,
    read_metrics,
    restore_run,
    save_run_checkpoint,
    train,
)
from marladona.viz.curves import (
    EVALUATIONS,
    HELIOS_LOG,
    RUN_LOGS,
    curve_figure,
    curve_summary,
    read_evaluations,
    run_curve,
)


class _StopAfter(Exception):
    """Raised by the hook to end the run once the wall-time budget is used."""


HELIOS_BENCH = Path(__file__).with_name("helios_eval.py")
HELIOS_ARGS = "--lineup 1 7 11 --modes matched --games 5"


def _helios_bench():
    """``bench/helios_eval.py`` as a module (the benchmarks are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location("helios_eval", HELIOS_BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def helios_row(run_dir: Path, iteration: int, train_s: float, helios_args: str, timeout_s: float = 3600.0) -> dict:
    """Play the checkpoint of ``iteration`` against HELIOS with ``bench/helios_eval.py`` and its ``helios_args``,
    append the result to ``<run_dir>/helios.jsonl`` and return it. A failed benchmark gives a row with ``error``
    (its exit code and the end of its output) and the run goes on."""
    ckpt = run_dir / ckpt_lib.CHECKPOINT_DIR / ckpt_lib.checkpoint_name(iteration)
    cmd = [sys.executable, str(HELIOS_BENCH), "--checkpoint", str(ckpt), *shlex.split(helios_args)]
    t0 = time.perf_counter()
    row: dict = {"iteration": iteration, "train_s": round(train_s, 1), "args": helios_args}
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
        if out.returncode or not lines:
            row["error"] = f"exit code {out.returncode}: {(out.stderr or out.stdout).strip()[-300:]}"
        else:
            summary = json.loads(lines[-1])
            row["modes"] = {m: {k: v for k, v in r.items() if k != "scenarios"} for m, r in summary["modes"].items()}
    except subprocess.TimeoutExpired:
        row["error"] = f"timed out after {timeout_s:g} s"
    row["wall_s"] = round(time.perf_counter() - t0, 1)
    row["time"] = time.strftime("%Y-%m-%d %H:%M:%S")
    with open(run_dir / HELIOS_LOG, "a") as f:
        f.write(json.dumps(row) + "\n")
    if "error" in row:
        print(f"[time-to-skill] iteration {iteration}: the HELIOS games failed ({row['error']})", flush=True)
    for mode, r in row.get("modes", {}).items():
        print(f"[time-to-skill] iteration {iteration}, {train_s / 60:.1f} min of training: vs HELIOS ({mode}) "
              f"W/D/L {r['win']:.1f}/{r['draw']:.1f}/{r['loss']:.1f} % of {r['games']} games", flush=True)
    return row


def make_hook(eval_every: int, eval_games: int, budget_s: float, opponent: str = "bot", helios_every: int = 0,
              helios_args: str = HELIOS_ARGS):
    """Evaluate against ``opponent`` every ``eval_every`` iterations and stop once ``budget_s`` seconds of training
    have run; every ``helios_every`` iterations (a multiple of ``eval_every``; 0: never) also play HELIOS
    (:func:`helios_row`)."""

    train_s = None  # the run's training seconds so far: read once from metrics.jsonl, then summed per iteration

    def hook(run_dir: Path, iteration: int, state, scalars: dict) -> None:
        nonlocal train_s
        if train_s is None:  # the runner has written this iteration's line before calling the hooks
            train_s = sum(m["perf/iteration_s"] for m in read_metrics(run_dir))
        else:
            train_s += scalars["perf/iteration_s"]
        stop = train_s >= budget_s
        if iteration % eval_every and not stop:
            return
        config = _saved_config(run_dir)
        result = evaluate_policy(state.params, config, opponent=opponent, games=eval_games, seed=12345)
        row = {"iteration": iteration, "train_s": round(train_s, 1), "opponent": opponent,
               "win_rate": result["win_rate"],
               "win": result["win"], "draw": result["draw"], "loss": result["loss"],
               "goals_for": result["goals_for"], "goals_against": result["goals_against"],
               "train_win_rate": scalars.get("game/win_rate"), "stage": scalars.get("curriculum/stage"),
               "time": time.strftime("%Y-%m-%d %H:%M:%S")}
        with open(run_dir / EVALUATIONS, "a") as f:
            f.write(json.dumps(row) + "\n")
        print(f"[time-to-skill] iteration {iteration}, {train_s / 60:.1f} min of training: "
              f"{100 * result['win_rate']:.1f} % wins vs {opponent} (W/D/L {result['win']}/{result['draw']}/"
              f"{result['loss']})", flush=True)
        if iteration % config.checkpoint_every:  # the runner did not checkpoint this one
            save_run_checkpoint(run_dir, config, state, iteration)
        if helios_every and iteration % helios_every == 0:
            helios_row(run_dir, iteration, train_s, helios_args)
        if stop:
            raise _StopAfter

    return hook


def _saved_config(run_dir: Path) -> TrainConfig:
    return load_run_config(run_dir)


def _rank(row: dict) -> tuple:
    """Order of evaluations: more wins, then fewer losses, then later."""
    return row["win_rate"], -row["loss"], row["iteration"]


def export_best(run_dir: Path, export: Path) -> dict:
    """Export the best evaluated checkpoint still on disk (policy only) and return the curve summary."""
    curve = read_evaluations(run_dir)
    on_disk = {int(p.name.split("_")[1]): p for p in ckpt_lib.list_checkpoints(run_dir)}
    candidates = [row for row in curve if row["iteration"] in on_disk]
    summary: dict = {"evaluations": len(curve)}
    metrics = read_metrics(run_dir) if (run_dir / "metrics.jsonl").is_file() else []
    if metrics:  # how fast the host trained: the curve's minutes mean little without it
        rates = sorted(m["perf/agent_steps_per_s"] for m in metrics)
        summary.update(iterations=len(metrics), median_agent_steps_per_s=round(rates[len(rates) // 2], 1),
                       devices=load_run_config(run_dir).devices)
    if curve:
        best = max(curve, key=_rank)
        summary.update(best_win_rate=best["win_rate"], best_at_train_s=best["train_s"],
                       best_iteration=best["iteration"])
        reached = [r for r in curve if r["win_rate"] >= 0.8]
        summary["reached_80_at_train_s"] = reached[0]["train_s"] if reached else None
        summary["final_win_rate"] = curve[-1]["win_rate"]
    if candidates:
        pick = max(candidates, key=_rank)
        params, config = ckpt_lib.load_checkpoint(on_disk[pick["iteration"]])
        ckpt_lib.save_checkpoint(export, params, dataclasses.replace(config, run_dir=None, resume=None),
                                 pick["iteration"])
        summary.update(exported=str(export), exported_iteration=pick["iteration"],
                       exported_win_rate=pick["win_rate"])
    return summary


def finish(run_dir: Path, export: Path, pack: str | None) -> dict:
    """:func:`export_best`, and with ``pack`` the run packed there (``packed``: its path)."""
    summary = export_best(run_dir, export)
    if pack:
        summary["packed"] = str(pack_run(run_dir, pack, logs=RUN_LOGS))
    return summary


def _kl_target(text: str) -> float | None:
    """``--sparse-desired-kl``'s value: a positive number, or 'none'."""
    if text.lower() == "none":
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a KL target > 0 or 'none'")
    return value


def plot(run_dirs: list[str], out: list[str], target: float = 0.8) -> None:
    """Draw the runs' evaluation curves (``marladona.viz.curves``) and print each run's summary as JSON."""
    curves = [run_curve(d) for d in run_dirs]
    written = curve_figure(curves, out, target=target)
    summaries = [curve_summary(c, target) for c in curves]
    for s in summaries:
        print(json.dumps(s))
    print(json.dumps({"figure": written, "target": target, "runs": len(curves),
                      "reached_target": sum(s["reached_target_at_min"] is not None for s in summaries)}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run-dir", default="runs/time_to_skill")
    ap.add_argument("--resume", default=None,
                    help="continue this run directory, or a run packed with --pack (a checkpoint): then it is "
                         "rebuilt in --run-dir and continues there")
    ap.add_argument("--hours", type=float, default=2.0, help="training wall-time budget (evaluations excluded)")
    ap.add_argument("--num-envs", type=int, default=TrainConfig().num_envs)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--static-share", type=float, default=None,
                    help="share of the training games whose red team stands still, in every stage (default: "
                         "TrainConfig.static_share in stage 0, StageConfig.static_share after it)")
    ap.add_argument("--num-epochs", type=int, default=TrainConfig().ppo.num_epochs,
                    help="PPO passes over each iteration's samples (PPOConfig.num_epochs)")
    ap.add_argument("--learning-rate", type=float, default=TrainConfig().ppo.learning_rate,
                    help="initial learning rate (PPOConfig.learning_rate; the adaptive schedule moves it)")
    ap.add_argument("--lr-schedule", choices=("adaptive", "fixed"), default=TrainConfig().ppo.lr_schedule,
                    help="learning-rate schedule (PPOConfig.lr_schedule)")
    ap.add_argument("--desired-kl", type=float, default=TrainConfig().ppo.desired_kl,
                    help="KL target of the adaptive schedule (PPOConfig.desired_kl)")
    ap.add_argument("--entropy-coef", type=float, default=TrainConfig().ppo.entropy_coef,
                    help="weight of the entropy bonus (PPOConfig.entropy_coef)")
    ap.add_argument("--saturation-coef", type=float, default=TrainConfig().ppo.saturation_coef,
                    help="weight of the penalty on actor logits below the floor (PPOConfig.saturation_coef; 0: off)")
    ap.add_argument("--team-sizes", type=int, nargs=2, metavar=("MIN", "MAX"),
                    default=(TrainConfig().env_params.team_size_min, TrainConfig().env_params.team_size_max),
                    help="range of the players per team drawn for the training games (EnvParams.team_size_min/max; "
                         "the evaluation always plays 3v3)")
    ap.add_argument("--field-top-stay", type=float, default=None,
                    help="probability that a win at the top field level stays there (EnvParams.field_top_stay; "
                         f"default {TrainConfig().env_params.field_top_stay:g}, with --previous-recipe 0)")
    ap.add_argument("--init-from", default=None, metavar="CHECKPOINT",
                    help="start from this checkpoint's parameters instead of drawn ones (TrainConfig.init_from): "
                         "the time to fine-tune it")
    ap.add_argument("--initial-stage", type=int, default=0,
                    help="curriculum stage the run starts in (TrainConfig.initial_stage)")
    ap.add_argument("--sim2d-level", action="store_true",
                    help="add a top field level with the Sim2D pitch's length and goal (5.53 m, goal 0.74 m; "
                         "EnvParams.with_top_level): the curriculum's top, the training evaluations' field and "
                         "the geometry of the games against Sim2D teams")
    ap.add_argument("--initial-levels", choices=("default", "drawn", "top"), default="default",
                    help="first field and ball-spawn levels of the games: TrainConfig.initial_field_level / "
                         "initial_ball_level, drawn per game from the params' ranges, or the top levels (the full "
                         "field, the ball at the centre)")
    ap.add_argument("--keep-dense", action="store_true",
                    help="keep the dense rewards when the self-play trigger first fires "
                         "(SelfPlayConfig.remove_dense false)")
    ap.add_argument("--sparse-desired-kl", type=_kl_target, default=TrainConfig().selfplay.sparse_desired_kl,
                    metavar="KL|none",
                    help="KL target of the adaptive learning rate once the dense rewards are removed "
                         "(SelfPlayConfig.sparse_desired_kl; none: keep --desired-kl)")
    ap.add_argument("--sparse", action="store_true",
                    help="no dense rewards from the first iteration (EnvParams.dense_scale and "
                         "StageConfig.dense_scale 0 in every stage)")
    ap.add_argument("--initial-policies", nargs="+", default=(), metavar="CHECKPOINT",
                    help="checkpoints that fill the self-play buffer at the start (SelfPlayConfig.initial_policies)")
    ap.add_argument("--goalie-catch", choices=tuple(TEAM_CHOICES), default="none",
                    help="teams whose goalie (slot 0) catches the ball in its penalty area, as in Sim2D "
                         "(EnvParams.goalie_catch; red: the adversary's keeper only); the evaluations play the "
                         "same rule")
    ap.add_argument("--sim2d-kick", choices=tuple(TEAM_CHOICES), default="none",
                    help="teams whose agents kick as Sim2D players: the whole kick disc, the command reached at "
                         "once (EnvParams.sim2d_kick; red: the adversary's); the evaluations play the same rule")
    ap.add_argument("--selfplay-share", type=float, default=None,
                    help="share of the games against the self-play buffer in the last stage (the last entry of "
                         f"SelfPlayConfig.share; default {TrainConfig().selfplay.share[-1]})")
    ap.add_argument("--trigger-win-rate", type=float, default=TrainConfig().stages.trigger_win_rate,
                    help="training win rate that moves the run to its next stage (StageConfig.trigger_win_rate)")
    ap.add_argument("--stage-max-iterations", type=int, default=TrainConfig().stages.max_iterations,
                    help="most iterations a stage other than the last runs before the run moves on without its "
                         "trigger (StageConfig.max_iterations; 0: wait for the trigger)")
    ap.add_argument("--no-stages", action="store_true", help="no staged curriculum (StageConfig.off())")
    ap.add_argument("--previous-recipe", action="store_true",
                    help="the recipe before static first: a quarter of the games static from the start, one "
                         "stage (3v3 at the trigger), levels drawn per game, won top-level games drawn again")
    ap.add_argument("--devices", type=int, default=TrainConfig().devices,
                    help="data-parallel devices (TrainConfig.devices; 0: one per core)")
    ap.add_argument("--eval-every", type=int, default=25, help="iterations between evaluations")
    ap.add_argument("--eval-games", type=int, default=200)
    ap.add_argument("--adversary", default=TrainConfig().adversary,
                    help="scripted red team of the training games (TrainConfig.adversary; e.g. bot+formation)")
    ap.add_argument("--eval-opponent", default="bot",
                    help="the evaluations' opponent, a scripted adversary (default bot); it ranks the export")
    ap.add_argument("--helios-every", type=int, default=0, metavar="N",
                    help="every N iterations (a multiple of --eval-every; default 0: never) also play HELIOS with "
                         f"bench/helios_eval.py and log it to <run-dir>/{HELIOS_LOG}; needs MARLADONA_HELIOS_DIR "
                         "or --helios-dir in --helios-args. Its wall time is not training time")
    ap.add_argument("--helios-args", default=HELIOS_ARGS,
                    help=f"bench/helios_eval.py's options for those games (default: {HELIOS_ARGS!r})")
    ap.add_argument("--export", default="pretrained/3v3", help="where the best policy is exported")
    ap.add_argument("--export-only", default=None, metavar="RUN_DIR", help="only export the best of a run")
    ap.add_argument("--pack", default=None, metavar="DIR",
                    help="at the end (also with --export-only) write the run's newest checkpoint with its train "
                         f"state and history ({EVALUATIONS}, {HELIOS_LOG}, the clock of metrics.jsonl) to DIR "
                         "(marladona.train.runner.pack_run), a few MB: --resume DIR --run-dir NEW continues the "
                         "run exactly on another machine")
    ap.add_argument("--plot", nargs="+", default=None, metavar="RUN_DIR",
                    help="only draw these runs' curves (marladona.viz.curves) to --plot-out and print a JSON line "
                         "per run and a summary line")
    ap.add_argument("--plot-out", nargs="+", default=["time_to_skill.png"], metavar="FILE",
                    help="the figure's files, the format from each suffix (default time_to_skill.png)")
    args = ap.parse_args()
    if args.helios_every:
        if args.helios_every < 0 or args.helios_every % args.eval_every:
            ap.error(f"--helios-every={args.helios_every}: allowed 0 or a positive multiple of --eval-every "
                     f"({args.eval_every})")
        opts = shlex.split(args.helios_args)
        given = opts[opts.index("--helios-dir") + 1] if "--helios-dir" in opts[:-1] else None
        if _helios_bench().helios_dir(given) is None:  # the HELIOS benchmark's own check
            ap.error("--helios-every needs HELIOS: set MARLADONA_HELIOS_DIR (or --helios-dir in --helios-args) to "
                     "a built helios-base directory holding start.sh and sample_player")
    if args.plot:
        plot(args.plot, args.plot_out)
        return
    if args.devices != 1:
        par.use_host_devices(args.devices or None)  # XLA CPU devices, before JAX's first computation
    if args.export_only:
        print(json.dumps(finish(Path(args.export_only), Path(args.export), args.pack)))
        return
    stage_config = dataclasses.replace(TrainConfig().stages, trigger_win_rate=args.trigger_win_rate,
                                       max_iterations=args.stage_max_iterations)
    static_share, initial = TrainConfig().static_share, args.initial_levels
    top_stay = args.field_top_stay
    if top_stay is None:
        top_stay = 0.0 if args.previous_recipe else TrainConfig().env_params.field_top_stay
    if args.previous_recipe:
        stage_config = dataclasses.replace(stage_config, team_size_min=(3,), team_size_max=(3,),
                                           dense_scale=(1.0,), static_share=())
        static_share, initial = 0.25, "drawn"
    if args.no_stages:
        stage_config = StageConfig.off()
    if args.sparse:
        stage_config = dataclasses.replace(stage_config, dense_scale=(0.0,) * len(stage_config.dense_scale))
    selfplay = dataclasses.replace(TrainConfig().selfplay, remove_dense=not args.keep_dense,
                                   initial_policies=tuple(args.initial_policies),
                                   sparse_desired_kl=args.sparse_desired_kl)
    if args.selfplay_share is not None:
        selfplay = dataclasses.replace(selfplay, share=selfplay.share[:-1] + (args.selfplay_share,))
    if args.static_share is not None:
        static_share = args.static_share
        stage_config = dataclasses.replace(stage_config, static_share=(args.static_share,) * stage_config.num_stages)
    env_params = TrainConfig().env_params
    if args.sim2d_level:
        length, _, goal = Scales().field()
        env_params = env_params.with_top_level(length, goal)
    levels = {"default": (TrainConfig().initial_field_level, TrainConfig().initial_ball_level),
              "drawn": (None, None), "top": (env_params.field_level_max, env_params.ball_level_max)}[initial]
    config = TrainConfig(run_dir=args.run_dir, num_envs=args.num_envs, seed=args.seed, iterations=10**7,
                         static_share=static_share, devices=args.devices, init_from=args.init_from,
                         adversary=args.adversary,
                         initial_stage=args.initial_stage,
                         initial_field_level=levels[0], initial_ball_level=levels[1],
                         ppo=dataclasses.replace(TrainConfig().ppo, num_epochs=args.num_epochs,
                                                 learning_rate=args.learning_rate, entropy_coef=args.entropy_coef,
                                                 saturation_coef=args.saturation_coef,
                                                 lr_schedule=args.lr_schedule, desired_kl=args.desired_kl),
                         env_params=env_params.replace(
                             field_top_stay=top_stay, team_size_min=args.team_sizes[0],
                             team_size_max=args.team_sizes[1],
                             dense_scale=0.0 if args.sparse else env_params.dense_scale,
                             goalie_catch=TEAM_CHOICES[args.goalie_catch],
                             sim2d_kick=TEAM_CHOICES[args.sim2d_kick]),
                         stages=stage_config,
                         selfplay=selfplay,
                         checkpoint_every=args.eval_every, keep_checkpoints=0, progress=False)
    resume = args.resume
    if resume and ckpt_lib.is_checkpoint(resume):  # a packed run: rebuild it in --run-dir
        try:
            resume = str(restore_run(resume, args.run_dir))
        except (OSError, ValueError) as e:
            ap.error(f"--resume {args.resume}: {e}")
        print(f"time to skill: {args.resume} restored into {resume}", flush=True)
    if resume:
        config = dataclasses.replace(_saved_config(Path(resume)), resume=resume, iterations=10**7)
    run_dir = Path(resume or args.run_dir)
    # the run's own start line counts to an iteration limit this benchmark never reaches: say when it stops
    print(f"time to skill: stops after {args.hours:g} h of training (evaluations excluded); every {args.eval_every} "
          f"iterations {args.eval_games} games against {args.eval_opponent} on the full field", flush=True)
    try:
        train(config, hooks=[make_hook(args.eval_every, args.eval_games, args.hours * 3600.0, args.eval_opponent,
                                       args.helios_every, args.helios_args)])
    except _StopAfter:
        pass
    print(json.dumps(finish(run_dir, Path(args.export), args.pack)))


if __name__ == "__main__":
    main()
