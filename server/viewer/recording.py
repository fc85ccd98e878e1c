"""The playback as a self-contained recording: one HTML file that plays without a server.

viser serializes a scene's messages with their timing (``ViserServer.get_scene_serializer``:
the scene so far, then every message with ``insert_sleep`` between frames) and
``StateSerializer.as_html`` puts the recording into viser's own client page (the client is one
self-contained HTML bundled in the wheel; it plays an embedded recording, looping, with a
play/pause bar), so the file opens from disk with no server and no network.

A client's scene cannot be serialized (viser records the server-wide scene), so the recording
is made on a private, headless viser server that no browser ever connects to: the robot,
contact markers, force arrows, feet, terrain and grid drawn by the same builders as a tab's,
posed frame by frame from the clip (and the ghost's, when there is one) at ``fps``.
"""

from __future__ import annotations

import numpy as np
from gaitlib.server.viewer.ghost import GHOST_COLOR, GHOST_ROOT, ghost_q
from gaitlib.server.viewer.kinematics import FORCE_SCALE, contact_points, urdf_path
from gaitlib.server.viewer.playback import Clip, frame_at
from gaitlib.server.viewer.scene import ContactScene, robot_urdf
from gaitlib.server.viewer.terrain import add_terrain

__all__ = ["RECORD_FPS", "record_html"]

RECORD_FPS = 30.0
_CAMERA_OFFSET = np.array([0.5, -2.4, 0.5])  # the side view of a tab ("side" preset)


def record_html(clip: Clip, strides: int = 3, speed: float = 1.0, ghost: Clip | None = None,
                fps: float = RECORD_FPS, force_scale: float = FORCE_SCALE) -> str:
    """The HTML recording of ``strides`` strides of ``clip`` played at ``speed`` x (with ``ghost`` drawn
    over it), ``fps`` frames per second of play."""
    import viser
    from gaitlib.generator.robot import default_robot
    from gaitlib.server.ports import free_port
    from viser.extras import ViserUrdf

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        scene = server.scene
        names = [f for side in ("left", "right") for f in default_robot().contact_frames[side]]
        scene.add_frame("/robot", show_axes=False)
        urdf = ViserUrdf(server, robot_urdf(), root_node_name="/robot")
        tr = clip.trajectory
        index = [tr.q_names.index(n) for n in urdf.get_actuated_joint_names()]
        urdf.update_cfg(np.zeros(len(index)))
        contacts = ContactScene(scene, urdf, names, contact_points(np.zeros(len(default_robot().q_names)), None, names))
        add_terrain(scene, clip, strides)
        ghost_urdf = None
        if ghost is not None:
            scene.add_frame(GHOST_ROOT, show_axes=False)
            ghost_urdf = ViserUrdf(server, urdf_path(), root_node_name=GHOST_ROOT, mesh_color_override=GHOST_COLOR)
            ghost_index = [ghost.trajectory.q_names.index(n) for n in ghost_urdf.get_actuated_joint_names()]
        title = clip.label + (f"  (ghost: {ghost.label})" if ghost is not None else "")
        scene.add_label("/title", title, position=(float(tr.q[0, tr.q_names.index("base_x")]), 0.0, 1.25))
        q0, *_ = frame_at(clip, 0.0, strides)
        x_mid = float(q0[tr.q_names.index("base_x")]) + 0.5 * (strides - 1) * float(clip.stride[0])
        target = np.array([x_mid, 0.0, 0.45])
        server.initial_camera.position = tuple(target + _CAMERA_OFFSET * max(1.0, 0.6 * strides))
        server.initial_camera.look_at = tuple(target)
        rec = server.get_scene_serializer()
        total = clip.duration * strides
        dt = speed / fps  # play time per recorded frame
        cols = [tr.contact_names.index(n) for n in names] if set(names) <= set(tr.contact_names) else None
        for i in range(int(np.ceil(total / dt)) + 1):
            t = min(i * dt, total)
            q, _, f, _ = frame_at(clip, t, strides)
            urdf.update_cfg(q[index])
            pts = contact_points(q, tr.q_names, names)
            contacts.update(pts, f[cols] if cols is not None else np.zeros((len(names), 2)), force_scale, True)
            if ghost_urdf is not None:
                ghost_urdf.update_cfg(ghost_q(ghost, t)[ghost_index])
            rec.insert_sleep(1.0 / fps)
        return rec.as_html()
    finally:
        server.stop()
