"""marladona: cooperative robot-soccer teams trained end to end with multi-agent reinforcement learning."""

from marladona.config import EnvConfig
from marladona.env import AgentObs, EnvParams, ExternalControl, GameState, GameStats, Observation, SoccerEnv
from marladona.train.checkpoint import load_checkpoint

__version__ = "0.1.0"

__all__ = ["AgentObs", "EnvConfig", "EnvParams", "ExternalControl", "GameState", "GameStats", "Observation",
           "SoccerEnv", "__version__", "load_checkpoint"]
