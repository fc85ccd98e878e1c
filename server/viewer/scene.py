"""What the viewer draws besides the robot: contact frames and force arrows, the feet, the ground grid.

viser's client applies a node's pose (``position``/``wxyz``) straight to its three.js object
in the frame the message arrives, but a change of a node's props (an arrow's points) goes
through React and lands a frame or more later.  So an arrow drawn at world coordinates
trails a moving foot.  Here every contact point is a frame node (``/contacts/<name>``) placed
by pose at the contact point (drawn in the plane ``y = DRAW_Y`` in front of the robot, where no
leg hides it: the walker is planar, y is only for show; the contact marker on the robot's toe or
heel link is drawn there too) and turned by pose along its force; its arrow is a child drawn
from the frame's origin along local +z, so its base is on the contact point in every
rendered frame, with the robot's links that arrive in the same (atomic) update.  Only the
arrow's length is a prop (a late length moves its tip, never its base).  The feet
(``/feet/<side>``) are frames at the heel along the sole, drawn as a line in their side's colour
and labelled L/R; the contact points on the robot's toe and heel links are magenta balls.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gaitlib.server.viewer.kinematics import MIN_FORCE

__all__ = ["DRAW_Y", "FORCE_COLORS", "MARKER_COLORS", "MARKER_RADIUS", "SIDE_COLORS", "ContactScene", "add_contact_markers", "add_ground_grid",
           "quat_z_to", "sides_of"]

# per side: the contact points on the robot's feet (magenta, cyan) and their force arrows (red, violet); the
# browser test tells them apart by colour
MARKER_COLORS = {"left": (255, 0, 255), "right": (0, 230, 230)}
FORCE_COLORS = {"left": (220, 30, 30), "right": (110, 40, 230)}
MARKER_RADIUS = 0.014  # m
DRAW_Y = -0.17  # m: the plane (in front of the robot, camera side) the contact points and forces are drawn in
SIDE_COLORS = {"left": (31, 119, 180), "right": (255, 127, 14)}  # blue, orange (the page's plots too)
_LENGTH_EPS = 4e-3  # m: arrow lengths closer than this are not re-sent (a props update is a React render)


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
        sides = sides_of(self.names)
        self.frames = [scene.add_frame(f"/contacts/{n}", show_axes=False) for n in self.names]
        self.arrows = [scene.add_arrows(f"/contacts/{n}/force", np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]]]),
                                        FORCE_COLORS[side], shaft_radius=0.008, head_radius=0.018, head_length=0.035,
                                        visible=False) for n, side in zip(self.names, sides)]
        self._length = [0.1] * len(self.names)
        self._visible = [False] * len(self.names)
        self.feet = {}
        for side in ("left", "right"):
            idx = [i for i, s in enumerate(sides) if s == side]
            if not idx:
                continue
            foot = scene.add_frame(f"/feet/{side}", show_axes=False)
            # the foot frame in its side's colour: its x axis along the sole, heel to toe, just under it
            # (no z line: it would hide the heel's force arrow)
            scene.add_line_segments(f"/feet/{side}/axes", np.array([[[0.0, 0.0, -0.004], [0.14, 0.0, -0.004]]]),
                                    SIDE_COLORS[side], thickness=0.006)
            # below the sole at the toe end: never over a force arrow (labels draw on top of everything)
            scene.add_label(f"/feet/{side}/label", "L" if side == "left" else "R", position=(0.16, 0.0, -0.03))
            self.feet[side] = (foot, idx)

    def update(self, points: np.ndarray, forces: np.ndarray, scale: float, show: bool) -> list[tuple[np.ndarray,
                                                                                                  np.ndarray]]:
        """Place every contact frame at its point (nc, 3; drawn at ``SIDE_OFFSET`` from it), turn it along its force (nc, 2: x, z) and
        size its arrow (``scale`` m per N); returns the drawn arrows as (base, tip) pairs in the world."""
        drawn = []
        for i, (frame, arrow) in enumerate(zip(self.frames, self.arrows)):
            p = np.array([points[i][0], DRAW_Y, points[i][2]], float)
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
            foot.position = (heel[0], DRAW_Y + 0.015, heel[2])
            foot.wxyz = _quat_about_y(-float(np.arctan2(d[2], d[0])))  # x along the sole, heel to toe
        return drawn


def add_contact_markers(scene: Any, urdf: Any, contact_names: Sequence[str], link_y: Sequence[float]) -> list[Any]:
    """A small ball at every contact point (``link_y``: the contact links' y), drawn in the robot's own
    link frames (the toe and heel links of the URDF), so it moves with the robot's meshes, and shifted
    to the plane ``y = DRAW_Y``; the arrows' bases must sit on them."""
    try:  # ViserUrdf keeps one frame per joint, named by the scene path of the joint's child link
        frames = {j.child: f for j, f in zip(urdf._urdf.joint_map.values(), urdf._joint_frames)}
    except AttributeError:  # another viser version: no markers
        return []
    return [scene.add_icosphere(f"{frames[n].name}/contact_marker", radius=MARKER_RADIUS, color=MARKER_COLORS[side],
                                subdivisions=2, cast_shadow=False, position=(0.0, DRAW_Y - float(y), 0.0))
            for n, side, y in zip(contact_names, sides_of(contact_names), link_y) if n in frames]


def add_ground_grid(scene: Any, x_lo: float, x_hi: float) -> list[Any]:
    """A ground grid over ``[x_lo, x_hi]`` (10 cm cells, 1 m sections) and a label at every metre."""
    lo, hi = np.floor(x_lo) - 1.0, np.ceil(x_hi) + 1.0
    width = float(hi - lo)
    handles = [scene.add_grid("/grid", width=width, height=1.0, cell_size=0.1, section_size=1.0,
                              position=((lo + hi) / 2, 0.0, 0.0005), shadow_opacity=0.0)]
    for k, x in enumerate(np.arange(lo, hi + 0.5)):
        handles.append(scene.add_label(f"/scale/m{k}", f"{x:g} m", position=(float(x), -0.45, 0.0)))
    return handles
