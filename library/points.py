"""A grid point written as text, ``FAMILY:AXIS=V[,AXIS=V...]``: the one parser of that syntax.

``gaitlib transition --from/--to``, a sweep's ``[[transitions]]`` ends (both through
``generator.transition.parse_point``, against the family registry) and a route's legs
(``library.route``, against the families and grid ranges of a library file) all write a
point this way.  ``parse_point(text, families)`` checks it against ``families``: each
family's axes in order, with the range its values must lie in; the result holds every axis
of the family, in the family's order.  A ``PointError`` (a ValueError) names what is wrong
and what is valid, without saying where the text came from (the caller prefixes that).

Imports only numpy and the standard library.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["AxisRange", "PointError", "parse_point"]

AxisRange = tuple[str, float, float]  # (axis name, lowest valid value, highest valid value)


class PointError(ValueError):
    """A point's text is not ``FAMILY:AXIS=V[,AXIS=V...]`` of a known family, every axis given,
    each value a number in its range; the message names the part and what is valid."""


def shown(v: float) -> str:
    """``v`` as short as it reads back exactly (``3``, ``0.55``; ``0.5500001``, never rounded)."""
    short = f"{v:g}"
    return short if float(short) == v else repr(float(v))


def _number(key: str, value: str, has_value: bool) -> float:
    try:
        v = float(value) if has_value else float("nan")
    except ValueError:
        v = float("nan")
    if not np.isfinite(v):
        raise PointError(f"{key} must be a number, got {value!r}")
    return v


def parse_point(text: str, families: Mapping[str, Sequence[AxisRange]]) -> tuple[str, dict[str, float]]:
    """``FAMILY:AXIS=V[,AXIS=V...]`` -> (family, {axis: value} in the family's axis order), every
    axis of the family given once and within its range (see the module docstring)."""
    name, sep, rest = str(text).partition(":")
    name = name.strip()
    if name not in families:
        raise PointError(f"unknown family {name!r}; valid: {sorted(families)}")
    axes = {a: (lo, hi) for a, lo, hi in families[name]}
    if not sep or not rest.strip():
        raise PointError(f"give the point as {name}:" + ",".join(f"{a}=V" for a in axes))
    given: dict[str, float] = {}
    for part in rest.split(","):
        key, eq, value = part.partition("=")
        key = key.strip()
        if key not in axes:
            raise PointError(f"family {name!r} has no axis {key!r}; its axes: {list(axes)}")
        if key in given:
            raise PointError(f"{key} is given twice; give each axis once")
        v = _number(key, value.strip(), bool(eq))
        lo, hi = axes[key]
        if not lo <= v <= hi:
            raise PointError(f"{key} = {shown(v)} is outside the valid range [{shown(lo)}, {shown(hi)}]")
        given[key] = v
    missing = [a for a in axes if a not in given]
    if missing:
        raise PointError(f"missing axis {missing} of family {name!r}")
    return name, {a: given[a] for a in axes}
