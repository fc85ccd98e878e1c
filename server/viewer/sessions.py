"""One browser tab of the viewer: its scene, GUI, playback thread and what it plays.

A :class:`Session` is built when a viser client connects and closed when it leaves.
Everything lives on the client's handles (``client.scene``, ``client.gui``), so tabs do
not share a robot, timeline or picker.  Its playback thread (about 30 frames per
second) advances the play time, poses the robot, moves the force arrows and the time
slider.  GUI callbacks run on viser's thread pool; a per-session ``RLock`` serialises
them with the playback thread (re-entrant because assigning a GUI value from the server
calls that element's callbacks synchronously, with ``event.client`` None).

Per frame: one ``update_cfg`` of the URDF (the floating base is three ordinary joints
of the URDF, so the whole ``q``, base included, re-ordered by joint name), the
contact-force arrows (only for loaded contacts) and, at 10 Hz, the time slider and the
camera.  Terrain boxes and the uPlot panels (q of the actuated joints and u over one
stride) are rebuilt only when the clip or the number of strides changes.  Every couple
of seconds the thread looks for another library (hot reload) and refreshes the pickers.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

import numpy as np
from gaitlib.generator.robot import default_robot
from gaitlib.library.interpolate import QueryError
from gaitlib.library.reader import Library
from gaitlib.server.viewer.camera import Camera
from gaitlib.server.viewer.controls import NO_GHOST, NONE_OPTION, build_controls
from gaitlib.server.viewer.downloads import file_stem, trajectory_file
from gaitlib.server.viewer.ghost import Ghost
from gaitlib.server.viewer.kinematics import contact_points
from gaitlib.server.viewer.panels import add_plots
from gaitlib.server.viewer.picker import axis_box, refusal
from gaitlib.server.viewer.playback import (
    Clip,
    advance_time,
    blend_clip,
    clip_from_gait,
    contact_events,
    frame_at,
    route_clip,
)
from gaitlib.server.viewer.recording import record_html
from gaitlib.server.viewer.scene import ContactScene, robot_urdf
from gaitlib.server.viewer.tabs import CAMERA_PRESETS
from gaitlib.server.viewer.terrain import add_terrain

__all__ = ["Session"]

log = logging.getLogger(__name__)

FPS = 30.0  # playback frames per second
SLIDER_HZ = 4.0  # how often the time slider follows playback (a GUI update re-renders the panel)
FOLLOW_HZ = 10.0  # how often the camera follows the robot
LIBRARY_POLL_S = 2.0  # how often a session looks for a reloaded library
SOFTWARE_SKY_LIGHT = 2.0  # hemisphere light intensity where a software renderer draws without the environment map



class Session:
    """The state, scene, GUI and playback thread of one viser client.

    ``get_library()`` returns the library served now; it is called for every lookup and
    never kept (hot reload).
    """

    def __init__(self, get_library: Callable[[], Library], client: Any, token: str | None = None,
                 initial: dict[str, Any] | None = None, software: bool = False) -> None:
        self._get_library = get_library
        self.software = software  # the tab renders WebGL in software: no shadow map, no environment map
        self.client = client
        self.token = token  # the page tab this client sits in (its iframe's token), None if opened alone
        self.lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.clip: Clip | None = None
        self.t_play = 0.0
        self.playing = False
        self.frames = 0  # frames rendered (for tests)
        self.last_error = ""  # last error shown to the user
        self._urdf_index: list[int] | None = None
        self._force_index: list[int] | None = None
        self._terrain_handles: list[Any] = []
        self.drawn: list[tuple[np.ndarray, np.ndarray]] = []
        self.events: list[tuple[float, str]] = []  # the timeline's marks (play time, "TD L"...)  # the last frame's force arrows (base, tip)
        self._axis_inputs: dict[str, Any] = {}
        self._last_slider = 0.0
        self._last_follow = 0.0
        self.camera = Camera(client)
        self._last_poll = time.monotonic()
        self._lib_key: tuple | None = None
        self._family_axes: dict[str, list[tuple[str, tuple[float, ...]]]] = {}
        self._tick_error = ""
        self.q_plot: Any = None
        self.u_plot: Any = None

        self._build_scene()
        build_controls(self)
        self._connect_callbacks()
        self.refresh_library(force=True)
        choices = [o for o in self.gait_dd.options if o != NONE_OPTION]
        if initial:
            self.play_request(initial)
        elif choices:
            self.play_stored(choices[0])
        else:
            self._set_status("**No solved gait** in the library: nothing to play.")

    def _build_scene(self) -> None:
        """The robot (the URDF under ``/robot``, posed by joint values) and the force arrows."""
        from viser.extras import ViserUrdf

        scene = self.client.scene
        if self.software:  # without a GPU every pass is CPU work: no shadow map (one more render pass a frame),
            # no image-based lighting (viser's client else loads its default HDRI; prefiltering it and recompiling
            # every material for it froze the player for 4-5 s a few seconds after it started)
            scene.configure_default_lights(enabled=True, cast_shadow=False)
            scene.configure_environment_map(None)
            # the light the environment map gave, from a sky/ground hemisphere: computed per pixel, no pass
            scene.add_light_hemisphere("/software_light", sky_color=(255, 255, 255), ground_color=(140, 140, 140),
                                       intensity=SOFTWARE_SKY_LIGHT)
        self.robot_frame = scene.add_frame("/robot", show_axes=False)
        self.urdf = ViserUrdf(self.client, robot_urdf(), root_node_name="/robot")
        self.urdf_joints = list(self.urdf.get_actuated_joint_names())
        robot = default_robot()
        names = [f for side in ("left", "right") for f in robot.contact_frames[side]]
        self.urdf.update_cfg(np.zeros(len(self.urdf_joints)))
        self.contacts = ContactScene(scene, self.urdf, names, contact_points(np.zeros(len(robot.q_names)), None, names))
        self.ghost = Ghost(self.client)  # its URDF is built the first time a ghost is chosen

    @property
    def follow(self) -> bool:
        """The camera follows the robot (presets "follow" and "feet")."""
        return self.camera_dd.value in ("follow", "feet")

    def _connect_callbacks(self) -> None:
        self.gait_dd.on_update(self._on_gait_dropdown)
        self.play_stored_btn.on_click(lambda _: self.play_stored(self.gait_dd.value))
        self.refresh_btn.on_click(lambda _: self.refresh_library(force=True))
        self.family_dd.on_update(lambda _: self._build_axis_inputs())
        self.play_interp_btn.on_click(lambda _: self.play_interpolated(self.interp_point()))
        self.play_route_btn.on_click(lambda _: self.play_route(str(self.route_box.value)))
        self.play_btn.on_click(lambda _: self.set_playing(not self.playing))
        self.ghost_dd.on_update(self._on_ghost_dropdown)
        for fmt, btn in self.download_btns.items():
            btn.on_click(lambda _, fmt=fmt: self.download(fmt))
        self.record_btn.on_click(lambda _: self.save_recording())
        self.ghost_point_btn.on_click(lambda _: self.set_ghost(dict(zip(("family", "point"), self.interp_point()))))
        self.step_btns.on_click(lambda e: self.step(-1 if e.target.value.startswith("\u25c0") else 1))
        self.time_slider.on_update(self._on_time_slider)
        self.strides_slider.on_update(lambda _: self._on_strides())
        self.camera_dd.on_update(lambda _: self.set_camera(self.camera_dd.value))
        self.forces_cb.on_update(lambda _: self.render())
        self.force_scale.on_update(lambda _: self.render())
        toggle, back, fwd = self.commands
        toggle.on_trigger(lambda _: self.set_playing(not self.playing))
        back.on_trigger(lambda _: self.step(-1))
        fwd.on_trigger(lambda _: self.step(1))

    # ------------------------------------------------------------------ lifetime
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name=f"viewer-client-{self.client.client_id}",
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        th = self._thread
        if th is not None and th is not threading.current_thread():
            th.join(timeout=5.0)

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _run(self) -> None:
        period = 1.0 / FPS
        last = time.monotonic()
        while not self._stop.wait(period):
            if self._connection_closed():  # gone; on_client_disconnect will close us
                break
            now = time.monotonic()
            dt, last = now - last, now
            try:
                self._tick(dt, now)
                self._tick_error = ""
            except Exception as e:  # keep the loop alive; report once
                msg = f"{type(e).__name__}: {e}"
                if msg != self._tick_error:
                    self._tick_error = msg
                    log.error("viewer client %s: playback error\n%s", self.client.client_id, traceback.format_exc())
                    self._set_status(f"**Playback error:** {msg}")

    def _connection_closed(self) -> bool:
        """True once viser closed this client's message buffer (the tab went away)."""
        try:
            return bool(self.client._websock_connection.get_message_buffer().done)
        except AttributeError:  # another viser version: rely on on_client_disconnect
            return False

    def _tick(self, dt: float, now: float) -> None:
        if now - self._last_poll >= LIBRARY_POLL_S:
            self._last_poll = now
            self.refresh_library()
        with self.lock:
            if self.clip is None or not self.playing:
                return
            total = self.total_time()
            self.t_play, self.playing = advance_time(self.t_play, dt * float(self.speed_slider.value), total,
                                                     bool(self.loop_cb.value))
            if not self.playing:
                self._update_play_button()
            self.render(now)

    # ------------------------------------------------------------------ library and pickers
    def _library(self) -> Library | None:
        try:
            return self._get_library()
        except Exception as e:
            self._error(f"the library cannot be read: {e}")
            return None

    def refresh_library(self, force: bool = False) -> None:
        """Re-read the gait list and the families if another library is served (or ``force``)."""
        lib = self._library()
        if lib is None:
            return
        key = (id(lib), str(getattr(lib, "path", "")), len(lib))
        with self.lock:
            if not force and key == self._lib_key:
                return
            self._lib_key = key
            try:
                solved = [i.gait_id for i in lib.list(status="solved")]
                families = [f for f in lib.families() if lib.list(family=f, status="solved")]
                self._family_axes = {f: [(a.name, a.values) for a in lib.axes(f)] for f in families}
            except Exception as e:
                self._error(f"the library cannot be listed: {e}")
                return
            current = self.gait_dd.value
            self.gait_dd.options = solved or [NONE_OPTION]
            if current in solved:
                self.gait_dd.value = current
            self.gait_dd.disabled = not solved
            self.play_stored_btn.disabled = not solved
            fam_current = self.family_dd.value
            self.family_dd.options = families or ["(none)"]
            if fam_current in families:
                self.family_dd.value = fam_current
            self.family_dd.disabled = not families
            self.play_interp_btn.disabled = not families
            self.ghost_point_btn.disabled = not families
            ghost = self.ghost_dd.value
            self.ghost_dd.options = [NO_GHOST, *solved]
            if ghost in solved:
                self.ghost_dd.value = ghost
            self._build_axis_inputs()
            if not solved:
                self.interp_msg.content = ""
                if self.clip is None:
                    self._set_status("**No solved gait** in the library: nothing to play.")

    def _build_axis_inputs(self) -> None:
        """One number box per axis of the chosen family (``picker.axis_box``: never clamped)."""
        with self.lock:
            for h in self._axis_inputs.values():
                h.remove()
            self._axis_inputs = {}
            axes = self._family_axes.get(self.family_dd.value)
            if not axes:
                return
            gui = self.client.gui
            with self.axes_folder:
                for name, values in axes:
                    self._axis_inputs[name] = axis_box(gui, name, values)

    def interp_point(self) -> tuple[str, dict[str, float]]:
        """The (family, point) chosen in the interpolated-gait picker."""
        with self.lock:
            return self.family_dd.value, {k: float(h.value) for k, h in self._axis_inputs.items()}

    def _on_gait_dropdown(self, event: Any) -> None:
        if event.client is not None and self.gait_dd.value != NONE_OPTION:
            self.play_stored(self.gait_dd.value)

    # ------------------------------------------------------------------ choosing what plays
    def play_stored(self, gait_id: str) -> bool:
        """Load a stored gait from the current library and play it; False (message shown) if it cannot."""
        if gait_id == NONE_OPTION:
            return False
        lib = self._library()
        if lib is None:
            return False
        try:
            clip = clip_from_gait(lib.get_shared(gait_id))
        except Exception as e:
            self._error(f"cannot play gait {gait_id!r}: {e}")
            return False
        with self.lock:
            if gait_id in self.gait_dd.options and self.gait_dd.value != gait_id:
                self.gait_dd.value = gait_id  # a server-side set: the dropdown callback ignores it
        self.set_clip(clip)
        return True

    def play_interpolated(self, family_point: tuple[str, dict[str, float]]) -> bool:
        """Query an interpolated gait and play it (corners that did not walk are allowed, and named in a
        warning); a QueryError is shown in the picker, not raised."""
        family, point = family_point
        lib = self._library()
        if lib is None:
            return False
        # e.g. outside the grid: refused, naming the valid range; nothing else plays
        clip = self._clip_or_why(lambda: blend_clip(lib, family, point), self.interp_msg,
                                 lambda e: refusal(e, self.clip.label if self.clip else None))
        if clip is None:
            return False
        blend = clip.trajectory
        self.interp_msg.content = f"Blend of {', '.join(f'`{g}` ({w:.2f})' for g, w in blend.sources)}" + (
            f"\n\n**\u26a0 Warning:** {clip.warning}" if clip.warning else "\n\nCertified.")
        self._show_point(family, blend.point)
        self.set_clip(clip)
        return True

    def _clip_or_why(self, make: Callable[[], Clip], msg: Any, refused: Callable[[QueryError], str]) -> Clip | None:
        """``make()``'s clip, or None with why in the panel's ``msg``: a QueryError as ``refused`` words it,
        any other error by its type (shown, never a 500 of the page's request)."""
        try:
            return make()
        except QueryError as e:
            why, err = refused(e), e
        except Exception as e:
            why, err = f"**Error:** {type(e).__name__}: {e}", e
        with self.lock:  # a panel's message is written under the session's lock, whatever the error
            msg.content = why
        self.last_error = str(err)
        return None

    def play_route(self, route: str) -> bool:
        """Plan a route (``library.route``) and play it once over its terrain; its refusal (the leg and what
        is wrong or missing) is shown under the route box, not raised, and what played before keeps playing."""
        lib = self._library()
        if lib is None:
            return False
        clip = self._clip_or_why(lambda: route_clip(lib, route), self.route_msg, lambda e: f"**Not played:** {e}" + (
            f"\n\nStill playing `{self.clip.label}`." if self.clip else ""))
        if clip is None:
            return False
        with self.lock:
            if self.route_box.value != route:
                self.route_box.value = route
            self.route_msg.content = clip.info + (f"\n\n**\u26a0 Warning:** {clip.warning}" if clip.warning else "")
        self.set_clip(clip)
        return True

    def _show_point(self, family: str, point: dict[str, float]) -> None:
        """Put a played point into the interpolated picker (it lies on the grid's axes, so no slider clamps it)."""
        with self.lock:
            if family in self.family_dd.options and self.family_dd.value != family:
                self.family_dd.value = family  # rebuilds the axis inputs
            for name, h in self._axis_inputs.items():
                if name in point and not h.disabled:
                    h.value = float(point[name])

    def play_request(self, what: dict[str, Any]) -> dict[str, Any]:
        """Do what the page asks (``POST /api/viewer/tabs/{token}``): ``{"gait_id"}`` plays a stored gait,
        ``{"family", "point"}`` an interpolated one, ``{"route"}`` a route, ``{"action": "toggle" | "play" | "pause" | "step",
        "frames"}`` drives playback, ``{"camera": preset}`` sets the camera, ``{"ghost": {"gait_id"} | {"family", "point"} | None}`` the ghost.
        Returns :meth:`describe`."""
        if "gait_id" in what:
            ok = self.play_stored(str(what["gait_id"]))
        elif "route" in what:
            ok = self.play_route(str(what["route"]))
        elif "family" in what:
            ok = self.play_interpolated((str(what["family"]), {k: float(v) for k, v in dict(what["point"]).items()}))
        else:
            ok = True
        action = what.get("action")
        if action in ("toggle", "play", "pause"):
            self.set_playing(not self.playing if action == "toggle" else action == "play")
        elif action == "step":
            self.step(int(what.get("frames", 1)))
        if what.get("camera"):
            self.set_camera(str(what["camera"]))
        if "ghost" in what:
            ok = self.set_ghost(what["ghost"]) and ok
        return {**self.describe(), "ok": ok}

    def set_ghost(self, what: dict[str, Any] | None) -> bool:
        """Draw a second gait as the ghost (``{"gait_id"}`` or ``{"family", "point"}``; None: no ghost) on
        this tab's clock; False (the reason in the ghost's message and ``last_error``) if it cannot."""
        lib = self._library() if what else None
        try:
            if not what:
                clip = None
            elif "gait_id" in what:
                clip = clip_from_gait(lib.get_shared(str(what["gait_id"])))
            else:
                clip = blend_clip(lib, str(what["family"]), {k: float(v) for k, v in dict(what["point"]).items()})
            with self.lock:
                self.ghost.set(clip)
                gait_id = (clip.source or {}).get("gait_id") if clip else NO_GHOST
                if gait_id in self.ghost_dd.options and self.ghost_dd.value != gait_id:
                    self.ghost_dd.value = gait_id  # a server-side set: the dropdown callback ignores it
        except Exception as e:  # a QueryError names the field and its valid range
            msg = f"{e}" if isinstance(e, QueryError) else f"{type(e).__name__}: {e}"
            self.ghost_msg.content = f"**No ghost:** {msg}."
            self.last_error = msg
            return False
        self.ghost_msg.content = "" if clip is None else (
            f"Ghost (light blue): `{clip.label}`, {clip.duration:.3f} s per stride"
            + (f"  \n**\u26a0 {clip.warning}**" if clip.warning else ""))
        self.render()
        return True

    def download(self, fmt: str) -> bytes | None:
        """Send the browser what plays as a file in export format ``fmt`` (the REST exports'); its bytes."""
        with self.lock:
            clip = self.clip
        lib = self._library()
        if clip is None or lib is None:
            self.download_msg.content = "**Nothing to download:** nothing plays."
            return None
        try:
            name, body = trajectory_file(lib, clip, fmt)
        except Exception as e:  # ExportError / QueryError name the field
            self.download_msg.content = f"**Cannot export `{clip.label}`:** {e}"
            self.last_error = str(e)
            return None
        self.client.send_file_download(name, body, save_immediately=True)
        self.download_msg.content = f"Downloaded `{name}` ({len(body) / 1024:.0f} KB)."
        return body

    def save_recording(self) -> str | None:
        """Send the browser the playback (the strides and speed shown, with the ghost) as one HTML file that
        plays without a server (``recording.record_html``); its text."""
        with self.lock:
            clip, ghost = self.clip, self.ghost.clip
            strides, speed = self.strides, float(self.speed_slider.value)
            scale = float(self.force_scale.value) * 1e-3
        if clip is None:
            self.download_msg.content = "**Nothing to record:** nothing plays."
            return None
        self.download_msg.content = f"Recording `{clip.label}` ({strides} strides at {speed:g}x)\u2026"
        try:
            html = record_html(clip, strides=strides, speed=speed, ghost=ghost, force_scale=scale)
        except Exception as e:
            log.exception("viewer client %s: recording failed", self.client.client_id)
            self.download_msg.content = f"**Recording failed:** {type(e).__name__}: {e}"
            return None
        name = f"{file_stem(clip).rsplit('-', 1)[0]}-recording.html"
        self.client.send_file_download(name, html.encode("utf-8"), save_immediately=True)
        self.download_msg.content = f"Saved `{name}` ({len(html) / 1e6:.1f} MB): open it in a browser, no server needed."
        return html

    def _on_ghost_dropdown(self, event: Any) -> None:
        if event.client is not None:
            v = self.ghost_dd.value
            self.set_ghost(None if v == NO_GHOST else {"gait_id": v})

    def describe(self) -> dict[str, Any]:
        """What this tab shows: the clip's label, warning, source and duration; play state, time, speed, strides
        and loop (the page's playhead runs on them); frames drawn, last error."""
        with self.lock:
            clip = self.clip
            return {"label": clip.label if clip else None, "warning": clip.warning if clip else "",
                    "source": clip.source if clip else None, "duration": clip.duration if clip else None,
                    "playing": self.playing, "t_play": self.t_play, "speed": float(self.speed_slider.value),
                    "strides": self.strides, "loop": bool(self.loop_cb.value),
                    "frames": self.frames, "error": self.last_error, "camera": self.camera_dd.value,
                    "ghost": self.ghost.label, "ghost_warning": self.ghost.clip.warning if self.ghost.clip else ""}

    def set_clip(self, clip: Clip) -> None:
        """Play ``clip`` from its start: terrain, plots, timeline and status are rebuilt."""
        try:
            index = [clip.trajectory.q_names.index(n) for n in self.urdf_joints]
        except ValueError:
            missing = sorted(set(self.urdf_joints) - set(clip.trajectory.q_names))
            self._error(f"{clip.label}: its q_names lack the URDF joints {missing}")
            return
        names = clip.trajectory.contact_names
        force_index = [names.index(n) for n in self.contacts.names] if set(self.contacts.names) <= set(names) else None
        with self.lock:
            self.clip = clip
            self._urdf_index = index
            self._force_index = force_index
            self.t_play = 0.0
            self.playing = True
            self.last_error = ""
            self._build_terrain()
            self._build_plots()
            self._update_slider_range()
            self._update_play_button()
            self._set_status(self._status_text())
            self._aim_camera()
            self.render()

    # ------------------------------------------------------------------ timeline
    @property
    def strides(self) -> int:
        """The periods played: the strides slider's, or 1 for a clip played once (a route)."""
        return 1 if self.clip is not None and self.clip.once else int(self.strides_slider.value)

    def total_time(self) -> float:
        return self.clip.duration * self.strides if self.clip is not None else 0.0

    def set_playing(self, playing: bool) -> None:
        with self.lock:
            if self.clip is None:
                return
            if playing and not self.loop_cb.value and self.t_play >= self.total_time() - 1e-9:
                self.t_play = 0.0  # play again from the start
            self.playing = bool(playing)
            self._update_play_button()
            self._set_status(self._status_text())

    def seek(self, t_play: float) -> None:
        """Jump to play time ``t_play`` (clamped to the timeline) and draw that frame."""
        with self.lock:
            self.t_play = min(max(float(t_play), 0.0), self.total_time())
            self.render()

    def step(self, frames: int) -> None:
        """Pause and move ``frames`` samples of the clip forward (negative: back), wrapping at the ends."""
        with self.lock:
            clip = self.clip
            if clip is None:
                return
            self.playing = False
            self._update_play_button()
            t = np.asarray(clip.trajectory.t, float)
            dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0 / FPS
            total = self.total_time()
            k = round(self.t_play / dt) + int(frames)
            self.t_play = min(max(k * dt, 0.0), total) if not self.loop_cb.value else (k * dt) % max(total, 1e-9)
            self._set_status(self._status_text())
            self.render()

    def set_camera(self, preset: str) -> None:
        """A camera preset: "side" (a fixed side view), "follow" (moves with the robot), "free"."""
        with self.lock:
            if preset not in CAMERA_PRESETS:
                raise ValueError(f"camera preset {preset!r} is unknown; valid: {list(CAMERA_PRESETS)}")
            if self.camera_dd.value != preset:
                self.camera_dd.value = preset
            if preset != "free":
                self._aim_camera()

    def _on_time_slider(self, event: Any) -> None:
        if event.client is not None:  # the user scrubbed (server-side updates have no client)
            self.seek(float(self.time_slider.value))

    def _on_strides(self) -> None:
        with self.lock:
            if self.clip is None:
                return
            self.t_play = min(self.t_play, self.total_time())
            self._update_slider_range()
            self._build_terrain()
            self.render()

    def _update_slider_range(self) -> None:
        total = max(self.total_time(), 1e-3)
        self.time_slider.max = round(total, 3)
        self._set_marks()
        self.time_slider.value = min(round(self.t_play, 3), self.time_slider.max)

    def _set_marks(self) -> None:
        """Touchdown and lift-off marks on the time slider for every stride played (labelled in the
        first: "L\u2193" a left touchdown, "R\u2191" a right lift-off; the slider is narrow)."""
        from viser._messages import GuiSliderMark  # the slider's own mark type (add_slider builds these)

        clip = self.clip
        if clip is None:
            return
        events = contact_events(clip.trajectory)
        self.events = [(round(k * clip.duration + t, 3), label) for k in range(self.strides)
                       for t, label in events]
        short = {"TD": "\u2193", "LO": "\u2191"}
        marks = [GuiSliderMark(value=t, label=f"{label[-1]}{short[label[:2]]}" if t < clip.duration else None)
                 for t, label in self.events]
        self.time_slider._marks = tuple(marks) or None

    def _update_play_button(self) -> None:
        self.play_btn.label = "Pause" if self.playing else "Play"

    # ------------------------------------------------------------------ drawing
    def render(self, now: float | None = None) -> None:
        """Draw the frame at the current play time: robot, force arrows, time slider, camera."""
        with self.lock:
            clip = self.clip
            if clip is None or self._urdf_index is None or self._connection_closed():
                return
            strides = self.strides
            q, _, forces, _ = frame_at(clip, self.t_play, strides)
            now = time.monotonic() if now is None else now
            with self.client.atomic():  # pose, contact frames, arrows and feet from one sample, in one update
                self.urdf.update_cfg(q[self._urdf_index])
                self.ghost.pose(self.t_play)
                pts = contact_points(q, clip.trajectory.q_names, self.contacts.names)
                f = forces[self._force_index] if self._force_index is not None else np.zeros((len(pts), 2))
                self.drawn = self.contacts.update(pts, f, float(self.force_scale.value) * 1e-3,
                                                  bool(self.forces_cb.value))
                if not self.playing or now - self._last_slider >= 1.0 / SLIDER_HZ:
                    self._last_slider = now
                    self.time_slider.value = min(round(self.t_play, 3), self.time_slider.max)
                if self.follow and (not self.playing or now - self._last_follow >= 1.0 / FOLLOW_HZ):
                    self._last_follow = now
                    self._follow(q, clip)
            self.frames += 1

    def _robot_target(self, q: np.ndarray, clip: Clip) -> np.ndarray:
        return self.camera.target(self.camera_dd.value, q, clip.trajectory.q_names, self.contacts.names)

    def _follow(self, q: np.ndarray, clip: Clip) -> None:
        self.camera.follow(self.camera_dd.value, self._robot_target(q, clip))

    def _aim_camera(self) -> None:
        """The preset's view of the robot at the current play time."""
        if self.clip is not None:
            q, *_ = frame_at(self.clip, self.t_play, self.strides)
            self.camera.aim(self.camera_dd.value, self._robot_target(q, self.clip))

    def _build_terrain(self) -> None:
        for h in self._terrain_handles:
            h.remove()
        self._terrain_handles = []
        clip = self.clip
        if clip is None:
            return
        try:
            self._terrain_handles = add_terrain(self.client.scene, clip, self.strides)
        except Exception as e:
            self._error(f"{clip.label}: cannot draw terrain {clip.terrain}: {e}")

    def _build_plots(self) -> None:
        if self.clip is None:
            return
        for h in (self.q_plot, self.u_plot):
            if h is not None:
                h.remove()
        with self.plot_folder:
            self.q_plot, self.u_plot = add_plots(self.client.gui, self.clip)

    # ------------------------------------------------------------------ messages
    def _status_text(self) -> str:
        clip = self.clip
        if clip is None:
            return "Nothing playing."
        state = "Playing" if self.playing else "Paused"
        warn = f"  \n**\u26a0 {clip.warning}**" if clip.warning else ""
        return f"**{state}:** `{clip.label}`{warn}  \n{clip.info}"

    def _set_status(self, text: str) -> None:
        self.status.content = text

    def _error(self, msg: str) -> None:
        self.last_error = msg
        log.warning("viewer client %s: %s", self.client.client_id, msg)
        prefix = self._status_text() + "  \n" if self.clip is not None else ""
        self._set_status(f"{prefix}**Error:** {msg}")
