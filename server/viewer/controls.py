"""The viewer panel's controls of one session: status, stored and interpolated gaits, a route, playback,
the ghost, downloads, plots and the legend (``build_controls`` makes them on the session it is given).
Their callbacks are wired by the session (``Session._connect_callbacks``)."""

from __future__ import annotations

from typing import Any

from gaitlib.server.viewer.downloads import DOWNLOAD_FORMATS
from gaitlib.server.viewer.kinematics import FORCE_SCALE
from gaitlib.server.viewer.tabs import CAMERA_PRESETS

__all__ = ["LEGEND", "MAX_STRIDES", "NONE_OPTION", "NO_GHOST", "build_controls"]

MAX_STRIDES = 10
NONE_OPTION = "(no solved gait)"
NO_GHOST = "(none)"

LEGEND = ("**Left** foot: blue line, **L**, contact points magenta, forces red. **Right** foot: orange line, **R**, "
          "contact points cyan, forces violet (drawn in front of the robot); "
          "grid: 10 cm cells, 1 m lines. Keys: Space play/pause, \u2190/\u2192 one frame.")


def build_controls(s: Any) -> None:
    """The status line, the legend and the folders on session ``s``: stored gaits, interpolated gait, route,
    playback, ghost, downloads, plots."""
    gui = s.client.gui
    s.status = gui.add_markdown("**Loading...**")
    with gui.add_folder("Stored gaits", expand_by_default=False):
        s.gait_dd = gui.add_dropdown("Gait", (NONE_OPTION,), disabled=True)
        s.play_stored_btn = gui.add_button("Play stored gait", disabled=True)
        s.refresh_btn = gui.add_button("Refresh list")
    with gui.add_folder("Interpolated gait", expand_by_default=False):
        s.family_dd = gui.add_dropdown("Family", ("(none)",), disabled=True)
        s.axes_folder = gui.add_folder("Parameters")
        s.play_interp_btn = gui.add_button("Play interpolated", disabled=True)
        s.interp_msg = gui.add_markdown("")
    with gui.add_folder("Route", expand_by_default=False):
        s.route_box = gui.add_text("Route", initial_value="", hint="legs FAMILY:AXIS=V[,AXIS=V...]:strides=N or "
                                      ":steps=N separated by ';', e.g. flat:speed=0.5:strides=2;"
                                      "flat:speed=0.55:strides=2")
        s.play_route_btn = gui.add_button("Play route")
        s.route_msg = gui.add_markdown("")
    _build_playback(s)
    with gui.add_folder("Compare (ghost)", expand_by_default=False):
        s.ghost_dd = gui.add_dropdown("Ghost", (NO_GHOST,), hint="a second stored gait drawn as a light "
                                         "blue, see-through robot on the same clock")
        s.ghost_point_btn = gui.add_button("Ghost the interpolated point", disabled=True)
        s.ghost_msg = gui.add_markdown("")
    with gui.add_folder("Download", expand_by_default=False):
        s.download_btns = {fmt: gui.add_button(f"Download {label}") for fmt, label in DOWNLOAD_FORMATS.items()}
        s.record_btn = gui.add_button("Save recording (HTML, opens without a server)",
                                         hint="the strides shown, at the speed shown, with the ghost")
        s.download_msg = gui.add_markdown("")
    with gui.add_folder("Plots", expand_by_default=False):
        s.plot_folder = gui.add_folder("Joint angles and torques")
    s.legend = gui.add_markdown(LEGEND)

def _build_playback(s: Any) -> None:
    """Play/pause, frame stepping (also Space and the arrow keys), the timeline, camera and forces."""
    gui = s.client.gui
    with gui.add_folder("Playback"):
        s.play_btn = gui.add_button("Pause")
        s.step_btns = gui.add_button_group("Frame", ("\u25c0 -1", "+1 \u25b6"))
        s.time_slider = gui.add_slider("Time (s)", min=0.0, max=1.0, step=0.005, initial_value=0.0,
                                          hint="marks: touchdown (TD) and lift-off (LO) of the left (L) and "
                                               "right (R) foot")
        s.speed_slider = gui.add_slider("Speed (x)", min=0.1, max=2.0, step=0.05, initial_value=1.0)
        s.strides_slider = gui.add_slider("Strides", min=1, max=MAX_STRIDES, step=1, initial_value=3)
        s.camera_dd = gui.add_dropdown("Camera", CAMERA_PRESETS, initial_value="follow",
                                          hint="side: a fixed side view; follow: moves with the robot; feet: a "
                                               "close view of the feet; free: stays where you put it")
        s.loop_cb = gui.add_checkbox("Loop", initial_value=True)
        s.forces_cb = gui.add_checkbox("Contact forces", initial_value=True)
        s.force_scale = gui.add_slider("Force scale (mm/N)", min=0.2, max=5.0, step=0.1,
                                          initial_value=FORCE_SCALE * 1e3)
    s.commands = [gui.add_command("Play / pause", hotkey="space"),
                     gui.add_command("Previous frame", hotkey="arrowleft"),
                     gui.add_command("Next frame", hotkey="arrowright")]
