"""The basic value types every layer passes around: a planar pose and a person's state.

Both are frozen dataclasses in the odom/world frame. They return themselves from
``__deepcopy__``: an immutable value needs no copy, and a compiled frozen dataclass
cannot be rebuilt attribute by attribute (core/native.py).
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Pose:
    """Planar pose in the odom/world frame."""

    x: float
    y: float
    th: float

    def __deepcopy__(self, memo: dict[int, object]) -> Pose:
        return self  # immutable


@dataclasses.dataclass(frozen=True)
class PersonState:
    """Person pose with the walking direction ``th`` and world velocity (vx, vy).

    ``w`` is the rate of change of the walking direction.
    """

    x: float
    y: float
    th: float
    vx: float = 0.0
    vy: float = 0.0
    w: float = 0.0

    def __deepcopy__(self, memo: dict[int, object]) -> PersonState:
        return self  # immutable
