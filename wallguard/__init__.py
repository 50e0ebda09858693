"""WallGuard's application layer: the command line and the loop that ties the core together.

The core packages (``interfaces``, ``datasets``, ``perception``, ``avoidance``, ``robot``)
never import this package; it sits on top of them. What lives where:

* ``cli`` and ``__main__``: the ``wallguard`` command, which only registers the
  sub-commands (``wallguard --help`` imports nothing heavy); ``arguments``: the bounded
  option types every command parses its numbers with;
* ``commands/``: one module per sub-command (``sim``, ``paper``, ``render``, ``perceive``,
  ``process``, ``live``, ``drive``, ``emulate``, ``bench``, ``eval``, ``demo``), each a
  ``register(subparsers)`` and a ``run(args) -> int`` that parses, sets up, runs and
  summarises, importing what it needs inside ``run``;
* ``runtime/``: the one loop every run goes through and its back-ends: ``loop`` (``Loop``,
  ``Tick``, ``run_live``), ``frame_sources`` (frames in time: rendered, replayed, RealSense),
  ``multisensor`` (several sensors merged), ``perceivers`` (frame -> obstacles: the
  pipeline, the scene oracle, recorded truth), ``robot_backends`` (where wheel speeds go:
  simulated drives, the Create 2, none), ``operators`` and ``joystick`` (the operator's
  intent X'_e), ``signals`` (every catchable signal stops the robot as Ctrl-C does),
  ``session`` (``--sensor``/``--robot`` specifications assembled into a run), ``stamps``
  (per-frame latency stamps), ``geometry_kernels`` (compiled nearest points and clearances
  of the scene oracle), ``help_texts`` (option help, importable without numpy);
* ``evaluation/``: scenario suites, simulated operators, baselines and metrics
  (``wallguard eval``); ``tuning/``: the parameter search over a suite;
* ``benchmarks/``: one module per ``wallguard bench`` target (printed medians and ratios,
  never timed tests);
* top-level modules: ``sim`` (closed-loop simulation of a scene: ``simulate``,
  ``SimulationResult``, ``write_outputs``), ``paper`` (the paper's experiments and their
  claims), ``outputs`` (the resumable output files of ``process`` and ``live --out``),
  ``files`` (atomic writes), ``plots`` (figures like the paper's Fig. 3 and 4),
  ``rerun_log`` (rerun recordings and reading them back).

The manual is in ``docs/`` beside the README.
"""

__version__ = "0.1.0"
