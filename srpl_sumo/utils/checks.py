"""Validation of settings: one helper set and one message format for every config of the project.

A refused value raises `ValueError("Owner.field: why, got value")`, one line that names the setting, so a
user who mistyped a config sees which field and why. Command-line argument types reuse the same checks.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Iterable
from typing import NoReturn


def message(owner: str, field: str, why: str, value: object) -> str:
    """The project's one format for a refused setting."""
    return f"{owner}.{field}: {why}, got {value!r}"


def fail(owner: str, field: str, why: str, value: object) -> NoReturn:
    """Raise the one-line ValueError for a refused setting (for checks that need their own condition)."""
    raise ValueError(message(owner, field, why, value))


def require(cond: bool, owner: str, field: str, why: str, value: object) -> None:
    """Raise the one-line ValueError unless `cond` holds."""
    if not cond:
        raise ValueError(message(owner, field, why, value))


def is_int(v: object) -> bool:
    """An int that is not a bool (True would otherwise pass as 1)."""
    return isinstance(v, int) and not isinstance(v, bool)


def is_number(v: object) -> bool:
    """A finite int or float that is not a bool."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _owner(obj: object) -> str:
    return type(obj).__name__


def positive_int(obj: object, *names: str, minimum: int = 1) -> None:
    """Each named attribute of `obj` is an int >= `minimum`."""
    for n in names:
        v = getattr(obj, n)
        why = "must be a positive int" if minimum == 1 else f"must be an int >= {minimum}"
        require(is_int(v) and v >= minimum, _owner(obj), n, why, v)


def positive_float(obj: object, *names: str, allow_zero: bool = False) -> None:
    """Each named attribute is a finite number > 0 (>= 0 with `allow_zero`)."""
    for n in names:
        v = getattr(obj, n)
        ok = is_number(v) and (v >= 0 if allow_zero else v > 0)
        require(ok, _owner(obj), n, "must be a finite number " + (">= 0" if allow_zero else "> 0"), v)


def unit_interval(obj: object, *names: str) -> None:
    """Each named attribute is a number in [0, 1]."""
    for n in names:
        v = getattr(obj, n)
        require(is_number(v) and 0.0 <= v <= 1.0, _owner(obj), n, "must be in [0, 1]", v)


def one_of(obj: object, name: str, choices: Iterable[object]) -> None:
    """The named attribute is one of `choices`."""
    choices = tuple(choices)
    v = getattr(obj, name)
    require(v in choices, _owner(obj), name, f"must be one of {', '.join(map(repr, choices))}", v)


def positive_ints(obj: object, name: str) -> tuple[int, ...]:
    """A non-empty sequence of positive ints (e.g. hidden sizes), returned as a tuple."""
    v = getattr(obj, name)
    ok = isinstance(v, (list, tuple)) and len(v) > 0 and all(is_int(h) and h >= 1 for h in v)
    require(ok, _owner(obj), name, "must be a non-empty sequence of positive ints", v)
    return tuple(v)


def cli_type(check: Callable[[float], bool], why: str, cast: Callable[[str], float] = int) -> Callable[[str], float]:
    """An argparse `type=` that casts and checks, refusing with the same wording as the configs."""

    def parse(text: str) -> float:
        try:
            v = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{why}, got {text!r}") from None
        if not check(v):
            raise argparse.ArgumentTypeError(f"{why}, got {text!r}")
        return v

    return parse


cli_positive_int = cli_type(lambda v: v >= 1, "must be a positive int")
"""argparse type for counts (episodes, workers, scenarios)."""
