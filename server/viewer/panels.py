"""The viewer panel's uPlot plots of a clip: q of the actuated joints and u over one stride."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["PALETTE", "add_plots"]

PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def _series(names: Sequence[str]) -> tuple[dict, ...]:
    return ({"label": "t (s)"},) + tuple(
        {"label": n, "stroke": PALETTE[i % len(PALETTE)], "width": 1.5} for i, n in enumerate(names))


def add_plots(gui: Any, clip: Any) -> tuple[Any, Any]:
    """Add the q and u plots of ``clip`` (a playback Clip) to ``gui`` (in the current folder); their handles."""
    tr = clip.trajectory
    t = tr.t - tr.t[0]
    actuated = [n for n in tr.u_names if n in tr.q_names] or tr.q_names[3:]
    q_cols = tuple(np.asarray(tr.q[:, tr.q_names.index(n)], float) for n in actuated)
    u_cols = tuple(np.asarray(tr.u[:, i], float) for i in range(len(tr.u_names)))
    q_plot = gui.add_uplot((t,) + q_cols, _series(actuated), title="Joint angles q (rad) over one stride",
                           scales={"x": {"time": False, "auto": True}}, legend={"show": True}, aspect=1.4)
    u_plot = gui.add_uplot((t,) + u_cols, _series(tr.u_names), title="Joint torques u (N m) over one stride",
                           scales={"x": {"time": False, "auto": True}}, legend={"show": True}, aspect=1.4)
    return q_plot, u_plot
