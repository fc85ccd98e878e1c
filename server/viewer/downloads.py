"""What the viewer lets a user take away: the shown trajectory as a file, and the playback as a recording.

The trajectory files are the REST exports' (``library.export``: the same ``select`` and formats
as ``gaitlib export`` and ``/api/gaits/{id}?format=`` / ``/api/query?format=``), of what the tab
plays: a stored gait's exact trajectory, or the interpolated blend at its point, at 100 Hz.
The recording is ``recording.record_html``: one HTML file that plays the scene without a server.
"""

from __future__ import annotations

from typing import Any

from gaitlib.library import export as X
from gaitlib.server.viewer.playback import INTERP_RATE_HZ, Clip

__all__ = ["DOWNLOAD_FORMATS", "file_stem", "trajectory_file"]

DOWNLOAD_FORMATS = {"csv": "CSV (units, stance)", "joint_trajectory": "JointTrajectory JSON (ROS 2)"}


def file_stem(clip: Clip, rate_hz: float = INTERP_RATE_HZ) -> str:
    """``flat-speed0.500-100hz`` (a stored gait) or ``flat-speed0.525-100hz`` (a point): the REST exports' names."""
    src = clip.source or {}
    if "gait_id" in src:
        return f"{src['gait_id']}-{rate_hz:g}hz"
    return "-".join([src.get("family", "gait")] + [f"{k}{x:g}" for k, x in dict(src.get("point") or {}).items()]
                    + [f"{rate_hz:g}hz"])


def trajectory_file(lib: Any, clip: Clip, fmt: str, rate_hz: float = INTERP_RATE_HZ) -> tuple[str, bytes]:
    """``(file name, bytes)`` of what ``clip`` plays in export format ``fmt`` (``library.export.FORMATS``);
    ``library.export.ExportError`` / ``QueryError`` name what is wrong."""
    src = clip.source or {}
    if "gait_id" in src:
        traj, meta = X.select(lib, gait=src["gait_id"], rate_hz=rate_hz)
    elif "family" in src:
        point = dict(src.get("point") or {})
        speed = point.pop("speed", None)
        traj, meta = X.select(lib, family=src["family"], params=point, speed=speed, rate_hz=rate_hz,
                              allow_uncertified=True)
    else:
        raise ValueError(f"{clip.label}: it names no stored gait or query point to export")
    return file_stem(clip, rate_hz) + X.SUFFIXES[fmt], X.export(traj, fmt, meta)
