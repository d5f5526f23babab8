"""Type checks of user-given values shared by every argument validation in the package."""

from __future__ import annotations

from typing import Any

import numpy as np


def is_integer(value: Any) -> bool:
    """:return: whether ``value`` is an integer (Python or numpy), ``bool`` excluded although it subclasses ``int``."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_number(value: Any) -> bool:
    """:return: whether ``value`` is a real number (Python or numpy), ``bool`` excluded."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
