"""The evaluation scenarios (where the ball spawns) and the environment a checkpoint plays in at any team size.

The paper's three scenarios ("Evaluation Methodology"): both teams spawn exactly as in training, uniformly in
their designated areas; only the ball's spawn differs. It is biased deep into blue's half for **offensive**
(blue reaches it first), kept around the centre for **equal**, and biased deep into red's half for
**defensive**. The boxes are in blue's normalised frame (``x`` from -1 at blue's goal line to +1 at red's); the
offensive box is the deepest level of the training's ball-spawn curriculum, the equal box its top level and the
defensive box the offensive box mirrored.

A checkpoint trained with up to ``M`` players per team plays any team size from 1 to 11: the GEE max-pools over
the observed neighbours, so its parameters do not depend on their number. For large teams each agent observes
more neighbours (the paper uses 5 from 5v5 up) and the field grows (:class:`PlayConfig`).
"""

from __future__ import annotations

import dataclasses

from marladona.config import EnvConfig, PlayConfig, check_int
from marladona.env.params import EnvParams


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One evaluation scenario: the ball's spawn box."""

    name: str
    """Scenario name (``offensive``, ``equal``, ``defensive``)."""
    ball_box: tuple[float, float, float, float]
    """Ball spawn box (x_min, x_max, y_min, y_max), normalised by the half field length / width, blue's frame."""

    def __post_init__(self) -> None:
        EnvParams._check_boxes(f"Scenario({self.name}).ball_box", (self.ball_box,))


SCENARIOS: dict[str, Scenario] = {
    "offensive": Scenario("offensive", (-0.75, -0.25, -0.75, 0.75)),
    "equal": Scenario("equal", (-0.25, 0.25, -0.75, 0.75)),
    "defensive": Scenario("defensive", (0.25, 0.75, -0.75, 0.75)),
}
"""The paper's scenarios by name, in the order of its Fig. 7."""


def parse_scenarios(text: str) -> list[Scenario]:
    """``"offensive,equal"`` or ``"all"`` -> scenarios; unknown names raise an error listing the known ones."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if names == ["all"]:
        return list(SCENARIOS.values())
    if not names:
        raise ValueError(f"scenarios={text!r} is empty; allowed: all or a list of {sorted(SCENARIOS)}")
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        raise ValueError(f"scenarios={text!r}: unknown {unknown}; allowed: all or a list of {list(SCENARIOS)}")
    return [SCENARIOS[n] for n in dict.fromkeys(names)]


def play_env(env_config: EnvConfig, env_params: EnvParams, team_size: int, scenario: Scenario | None = None,
             play: PlayConfig = PlayConfig()) -> tuple[EnvConfig, EnvParams]:
    """The environment shapes and parameters of games with ``team_size`` players per team (both teams), the
    ball spawned per ``scenario`` (``None``: as configured), games not reset automatically.

    Every ball-spawn level gets the scenario's box, so the parameters' structure (and a compiled game) is the
    same for every scenario.
    """
    check_int("team_size", team_size, 1, 11)
    neighbours = env_config.num_neighbours
    if team_size >= play.large_team_from:
        neighbours = max(neighbours, play.large_team_neighbours)
    cfg = dataclasses.replace(env_config, max_team_size=team_size, num_neighbours=neighbours,
                              auto_reset=False)
    scale = play.field_scale(team_size)
    params = env_params.replace(
        team_size_min=team_size, team_size_max=team_size,
        field_lengths=tuple(scale * v for v in env_params.field_lengths),
        goal_widths=tuple(scale * v for v in env_params.goal_widths),
        field_width=scale * env_params.field_width,
        ball_curriculum=False)
    if scenario is not None:
        params = params.replace(ball_spawn=(tuple(scenario.ball_box),) * len(env_params.ball_spawn))
    return cfg, params.validate(cfg)
