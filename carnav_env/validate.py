"""Checks for the frozen config dataclasses, with one error format for the whole project.

Every failure is a ``ValueError`` reading ``Owner.field=value is invalid: why``, so a
bad setting is named with its value wherever it was given (Python, TOML, a CLI flag).
Booleans are not numbers here: ``True`` for a length is a mistake, not 1.0.
"""

from __future__ import annotations

import math


def invalid(owner: str, name: str, value: object, why: str) -> ValueError:
    """The error for ``owner.name = value`` (raise it)."""
    return ValueError(f"{owner}.{name}={value!r} is invalid: {why}")


def check(cond: bool, owner: str, name: str, value: object, why: str) -> None:
    """Raise :func:`invalid` unless ``cond``."""
    if not cond:
        raise invalid(owner, name, value, why)


def is_number(value: object) -> bool:
    """An int or float, not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def finite(owner: str, **values: object) -> None:
    """Each value is a finite number."""
    for name, v in values.items():
        check(is_number(v) and math.isfinite(v), owner, name, v, "must be a finite number")  # type: ignore[arg-type]


def positive(owner: str, **values: object) -> None:
    """Each value is a finite number > 0."""
    for name, v in values.items():
        ok = is_number(v) and math.isfinite(v) and v > 0  # type: ignore[arg-type,operator]
        check(ok, owner, name, v, "must be a finite number > 0")


def non_negative(owner: str, **values: object) -> None:
    """Each value is a finite number >= 0."""
    for name, v in values.items():
        ok = is_number(v) and math.isfinite(v) and v >= 0  # type: ignore[arg-type,operator]
        check(ok, owner, name, v, "must be a finite number >= 0")


def positive_or_inf(owner: str, **values: object) -> None:
    """Each value is a number > 0, ``inf`` meaning no limit."""
    for name, v in values.items():
        check(is_number(v) and v > 0, owner, name, v, "must be > 0 (inf for no limit)")  # type: ignore[operator]


def integer(owner: str, name: str, value: object, minimum: int) -> None:
    """``value`` is an int (not a bool) >= ``minimum``."""
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= minimum
    check(ok, owner, name, value, f"must be an integer >= {minimum}")


def at_least(owner: str, name: str, value: object, lo_name: str, lo: float) -> None:
    """``value`` is a finite number >= the setting ``lo_name`` (whose value is ``lo``)."""
    ok = is_number(value) and math.isfinite(value) and value >= lo  # type: ignore[arg-type,operator]
    check(ok, owner, name, value, f"must be a finite number >= {lo_name}={lo!r}")


def in_range(
    owner: str, name: str, value: object, lo: float, hi: float, include_lo: bool = True
) -> None:
    """``value`` is a finite number in ``[lo, hi]`` (or ``(lo, hi]``)."""
    ok = is_number(value) and math.isfinite(value)  # type: ignore[arg-type]
    ok = ok and (lo <= value if include_lo else lo < value) and value <= hi  # type: ignore[operator]
    check(ok, owner, name, value, f"must be in {'[' if include_lo else '('}{lo}, {hi}]")


__all__ = [
    "invalid",
    "check",
    "is_number",
    "finite",
    "positive",
    "non_negative",
    "positive_or_inf",
    "integer",
    "at_least",
    "in_range",
]
