"""RoboCup Soccer Simulation 2D interface: Sim2D teams (e.g. HELIOS) play inside our environment.

* :func:`marladona.sim2d.server.main` (``argv: list[str] | None = None) -> int``): ``marladona serve-sim2d``.
* :func:`marladona.sim2d.evaluate.run_sim2d_games`: start the server, launch an external Sim2D team, play N
  games and return win/draw/loss and the game metrics (``marladona evaluate --opponent sim2d``).

Modules: :mod:`~marladona.sim2d.sexp` (S-expressions), :mod:`~marladona.sim2d.bridge` (scales, coordinates,
Sim2D movement / stamina / kick models), :mod:`~marladona.sim2d.referee` (play modes),
:mod:`~marladona.sim2d.game`
(players, commands, the cycle), :mod:`~marladona.sim2d.sensors` (sense_body, see, fullstate, see_global),
:mod:`~marladona.sim2d.params` (server_param / player_param / player_type), :mod:`~marladona.sim2d.world` and
:mod:`~marladona.sim2d.envworld` (the world a game runs in), :mod:`~marladona.sim2d.server` (UDP server, CLI).
See ``docs/sim2d.md``. """
