"""Type aliases for annotations that several core modules share (nothing here runs).

- ``PathLike``: a file or folder path as callers give it (``str`` or ``os.PathLike``).
- ``Seed``: an explicit random seed or an existing ``numpy.random.Generator``
  (core.sim.synthetic.rng_from turns either into a Generator; never global state).
- ``ArrayLike``: anything numpy turns into an array (a list of numbers, a tuple, an ndarray).
- ``Segment``: a straight piece between two points, ((x0, y0), (x1, y1)).
"""

from __future__ import annotations

import os
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike

PathLike: TypeAlias = str | os.PathLike[str]
Seed: TypeAlias = int | np.random.Generator
Segment: TypeAlias = tuple[tuple[float, float], tuple[float, float]]

__all__ = ["ArrayLike", "PathLike", "Seed", "Segment"]
