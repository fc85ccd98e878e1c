"""The ghost: a second gait (stored or interpolated) drawn as a semi-transparent robot over the one
that plays, on the same clock, for comparing speeds or rises (issue 21, item 5).

It is a second copy of the URDF under ``/ghost`` (built the first time a ghost is chosen, then
hidden or shown), posed in the same atomic update as the robot from its own clip at the same
play time: at ``t_play`` it is ``t_play`` seconds into its own strides (its timeline never ends
before the main one's, so a faster gait walks ahead and a slower one falls behind, and both
start again together when the main timeline loops).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gaitlib.server.viewer.kinematics import urdf_path
from gaitlib.server.viewer.playback import Clip, frame_at

__all__ = ["GHOST_COLOR", "GHOST_ROOT", "Ghost", "ghost_q"]

GHOST_COLOR = (0.30, 0.55, 1.0, 0.35)  # RGBA: a light blue, semi-transparent robot
GHOST_ROOT = "/ghost"


def ghost_q(clip: Clip, t_play: float) -> np.ndarray:
    """The ghost's q at play time ``t_play``: ``t_play`` seconds into its own (unbounded) strides."""
    strides = max(1, int(math.floor(max(t_play, 0.0) / clip.duration)) + 1) if clip.duration > 0 else 1
    q, *_ = frame_at(clip, t_play, strides)
    return q


class Ghost:
    """The ghost robot of one client's scene (``target``: the viser client or server)."""

    def __init__(self, target: Any) -> None:
        self.target = target
        self.clip: Clip | None = None
        self.urdf: Any = None
        self._root: Any = None
        self._index: list[int] | None = None

    @property
    def label(self) -> str | None:
        return self.clip.label if self.clip is not None else None

    def set(self, clip: Clip | None) -> None:
        """Show ``clip`` as the ghost (None: hide it); ValueError if its q lacks the URDF's joints."""
        if clip is None:
            self.clip = None
            if self._root is not None:
                self._root.visible = False
            return
        if self.urdf is None:
            from viser.extras import ViserUrdf

            self._root = self.target.scene.add_frame(GHOST_ROOT, show_axes=False)
            self.urdf = ViserUrdf(self.target, urdf_path(), root_node_name=GHOST_ROOT, mesh_color_override=GHOST_COLOR)
        joints = list(self.urdf.get_actuated_joint_names())
        missing = sorted(set(joints) - set(clip.trajectory.q_names))
        if missing:
            raise ValueError(f"{clip.label}: its q_names lack the URDF joints {missing}")
        self._index = [clip.trajectory.q_names.index(n) for n in joints]
        self.clip = clip
        self._root.visible = True

    def pose(self, t_play: float) -> np.ndarray | None:
        """Pose the ghost at play time ``t_play`` (call inside the robot's atomic update); its q, or None."""
        if self.clip is None or self._index is None:
            return None
        q = ghost_q(self.clip, t_play)
        self.urdf.update_cfg(q[self._index])
        return q
