"""Renamed names: the one place where every old keyword, attribute and config key of the package is mapped onto
its new name and warned about (a ``DeprecationWarning`` that names the new name).

An old name keeps working for one release after its rename (:data:`REMOVED_IN`), then goes.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable, Mapping
from typing import Any, Generic, ParamSpec, TypeVar, cast, overload

P = ParamSpec("P")
R = TypeVar("R")
T = TypeVar("T")

#: the release that removes the names renamed in this one
REMOVED_IN = "0.3.0"


def renamed_message(old: str, new: str, where: str = "") -> str:
    """
    :param old: the old name
    :param new: the name that replaces it
    :param where: what holds the name (a function, a config file and key), for the message
    :return: the warning's text; it always starts with ``sb3-meta renamed`` (a filter for all of them)
    """
    place = f" ({where})" if where else ""
    return f"sb3-meta renamed {old!r} to {new!r}{place}: use {new!r}, the old name stops working in sb3-meta {REMOVED_IN}."


def warn_renamed(old: str, new: str, where: str = "", stacklevel: int = 2) -> None:
    """
    Warn that ``old`` is now ``new``.

    :param old: the old name
    :param new: the new name
    :param where: what holds the name, for the message
    :param stacklevel: as ``warnings.warn``'s, counted from the caller of this function (2: the caller's caller)
    """
    warnings.warn(renamed_message(old, new, where), DeprecationWarning, stacklevel=stacklevel + 1)


def rename_keys(
    mapping: Mapping[str, Any],
    renames: Mapping[str, str],
    where: str = "",
    warn: bool = True,
    stacklevel: int = 2,
) -> dict[str, Any]:
    """
    Move the values of old keys to their new keys.

    :param mapping: keyword arguments or a config mapping
    :param renames: old name -> new name
    :param where: what holds the keys, for the messages (e.g. ``"run.yaml: maml_kwargs"``)
    :param warn: warn once per old key found (``False``: files the package wrote itself, such as a run folder's
        ``config.json``, which the user did not write and need not change)
    :param stacklevel: as for :func:`warn_renamed`, counted from the caller of this function
    :return: a new dict, in the same key order, with every old key under its new name
    :raises TypeError: if both an old key and its new key are given
    """
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        new = renames.get(key)
        if new is None:
            out[key] = value
            continue
        if new in mapping:
            place = f"{where}: " if where else ""
            raise TypeError(f"{place}got both {key!r} and {new!r}; {key!r} is the old name of {new!r}, give only {new!r}.")
        if warn:
            warn_renamed(key, new, where, stacklevel=stacklevel + 1)
        out[new] = value
    return out


def renamed_kwargs(**renames: str) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """
    Let a function take the old names of its renamed keyword arguments, with a warning.

    :param renames: old keyword -> new keyword
    :return: the decorator (the decorated function keeps its signature, which has the new names only)
    """

    def decorator(function: Callable[P, R]) -> Callable[P, R]:
        name = function.__qualname__
        where = f"{name.removesuffix('.__init__')}()"  # a class's constructor: MAML(), not MAML.__init__()

        @functools.wraps(function)
        def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
            if not renames.keys().isdisjoint(kwargs):
                # A TypeError, as Python's own for a keyword given twice.
                kwargs = rename_keys(kwargs, renames, where, stacklevel=2)  # type: ignore[assignment]
            return function(*args, **kwargs)

        return wrapper

    return decorator


class RenamedAttribute(Generic[T]):
    """
    The old name of a renamed attribute, as a class attribute: it reads (and sets) the new one, warning each time::

        class MAML:
            num_inner_steps = RenamedAttribute[int]("n_inner_steps")

    A data descriptor, so that an old name left in an instance's ``__dict__`` (SB3's ``load`` puts a saved model's
    data there) never hides the new attribute.

    :param new: the attribute's new name
    :param settable: whether the old name can be set too (``False``: read-only, as a property without setter)
    """

    def __init__(self, new: str, settable: bool = True) -> None:
        self.new = new
        self.settable = settable
        self.old = ""
        self.__doc__ = f"Deprecated alias of ``{new}`` (warns; removed in sb3-meta {REMOVED_IN})."

    def __set_name__(self, owner: type, name: str) -> None:
        self.old = name

    @overload
    def __get__(self, instance: None, owner: type | None = None) -> RenamedAttribute[T]: ...

    @overload
    def __get__(self, instance: object, owner: type | None = None) -> T: ...

    def __get__(self, instance: object | None, owner: type | None = None) -> T | RenamedAttribute[T]:
        if instance is None:
            return self
        self._warn(instance)
        return cast(T, getattr(instance, self.new))

    def __set__(self, instance: object, value: T) -> None:
        if not self.settable:
            raise AttributeError(f"{type(instance).__name__}.{self.old} is read-only (a deprecated alias of {self.new}).")
        self._warn(instance)
        setattr(instance, self.new, value)

    def _warn(self, instance: object) -> None:
        owner = type(instance).__name__
        # stacklevel 3: past this method and __get__/__set__, at the code that used the old name.
        warn_renamed(f"{owner}.{self.old}", f"{owner}.{self.new}", stacklevel=3)
