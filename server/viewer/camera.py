"""The camera presets of one tab: "side" (a fixed side view), "follow" (moves with the robot at the
offset the user left), "feet" (a close side view of the feet, following them), "free" (stays put)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from gaitlib.server.viewer.kinematics import contact_points

__all__ = ["FIXED_OFFSETS", "SIDE_OFFSET", "Camera"]

FIXED_OFFSETS = {"feet": np.array([0.05, -0.55, 0.1])}  # camera position - target of a fixed view
SIDE_OFFSET = np.array([0.5, -2.1, 0.4])  # the others' view when aimed


class Camera:
    """Aims and follows one viser client's camera (``client.camera``) for a preset."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self._aimed: tuple[float, np.ndarray] = (0.0, SIDE_OFFSET)  # when it was last aimed, and its offset

    @staticmethod
    def target(preset: str, q: np.ndarray, q_names: Sequence[str], contact_names: Sequence[str]) -> np.ndarray:
        """What the camera looks at: the body (below the hip), or for "feet" the feet."""
        names = list(q_names)
        if preset == "feet":
            pts = contact_points(q, names, contact_names)
            return np.array([float(pts[:, 0].mean()), 0.0, float(pts[:, 2].min()) + 0.03])
        return np.array([q[names.index("base_x")], 0.0, q[names.index("base_z")] - 0.2])

    def follow(self, preset: str, target: np.ndarray) -> None:
        """Move the camera with ``target``: a fixed view at its offset, "follow" at the offset the user left."""
        cam = self.client.camera
        look = np.asarray(cam.look_at, float)
        if np.linalg.norm(target - look) < 0.01:
            return
        offset = np.asarray(cam.position, float) - look
        if preset in FIXED_OFFSETS:
            offset = FIXED_OFFSETS[preset]
        elif time.monotonic() - self._aimed[0] < 2.0:  # the client may not have reported the preset's view yet
            offset = self._aimed[1]
        cam.position = target + offset
        cam.look_at = target

    def aim(self, preset: str, target: np.ndarray) -> None:
        """The preset's view of ``target`` (a side view unless a fixed one); nothing before the client's camera
        state arrived."""
        try:
            cam = self.client.camera
            offset = FIXED_OFFSETS.get(preset, SIDE_OFFSET)
            self._aimed = (time.monotonic(), offset)
            cam.position = target + offset
            cam.look_at = target
            cam.up_direction = (0.0, 0.0, 1.0)
        except (AssertionError, ValueError):  # no camera state yet
            pass
