"""The layouts of the observation and of the action: one table each, everything else derived from them.

:data:`LOCAL_LAYOUT` lists the entries of ``AgentObs.local`` in their stacking order, :data:`NEIGHBOUR_LAYOUT`
those of one history step of a neighbour feature (``AgentObs.mates`` / ``opps`` repeat it ``H`` times, newest
first), :data:`ACTION_LAYOUT` those of an action. Each entry has a name, a width, a meaning, its units, the
kind of actor noise it gets and its signs under the y-mirror ``y -> -y`` of the field. The observation code
stacks the local entries in this order, the noise amplitudes, the mirror signs, the bot's indices and the tests
come from these tables, so adding an entry is one edit here plus the line that computes it.

All quantities are in the observing agent's team frame (own goal at -x); "normalised" positions are divided by
the current field's half length (x) and half width (y).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

NoiseKind = Literal["position", "velocity", "none"]


@dataclasses.dataclass(frozen=True)
class LayoutEntry:
    """One named block of consecutive components of an observation or action vector."""

    name: str
    """Unique name within its layout."""
    width: int
    """Number of components."""
    meaning: str
    """What the components are, in order."""
    units: str
    """Their units (or normalisation)."""
    noise: NoiseKind
    """Actor noise: ``EnvParams.obs_noise_pos`` ('position'), ``obs_noise_vel`` ('velocity') or exact ('none')."""
    mirror: tuple[float, ...]
    """Sign of each component under the y-mirror of the field (+1 unchanged, -1 negated)."""

    def __post_init__(self) -> None:
        if len(self.mirror) != self.width:
            raise ValueError(f"LayoutEntry {self.name!r}: mirror has {len(self.mirror)} signs for width {self.width}")


LOCAL_LAYOUT: tuple[LayoutEntry, ...] = (
    LayoutEntry("position", 2, "own position (x, y)", "normalised", "position", (1, -1)),
    LayoutEntry("heading", 2, "(sin, cos) of the own yaw", "unitless", "position", (-1, 1)),
    LayoutEntry("velocity", 2, "own linear velocity (v_x, v_y), field axes", "m/s", "velocity", (1, -1)),
    LayoutEntry("yaw_rate", 1, "own yaw rate", "rad/s", "velocity", (-1,)),
    LayoutEntry("ball_position", 2, "ball position (x, y)", "normalised", "position", (1, -1)),
    LayoutEntry("ball_velocity", 2, "ball velocity (v_x, v_y), field axes", "m/s", "velocity", (1, -1)),
    LayoutEntry("goal_posts", 2, "y of the two goal posts, (+goal half width, -goal half width) / half width",
                "normalised", "none", (1, 1)),
    LayoutEntry("field_size", 2, "field half length and half width over EnvParams.ref_half_length / "
                "ref_half_width", "ratio", "none", (1, 1)),
    LayoutEntry("active", 1, "1 for an active player (an inactive slot's observation is all zeros)", "flag",
                "none", (1,)),
    LayoutEntry("team_counts", 2, "active players of the own and of the other team, each capped at "
                "EnvParams.count_cap", "players", "none", (1, 1)),
)
"""Entries of ``AgentObs.local``, in order (the paper's Table 1)."""

NEIGHBOUR_LAYOUT: tuple[LayoutEntry, ...] = (
    LayoutEntry("position", 2, "the neighbour's position (x, y)", "normalised", "position", (1, -1)),
    LayoutEntry("heading", 2, "(sin, cos) of the neighbour's yaw", "unitless", "position", (-1, 1)),
)
"""Entries of one history step of a neighbour's features (``AgentObs.mates`` / ``opps`` hold ``H`` steps)."""

ACTION_LAYOUT: tuple[LayoutEntry, ...] = (
    LayoutEntry("velocity", 2, "body-frame velocity command (v_x, v_y), square-to-disc remapped, times the "
                "speed limits", "[-1, 1]", "none", (1, -1)),
    LayoutEntry("yaw_rate", 1, "yaw-rate command, times EnvParams.max_yaw_rate", "[-1, 1]", "none", (-1,)),
    LayoutEntry("kick", 2, "body-frame kick command (k_x, k_y), square-to-disc remapped, times the kick speeds",
                "[-1, 1]", "none", (1, -1)),
)
"""Entries of an action (paper Fig. 1 F)."""


def layout_size(layout: tuple[LayoutEntry, ...]) -> int:
    """Total width of a layout."""
    return sum(entry.width for entry in layout)


def layout_slices(layout: tuple[LayoutEntry, ...]) -> dict[str, slice]:
    """Name -> slice of each entry."""
    out, start = {}, 0
    for entry in layout:
        if entry.name in out:
            raise ValueError(f"layout entry {entry.name!r} appears twice")
        out[entry.name] = slice(start, start + entry.width)
        start += entry.width
    return out


def layout_array(layout: tuple[LayoutEntry, ...], attribute: str) -> np.ndarray:
    """One attribute (``"mirror"`` signs, float32; ``"noise"`` kinds, str) per component."""
    if attribute == "mirror":
        return np.concatenate([np.asarray(e.mirror, np.float32) for e in layout])
    return np.asarray([getattr(e, attribute) for e in layout for _ in range(e.width)])


_SLICES = {"local": layout_slices(LOCAL_LAYOUT), "neighbour": layout_slices(NEIGHBOUR_LAYOUT),
           "action": layout_slices(ACTION_LAYOUT)}

LOCAL_SIZE = layout_size(LOCAL_LAYOUT)
"""Width of ``AgentObs.local``."""
NEIGHBOUR_STEP_SIZE = layout_size(NEIGHBOUR_LAYOUT)
"""Width of one history step of a neighbour feature."""
ACTION_SIZE = layout_size(ACTION_LAYOUT)
"""Width of an action."""


def slice_of(name: str, layout: Literal["local", "neighbour", "action"] = "local") -> slice:
    """The slice of entry ``name`` in a layout (the local observation by default)."""
    try:
        return _SLICES[layout][name]
    except KeyError:
        raise ValueError(f"no entry {name!r} in the {layout} layout; known: {sorted(_SLICES.get(layout, {}))}") \
            from None


def index_of(name: str, layout: Literal["local", "neighbour", "action"] = "local", component: int = 0) -> int:
    """The index of component ``component`` of entry ``name``."""
    s = slice_of(name, layout)
    if not 0 <= component < s.stop - s.start:
        raise ValueError(f"entry {name!r} has {s.stop - s.start} components; got component={component}")
    return s.start + component


def layout_table(layout: tuple[LayoutEntry, ...]) -> list[dict]:
    """JSON-ready description of a layout (name, start, width, meaning, units, noise, mirror), e.g. for model
    metadata."""
    slices = layout_slices(layout)
    return [{"name": e.name, "start": slices[e.name].start, "width": e.width, "meaning": e.meaning,
             "units": e.units, "noise": e.noise, "mirror": list(e.mirror)} for e in layout]
