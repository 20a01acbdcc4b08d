"""Training curves of runs against training time: the evaluations of ``bench/time_to_skill.py`` and what the
curricula and self-play did meanwhile.

* :func:`run_curve` reads a run directory (``metrics.jsonl``, and ``time_to_skill.jsonl`` and ``helios.jsonl``
  where the benchmark wrote them) into plain lists: per iteration the training minutes so far (the sum of the
  iterations' times, evaluations excluded, as the benchmark counts them), the training win rate and the mean
  field level; per evaluation its win rate; per HELIOS evaluation (``--helios-every``) its win rate; and the
  minutes at which each curriculum stage began, the self-play buffer grew and the dense rewards were removed.
* :func:`curve_figure` draws runs side by side: the evaluation win rate (and HELIOS's, where played) with a
  target line and those events above, the training games' mean field level below.

``python bench/time_to_skill.py --plot RUN_DIR [RUN_DIR ...]`` draws it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from marladona.train.runner import load_run_config, read_metrics

EVALUATIONS = "time_to_skill.jsonl"
"""The file of a run directory in which ``bench/time_to_skill.py`` appends its evaluations, a JSON line each."""


HELIOS_LOG = "helios.jsonl"
"""The file in which ``bench/time_to_skill.py --helios-every`` appends its games against HELIOS: per line the
iteration, the training seconds and, per mode, ``bench/helios_eval.py``'s summary (or ``error``)."""

RUN_LOGS = (EVALUATIONS, HELIOS_LOG)
"""The benchmark's logs that a packed run carries (``marladona pack``, ``runner.pack_run``)."""


def _jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def read_evaluations(run_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """The parsed :data:`EVALUATIONS` of a run (empty when it has none)."""
    return _jsonl(Path(run_dir) / EVALUATIONS)


def read_helios(run_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """The parsed :data:`HELIOS_LOG` of a run (empty when it has none)."""
    return _jsonl(Path(run_dir) / HELIOS_LOG)


def _helios_points(rows: Sequence[dict[str, Any]]) -> tuple[str | None, list[dict[str, Any]]]:
    """The mode drawn (matched where played, else the first) and its points: iteration, minutes, win rate."""
    played = [r for r in rows if r.get("modes")]
    modes = [m for r in played for m in r["modes"]]
    mode = "matched" if "matched" in modes else (modes[0] if modes else None)
    return mode, [{"iteration": r["iteration"], "minutes": r["train_s"] / 60.0,
                   "win_rate": r["modes"][mode]["win"] / 100.0, "games": r["modes"][mode]["games"]}
                  for r in played if mode in r["modes"]]


def run_curve(run_dir: str | os.PathLike, label: str | None = None) -> dict[str, Any]:
    """The curves of one run directory (see the module docstring). ``label`` defaults to the run's seed and
    ``EnvParams.field_top_stay`` (from its ``config.json``). Raises ``FileNotFoundError`` naming the directory
    when it holds no ``metrics.jsonl``."""
    run_dir = Path(run_dir)
    metrics = read_metrics(run_dir) if (run_dir / "metrics.jsonl").is_file() else []
    if not metrics:
        raise FileNotFoundError(f"no metrics.jsonl with rows in {run_dir} (not a training run directory)")
    if label is None:
        label = run_dir.name
        if (run_dir / "config.json").is_file():
            cfg = load_run_config(run_dir)
            label = f"{run_dir.name} (seed {cfg.seed}, field_top_stay {cfg.env_params.field_top_stay:g})"
    iteration = np.array([m["train/iteration"] for m in metrics], int)
    minutes = np.cumsum([m["perf/iteration_s"] for m in metrics]) / 60.0
    started = np.concatenate([[0.0], minutes[:-1]])  # the minutes before each iteration
    stage = np.array([m.get("curriculum/stage", 0.0) for m in metrics])
    begins = [(int(stage[0]), 0.0)]
    begins += [(int(stage[k]), float(started[k])) for k in range(1, len(stage)) if stage[k] != stage[k - 1]]
    removed = [float(minutes[k]) for k, m in enumerate(metrics) if m.get("selfplay/dense_removed_now", 0.0) >= 1]
    evals = read_evaluations(run_dir)
    helios_mode, helios = _helios_points(read_helios(run_dir))
    return {
        "label": label,
        "iteration": iteration.tolist(),
        "minutes": minutes.tolist(),
        "train_win_rate": [m.get("game/win_rate", float("nan")) for m in metrics],
        "field_level": [m.get("curriculum/field_level", float("nan")) for m in metrics],
        "stage_begins": begins,
        "added_minutes": [float(minutes[k]) for k, m in enumerate(metrics) if m.get("selfplay/added", 0.0) >= 1],
        "dense_removed_minutes": removed[0] if removed else None,
        "eval_iteration": [e["iteration"] for e in evals],
        "eval_minutes": [e["train_s"] / 60.0 for e in evals],
        "eval_win_rate": [e["win_rate"] for e in evals],
        "eval_opponent": evals[0]["opponent"] if evals else None,
        "helios_mode": helios_mode,
        "helios_iteration": [h["iteration"] for h in helios],
        "helios_minutes": [h["minutes"] for h in helios],
        "helios_win_rate": [h["win_rate"] for h in helios],
        "helios_games": [h["games"] for h in helios],
    }


def _smooth(values: Sequence[float], window: int) -> np.ndarray:
    v = np.asarray(values, float)
    if window <= 1 or len(v) < window:
        return v
    ok = np.isfinite(v)
    num = np.convolve(np.where(ok, v, 0.0), np.ones(window), "same")
    den = np.convolve(ok.astype(float), np.ones(window), "same")
    return np.where(den > 0, num / np.maximum(den, 1), np.nan)


def curve_figure(curves: Sequence[dict[str, Any]], paths: Sequence[str | os.PathLike], target: float = 0.8,
                 smooth: int = 25, title: str | None = None) -> list[str]:
    """Draw :func:`run_curve` results to ``paths`` (the format from each suffix, written atomically): above, each
    run's evaluation win rate against training minutes, with a dashed line at ``target``, a tick where each
    curriculum stage began (``S1``, ``S2``, ...), dots where the self-play buffer grew and a cross where the
    dense rewards went, and the wins against HELIOS where the run played it (squares, dashed); below, the training
    games' mean field level (``smooth`` iterations' running mean)."""
    from marladona.viz.topdown import plt, save_figure  # matplotlib, only when a figure is drawn

    if not curves:
        raise ValueError("curve_figure needs at least one run's curves")
    if not 0.0 <= target <= 1.0:
        raise ValueError(f"target={target} is outside the allowed range [0, 1]")
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7), sharex=True, gridspec_kw={"height_ratios": [3, 1.3]})
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, c in enumerate(curves):
        colour = colours[k % len(colours)]
        top.plot(c["eval_minutes"], 100 * np.asarray(c["eval_win_rate"], float), "-", color=colour, lw=1.6,
                 label=c["label"])
        for stage, minute in c["stage_begins"][1:]:
            top.axvline(minute, color=colour, ls=":", lw=0.9)
            top.text(minute, 101 + 4 * k, f"S{stage}", color=colour, fontsize=8, ha="center", va="bottom")
        if c.get("helios_minutes"):
            top.plot(c["helios_minutes"], 100 * np.asarray(c["helios_win_rate"], float), "s--", color=colour,
                     lw=1.0, ms=4, label=f"{c['label']}: vs HELIOS ({c['helios_mode']})")
        if c["added_minutes"]:
            top.plot(c["added_minutes"], [2 + 3 * k] * len(c["added_minutes"]), ".", color=colour, ms=5)
        if c["dense_removed_minutes"] is not None:
            top.plot([c["dense_removed_minutes"]], [2 + 3 * k], "x", color=colour, ms=9, mew=2)
        bottom.plot(c["minutes"], _smooth(c["field_level"], smooth), color=colour, lw=1.2)
    opponent = next((c["eval_opponent"] for c in curves if c["eval_opponent"]), "the bot")
    top.axhline(100 * target, color="0.4", ls="--", lw=1)
    top.set_ylabel(f"evaluation wins vs {opponent} (%)")
    top.set_ylim(0, 100 + 4 * len(curves) + 4)
    top.legend(loc="center left", fontsize=8, framealpha=0.9)
    top.set_title(title or "win rate against training time (dotted: stage starts; dots: buffer additions; "
                           "x: dense rewards removed)", fontsize=9)
    bottom.set_ylabel("mean field level")
    bottom.set_xlabel("training time (min, evaluations excluded)")
    fig.tight_layout()
    return save_figure(fig, paths, dpi=110)


def curve_summary(curve: dict[str, Any], target: float = 0.8) -> dict[str, Any]:
    """One run's figures for a JSON line: its best evaluation (win rate, minute, iteration), the first minute at
    ``target`` or above (None if never), the minute each stage began and, where it played HELIOS, its best and
    last win rate there."""
    wins = curve["eval_win_rate"]
    best = int(np.argmax(wins)) if wins else None
    reached = next((m for m, w in zip(curve["eval_minutes"], wins, strict=True) if w >= target), None)
    removed = curve["dense_removed_minutes"]
    out = {
        "label": curve["label"],
        "evaluations": len(wins),
        "best_win_rate": wins[best] if best is not None else None,
        "best_at_min": round(curve["eval_minutes"][best], 2) if best is not None else None,
        "best_iteration": curve["eval_iteration"][best] if best is not None else None,
        "reached_target_at_min": None if reached is None else round(reached, 2),
        "stage_begins_min": {str(s): round(m, 2) for s, m in curve["stage_begins"]},
        "dense_removed_min": None if removed is None else round(removed, 2),
        "minutes": round(curve["minutes"][-1], 2),
    }
    helios = curve.get("helios_win_rate") or []
    if helios:
        best_h = int(np.argmax(helios))
        out.update(helios_mode=curve["helios_mode"], helios_evaluations=len(helios),
                   helios_best_win_rate=helios[best_h], helios_best_iteration=curve["helios_iteration"][best_h],
                   helios_last_win_rate=helios[-1])
    return out
