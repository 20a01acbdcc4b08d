"""Environment-only throughput: marladona's SoccerEnv against VMAS's football scenario, 3v3, random actions.

For each batch size both environments are warmed up, then stepped for about ``--seconds`` of wall time:

* **ours**: ``jax.jit`` of a ``lax.scan`` over ``--scan-length`` calls of ``SoccerEnv.step`` (the form a
  training rollout takes), uniform random actions in [-1, 1] for all 6 agents drawn before the timing (as for
  VMAS; the per-game step keys are split inside, they are part of the step's interface),
  auto-reset on, every game 3v3 (team size fixed), ``block_until_ready`` after each call. Measured twice: on
  one XLA CPU device (XLA runs the step on one core) and with the batch split over one device per core
  (``marladona.parallel``, ``--devices``); the second is "ours" in the JSON line, as VMAS gets its best thread
  count.
* **VMAS**: ``vmas.make_env("football", num_envs=B, device="cpu")`` with 3 blue and 3 red agents, the red
  heuristic AI off so that all 6 agents take uniform random actions as ours do (``--vmas-red-ai`` turns it
  on), under ``torch.no_grad``. Its control rate is the scenario's own (dt 0.1 s, 2 substeps);
  ``--vmas-match-rate`` sets it to ours (0.08 s, 4 substeps).

One env step advances every game of the batch by one control step; agent-steps count the 6 agents. Rates come
from the median duration of the timed calls (ours: one call = ``--scan-length`` steps; VMAS: one step, the
random actions drawn outside the timing), so that stalls caused by other work on the machine do not dominate.
Each VMAS measurement runs in a fresh subprocess (``--vmas-in-process`` to disable), once per torch intra-op
thread count of ``--torch-threads`` (default 1 and the core count), and the fastest counts: on a shared machine
torch's two threads can stall each other (at batch 4096 one step took ~1 s with 2 threads against ~40 ms
with 1).
At batch 4096 the two are measured in ``--rounds`` paired rounds (default 3: ours, then VMAS, then ours
again, ...): the host's speed drifts by up to 1.5x within minutes, so a ratio is only taken between
measurements made side by side, and the JSON line reports the median of the rounds' ratios (with each round's
in ``round_ratios``) and the median rates.
The last line is JSON: ``{"batch": 4096, "ours_env_steps_per_s": ..., "vmas_env_steps_per_s": ...,
"ratio_vs_vmas": ..., "ours_devices": ..., "ours_one_device_env_steps_per_s": ..., "ratio_one_device_vs_vmas": ...,
"contact_iterations": ..., "rounds": ..., "round_ratios": [...], "contact_model": ..., "compared_contact_model": ...,
"contact_model_ratio": ..., "compared_params": ..., "params_ratio": ...}`` (ratio = ours / VMAS; with
``--compare-contact-model M`` ours is also measured with ``EnvParams.contact_model = M`` in every round, and
contact_model_ratio = default model / model M; ``--compare-params NAME=VALUE ...`` does the same for any
``EnvParams`` values, params_ratio = defaults / those).

    python bench/env_throughput.py [--batches 1 256 4096 16384] [--seconds 3] [--rounds 3] [--no-vmas]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp

import marladona
import marladona.parallel as par

TEAM = 3
JSON_BATCH = 4096
MIN_CALLS = 5
"""At least this many timed calls per measurement; the rate is taken from the median call time, which a
shared machine's stalls (one call taking many times longer) do not move."""


def ours_runner(batch: int, scan_length: int, warmup_calls: int, devices: int = 1,
                contact_iterations: int | None = None, overrides: dict | None = None) -> Callable[[float], float]:
    """Compile and warm up SoccerEnv (3v3) at this batch size, the batch split over ``devices`` XLA CPU devices
    (``marladona.parallel.over_devices``; 1 = the plain call), with ``contact_iterations`` solver iterations per
    substep (default: ``EnvConfig``'s) and the ``EnvParams`` defaults but for ``overrides`` (field: value).
    Returns ``measure(seconds)``: env steps per second over about that much
    wall time (median call), continuing the same games; call it as often as needed."""
    config = marladona.EnvConfig(max_team_size=TEAM)
    if contact_iterations is not None:
        config = dataclasses.replace(config, contact_iterations=contact_iterations)
    env = marladona.SoccerEnv(config)
    params = env.default_params.replace(team_size_min=TEAM, team_size_max=TEAM)
    if overrides:
        params = params.replace(**overrides)
    num_agents = env.num_agents

    def rollout(state, key, actions):
        b = state.batch_size        # this device's share of the batch
        key = key[0]

        def body(carry, act):
            state, key = carry
            key, k_step = jax.random.split(key)
            state, _, reward, *_ = env.step(jax.random.split(k_step, b), state, act, params)
            return (state, key), reward[:1, 0]

        (state, key), r = jax.lax.scan(body, (state, key), jnp.swapaxes(actions, 0, 1))
        return state, key[None], r.T

    mesh = par.device_mesh(jax.local_devices()[:devices])
    run = jax.jit(par.over_devices(rollout, batched=(0, 1, 2), mesh=mesh))
    key = jax.random.split(jax.random.key(0), devices)
    # Random actions are drawn once, outside the timing, as for VMAS: [B, scan, A, 5] (batch leading).
    actions = jax.random.uniform(jax.random.key(2), (batch, scan_length, num_agents, 5), minval=-1.0, maxval=1.0)
    state, _ = jax.jit(par.over_devices(env.reset, batched=(0,), mesh=mesh))(
        jax.random.split(jax.random.key(1), batch), params)
    for _ in range(warmup_calls):
        state, key, r = run(state, key, actions)
    jax.block_until_ready(r)
    carry = [state, key]

    def measure(seconds: float) -> float:
        state, key = carry
        times = []
        while sum(times) < seconds or len(times) < MIN_CALLS:
            t0 = time.perf_counter()
            state, key, r = run(state, key, actions)
            jax.block_until_ready(r)
            times.append(time.perf_counter() - t0)
        carry[:] = [state, key]
        return scan_length * batch / statistics.median(times)

    return measure


def bench_vmas(batch: int, seconds: float, warmup_steps: int, red_ai: bool, match_rate: bool) -> float | None:
    """Env steps per second of VMAS football (3v3) at this batch size, or None if VMAS is not installed."""
    try:
        import torch
        import vmas
        from vmas.scenarios.football import Scenario
        from vmas.simulator.core import World
    except ImportError:
        return None

    class MatchedRateFootball(Scenario):
        """VMAS football with our control period (0.08 s) and substeps (4)."""

        def init_world(self, batch_dim, device):
            world = super().init_world(batch_dim, device)
            matched = World(batch_dim, device, dt=0.08, drag=world._drag, x_semidim=world.x_semidim,
                            y_semidim=world.y_semidim, substeps=4)
            for name in ("agent_size", "pitch_width", "pitch_length", "goal_size", "goal_depth"):
                setattr(matched, name, getattr(world, name))
            return matched

    scenario = MatchedRateFootball() if match_rate else "football"
    env = vmas.make_env(scenario, num_envs=batch, device="cpu", continuous_actions=True, seed=0,
                        n_blue_agents=TEAM, n_red_agents=TEAM, ai_red_agents=red_ai, ai_blue_agents=False)
    gen = torch.Generator().manual_seed(0)

    def random_actions():
        return [2.0 * torch.rand(batch, env.get_agent_action_size(a), generator=gen) - 1.0
                for a in env.agents]

    with torch.no_grad():
        env.reset()
        for _ in range(warmup_steps):
            env.step(random_actions())
        times = []
        while sum(times) < seconds or len(times) < MIN_CALLS:
            actions = random_actions()
            t0 = time.perf_counter()
            env.step(actions)
            times.append(time.perf_counter() - t0)
        return batch / statistics.median(times)


def _vmas_subprocess(batch: int, threads: int, args: argparse.Namespace) -> float | None:
    """One VMAS measurement in a fresh Python process. In one long-lived process VMAS's step time depended on
    what the process had run before (e.g. 20x slower at batch 4096 after a batch-1 run), so every batch size
    gets a clean process."""
    cmd = [sys.executable, __file__, "--vmas-worker", str(batch), "--seconds", str(args.seconds),
           "--vmas-warmup", str(args.vmas_warmup)]
    cmd += ["--vmas-red-ai"] * args.vmas_red_ai + ["--vmas-match-rate"] * args.vmas_match_rate
    cmd += ["--torch-threads", str(threads)]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip().splitlines()
    return json.loads(out[-1])["vmas_env_steps_per_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 256, 4096, 16384],
                    help="batch sizes (games)")
    ap.add_argument("--seconds", type=float, default=3.0, help="timed wall seconds per measurement")
    ap.add_argument("--scan-length", type=int, default=32, help="env steps per jitted call (ours)")
    ap.add_argument("--warmup", type=int, default=2, help="warm-up calls (ours; compilation happens here)")
    ap.add_argument("--vmas-warmup", type=int, default=5, help="warm-up steps (VMAS)")
    ap.add_argument("--no-vmas", action="store_true", help="measure ours only")
    ap.add_argument("--torch-threads", type=int, nargs="+", default=[1, os.cpu_count() or 1],
                    help="torch intra-op thread counts to try for VMAS; the fastest is reported")
    ap.add_argument("--vmas-in-process", action="store_true",
                    help="measure VMAS in this process instead of a fresh subprocess per batch size")
    ap.add_argument("--vmas-worker", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--vmas-red-ai", action="store_true", help="let VMAS's heuristic AI drive the red team")
    ap.add_argument("--vmas-match-rate", action="store_true",
                    help="run VMAS at our control period and substeps (0.08 s, 4) instead of its own "
                         "(0.1 s, 2)")
    ap.add_argument("--devices", type=int, default=None,
                    help="XLA CPU devices for ours (default: one per core); batches that are not a multiple of it "
                         "run on one device. Ours is measured on one device and, when this is > 1, on all of them")
    ap.add_argument("--rounds", type=int, default=3,
                    help=f"paired rounds at batch {JSON_BATCH} (ours, then VMAS, in turn; the other batches run one): "
                         "the JSON line's figures are the rounds' medians, its ratio the median of the rounds' "
                         "ratios, so that a change of the host's speed between the two measurements does not move it")
    ap.add_argument("--contact-iterations", type=int, default=None,
                    help="contact-solver iterations per substep for ours (default: EnvConfig's, "
                         f"{marladona.EnvConfig().contact_iterations})")
    ap.add_argument("--compare-contact-model", type=int, default=None, choices=[1, 2],
                    help=f"also measure ours at batch {JSON_BATCH} with this EnvParams.contact_model, on as many "
                         "devices, in every round (the JSON's contact_model_ratio: default model / this one, the "
                         "median of the rounds' ratios)")
    ap.add_argument("--compare-params", nargs="+", default=None, metavar="NAME=VALUE",
                    help=f"also measure ours at batch {JSON_BATCH} with these EnvParams values (e.g. "
                         "out_respawn_clear=False), on as many devices, in every round (the JSON's params_ratio: "
                         "defaults / these, the median of the rounds' ratios)")
    args = ap.parse_args()
    overrides = _parse_overrides(ap, args.compare_params)
    if args.rounds < 1:
        ap.error(f"--rounds must be >= 1, got {args.rounds}")
    if args.vmas_worker is not None:
        try:
            import torch
            torch.set_num_threads(args.torch_threads[0])
        except ImportError:
            pass       # child process: one VMAS measurement, printed as JSON
        v = bench_vmas(args.vmas_worker, args.seconds, args.vmas_warmup, args.vmas_red_ai, args.vmas_match_rate)
        print(json.dumps({"vmas_env_steps_per_s": v}))
        return

    devices = par.use_host_devices(args.devices)   # before JAX's first computation
    contact_iterations = (marladona.EnvConfig().contact_iterations if args.contact_iterations is None
                          else args.contact_iterations)

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"jax {jax.__version__} on {jax.default_backend()}, load average {os.getloadavg()[0]:.2f}, "
          f"ours with {contact_iterations} contact iteration(s) per substep")
    ours, theirs, one, ratios = {}, {}, {}, {}
    # Variants measured beside ours in every round at JSON_BATCH: (label, EnvParams overrides, their ratios).
    variants = []
    if args.compare_contact_model is not None:
        variants.append((f"contact model {args.compare_contact_model}",
                         {"contact_model": args.compare_contact_model}, []))
    if overrides:
        variants.append((" ".join(args.compare_params), overrides, []))
    model_ratios = variants[0][2] if args.compare_contact_model is not None else []
    param_ratios = variants[-1][2] if overrides else []
    vmas_missing = args.no_vmas
    print(f"{'env':<6} {'batch':>6} {'env steps/s':>14} {'agent-steps/s':>15}")
    for batch in args.batches:
        run_one = ours_runner(batch, args.scan_length, args.warmup, contact_iterations=contact_iterations)
        run_all = (ours_runner(batch, args.scan_length, args.warmup, devices, contact_iterations)
                   if devices > 1 and batch % devices == 0 else None)
        rounds = args.rounds if batch == JSON_BATCH else 1
        runners = []
        if batch == JSON_BATCH:
            runners = [(label, ours_runner(batch, args.scan_length, args.warmup, devices if run_all is not None else 1,
                                           contact_iterations, over), got) for label, over, got in variants]
        one_r, ours_r, vmas_r = [], [], []
        for rnd in range(rounds):
            tag = f"; round {rnd + 1}/{rounds}" if rounds > 1 else ""
            one_r.append(run_one(args.seconds))
            print(f"{'ours':<6} {batch:>6} {one_r[-1]:>14,.0f} {one_r[-1] * 2 * TEAM:>15,.0f}   (1 device{tag})",
                  flush=True)
            ours_r.append(one_r[-1])
            if run_all is not None:
                ours_r[-1] = run_all(args.seconds)
                print(f"{'ours':<6} {batch:>6} {ours_r[-1]:>14,.0f} {ours_r[-1] * 2 * TEAM:>15,.0f}   "
                      f"({devices} devices: {ours_r[-1] / one_r[-1]:.2f}x one device{tag})", flush=True)
            for label, run, got in runners:
                other = run(args.seconds)
                got.append(ours_r[-1] / other)
                print(f"{'ours':<6} {batch:>6} {other:>14,.0f} {other * 2 * TEAM:>15,.0f}   "
                      f"({label}: defaults / it = {got[-1]:.3f}{tag})", flush=True)
            if vmas_missing:
                continue
            if args.vmas_in_process:
                tries = {None: bench_vmas(batch, args.seconds, args.vmas_warmup, args.vmas_red_ai,
                                          args.vmas_match_rate)}
            else:
                tries = {t: _vmas_subprocess(batch, t, args) for t in args.torch_threads}
            if any(v is None for v in tries.values()):
                vmas_missing = True
                print("VMAS is not installed (pip install torch vmas); measuring ours only.")
                continue
            threads, v = max(tries.items(), key=lambda kv: kv[1])
            vmas_r.append(v)
            note = "" if threads is None else (
                f", {threads} torch thread(s); " + ", ".join(f"{t}: {r:,.0f}" for t, r in tries.items()))
            print(f"{'vmas':<6} {batch:>6} {v:>14,.0f} {v * 2 * TEAM:>15,.0f}   "
                  f"(ours / vmas = {ours_r[-1] / v:.1f}{note}{tag})", flush=True)
        one[batch], ours[batch] = statistics.median(one_r), statistics.median(ours_r)
        if vmas_r and len(vmas_r) == len(ours_r):
            theirs[batch] = statistics.median(vmas_r)
            ratios[batch] = [o / v for o, v in zip(ours_r, vmas_r, strict=True)]
            if rounds > 1:
                print(f"{'':<6} {batch:>6} paired ratios " + ", ".join(f"{r:.2f}" for r in ratios[batch])
                      + f"; median {statistics.median(ratios[batch]):.2f}", flush=True)
    b = JSON_BATCH if JSON_BATCH in ours else args.batches[-1]
    v = theirs.get(b)
    print(json.dumps({"batch": b, "ours_env_steps_per_s": round(ours[b], 1),
                      "vmas_env_steps_per_s": None if v is None else round(v, 1),
                      "ratio_vs_vmas": None if v is None else round(statistics.median(ratios[b]), 2),
                      "ours_devices": devices if b % devices == 0 else 1,
                      "ours_one_device_env_steps_per_s": round(one[b], 1),
                      "ratio_one_device_vs_vmas": None if v is None else round(one[b] / v, 2),
                      "contact_iterations": contact_iterations,
                      "rounds": args.rounds if b == JSON_BATCH else 1,
                      "round_ratios": [round(r, 2) for r in ratios.get(b, [])],
                      "contact_model": marladona.EnvParams().contact_model,
                      "compared_contact_model": args.compare_contact_model,
                      "contact_model_ratio": round(statistics.median(model_ratios), 3) if model_ratios else None,
                      "compared_params": overrides or None,
                      "params_ratio": round(statistics.median(param_ratios), 3) if param_ratios else None}))


def _parse_overrides(ap: argparse.ArgumentParser, items: list[str] | None) -> dict:
    """``NAME=VALUE`` items as EnvParams overrides (VALUE: True/False, an int or a float), checked by EnvParams."""
    if not items:
        return {}
    fields = {f.name for f in dataclasses.fields(marladona.EnvParams)}
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in fields:
            ap.error(f"--compare-params {item!r}: expected NAME=VALUE with NAME an EnvParams field")
        value = {"True": True, "False": False}.get(text)
        if value is None:
            try:
                value = int(text) if text.lstrip("-").isdigit() else float(text)
            except ValueError:
                ap.error(f"--compare-params {item!r}: VALUE must be True, False or a number")
        out[name] = value
    try:
        marladona.EnvParams().replace(**out).validate(marladona.EnvConfig(max_team_size=TEAM))
    except ValueError as e:
        ap.error(f"--compare-params: {e}")
    return out


if __name__ == "__main__":
    main()
