"""The paper's discrete actions: forward 0.1 m, turn left or right 10 degrees, stop."""

from __future__ import annotations

from enum import IntEnum


class Action(IntEnum):
    """The robot's actions (``STOP`` ends an episode). The order is the one-hot order of the
    datasets' ``action`` and of every policy's output."""

    FORWARD = 0
    LEFT = 1
    RIGHT = 2
    STOP = 3


ACTION_NAMES = [a.name.lower() for a in Action]  # "forward", "left", "right", "stop"
