"""The 3D gait viewer: a viser server that plays stored and interpolated gaits.

Design
------
* **One ``viser.ViserServer``** is owned by :class:`Viewer` (``start``/``stop``).  Nothing
  is put on the server-wide scene or GUI: everything lives on the *client* handles
  (``client.scene``, ``client.gui``), so every browser tab has its own robot, terrain,
  timeline, plots and picker, and one tab scrubbing or switching gaits does not move
  another.  A reload of the page arrives as a new client and gets fresh state.
* **Per-client state** is a :class:`_Session`, built in the ``on_client_connect``
  callback and torn down in ``on_client_disconnect`` (and by ``Viewer.stop``).  Each
  session runs its own playback thread (about 30 frames per second) that advances the
  play time, poses the robot, moves the force arrows and the time slider.  GUI
  callbacks run on viser's thread pool; a per-session ``RLock`` serialises them with
  the playback thread (re-entrant because assigning a GUI value from the server calls
  that element's callbacks synchronously, with ``event.client`` None).
* **Hot reload.**  The served library changes when its file is replaced on disk, so the
  viewer never keeps a :class:`~library.reader.Library`: it calls ``get_library()`` for
  every lookup (listing gaits, loading one, an interpolated query).  What is being
  played is copied out into a :class:`Clip` (arrays + names + terrain), which stays valid
  whatever happens to the file.  The playback thread looks at ``get_library()`` every
  couple of seconds and refreshes the pickers when another library object is served.
* **Robot.**  ``viser.extras.ViserUrdf`` loads ``models/planar_biped.urdf`` (primitive
  boxes only, no mesh files) under the frame ``/robot``.  The URDF's root is a fixed
  ``world`` link and the floating base is three ordinary joints (``base_x`` and
  ``base_z`` prismatic, ``base_pitch`` continuous), which ViserUrdf reports as actuated
  joints; so the whole configuration, base included, is set with one ``update_cfg`` call
  with ``q`` re-ordered by joint name.  No separate base pose is computed and the same
  ``q`` drives Drake, the CasADi model and this view.  ``/robot`` stays at the origin.
* **Coordinates.**  viser's world is the URDF's world: x forward, y lateral (left
  positive), z up; the gait lives in the x-z plane.
* **Per frame** the playback thread sends the joint transforms (one ``update_cfg``), the
  contact-force arrows (``scene.add_arrows``, 2 mm/N by default, only for loaded
  contacts) and, at 10 Hz, the time slider and the camera (which keeps its offset from the
  robot while "Camera follows" is on).  Terrain boxes and the uPlot panels (q of the
  actuated joints and u over one stride) are rebuilt only when the gait or the number
  of strides changes.
* **Several strides.**  A gait is periodic up to its stride ``(dx, dz)``: the state at
  the end equals the state at the start shifted by the stride.  Playing ``n`` strides
  plays the period ``n`` times, adding ``k * stride`` to ``base_x``/``base_z`` in period
  ``k`` (:func:`frame_at`).

The math (playback time, interpolation, contact points, force segments, terrain boxes)
is in module-level functions that need no browser; ``tests/test_viewer.py`` tests them.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import traceback
import warnings
import weakref
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from gaitlib.generator.simulate import terrain_boxes
from gaitlib.generator.terrain import terrain_from_dict
from gaitlib.library.interpolate import QueryError, query
from gaitlib.library.reader import Library
from gaitlib.models import robot_config

__all__ = [
    "Clip",
    "Viewer",
    "advance_time",
    "clip_from_blend",
    "clip_from_gait",
    "blend_terrain",
    "contact_points",
    "force_segments",
    "frame_at",
    "terrain_box_specs",
]

log = logging.getLogger(__name__)

# A playback thread can draw one last frame between its tab closing and viser's
# disconnect callback stopping it; viser then warns (once per client) that the message
# will never be delivered.  That is expected for an animation loop: silence only it.
warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection", category=UserWarning,
                        module=r"viser(\.|$)")

FPS = 30.0  # playback frames per second
SLIDER_HZ = 10.0  # how often the time slider follows playback
FOLLOW_HZ = 10.0  # how often the camera follows the robot
LIBRARY_POLL_S = 2.0  # how often a session looks for a reloaded library
FORCE_SCALE = 2.0e-3  # m per N (2 mm/N) by default
MIN_FORCE = 1.0e-3  # N: forces below this draw no arrow
TERRAIN_WIDTH = 0.6  # m, lateral (y) extent of the terrain boxes
TERRAIN_MARGIN = 1.5  # m of ground shown before and after the strides played
INTERP_RATE_HZ = 100.0  # sample rate of interpolated gaits
MAX_STRIDES = 10
NONE_OPTION = "(no solved gait)"

_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")
_TREAD_COLORS = ((176, 176, 176), (150, 150, 150))
_FORCE_COLOR = (220, 30, 30)


# ============================================================================ the playable clip
@dataclass
class Clip:
    """One period of a gait, ready to play: samples, names, stride and terrain.

    ``t`` (N,) s ascending, ``q`` (N, nq), ``u`` (N, nu), ``forces`` (N, nc, 2) as
    (tangential x, normal z) per contact, ``stride`` (2,) the (dx, dz) shift per period,
    ``terrain`` the terrain dict (as in a gait spec).  Duck-compatible with
    ``library.interpolate.Blend`` for :func:`frame_at`.
    """

    label: str
    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    forces: np.ndarray
    stride: np.ndarray
    q_names: list[str]
    u_names: list[str]
    contact_names: list[str]
    terrain: dict[str, Any]
    info: str = ""

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def clip_from_gait(gait: Any) -> Clip:
    """A :class:`Clip` of a stored gait (its uniform samples); ValueError if it has none."""
    s = gait.samples
    if s is None or len(s.t) < 2:
        raise ValueError(f"gait {gait.gait_id!r} has no samples to play (status {gait.status})")
    speed = gait.speed
    info = f"stored gait, {gait.duration:.3f} s per stride" + (f", {speed:.3f} m/s" if speed else "")
    return Clip(label=gait.gait_id, t=np.asarray(s.t, float), q=np.asarray(s.q, float), u=np.asarray(s.u, float),
                forces=np.asarray(s.forces, float), stride=np.asarray(gait.stride, float).reshape(2),
                q_names=list(gait.q_names), u_names=list(gait.u_names), contact_names=list(gait.contact_names),
                terrain=dict(gait.spec.get("terrain") or {"kind": "flat"}), info=info)


def blend_terrain(source_terrain: dict[str, Any], point: dict[str, float]) -> dict[str, Any]:
    """The terrain of an interpolated gait: a corner gait's terrain with the query point's
    terrain parameters (axes named like terrain fields, e.g. ``rise``) put in.  Falls back
    to the corner's terrain if the result is not a valid terrain."""
    out = dict(source_terrain)
    for k, v in point.items():
        if k in out and k != "kind":
            out[k] = float(v)
    try:
        terrain_from_dict(out)
    except ValueError:
        return dict(source_terrain)
    return out


def clip_from_blend(blend: Any, terrain: dict[str, Any]) -> Clip:
    """A :class:`Clip` of an interpolated gait (a ``library.interpolate.Blend``)."""
    point = ", ".join(f"{k}={v:g}" for k, v in blend.point.items())
    src = ", ".join(f"{g} ({w:.2f})" for g, w in blend.sources)
    info = f"interpolated from {src}; {blend.duration:.3f} s per stride, {blend.speed:.3f} m/s"
    return Clip(label=f"{blend.family} [{point}]", t=np.asarray(blend.t, float), q=np.asarray(blend.q, float),
                u=np.asarray(blend.u, float), forces=np.asarray(blend.forces, float),
                stride=np.asarray(blend.stride, float).reshape(2), q_names=list(blend.q_names),
                u_names=list(blend.u_names), contact_names=list(blend.contact_names), terrain=dict(terrain),
                info=info)


# ============================================================================ playback math
def advance_time(t_play: float, dt: float, total: float, loop: bool) -> tuple[float, bool]:
    """Play time after ``dt`` more seconds on a timeline of length ``total``.

    Returns ``(t, playing)``: with ``loop`` the time wraps modulo ``total`` (and keeps
    playing); without, it stops at ``total`` (``playing`` False once it gets there).
    """
    if total <= 0.0:
        return 0.0, False
    t = t_play + dt
    if loop:
        return float(t % total), True
    if t >= total:
        return float(total), False
    return float(max(t, 0.0)), True


def _interp_rows(t: np.ndarray, x: np.ndarray, at: float) -> np.ndarray:
    """Linear interpolation of the rows of ``x`` (sampled at ascending ``t``) at time ``at``."""
    n = len(t)
    if at <= t[0]:
        return np.array(x[0], dtype=float)
    if at >= t[-1]:
        return np.array(x[-1], dtype=float)
    j = int(np.clip(np.searchsorted(t, at, side="right") - 1, 0, n - 2))
    a = (at - t[j]) / (t[j + 1] - t[j])
    return x[j] * (1.0 - a) + x[j + 1] * a


def frame_at(clip: Any, t_play: float, strides: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The pose of ``clip`` at play time ``t_play`` on a timeline of ``strides`` periods.

    ``clip`` has ``t, q, u, forces, stride, q_names`` (a :class:`Clip` or a ``Blend``).
    The timeline runs from 0 to ``strides * T`` (T the clip's duration; ``t_play`` is
    clamped to it).  In period ``k = floor(t_play / T)`` (the end time belongs to the last
    period) the samples are interpolated linearly at ``t0 + t_play - k T`` and ``base_x``
    and ``base_z`` are shifted by ``k * stride``.  Returns ``(q, u, forces, k)``.
    """
    t = np.asarray(clip.t, float)
    T = float(t[-1] - t[0])
    strides = max(1, int(strides))
    total = strides * T
    tp = min(max(float(t_play), 0.0), total)
    k = min(int(math.floor(tp / T)) if T > 0 else 0, strides - 1)
    local = t[0] + (tp - k * T)
    q = _interp_rows(t, np.asarray(clip.q, float), local)
    u = _interp_rows(t, np.asarray(clip.u, float), local)
    f = _interp_rows(t, np.asarray(clip.forces, float), local)
    if k:
        names = list(clip.q_names)
        dx, dz = (float(v) for v in np.asarray(clip.stride, float).reshape(2))
        q[names.index("base_x")] += k * dx
        q[names.index("base_z")] += k * dz
    return q, u, f, k


# ============================================================================ kinematics
@lru_cache(maxsize=1)
def _robot() -> Any:
    from gaitlib.generator.robot import default_robot

    return default_robot()


@lru_cache(maxsize=1)
def _link_lateral() -> dict[str, float]:
    """Lateral (y) position of every link frame, from the URDF joint origins.

    The robot is sagittal: every rotation is about y and every prismatic axis lies in
    the x-z plane, so a link's y is the sum of the joint-origin y offsets above it.
    """
    root = ET.fromstring(robot_config()["urdf_text"])
    parent = {}
    for j in root.findall("joint"):
        o = j.find("origin")
        y = float((o.get("xyz") if o is not None else "0 0 0").split()[1])
        parent[j.find("child").get("link")] = (j.find("parent").get("link"), y)
    out: dict[str, float] = {}

    def y_of(link: str) -> float:
        if link not in out:
            p = parent.get(link)
            out[link] = 0.0 if p is None else y_of(p[0]) + p[1]
        return out[link]

    for link in [el.get("name") for el in root.findall("link")]:
        y_of(link)
    return out


def contact_points(q: np.ndarray, q_names: Sequence[str] | None = None,
                   contact_names: Sequence[str] | None = None) -> np.ndarray:
    """World positions (viser coordinates x, y, z) of the contact frames at ``q``.

    ``q`` is (nq,) -> (nc, 3), or (N, nq) -> (N, nc, 3).  ``q_names`` gives the order of
    ``q``'s columns (default: the model's), ``contact_names`` which frames and in what
    order (default: left toe, left heel, right toe, right heel).  x and z come from the
    planner's model (``generator.robot``), y from the URDF.
    """
    robot = _robot()
    q = np.asarray(q, float)
    single = q.ndim == 1
    q2 = np.atleast_2d(q)
    if q_names is not None:
        names = list(q_names)
        q2 = q2[:, [names.index(n) for n in robot.q_names]]
    if contact_names is None:
        contact_names = [f for side in ("left", "right") for f in robot.contact_frames[side]]
    poses = robot._poses(q2, numeric=True)
    lateral = _link_lateral()
    out = np.empty((q2.shape[0], len(contact_names), 3))
    for c, name in enumerate(contact_names):
        x, z, _ = poses[name]
        out[:, c, 0], out[:, c, 1], out[:, c, 2] = x, lateral.get(name, 0.0), z
    return out[0] if single else out


def force_segments(points: np.ndarray, forces: np.ndarray, scale: float = FORCE_SCALE,
                   min_force: float = MIN_FORCE) -> np.ndarray:
    """Segments (n, 2, 3) from each contact point along its force, ``scale`` m per N.

    ``points`` (nc, 3) in viser coordinates, ``forces`` (nc, 2) as (tangential x,
    normal z).  Contacts whose force magnitude is below ``min_force`` are left out, so n
    is the number of loaded contacts (possibly 0).
    """
    points = np.asarray(points, float).reshape(-1, 3)
    forces = np.asarray(forces, float).reshape(-1, 2)
    keep = np.hypot(forces[:, 0], forces[:, 1]) >= min_force
    p = points[keep]
    f3 = np.zeros((len(p), 3))
    f3[:, 0], f3[:, 2] = forces[keep, 0], forces[keep, 1]
    return np.stack([p, p + scale * f3], axis=1) if len(p) else np.zeros((0, 2, 3))


def terrain_box_specs(terrain: dict[str, Any], x_lo: float, x_hi: float, width: float = TERRAIN_WIDTH,
                      margin: float = TERRAIN_MARGIN) -> list[tuple[np.ndarray, np.ndarray]]:
    """Boxes ``(center (3,), dimensions (3,))`` that draw ``terrain`` over ``[x_lo, x_hi]``.

    The boxes come from ``generator.simulate.terrain_boxes`` (the same boxes the checker
    simulates on) clipped to ``[x_lo - margin, x_hi + margin]`` in x (the flat ground is a
    2 km slab otherwise), ``width`` wide in y, centred on y = 0.
    """
    boxes = terrain_boxes(terrain_from_dict(terrain), x_lo, x_hi)
    lo, hi = x_lo - margin, x_hi + margin
    out = []
    for x0, x1, z_top, z_bottom in boxes:
        a, b = max(x0, lo), min(x1, hi)
        if b - a <= 1e-9 or z_top - z_bottom <= 1e-9:
            continue
        center = np.array([(a + b) / 2, 0.0, (z_top + z_bottom) / 2])
        out.append((center, np.array([b - a, width, z_top - z_bottom])))
    return out


def _axis_step(lo: float, hi: float) -> float:
    """A slider step of about 1/100 of the range, rounded to 1, 2 or 5 x 10^k."""
    span = hi - lo
    if span <= 0:
        return 0.01
    raw = span / 100.0
    e = 10.0 ** math.floor(math.log10(raw))
    return next(m * e for m in (1.0, 2.0, 5.0, 10.0) if m * e >= raw)


# ============================================================================ the server
class Viewer:
    """The viser 3D viewer of the library returned by ``get_library()``; see the module docstring."""

    def __init__(self, get_library: Callable[[], Library], host: str = "127.0.0.1", port: int = 8080) -> None:
        self._get_library = get_library
        self.host = host
        self._requested_port = int(port)
        self._server: Any = None
        self._sessions: dict[int, _Session] = {}
        self._created: weakref.WeakSet[_Session] = weakref.WeakSet()  # also those a disconnect is closing
        self._lock = threading.Lock()
        self._stopping = False

    # ------------------------------------------------------------------ lifetime
    def start(self) -> None:
        """Start the viser server (if not started) and register the client callbacks."""
        import viser

        with self._lock:
            if self._server is not None:
                return
            self._stopping = False
            server = viser.ViserServer(host=self.host, port=self._requested_port, label="gaitlib viewer",
                                       verbose=False)
            server.initial_camera.position = (0.4, -2.6, 0.9)
            server.initial_camera.look_at = (0.4, 0.0, 0.5)
            self._server = server
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)

    def stop(self) -> None:
        """Stop every session's playback thread and the viser server; safe to call twice."""
        with self._lock:
            server, self._server = self._server, None
            self._stopping = True
            sessions = list(self._sessions.values()) + list(self._created)
            self._sessions.clear()
        for s in sessions:  # close() is idempotent and joins the playback thread
            s.close()
        if server is not None:
            server.stop()

    @property
    def port(self) -> int:
        """The port viser listens on (it moves to the next free one if the asked one is taken)."""
        server = self._server
        return int(server.get_port()) if server is not None else self._requested_port

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    @property
    def running(self) -> bool:
        return self._server is not None

    def sessions(self) -> list[_Session]:
        """The live per-client sessions (for tests and diagnostics)."""
        with self._lock:
            return list(self._sessions.values())

    def __enter__(self) -> Viewer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ clients
    def library(self) -> Library:
        """The library served now (``get_library()``; called for every lookup, never kept)."""
        return self._get_library()

    def _on_connect(self, client: Any) -> None:
        with self._lock:
            if self._stopping or self._server is None:
                return
        try:
            session = _Session(self, client)
        except Exception as e:  # e.g. yourdfpy (needed by ViserUrdf) is not installed
            log.exception("viewer: building the state of client %s failed", client.client_id)
            try:
                client.gui.add_markdown(f"**The viewer failed to start for this tab:** {type(e).__name__}: {e}")
            except Exception:  # the tab may be gone already
                pass
            return
        session.start()
        with self._lock:
            self._created.add(session)
            stale = self._stopping or self._server is None
            if not stale:
                self._sessions[client.client_id] = session
        if stale:  # stop() ran meanwhile
            session.close()

    def _on_disconnect(self, client: Any) -> None:
        with self._lock:
            session = self._sessions.pop(client.client_id, None)
        if session is not None:
            session.close()


# ============================================================================ one browser tab
class _Session:
    """The state, scene, GUI and playback thread of one viser client."""

    def __init__(self, viewer: Viewer, client: Any) -> None:
        from viser.extras import ViserUrdf

        self.viewer = viewer
        self.client = client
        self.lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.clip: Clip | None = None
        self.t_play = 0.0
        self.playing = False
        self.frames = 0  # frames rendered (for tests)
        self.last_error = ""  # last error shown to the user
        self._urdf_index: list[int] | None = None
        self._terrain_handles: list[Any] = []
        self._axis_inputs: dict[str, Any] = {}
        self._last_slider = 0.0
        self._last_follow = 0.0
        self._last_poll = time.monotonic()
        self._lib_key: tuple | None = None
        self._family_axes: dict[str, list[tuple[str, tuple[float, ...]]]] = {}
        self._tick_error = ""

        scene, gui = client.scene, client.gui
        # ---------------------------------------------------------------- scene
        self.robot_frame = scene.add_frame("/robot", show_axes=False)
        self.urdf = ViserUrdf(client, Path(robot_config()["urdf_path"]), root_node_name="/robot")
        self.urdf_joints = list(self.urdf.get_actuated_joint_names())
        self.arrows = scene.add_arrows("/forces", np.zeros((1, 2, 3)), _FORCE_COLOR, shaft_radius=0.008,
                                       head_radius=0.018, head_length=0.035, visible=False)
        # ---------------------------------------------------------------- GUI
        self.status = gui.add_markdown("**Loading...**")
        with gui.add_folder("Stored gaits"):
            self.gait_dd = gui.add_dropdown("Gait", (NONE_OPTION,), disabled=True)
            self.play_stored_btn = gui.add_button("Play stored gait", disabled=True)
            self.refresh_btn = gui.add_button("Refresh list")
        with gui.add_folder("Interpolated gait"):
            self.family_dd = gui.add_dropdown("Family", ("(none)",), disabled=True)
            self.axes_folder = gui.add_folder("Parameters")
            self.play_interp_btn = gui.add_button("Play interpolated", disabled=True)
            self.interp_msg = gui.add_markdown("")
        with gui.add_folder("Playback"):
            self.play_btn = gui.add_button("Pause")
            self.time_slider = gui.add_slider("Time (s)", min=0.0, max=1.0, step=0.005, initial_value=0.0)
            self.speed_slider = gui.add_slider("Speed (x)", min=0.1, max=2.0, step=0.05, initial_value=1.0)
            self.strides_slider = gui.add_slider("Strides", min=1, max=MAX_STRIDES, step=1, initial_value=3)
            self.loop_cb = gui.add_checkbox("Loop", initial_value=True)
            self.follow_cb = gui.add_checkbox("Camera follows", initial_value=True)
            self.forces_cb = gui.add_checkbox("Contact forces", initial_value=True)
            self.force_scale = gui.add_slider("Force scale (mm/N)", min=0.2, max=5.0, step=0.1,
                                              initial_value=FORCE_SCALE * 1e3)
        with gui.add_folder("Plots"):
            self.plot_folder = gui.add_folder("Joint angles and torques")
        self.q_plot: Any = None
        self.u_plot: Any = None

        self.gait_dd.on_update(self._on_gait_dropdown)
        self.play_stored_btn.on_click(lambda _: self.play_stored(self.gait_dd.value))
        self.refresh_btn.on_click(lambda _: self.refresh_library(force=True))
        self.family_dd.on_update(lambda _: self._build_axis_inputs())
        self.play_interp_btn.on_click(lambda _: self.play_interpolated(self.interp_point()))
        self.play_btn.on_click(lambda _: self.set_playing(not self.playing))
        self.time_slider.on_update(self._on_time_slider)
        self.strides_slider.on_update(lambda _: self._on_strides())
        self.forces_cb.on_update(lambda _: self.render())
        self.force_scale.on_update(lambda _: self.render())

        self.refresh_library(force=True)
        choices = [o for o in self.gait_dd.options if o != NONE_OPTION]
        if choices:
            self.play_stored(choices[0])
        else:
            self._set_status("**No solved gait** in the library: nothing to play.")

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
            return self.viewer.library()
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
            self._build_axis_inputs()
            if not solved:
                self.interp_msg.content = ""
                if self.clip is None:
                    self._set_status("**No solved gait** in the library: nothing to play.")

    def _build_axis_inputs(self) -> None:
        """One slider per axis of the chosen family (a fixed number for a one-value axis)."""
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
                    lo, hi = float(values[0]), float(values[-1])
                    mid = float(values[len(values) // 2])
                    if hi > lo:
                        step = _axis_step(lo, hi)
                        self._axis_inputs[name] = gui.add_slider(name, min=lo, max=hi, step=step, initial_value=mid,
                                                                 hint=f"grid: {', '.join(f'{v:g}' for v in values)}")
                    else:
                        self._axis_inputs[name] = gui.add_number(name, initial_value=lo, disabled=True,
                                                                 hint="the only grid value of this axis")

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
        """Query an interpolated gait and play it; a QueryError is shown in the picker, not raised."""
        family, point = family_point
        lib = self._library()
        if lib is None:
            return False
        try:
            blend = query(lib, family, point, rate_hz=INTERP_RATE_HZ)
            terrain = blend_terrain(lib.get_shared(blend.sources[0][0]).spec.get("terrain") or {"kind": "flat"},
                                    blend.point)
            clip = clip_from_blend(blend, terrain)
        except QueryError as e:
            self.interp_msg.content = f"**Cannot interpolate:** {e}"
            self.last_error = str(e)
            return False
        except Exception as e:
            self.interp_msg.content = f"**Error:** {type(e).__name__}: {e}"
            self.last_error = str(e)
            return False
        self.interp_msg.content = f"Blend of {', '.join(f'`{g}` ({w:.2f})' for g, w in blend.sources)}"
        self.set_clip(clip)
        return True

    def set_clip(self, clip: Clip) -> None:
        """Play ``clip`` from its start: terrain, plots, timeline and status are rebuilt."""
        try:
            index = [clip.q_names.index(n) for n in self.urdf_joints]
        except ValueError:
            missing = sorted(set(self.urdf_joints) - set(clip.q_names))
            self._error(f"{clip.label}: its q_names lack the URDF joints {missing}")
            return
        with self.lock:
            self.clip = clip
            self._urdf_index = index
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
    def total_time(self) -> float:
        return self.clip.duration * int(self.strides_slider.value) if self.clip is not None else 0.0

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
        self.time_slider.value = min(round(self.t_play, 3), self.time_slider.max)

    def _update_play_button(self) -> None:
        self.play_btn.label = "Pause" if self.playing else "Play"

    # ------------------------------------------------------------------ drawing
    def render(self, now: float | None = None) -> None:
        """Draw the frame at the current play time: robot, force arrows, time slider, camera."""
        with self.lock:
            clip = self.clip
            if clip is None or self._urdf_index is None or self._connection_closed():
                return
            strides = int(self.strides_slider.value)
            q, _, forces, _ = frame_at(clip, self.t_play, strides)
            now = time.monotonic() if now is None else now
            with self.client.atomic():
                self.urdf.update_cfg(q[self._urdf_index])
                if self.forces_cb.value:
                    pts = contact_points(q, clip.q_names, clip.contact_names)
                    seg = force_segments(pts, forces, float(self.force_scale.value) * 1e-3)
                    if len(seg):
                        self.arrows.points = seg.astype(np.float32)
                    self.arrows.visible = bool(len(seg))
                else:
                    self.arrows.visible = False
                if not self.playing or now - self._last_slider >= 1.0 / SLIDER_HZ:
                    self._last_slider = now
                    self.time_slider.value = min(round(self.t_play, 3), self.time_slider.max)
                if self.follow_cb.value and (not self.playing or now - self._last_follow >= 1.0 / FOLLOW_HZ):
                    self._last_follow = now
                    self._follow(q, clip)
            self.frames += 1

    def _robot_target(self, q: np.ndarray, clip: Clip) -> np.ndarray:
        return np.array([q[clip.q_names.index("base_x")], 0.0, q[clip.q_names.index("base_z")] - 0.2])

    def _follow(self, q: np.ndarray, clip: Clip) -> None:
        """Keep the camera's offset from the robot: move position and look-at with the base."""
        cam = self.client.camera
        target = self._robot_target(q, clip)
        look = np.asarray(cam.look_at, float)
        if np.linalg.norm(target - look) < 0.01:
            return
        offset = np.asarray(cam.position, float) - look
        cam.position = target + offset
        cam.look_at = target

    def _aim_camera(self) -> None:
        """A side view of the robot at the start of a new clip."""
        clip = self.clip
        if clip is None:
            return
        q, *_ = frame_at(clip, 0.0, 1)
        target = self._robot_target(q, clip)
        try:
            cam = self.client.camera
            cam.position = target + np.array([0.5, -2.1, 0.4])
            cam.look_at = target
            cam.up_direction = (0.0, 0.0, 1.0)
        except (AssertionError, ValueError):  # no camera state yet
            pass

    def _build_terrain(self) -> None:
        for h in self._terrain_handles:
            h.remove()
        self._terrain_handles = []
        clip = self.clip
        if clip is None:
            return
        strides = int(self.strides_slider.value)
        bx = clip.q[:, clip.q_names.index("base_x")]
        x_lo = float(bx.min()) - 0.3
        x_hi = float(bx.max()) + (strides - 1) * float(clip.stride[0]) + 0.3
        try:
            specs = terrain_box_specs(clip.terrain, x_lo, x_hi)
        except Exception as e:
            self._error(f"{clip.label}: cannot draw terrain {clip.terrain}: {e}")
            return
        scene = self.client.scene
        for i, (center, dims) in enumerate(specs):
            self._terrain_handles.append(
                scene.add_box(f"/terrain/box_{i}", color=_TREAD_COLORS[i % 2], dimensions=tuple(dims),
                              position=tuple(center), cast_shadow=False)
            )

    def _build_plots(self) -> None:
        clip = self.clip
        if clip is None:
            return
        for h in (self.q_plot, self.u_plot):
            if h is not None:
                h.remove()
        t = clip.t - clip.t[0]
        actuated = [n for n in clip.u_names if n in clip.q_names] or clip.q_names[3:]
        q_cols = tuple(np.asarray(clip.q[:, clip.q_names.index(n)], float) for n in actuated)
        u_cols = tuple(np.asarray(clip.u[:, i], float) for i in range(len(clip.u_names)))

        def series(names: Sequence[str]) -> tuple[dict, ...]:
            return ({"label": "t (s)"},) + tuple(
                {"label": n, "stroke": _PALETTE[i % len(_PALETTE)], "width": 1.5} for i, n in enumerate(names))

        with self.plot_folder:
            self.q_plot = self.client.gui.add_uplot(
                (t,) + q_cols, series(actuated), title="Joint angles q (rad) over one stride",
                scales={"x": {"time": False, "auto": True}}, legend={"show": True}, aspect=1.4)
            self.u_plot = self.client.gui.add_uplot(
                (t,) + u_cols, series(clip.u_names), title="Joint torques u (N m) over one stride",
                scales={"x": {"time": False, "auto": True}}, legend={"show": True}, aspect=1.4)

    # ------------------------------------------------------------------ messages
    def _status_text(self) -> str:
        clip = self.clip
        if clip is None:
            return "Nothing playing."
        state = "Playing" if self.playing else "Paused"
        return f"**{state}:** `{clip.label}`  \n{clip.info}"

    def _set_status(self, text: str) -> None:
        self.status.content = text

    def _error(self, msg: str) -> None:
        self.last_error = msg
        log.warning("viewer client %s: %s", self.client.client_id, msg)
        prefix = self._status_text() + "  \n" if self.clip is not None else ""
        self._set_status(f"{prefix}**Error:** {msg}")
