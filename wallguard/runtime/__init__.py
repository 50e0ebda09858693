"""The loop and its back-ends: everything a run is made of, whatever its use.

* ``loop``: :class:`~wallguard.runtime.loop.Loop` (one frame: perceive, model, track,
  drive) and the drivers of it in time (``run_live``, on a real or a virtual clock);
* ``stamps``: per-frame monotonic timestamps and latency percentiles;
* ``frame_sources``: where frames come from in time (rendered scenes, replayed recordings);
* ``perceivers``: frame -> obstacles (the perception pipeline, the scene oracle, recorded
  ground truth);
* ``robot_backends``: where wheel speeds go (simulated robots, the Create 2, none);
* ``operators``: the operator's intent X'_e (goal, constant, keyboard);
* ``session``: ``--sensor`` / ``--robot`` specifications assembled into a run.
"""
