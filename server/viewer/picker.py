"""The viewer's interpolated-gait picker: one number box per grid axis, never clamped.

A viser slider (or a number box with bounds) clamps a typed value to its range on its way to the
server while the box keeps showing what was typed: speed 0.7 played 0.55, rise 0.2 played 0.03
(issue 21).  So every axis here is a number box without bounds; its hint names the valid range
and the grid, and :func:`refusal` turns a point outside the grid into a plain message naming
the field and its valid range (the one the library's lookup gives), so nothing but the typed
point is ever played.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from gaitlib.generator.families import axis_units
from gaitlib.library.interpolate import QueryError

__all__ = ["BOX_STEP", "axis_box", "refusal"]

BOX_STEP = 0.001  # the boxes' step (and so their precision: 3 decimals, as the page's form)


def axis_box(gui: Any, name: str, values: Sequence[float]) -> Any:
    """A number box for axis ``name`` (grid ``values``) at the grid's middle value; disabled for a
    one-value axis.  No min/max: a value outside the grid reaches the server as typed."""
    unit = axis_units().get(name, "")
    lo, hi = float(values[0]), float(values[-1])
    mid = float(values[len(values) // 2])
    label = f"{name} ({unit})" if unit else name
    if hi <= lo:
        return gui.add_number(label, initial_value=lo, step=BOX_STEP, disabled=True,
                              hint="the only grid value of this axis")
    grid = ", ".join(f"{v:g}" for v in values)
    return gui.add_number(label, initial_value=mid, step=BOX_STEP,
                          hint=f"valid range [{lo:g}, {hi:g}] {unit}; grid: {grid}".replace("  ", " "))


def refusal(e: QueryError, playing: str | None) -> str:
    """The picker's message for a point the lookup refused: why (the field and its valid range, in
    the library's words), and that nothing else was played instead."""
    unit = axis_units().get(getattr(e, "field", None) or "", "")
    msg = str(e)
    if unit and unit not in msg:
        msg += f" ({unit})"
    still = f" Still playing `{playing}`." if playing else ""
    return f"**Not played:** {msg}.{still}"
