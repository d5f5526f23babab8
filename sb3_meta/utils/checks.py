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


def _subject(name: str, owner: str | None) -> str:
    return f"{owner}: {name}" if owner else name


def check_count(name: str, value: Any, least: int = 1, owner: str | None = None, why: str | None = None) -> int:
    """
    :param name: the argument (or command-line flag) the value was given as, for the message
    :param value: the value to check
    :param least: the smallest allowed value
    :param owner: the class or function taking the argument, for the message (``None``: none)
    :param why: the reason, unit or alternative put in parentheses after the bound in the message, e.g. ``"the Stein
        kernel needs pairs"``, ``"meta-iterations"`` or ``"or None for one per core"`` (``None``: none)
    :return: ``value`` as an ``int``
    :raises ValueError: unless ``value`` is an integer ``>= least`` (``bool`` and ``2.0`` are not)
    """
    if not is_integer(value) or value < least:
        reason = f" ({why})" if why else ""
        raise ValueError(f"{_subject(name, owner)} must be an integer >= {least}{reason}, got {value!r}.")
    return int(value)


def check_bool(name: str, value: Any, owner: str | None = None) -> bool:
    """
    :param name: the argument the value was given as, for the message
    :param value: the value to check
    :param owner: the class or function taking the argument, for the message (``None``: none)
    :return: ``value`` as a ``bool``
    :raises ValueError: unless ``value`` is ``True`` or ``False``: a string such as ``"false"`` would be truthy
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{_subject(name, owner)} must be True or False, got {value!r} ({type(value).__name__}).")
    return bool(value)


def check_finite_number(
    name: str, value: Any, above: float | None = None, owner: str | None = None, why: str | None = None
) -> float:
    """
    :param name: the argument (or command-line flag) the value was given as, for the message
    :param value: the value to check
    :param above: a bound the value must exceed (``None``: any finite number)
    :param owner: the class or function taking the argument, for the message (``None``: none)
    :param why: the reason, unit or alternative put in parentheses after the bound in the message, as in
        :func:`check_count` (``None``: none)
    :return: ``value`` as a ``float``
    :raises ValueError: unless ``value`` is a finite real number (``> above`` when given)
    """
    if not is_number(value) or not np.isfinite(value) or (above is not None and not value > above):
        what = "a finite number" if above is None else f"a finite number > {above:g}"
        reason = f" ({why})" if why else ""
        raise ValueError(f"{_subject(name, owner)} must be {what}{reason}, got {value!r}.")
    return float(value)


def check_choice(name: str, value: Any, choices: tuple[Any, ...], owner: str | None = None) -> Any:
    """
    :param name: the argument the value was given as, for the message
    :param value: the value to check
    :param choices: the allowed values
    :param owner: the class or function taking the argument, for the message (``None``: none)
    :return: ``value``
    :raises ValueError: unless ``value`` is one of ``choices``
    """
    # Compared with their types: True == 1, and an array's == would not give one answer.
    if not any(type(value) is type(choice) and value == choice for choice in choices):
        raise ValueError(f"{_subject(name, owner)} must be one of {', '.join(map(repr, choices))}, got {value!r}.")
    return value


def check_finite_array(name: str, value: Any, shape: tuple[int, ...], owner: str | None = None) -> np.ndarray:
    """
    :param name: the argument the value was given as, for the message
    :param value: a number (the same in every entry) or an array-like of ``shape``
    :param shape: the shape the value broadcasts to
    :param owner: the class or function taking the argument, for the message (``None``: none)
    :return: a new float64 array of ``shape``
    :raises ValueError: unless ``value`` holds finite real numbers (not booleans or strings) and is a scalar or of
        ``shape``: as in gymnasium's ``Box``, a one-element list on a 2-D shape is a mistake, not a request to repeat it
    """
    expected = f"a finite number or an array of shape {tuple(shape)}"
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{_subject(name, owner)} must be {expected}, got {value!r}.") from None
    # numpy would turn "0.5" and True into numbers; neither is what a user means by a bound.
    if raw.dtype.kind not in "iuf" or (raw.ndim != 0 and raw.shape != tuple(shape)):
        got = f"shape {raw.shape}" if raw.dtype.kind in "iuf" else repr(value)
        raise ValueError(f"{_subject(name, owner)} must be {expected}, got {got}.")
    array = np.broadcast_to(raw.astype(np.float64), shape).copy()
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{_subject(name, owner)} must be {expected}, got {value!r} (NaN or inf).")
    return array
