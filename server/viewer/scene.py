"""What the viewer draws besides the robot: contact markers and force arrows, the feet, the ground grid.

Everything about a foot hangs on the robot's own foot links (the toe and heel links of the URDF
that ``ViserUrdf`` poses): the contact marker (a ball), the force arrow's frame and the foot's
line and label are children of those link frames, drawn in the plane ``y = DRAW_Y`` in front of
the robot (where no leg hides them; the walker is planar, y is only for show).  So an arrow's
base sits on its contact point in every rendered frame, whatever viser's client renders
between two scene updates: viser's atomic update is not a hard guarantee (its message windows
can end inside a frame's messages, and the rest of that frame is then superseded by the next
frame's), and an arrow posed in the world beside a link posed by the URDF was seen 28 mm off its
foot at touchdown, the foot moving a frame's worth.  Per frame only the arrows' orientations
(the world force turned into its link's frame) are sent, with their lengths (props, when they
change by more than 4 mm: a late length moves the tip, never the base) and visibility.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gaitlib.server.viewer.kinematics import MIN_FORCE

__all__ = ["DRAW_Y", "FORCE_COLORS", "MARKER_COLORS", "MARKER_RADIUS", "SIDE_COLORS", "ContactScene", "add_ground_grid",
           "quat_z_to", "robot_urdf", "sides_of"]

ROBOT_ROUGHNESS = 0.6  # the links' surface: a matte plastic (metallic 0)


def robot_urdf() -> Any:
    """The robot's URDF (``yourdfpy.URDF``, for ``ViserUrdf``), each link mesh with its URDF colour as a
    matte, non-metallic PBR material.  The meshes carry only colours, which trimesh exports without a
    material, and glTF reads a missing material as fully metallic: a metal reflects only its
    environment, so the robot drew black where the player has no environment map (software WebGL).
    One per caller: ``ViserUrdf`` poses the URDF object it is given."""
    import trimesh
    import yourdfpy
    from gaitlib.server.viewer.kinematics import urdf_path

    urdf = yourdfpy.URDF.load(urdf_path(), build_scene_graph=True)
    for mesh in urdf.scene.geometry.values():
        color = np.asarray(mesh.visual.main_color, float) / 255.0
        mesh.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
            baseColorFactor=color, metallicFactor=0.0, roughnessFactor=ROBOT_ROUGHNESS))
    return urdf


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


class ContactScene:
    """The contact markers, force arrows and feet of one scene, on the foot links of ``urdf`` (a ViserUrdf)."""

    def __init__(self, scene: Any, urdf: Any, contact_names: Sequence[str], q0_points: np.ndarray) -> None:
        """``q0_points`` (nc, 3): the contact points at q = 0 (their y: the links' y; the feet's shape)."""
        self.names = list(contact_names)
        self.urdf = urdf
        self.links = _link_frames(urdf, self.names)
        sides = sides_of(self.names)
        pts = np.asarray(q0_points, float)
        rot0 = [self.rotation(n) for n in self.names]
        self.markers, self.frames, self.arrows = [], [], []
        for n, side, p in zip(self.names, sides, pts):
            base = self.links[n]
            at = (0.0, DRAW_Y - float(p[1]), 0.0)  # the link's origin is the contact point
            self.markers.append(scene.add_icosphere(f"{base}/contact_marker", radius=MARKER_RADIUS,
                                                    color=MARKER_COLORS[side], subdivisions=2, cast_shadow=False,
                                                    position=at))
            frame = scene.add_frame(f"{base}/force_frame", show_axes=False, position=at)
            self.frames.append(frame)
            self.arrows.append(scene.add_arrows(f"{base}/force_frame/force", np.array([[[0.0, 0.0, 0.0],
                                                                                        [0.0, 0.0, 0.1]]]),
                                                FORCE_COLORS[side], shaft_radius=0.008, head_radius=0.018,
                                                head_length=0.035, visible=False))
        self._length = [0.1] * len(self.names)
        self._visible = [False] * len(self.names)
        for side in ("left", "right"):
            idx = [i for i, s_ in enumerate(sides) if s_ == side]
            if idx:
                self._add_foot(scene, side, idx[0], idx[-1], pts, rot0)

    def _add_foot(self, scene: Any, side: str, toe: int, heel: int, pts: np.ndarray, rot0: list) -> None:
        """The foot's line (heel to toe, just under the sole, in its side's colour) and its L/R label below the
        toe, on the heel link (the foot is rigid: drawn once)."""
        sole = rot0[heel].T @ (pts[toe] - pts[heel])  # heel to toe in the heel link's frame
        sole[1] = 0.0
        u = sole / max(float(np.linalg.norm(sole)), 1e-9)
        down = np.cross(u, [0.0, 1.0, 0.0])  # in the sagittal plane, 90 degrees from the sole
        down = down if down @ (rot0[heel].T @ [0.0, 0.0, -1.0]) > 0 else -down
        y = np.array([0.0, DRAW_Y + 0.015 - float(pts[heel][1]), 0.0])
        base = self.links[self.names[heel]]
        scene.add_line_segments(f"{base}/foot_line", np.array([[y + 0.004 * down, y + 0.004 * down + 0.14 * u]]),
                                SIDE_COLORS[side], thickness=0.006)
        # below the sole at the toe end: never over a force arrow (labels draw on top of everything)
        scene.add_label(f"{base}/foot_label", "L" if side == "left" else "R",
                        position=tuple(y + 0.16 * u + 0.03 * down))

    def rotation(self, name: str) -> np.ndarray:
        """The world rotation (3, 3) of contact ``name``'s link, as the URDF is posed now."""
        return np.asarray(self.urdf._urdf.get_transform(name), float)[:3, :3]

    def update(self, points: np.ndarray, forces: np.ndarray, scale: float, show: bool) -> list[tuple[np.ndarray,
                                                                                                  np.ndarray]]:
        """Turn every arrow along its contact's force (nc, 2: x, z; in its link's frame, the URDF posed at the
        same sample first) and size it (``scale`` m per N); returns the drawn arrows as world (base, tip)
        pairs (``points`` (nc, 3): the contact points, for that)."""
        drawn = []
        for i, (frame, arrow) in enumerate(zip(self.frames, self.arrows)):
            f3 = np.array([forces[i][0], 0.0, forces[i][1]], float)
            mag = float(np.linalg.norm(f3))
            on = show and mag >= MIN_FORCE
            if on:
                frame.wxyz = quat_z_to(self.rotation(self.names[i]).T @ f3)
                length = mag * scale
                if abs(length - self._length[i]) > _LENGTH_EPS:
                    self._length[i] = length
                    arrow.points = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, length]]], np.float32)
                p = np.array([points[i][0], DRAW_Y, points[i][2]], float)
                drawn.append((p, p + f3 * scale))
            if on != self._visible[i]:
                self._visible[i] = on
                arrow.visible = on
        return drawn


def _link_frames(urdf: Any, names: Sequence[str]) -> dict[str, str]:
    """The scene path of each contact link's frame in ``urdf`` (ViserUrdf keeps one frame per joint, named by
    the scene path of the joint's child link); ValueError naming what is missing."""
    try:
        frames = {j.child: f.name for j, f in zip(urdf._urdf.joint_map.values(), urdf._joint_frames)}
    except AttributeError as e:  # another viser version
        raise ValueError(f"this viser's ViserUrdf keeps no joint frames ({e}): the contacts cannot be drawn") from None
    missing = [n for n in names if n not in frames]
    if missing:
        raise ValueError(f"the URDF has no links {missing} for the contacts")
    return frames


def add_ground_grid(scene: Any, x_lo: float, x_hi: float) -> list[Any]:
    """A ground grid over ``[x_lo, x_hi]`` (10 cm cells, 1 m sections) and a label at every metre."""
    lo, hi = np.floor(x_lo) - 1.0, np.ceil(x_hi) + 1.0
    width = float(hi - lo)
    handles = [scene.add_grid("/grid", width=width, height=1.0, cell_size=0.1, section_size=1.0,
                              position=((lo + hi) / 2, 0.0, 0.0005), shadow_opacity=0.0)]
    for k, x in enumerate(np.arange(lo, hi + 0.5)):
        handles.append(scene.add_label(f"/scale/m{k}", f"{x:g} m", position=(float(x), -0.45, 0.0)))
    return handles
