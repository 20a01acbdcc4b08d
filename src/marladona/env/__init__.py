"""The soccer environment: batched pure functions over explicit state."""

from marladona.env.params import EnvParams
from marladona.env.soccer import SoccerEnv
from marladona.env.state import AgentObs, ExternalControl, GameState, GameStats, Observation

__all__ = ["AgentObs", "EnvParams", "ExternalControl", "GameState", "GameStats", "Observation", "SoccerEnv"]
