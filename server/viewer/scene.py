"""What the viewer draws besides the robot: contact frames and force arrows, the feet, the ground grid.

viser's client applies a node's pose (``position``/``wxyz``) straight to its three.js object
in the frame the message arrives, but a change of a node's props (an arrow's points) goes
through React and lands a frame or more later.  So an arrow drawn at world coordinates
trails a moving foot.  Here every contact point is a frame node (``/contacts/<name>``) placed
by pose at the contact point and turned by pose along its force; its arrow is a child drawn
from the frame's origin along local +z, so its base is on the contact point in every
rendered frame, with the robot's links that arrive in the same (atomic) update.  Only the
arrow's length is a prop (a late length moves its tip, never its base).  The feet
(``/feet/<side>``) are frames at the heel along the sole, coloured and labelled left/right.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gaitlib.server.viewer.kinematics import MIN_FORCE

__all__ = ["SIDE_COLORS", "ContactScene", "add_ground_grid", "quat_z_to", "sides_of"]

SIDE_COLORS = {"left": (31, 119, 180), "right": (255, 127, 14)}  # blue, orange (the page's plots too)
_FORCE_COLOR = (220, 30, 30)
_LENGTH_EPS = 2e-4  # m: arrow lengths closer than this are not re-sent


def sides_of(contact_names: Sequence[str]) -> list[str]:
    """"left"/"right" of each contact name (by its prefix)."""
    return ["left" if n.startswith("left") else "right" for n in contact_names]


def quat_z_to(d: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) that turns +z onto the direction ``d`` (3,)."""
    d = np.asarray(d, float)
    n = np.linalg.norm(d)
    if n == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    d = d / n
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ d)
    if c < -1.0 + 1e-12:  # straight down: half a turn about x
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, d)
    w = 1.0 + c
    q = np.array([w, *axis])
    return q / np.linalg.norm(q)


def _quat_about_y(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, np.sin(angle / 2), 0.0])


class ContactScene:
    """The contact frames with their force arrows and the two feet, of one client's scene."""

    def __init__(self, scene: Any, contact_names: Sequence[str]) -> None:
        self.names = list(contact_names)
        self.frames = [scene.add_frame(f"/contacts/{n}", show_axes=False) for n in self.names]
        self.arrows = [scene.add_arrows(f"/contacts/{n}/force", np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]]]),
                                        _FORCE_COLOR, shaft_radius=0.008, head_radius=0.018, head_length=0.035,
                                        visible=False) for n in self.names]
        self._length = [0.1] * len(self.names)
        self._visible = [False] * len(self.names)
        sides = sides_of(self.names)
        self.feet = {}
        for side in ("left", "right"):
            idx = [i for i, s in enumerate(sides) if s == side]
            if not idx:
                continue
            foot = scene.add_frame(f"/feet/{side}", show_axes=True, axes_length=0.06, axes_radius=0.004)
            scene.add_icosphere(f"/feet/{side}/dot", radius=0.012, color=SIDE_COLORS[side])
            scene.add_label(f"/feet/{side}/label", "L" if side == "left" else "R", position=(0.0, -0.05, 0.03))
            self.feet[side] = (foot, idx)

    def update(self, points: np.ndarray, forces: np.ndarray, scale: float, show: bool) -> list[tuple[np.ndarray,
                                                                                                  np.ndarray]]:
        """Place every contact frame at its point (nc, 3), turn it along its force (nc, 2: x, z) and
        size its arrow (``scale`` m per N); returns the drawn arrows as (base, tip) pairs in the world."""
        drawn = []
        for i, (frame, arrow) in enumerate(zip(self.frames, self.arrows)):
            p = np.asarray(points[i], float)
            f3 = np.array([forces[i][0], 0.0, forces[i][1]], float)
            mag = float(np.linalg.norm(f3))
            frame.position = p
            on = show and mag >= MIN_FORCE
            if on:
                frame.wxyz = quat_z_to(f3)
                length = mag * scale
                if abs(length - self._length[i]) > _LENGTH_EPS:
                    self._length[i] = length
                    arrow.points = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, length]]], np.float32)
                drawn.append((p, p + f3 * scale))
            if on != self._visible[i]:
                self._visible[i] = on
                arrow.visible = on
        for foot, idx in self.feet.values():
            toe, heel = np.asarray(points[idx[0]], float), np.asarray(points[idx[-1]], float)
            d = toe - heel
            foot.position = heel
            foot.wxyz = _quat_about_y(-float(np.arctan2(d[2], d[0])))  # x along the sole, heel to toe
        return drawn


def add_ground_grid(scene: Any, x_lo: float, x_hi: float) -> list[Any]:
    """A ground grid over ``[x_lo, x_hi]`` (10 cm cells, 1 m sections) and a label at every metre."""
    lo, hi = np.floor(x_lo) - 1.0, np.ceil(x_hi) + 1.0
    width = float(hi - lo)
    handles = [scene.add_grid("/grid", width=width, height=1.0, cell_size=0.1, section_size=1.0,
                              position=((lo + hi) / 2, 0.0, 0.0005), shadow_opacity=0.0)]
    for k, x in enumerate(np.arange(lo, hi + 0.5)):
        handles.append(scene.add_label(f"/scale/m{k}", f"{x:g} m", position=(float(x), -0.45, 0.0)))
    return handles
