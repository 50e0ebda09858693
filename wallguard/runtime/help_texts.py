"""Help texts of the run specifications (``--nominal``), importable without numpy.

``wallguard live``'s parser is built for ``wallguard --help``; its option help must not
load the operators (numpy) it describes.
"""

from __future__ import annotations

#: What ``--nominal`` accepts (``wallguard.runtime.operators.operator_from_spec``).
SPEC_HELP = (
    "goal:X,Y[,SPEED] (head for a world point), constant:VX,VY (world frame), "
    "forward:SPEED (straight ahead in the robot frame), keys[:HOLD_S] (arrow keys held, "
    "a dead-man input: no key for HOLD_S seconds, default 0.7, and the intent is zero), "
    "joystick[:DEVICE] (evdev joystick or gamepad: /dev/input/eventN or part of its name), "
    "scene (the scene's own goal or velocity)"
)

__all__ = ["SPEC_HELP"]
