"""The viser gait viewer: its playback math, and a real server with a (fake) browser client.

The library here is synthetic (numpy only, written with ``LibraryWriter``): smooth periodic
gaits whose q names are the URDF's, so the viewer can pose the robot with them.  The
websocket client speaks viser's protocol (msgpack over websockets): it sends one camera
message, which is what makes viser call ``on_client_connect``.
"""

from __future__ import annotations

import asyncio
import math
import socket
import threading
import time
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from gaitlib.library import Library, LibraryWriter
from gaitlib.library.trajectory import Trajectory
from gaitlib.server.ports import free_port, port_free
from gaitlib.server.viewer.kinematics import contact_points, force_segments
from gaitlib.server.viewer.playback import Clip, advance_time, clip_from_blend, clip_from_gait, frame_at
from gaitlib.server.viewer.terrain import blend_terrain, terrain_box_specs
from gaitlib.server.viewer.viser_app import Viewer

from tests.test_library import CONTACTS, PROV, Q_NAMES, RATE, U_NAMES


# ============================================================================ synthetic gaits
def gait_q(phi: np.ndarray, stride: tuple[float, float], speed: float) -> np.ndarray:
    """(len(phi), 9): walking-like, periodic up to the stride (q(1) = q(0) + stride)."""
    phi = np.asarray(phi, float)
    w = 2 * np.pi * phi
    q = np.zeros((len(phi), 9))
    q[:, 0] = 0.05 + stride[0] * phi
    q[:, 1] = 0.70 + stride[1] * phi + 0.01 * np.sin(2 * w)
    q[:, 2] = 0.02 * np.sin(w)
    for side, lag in ((3, 0.0), (6, np.pi)):
        q[:, side] = -0.25 + 0.35 * np.sin(w + lag) * (1 + speed)
        q[:, side + 1] = 0.6 + 0.3 * np.cos(w + lag)
        q[:, side + 2] = -0.3 + 0.1 * np.sin(w + lag)
    return q


def gait_forces(phi: np.ndarray) -> np.ndarray:
    """(len(phi), 4, 2): left foot loaded in the first half, right in the second, zero otherwise."""
    f = np.zeros((len(phi), 4, 2))
    left = phi < 0.5
    f[left, 0], f[left, 1] = (5.0, 70.0), (3.0, 50.0)
    f[~left, 2], f[~left, 3] = (-4.0, 72.0), (-2.0, 48.0)
    return f


def make_gait(terrain: dict, speed: float, stride: tuple[float, float]) -> tuple[dict, dict]:
    T = stride[0] / speed
    K = 9
    t = np.linspace(0.0, T, K)
    q = gait_q(t / T, stride, speed)
    n = math.floor(T * RATE + 1e-9)
    ts = np.minimum(np.arange(n + 1) / RATE, T)
    if T - ts[-1] > 1e-9:
        ts = np.append(ts, T)
    ts[-1] = T
    qs = gait_q(ts / T, stride, speed)
    rec = dict(
        spec={"terrain": terrain, "speed": speed}, status="solved", reason="", q_names=Q_NAMES, u_names=U_NAMES,
        contact_names=CONTACTS, solver={"time_s": 1.0}, check={"passed": True}, simulation={"success": True}, slacks={},
        warm_start="default", stance=["left", "right", "left"], t=t, mode=np.repeat([0, 1, 2], 3),
        virtual=np.zeros(K, bool), q=q, v=np.zeros_like(q), vdot=np.zeros_like(q), u=q[:, 3:] * 10,
        forces=gait_forces(t / T), interval_knot=np.arange(K - 1), forces_c=np.zeros((K - 1, 4, 2)),
        gamma_c=np.zeros((K - 1, 3)), impact_knot=np.array([3, 6]), impulses=np.zeros((2, 4, 2)),
        footholds=np.array([[0.0, 0.0], [stride[0] / 2, stride[1] / 2], [stride[0], stride[1]]]), stride=stride,
    )
    samples = {"t": ts, "q": qs, "v": np.zeros_like(qs), "vdot": np.zeros_like(qs), "u": qs[:, 3:] * 10,
               "forces": gait_forces(ts / T), "rate_hz": RATE}
    return rec, samples


def build_library(path: Path, flat_speeds=(0.4, 0.5), with_stairs: bool = True) -> Path:
    with LibraryWriter(path, PROV) as w:
        w.add_family("flat", {"speed": list(flat_speeds)})
        for s in flat_speeds:
            rec, smp = make_gait({"kind": "flat"}, s, (0.4, 0.0))
            w.add_gait(f"flat-v{s:.2f}", rec, smp, "flat", {"speed": s})
        if with_stairs:
            w.add_family("stairs", {"rise": [-0.03, 0.03], "speed": [0.5]})
            for r in (-0.03, 0.03):
                rec, smp = make_gait({"kind": "stairs", "rise": r, "run": 0.22, "steps": 12}, 0.5, (0.44, 2 * r))
                w.add_gait(f"stairs-r{r:+.2f}", rec, smp, "stairs", {"rise": r, "speed": 0.5})
    return path


def build_empty_library(path: Path) -> Path:
    """A library with a family and one infeasible gait: nothing to play."""
    with LibraryWriter(path, PROV) as w:
        w.add_family("flat", {"speed": [0.5]})
        rec, _ = make_gait({"kind": "flat"}, 0.5, (0.4, 0.0))
        rec = dict(rec, status="infeasible", reason="friction cone violated", t=np.zeros(0))
        w.add_gait("flat-v0.50", rec, None, "flat", {"speed": 0.5})
    return path


@pytest.fixture(scope="module")
def lib_path(tmp_path_factory) -> Path:
    return build_library(tmp_path_factory.mktemp("viewer") / "lib.h5")


@pytest.fixture(scope="module")
def lib(lib_path):
    with Library(lib_path) as L:
        yield L


def simple_clip(stride=(0.4, 0.02), n: int = 11, T: float = 1.0) -> Clip:
    t = np.linspace(0.0, T, n) + 0.25  # a clip need not start at 0
    q = gait_q((t - t[0]) / T, stride, 0.5)
    u = q[:, 3:] * 10
    f = gait_forces((t - t[0]) / T)
    traj = Trajectory(t=t, q=q, v=np.zeros_like(q), vdot=np.zeros_like(q), u=u, forces=f, q_names=Q_NAMES,
                      u_names=U_NAMES, contact_names=CONTACTS, stance=[], touchdowns=np.zeros(0))
    return Clip("test", traj, np.array(stride), {"kind": "flat"})


# ============================================================================ pure functions
def test_advance_time_wraps_over_several_strides_or_stops():
    total = 3 * 0.8
    t, playing = advance_time(2.3, 0.2, total, loop=True)
    assert playing and t == pytest.approx(2.5 - total)
    t, playing = advance_time(0.1, 5 * total + 0.05, total, loop=True)
    assert playing and t == pytest.approx(0.15)
    t, playing = advance_time(2.3, 0.2, total, loop=False)
    assert not playing and t == total
    t, playing = advance_time(1.0, 0.2, total, loop=False)
    assert playing and t == pytest.approx(1.2)
    assert advance_time(1.0, 0.1, 0.0, loop=True) == (0.0, False)


def test_frame_at_offsets_the_base_by_k_strides():
    clip = simple_clip(stride=(0.4, 0.02))
    T = clip.duration
    ix, iz = Q_NAMES.index("base_x"), Q_NAMES.index("base_z")
    for k in range(4):
        for s in (0.0, 0.3, 0.55):
            q, u, f, kk = frame_at(clip, k * T + s, strides=4)
            q0, u0, f0, k0 = frame_at(clip, s, strides=1)
            assert kk == k and k0 == 0
            np.testing.assert_allclose(q[ix], q0[ix] + k * 0.4, atol=1e-12)
            np.testing.assert_allclose(q[iz], q0[iz] + k * 0.02, atol=1e-12)
            np.testing.assert_allclose(np.delete(q, [ix, iz]), np.delete(q0, [ix, iz]), atol=1e-12)
            np.testing.assert_allclose(u, u0, atol=1e-12)
            np.testing.assert_allclose(f, f0, atol=1e-12)
    # the end of the timeline belongs to the last stride; beyond it (and before 0) is clamped
    q_end, *_, k_end = frame_at(clip, 4 * T, strides=4)
    assert k_end == 3
    np.testing.assert_allclose(q_end[ix], clip.trajectory.q[-1, ix] + 3 * 0.4, atol=1e-12)
    np.testing.assert_allclose(frame_at(clip, 99.0, 4)[0], q_end, atol=1e-12)
    np.testing.assert_allclose(frame_at(clip, -1.0, 4)[0], clip.trajectory.q[0], atol=1e-12)
    # periodic up to the stride: continuous across stride boundaries
    for k in (1, 2, 3):
        a = frame_at(clip, k * T - 1e-9, 4)[0]
        b = frame_at(clip, k * T + 1e-9, 4)[0]
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_frame_at_sample_times_gives_the_samples_and_interpolates_between():
    clip = simple_clip()
    t0 = clip.trajectory.t[0]
    for i, ti in enumerate(clip.trajectory.t):
        q, u, f, k = frame_at(clip, ti - t0, strides=1)
        assert k == 0
        np.testing.assert_allclose(q, clip.trajectory.q[i], atol=1e-12)
        np.testing.assert_allclose(u, clip.trajectory.u[i], atol=1e-12)
        np.testing.assert_allclose(f, clip.trajectory.forces[i], atol=1e-12)
    mid = 0.5 * (clip.trajectory.t[3] + clip.trajectory.t[4]) - t0
    np.testing.assert_allclose(frame_at(clip, mid, 1)[0], 0.5 * (clip.trajectory.q[3] + clip.trajectory.q[4]), atol=1e-12)


def test_frame_at_plays_a_blend(lib):
    from gaitlib.library import query

    blend = query(lib, "flat", {"speed": 0.45}, allow_uncertified=True)
    clip = clip_from_blend(blend, {"kind": "flat"})
    assert clip.trajectory is blend  # a Blend is a Trajectory: nothing is copied into another shape
    q, u, f, k = frame_at(clip, blend.duration * 1.5, strides=2)
    assert k == 1 and q.shape == (9,) and u.shape == (6,) and f.shape == (4, 2)
    np.testing.assert_allclose(q[2:], frame_at(clip, blend.duration * 0.5, strides=2)[0][2:], atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_contact_points_match_drake(plant, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1, 1, 9)
    ctx = plant.CreateDefaultContext()
    drake_order = [Q_NAMES.index(plant.get_joint(plant.GetJointByName(n).index()).name()) for n in Q_NAMES]
    assert drake_order == list(range(9))
    plant.SetPositions(ctx, q)
    want = np.array([plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(c)).translation() for c in CONTACTS])
    np.testing.assert_allclose(contact_points(q, Q_NAMES, CONTACTS), want, atol=1e-12)
    assert want[0, 1] > 0 > want[2, 1]  # left foot on +y (viser's lateral axis)
    # another column order and contact order, and a batch
    perm = rng.permutation(9)
    names = [Q_NAMES[i] for i in perm]
    np.testing.assert_allclose(contact_points(q[perm], names, CONTACTS[::-1]), want[::-1], atol=1e-12)
    batch = contact_points(np.stack([q, q]), Q_NAMES)
    assert batch.shape == (2, 4, 3)
    np.testing.assert_allclose(batch[1], want, atol=1e-12)


def test_contact_points_match_the_casadi_model():
    from gaitlib.generator.robot import default_robot

    robot = default_robot()
    q = gait_q(np.array([0.3]), (0.4, 0.0), 0.5)[0]
    xz = np.array(robot.f_points(q)).reshape(-1, 2)
    np.testing.assert_allclose(contact_points(q)[:, [0, 2]], xz, atol=1e-12)


def test_force_segments_scale_and_drop_zero_forces():
    pts = np.array([[0.0, 0.1, 0.0], [0.1, 0.1, 0.0], [0.2, -0.1, 0.0], [0.3, -0.1, 0.0]])
    forces = np.array([[10.0, 100.0], [0.0, 0.0], [-5.0, 50.0], [0.0, 1e-6]])
    seg = force_segments(pts, forces, scale=1e-3)
    assert seg.shape == (2, 2, 3)
    np.testing.assert_allclose(seg[:, 0], pts[[0, 2]])
    np.testing.assert_allclose(seg[0, 1], [0.01, 0.1, 0.1])
    np.testing.assert_allclose(seg[1, 1], [0.195, -0.1, 0.05])
    np.testing.assert_allclose(force_segments(pts, forces, scale=2e-3)[0, 1], [0.02, 0.1, 0.2])
    assert force_segments(pts, np.zeros((4, 2))).shape == (0, 2, 3)


def _top(center, dims):
    return center[2] + dims[2] / 2


def test_terrain_boxes_flat_is_one_clipped_slab():
    specs = terrain_box_specs({"kind": "flat"}, 0.0, 2.0, width=0.6, margin=1.0)
    assert len(specs) == 1
    (c, d), = specs
    np.testing.assert_allclose(c[:2], [1.0, 0.0])
    np.testing.assert_allclose(d[:2], [4.0, 0.6])
    assert _top(c, d) == pytest.approx(0.0)


def test_terrain_boxes_stairs():
    rise, run = 0.03, 0.22
    specs = terrain_box_specs({"kind": "stairs", "rise": rise, "run": run, "steps": 12}, 0.0, 1.0, margin=0.5)
    xs = [(c[0] - d[0] / 2, c[0] + d[0] / 2) for c, d in specs]
    assert xs[0][0] == pytest.approx(-0.5) and xs[-1][1] == pytest.approx(1.5)  # clipped to the margin
    for left, right in zip(xs, xs[1:]):
        assert left[1] == pytest.approx(right[0])  # treads touch
    for c, d in specs:
        i = round(c[0] / run) if d[0] == pytest.approx(run) else None
        if i is not None:  # a whole tread: its top is i * rise
            assert _top(c, d) == pytest.approx(i * rise)
    tops = [_top(c, d) for c, d in specs]
    assert all(b - a == pytest.approx(rise) for a, b in zip(tops, tops[1:]))
    down = terrain_box_specs({"kind": "stairs", "rise": -0.05, "run": 0.3}, 0.0, 1.0)
    tops = [_top(c, d) for c, d in down]
    assert all(b - a == pytest.approx(-0.05) for a, b in zip(tops, tops[1:]))


def test_terrain_boxes_piles():
    specs = terrain_box_specs({"kind": "piles", "length": 0.2, "gap": 0.1, "height": 0.3}, 0.0, 1.0, margin=0.5)
    piles = [(c, d) for c, d in specs if _top(c, d) == pytest.approx(0.0)]
    floor = [(c, d) for c, d in specs if _top(c, d) == pytest.approx(-0.3)]
    assert len(floor) == 1 and len(piles) >= 5
    for c, d in piles:
        if -0.4 < c[0] < 1.4:
            assert d[0] == pytest.approx(0.2) and c[0] / 0.3 == pytest.approx(round(c[0] / 0.3))
    c, d = floor[0]
    assert c[0] - d[0] / 2 == pytest.approx(-0.5) and c[0] + d[0] / 2 == pytest.approx(1.5)


def test_blend_terrain_takes_the_query_point():
    src = {"kind": "stairs", "rise": 0.03, "run": 0.22, "steps": 12}
    assert blend_terrain(src, {"rise": 0.0, "speed": 0.5}) == dict(src, rise=0.0)
    assert blend_terrain({"kind": "flat"}, {"speed": 0.5}) == {"kind": "flat"}
    assert blend_terrain(src, {"rise": 0.9}) == src  # invalid -> the corner's terrain


def test_clip_from_gait(lib):
    clip = clip_from_gait(lib.get_shared("stairs-r+0.03"))
    assert clip.terrain["kind"] == "stairs" and clip.trajectory.q_names == Q_NAMES
    np.testing.assert_allclose(clip.stride, [0.44, 0.06])
    assert clip.duration == pytest.approx(0.88)
    with pytest.raises(ValueError, match="no samples"):
        clip_from_gait(SimpleNamespace(samples=None, gait_id="x", status="failed"))


# ============================================================================ the server
def camera_message() -> bytes:
    """The camera message a browser sends when it connects (viser's msgpack)."""
    import msgspec.msgpack
    from viser import _messages

    cam = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, -3.0, 1.0), fov=1.0, near=0.01, far=100.0,
        image_height=600, image_width=800, look_at=(0.0, 0.0, 0.5), up_direction=(0.0, 0.0, 1.0))
    return msgspec.msgpack.encode(cam.as_serializable_dict())


def viser_socket(port: int, path: str = ""):
    """A websocket to the viewer at ``port`` (``path``: a tab's), speaking this viser's protocol."""
    import viser
    import websockets

    return websockets.connect(f"ws://127.0.0.1:{port}{path}", max_size=None,
                              subprotocols=[f"viser-v{viser.__version__}"])


class FakeBrowser:
    """A viser websocket client: connects, sends one camera message, reads until closed."""

    def __init__(self, port: int) -> None:
        self.port, self.received, self.error = port, 0, None
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self._stop = None
        self.future = asyncio.run_coroutine_threadsafe(self._main(), self.loop)

    async def _main(self) -> None:
        import websockets

        self._stop = asyncio.Event()
        async with viser_socket(self.port) as ws:
            await ws.send(camera_message())

            async def read() -> None:
                try:
                    while True:
                        await ws.recv()
                        self.received += 1
                except websockets.ConnectionClosed:  # the server went away
                    self._stop.set()

            reader = asyncio.ensure_future(read())
            await self._stop.wait()
            reader.cancel()

    def close(self) -> None:
        if not self.thread.is_alive():
            return
        if self._stop is not None:
            self.loop.call_soon_threadsafe(self._stop.set)
        try:
            self.future.result(timeout=5)
        except Exception as e:  # noqa: BLE001 - reported by the caller if it matters
            self.error = e
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(timeout=5)
        if not self.thread.is_alive():
            self.loop.close()


def wait_for(cond, timeout: float = 10.0, step: float = 0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(step)
    raise AssertionError("timed out waiting")


@pytest.fixture()
def viewer(lib_path):
    holder = {"lib": Library(lib_path)}
    v = Viewer(lambda: holder["lib"], port=free_port())
    v.holder = holder
    v.start()
    yield v
    v.stop()
    holder["lib"].close()


def test_viewer_serves_the_client_page_and_releases_the_port(viewer):
    port = viewer.port
    assert viewer.url == f"http://127.0.0.1:{port}/"
    with urllib.request.urlopen(viewer.url, timeout=10) as r:
        assert r.status == 200
        body = r.read().decode("utf-8", "replace").lower()
    assert "<html" in body and "viser" in body
    viewer.stop()
    viewer.stop()  # idempotent
    assert not viewer.running
    wait_for(lambda: port_free("127.0.0.1", port), timeout=5)


def test_viewer_moves_to_the_next_port_when_taken(lib_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        taken = busy.getsockname()[1]
        with Library(lib_path) as L:
            v = Viewer(lambda: L, port=taken)
            try:
                v.start()
                assert v.port != taken and v.url.endswith(f":{v.port}/")
            finally:
                v.stop()


def test_a_client_gets_its_own_state_and_playback(viewer, tmp_path):
    pytest.importorskip("yourdfpy", reason="viser.extras.ViserUrdf needs yourdfpy (viser[urdf])")
    a = FakeBrowser(viewer.port)
    b = None
    try:
        s1 = wait_for(lambda: viewer.sessions() and viewer.sessions()[0])
        b = FakeBrowser(viewer.port)
        s2 = wait_for(lambda: len(viewer.sessions()) == 2 and next(s for s in viewer.sessions() if s is not s1))
        assert s1.alive and s2.alive and s1.client.client_id != s2.client.client_id
        assert s1.last_error == "" and s1.clip is not None and s1.clip.label == "flat-v0.40"
        assert set(s1.gait_dd.options) == {"flat-v0.40", "flat-v0.50", "stairs-r+0.03", "stairs-r-0.03"}
        assert set(s1.family_dd.options) == {"flat", "stairs"}
        f0 = s1.frames
        wait_for(lambda: s1.frames > f0 + 5)  # the playback thread draws frames
        assert 0.0 <= s1.t_play <= s1.total_time()
        assert wait_for(lambda: a.received > 10)

        # per-client: one tab switching gaits and pausing does not touch the other
        assert s1.play_stored("stairs-r+0.03")
        assert s1.clip.label == "stairs-r+0.03" and s1.gait_dd.value == "stairs-r+0.03"
        assert s2.clip.label == "flat-v0.40"
        s1.set_playing(False)
        t_paused = s1.t_play
        time.sleep(0.2)
        assert s1.t_play == t_paused and s2.playing
        s1.seek(0.3)
        assert s1.t_play == pytest.approx(0.3)
        s1.strides_slider.value = 5
        assert s1.time_slider.max == pytest.approx(round(5 * 0.88, 3))

        # the interpolated picker: a blend plays, a QueryError is shown, not raised
        assert s1.play_interpolated(("flat", {"speed": 0.45}))
        assert s1.clip.label.startswith("flat") and "flat-v0.40" in s1.interp_msg.content
        assert not s1.play_interpolated(("flat", {"speed": 0.9}))
        assert "outside the grid" in s1.interp_msg.content and s1.clip.label.startswith("flat")
        assert s1.play_interpolated(("stairs", {"rise": 0.0, "speed": 0.5}))
        assert s1.clip.terrain == {"kind": "stairs", "rise": 0.0, "run": 0.22, "steps": 12}
        s1.family_dd.value = "stairs"
        family, point = s1.interp_point()
        assert family == "stairs" and set(point) == {"rise", "speed"}
        assert not s1.play_stored("no-such-gait") and "no-such-gait" in s1.status.content

        # hot reload: the session follows get_library() when it changes
        viewer.holder["lib"] = Library(build_library(tmp_path / "other.h5", flat_speeds=(0.3, 0.6),
                                                     with_stairs=False))
        s2.refresh_library()
        assert set(s2.gait_dd.options) == {"flat-v0.30", "flat-v0.60"}
        assert s2.play_stored("flat-v0.60")
        a.close()
        wait_for(lambda: viewer.sessions() == [s2] and not s1.alive)  # a's session and thread are gone ...
        assert s2.alive  # ... b's are not
        b.close()
        wait_for(lambda: not viewer.sessions() and not s2.alive)
    finally:
        for c in (a, b):
            if c is not None:
                c.close()


def test_a_library_without_solved_gaits_shows_a_message(tmp_path):
    pytest.importorskip("yourdfpy", reason="viser.extras.ViserUrdf needs yourdfpy (viser[urdf])")
    with Library(build_empty_library(tmp_path / "empty.h5")) as L:
        v = Viewer(lambda: L, port=free_port())
        v.start()
        c = FakeBrowser(v.port)
        try:
            s = wait_for(lambda: v.sessions() and v.sessions()[0])
            assert s.clip is None and "No solved gait" in s.status.content
            assert s.gait_dd.disabled and not s.play_stored(s.gait_dd.value)
            time.sleep(0.2)
            assert s.alive and s.frames == 0
        finally:
            c.close()
            v.stop()
        assert not s.alive
