"""Static configuration of the environment and shared validation helpers.

Everything that fixes an array shape lives in :class:`EnvConfig` (a frozen dataclass of Python values, hashable,
usable as a ``jax.jit`` static argument). Every numeric knob that does not change a shape lives in
:class:`marladona.env.params.EnvParams`, a pytree passed to ``reset`` / ``step``. :class:`PlayConfig` says how a
checkpoint's shapes and field change for team sizes it did not train at (``marladona evaluate --play.*``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any


def check_range(name: str, value: Any, lo: float | None = None, hi: float | None = None,
                *, lo_open: bool = False, hi_open: bool = False) -> None:
    """Raise ``ValueError`` naming ``name``, ``value`` and the allowed range unless ``lo <= value <= hi``.

    ``lo_open`` / ``hi_open`` make the corresponding bound strict. ``None`` means unbounded.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} is not a number") from None
    if math.isnan(v):
        raise ValueError(f"{name}={value!r} is NaN")
    bad_lo = lo is not None and (v <= lo if lo_open else v < lo)
    bad_hi = hi is not None and (v >= hi if hi_open else v > hi)
    if bad_lo or bad_hi:
        lb = "-inf" if lo is None else f"{lo}"
        ub = "inf" if hi is None else f"{hi}"
        interval = f"{'(' if lo_open or lo is None else '['}{lb}, {ub}{')' if hi_open or hi is None else ']'}"
        raise ValueError(f"{name}={value!r} is outside the allowed range {interval}")


def check_int(name: str, value: Any, lo: int | None = None, hi: int | None = None) -> None:
    """Like :func:`check_range` for integers; also rejects non-integral values."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name}={value!r} must be an integer")
    check_range(name, value, lo, hi)


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Static (shape-fixing) settings of the soccer environment."""

    max_team_size: int = 3
    """Agent slots per team (1..11). Active players per game are drawn at reset from
    ``EnvParams.team_size_min..team_size_max``; unused slots are masked out."""
    num_neighbours: int = 3
    """N_max: closest teammates and closest opponents each agent observes (paper: 3 in training, 5 for 5v5+)."""
    history: int = 2
    """H: number of time steps of neighbour poses in the observation (current one included)."""
    substeps: int = 4
    """Physics substeps per control step (decimation); the control period is ``substeps * EnvParams.dt``."""
    contact_iterations: int = 1
    """Velocity-solver iterations per substep for the rigid contacts (projected Jacobi). One resolves every
    single contact exactly; coupled ones (the ball squeezed between agents) stay partly resolved at any count
    that fits a step (docs/fidelity.md, "Coupled contacts")."""
    batch_chunk: int = 512
    """``step`` runs the physics of batches larger than this in chunks of this many games (when it divides the
    batch), which keeps the solver's working set in the CPU cache; the rest of the step runs on the whole batch.
    0 disables chunking. Results do not depend on it."""
    auto_reset: bool = True
    """Reset finished games inside ``step`` (the pre-reset observation is kept in ``info``)."""
    reset_slots: int = 16
    """Fresh starts computed per step for every ``batch_chunk`` games (or for the batch when it is not chunked):
    when at most this many of those games ended, only their fresh starts are computed; otherwise all games get
    one. A speed setting only: results do not depend on it (0 always computes all)."""

    def __post_init__(self) -> None:
        check_int("EnvConfig.max_team_size", self.max_team_size, 1, 11)
        check_int("EnvConfig.num_neighbours", self.num_neighbours, 1, 11)
        check_int("EnvConfig.history", self.history, 1, 16)
        check_int("EnvConfig.substeps", self.substeps, 1, 64)
        check_int("EnvConfig.contact_iterations", self.contact_iterations, 1, 64)
        check_int("EnvConfig.batch_chunk", self.batch_chunk, 0, 1 << 24)
        check_int("EnvConfig.reset_slots", self.reset_slots, 0, 1 << 24)

    @property
    def num_agents(self) -> int:
        """Agent slots of both teams: blue ``[0, max_team_size)`` then red."""
        return 2 * self.max_team_size


@dataclasses.dataclass(frozen=True)
class PlayConfig:
    """How a checkpoint's environment is set up for a team size other than the one it trained at."""

    large_team_from: int = 5
    """From this many players per team on, agents observe ``large_team_neighbours`` neighbours (paper: 5v5)."""
    large_team_neighbours: int = 5
    """N_max for large teams: closest teammates and closest opponents observed (paper: 5)."""
    field_growth_from: int = 5
    """Team size whose area per player the field keeps for larger teams: with ``n`` players per team above
    this, the field's length, width and goals grow by ``sqrt(n / field_growth_from)`` (11v11: x1.48, a
    8.0 m x 5.3 m field at the top level). The paper does not state the field size of its large games. 11 keeps
    the trained field for every team size."""

    def __post_init__(self) -> None:
        check_int("PlayConfig.large_team_from", self.large_team_from, 1, 11)
        check_int("PlayConfig.large_team_neighbours", self.large_team_neighbours, 1, 11)
        check_int("PlayConfig.field_growth_from", self.field_growth_from, 1, 11)

    def field_scale(self, team_size: int) -> float:
        """The factor on the trained field's length, width and goal widths at ``team_size`` players per team."""
        return math.sqrt(team_size / self.field_growth_from) if team_size > self.field_growth_from else 1.0
