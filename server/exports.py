"""The ``format=`` answers of /api/gaits/{gait_id} and /api/query: the controller formats of
``library.export`` as downloads (the format logic lives there; this is the HTTP layer).

A bad ``format`` or ``rate_hz`` is a 422 naming the field; the file is named after the gait
(or the query point) and the rate, with the format's suffix.
"""

from __future__ import annotations

from typing import Any

from fastapi.responses import Response
from gaitlib.library import export as X
from gaitlib.library.gait import Gait
from gaitlib.library.interpolate import Blend
from gaitlib.library.piecewise import RATE_RANGE
from gaitlib.library.trajectory import Trajectory
from gaitlib.server.errors import ApiError

__all__ = ["FORMAT_DOC", "blend_export", "check_format", "download", "gait_export"]

FORMAT_DOC = (f"Answer in a controller format instead of JSON: one of {list(X.FORMATS)} (ROS 2 JointTrajectory "
              "JSON with a sidecar, CSV with units, .npz, MATLAB v7.3 .mat, degree-5 Bezier per mode; server/API.md)")


def check_format(fmt: str | None) -> str | None:
    """``fmt`` when it is a format (or None); a 422 naming ``format`` otherwise."""
    if fmt is not None and fmt not in X.FORMATS:
        raise ApiError(422, f"format {fmt!r} is not one of {list(X.FORMATS)}", "format")
    return fmt


def download(traj: Trajectory, fmt: str, meta: dict[str, Any], name: str) -> Response:
    """``traj`` in format ``fmt`` as an attachment ``name<suffix>``."""
    try:
        body = X.export(traj, fmt, meta)
    except X.ExportError as e:  # e.g. too few samples per mode for the Bezier fit: rate_hz
        raise ApiError(422, str(e), e.field) from None
    return Response(body, media_type=X.MEDIA_TYPES[fmt],
                    headers={"Content-Disposition": f'attachment; filename="{name}{X.SUFFIXES[fmt]}"'})


def gait_export(library: Any, g: Gait, fmt: str, rate_hz: float) -> Response:
    """A stored gait's exact trajectory at ``rate_hz`` in ``fmt`` (409 when it has no arrays)."""
    if not g.solved or not g.has_arrays:
        raise ApiError(409, f"gait {g.gait_id!r} is {g.status} and has nothing to export"
                       + (f": {g.reason}" if g.reason else ""), "gait_id")
    lo, hi = RATE_RANGE
    if not lo <= rate_hz <= hi:
        raise ApiError(422, f"rate_hz = {rate_hz:g} is outside the valid range [{lo:g}, {hi:g}] Hz", "rate_hz")
    traj = g.trajectory().at(rate_hz)
    return download(traj, fmt, X.export_meta(library, traj, g.gait_id, g.footholds), f"{g.gait_id}-{rate_hz:g}hz")


def blend_export(library: Any, b: Blend, fmt: str) -> Response:
    """An interpolated blend in ``fmt``, sampled through its trajectory at the blend's rate (at a
    grid point: its gait's exact trajectory, not the stored samples)."""
    traj = b.trajectory().at(b.rate_hz) if b.method == "samples" else b
    name = "-".join([b.family] + [f"{k}{x:g}" for k, x in b.point.items()] + [f"{b.rate_hz:g}hz"])
    return download(traj, fmt, X.export_meta(library, b), name)
