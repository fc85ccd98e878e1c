"""The viewer's per-tab targeting, contact geometry and timeline marks (no browser; issue 21)."""

from __future__ import annotations

import asyncio
import contextlib
import threading
from pathlib import Path

import numpy as np
import pytest
from gaitlib.library import Library
from gaitlib.server.run import free_port
from gaitlib.server.viewer.playback import clip_from_gait, contact_events, frame_at
from gaitlib.server.viewer.scene import quat_z_to
from gaitlib.server.viewer.viser_app import Viewer

from tests.test_viewer import camera_message, lib_path, viser_socket, wait_for  # noqa: F401 - the synthetic library fixture


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return r @ v


@pytest.mark.parametrize("d", [(0, 0, 1), (0.3, 0, 0.9), (-1, 0, 0.01), (0, 0, -1), (0.2, 0, -0.5)])
def test_quat_z_to_turns_z_onto_the_force(d):
    d = np.array(d, float)
    q = quat_z_to(d)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert _rotate(q, np.array([0.0, 0.0, 1.0])) == pytest.approx(d / np.linalg.norm(d), abs=1e-12)


def test_contact_events_mark_touchdowns_and_lift_offs(lib_path):  # noqa: F811
    with Library(lib_path) as lib:
        clip = clip_from_gait(lib.get_shared("flat-v0.40"))
    events = contact_events(clip.trajectory)
    # the synthetic gait: left loaded in the first half of the stride, right in the second
    assert events[:2] == [(0.0, "LO R"), (0.0, "TD L")]  # on the period's boundary
    assert [label for _, label in events[2:]] == ["LO L", "TD R"] and events[2][0] == pytest.approx(events[3][0])
    assert 0.4 * clip.duration < events[2][0] < 0.6 * clip.duration


class _Browser:
    """A viser websocket client on ``path`` (one camera message makes viser build its session)."""

    def __init__(self, port: int, path: str) -> None:
        self.loop = asyncio.new_event_loop()
        self.stop = None
        threading.Thread(target=self.loop.run_forever, daemon=True).start()
        self.future = asyncio.run_coroutine_threadsafe(self._main(port, path), self.loop)

    async def _main(self, port: int, path: str) -> None:
        self.stop = asyncio.Event()
        async with viser_socket(port, path) as ws:
            await ws.send(camera_message())
            reader = asyncio.ensure_future(self._read(ws))
            await self.stop.wait()
            reader.cancel()

    async def _read(self, ws) -> None:
        try:
            while True:
                await ws.recv()
        except Exception:  # noqa: BLE001 - closed
            self.stop.set()

    def close(self) -> None:
        if self.stop is not None:
            self.loop.call_soon_threadsafe(self.stop.set)
        try:
            self.future.result(timeout=5)
        finally:
            self.loop.call_soon_threadsafe(self.loop.stop)


def test_a_tab_token_reaches_only_its_client_and_a_request_waits_for_it(lib_path):  # noqa: F811
    with Library(lib_path) as lib:
        v = Viewer(lambda: lib, port=free_port())
        v.start()
        clients = []
        try:
            # asked before its client connects: kept, and played when it does
            assert v.tab_request("tabAAAA1", {"gait_id": "stairs-r+0.03"}) == {"connected": False, "label": None,
                                                                                 "ok": None}
            clients += [_Browser(v.port, "/tab/tabAAAA1"), _Browser(v.port, "/tab/tabBBBB2")]
            a = wait_for(lambda: v.tab("tabAAAA1"))
            b = wait_for(lambda: v.tab("tabBBBB2"))
            assert a is not b and a.token == "tabAAAA1" and a.clip.label == "stairs-r+0.03"
            assert b.clip.label == "flat-v0.40"  # no request: the first gait
            doc = v.tab_request("tabBBBB2", {"family": "flat", "point": {"speed": 0.45}})
            assert doc["connected"] and doc["ok"] and doc["label"].startswith("flat [speed=0.45")
            assert "uncertified" in doc["warning"]  # the synthetic library holds no certificates
            assert a.clip.label == "stairs-r+0.03"
            doc = v.tab_request("tabAAAA1", {"action": "step", "frames": 3})
            assert not doc["playing"] and not a.playing
            assert v.tab_request("tabAAAA1", {"camera": "feet"})["camera"] == "feet"
            with pytest.raises(ValueError):
                v.tab_request("no", {"action": "play"})
        finally:
            for c in clients:
                c.close()
            v.stop()


@contextlib.contextmanager
def _one_tab(lib_path: Path, token: str, suffix: str = ""):  # noqa: F811
    """A viewer on ``lib_path`` with one fake browser in page tab ``token``: ``(viewer, its session)``."""
    pytest.importorskip("yourdfpy", reason="viser.extras.ViserUrdf needs yourdfpy (viser[urdf])")
    with Library(lib_path) as lib:
        v = Viewer(lambda: lib, port=free_port())
        v.start()
        c = _Browser(v.port, f"/tab/{token}{suffix}")
        try:
            yield v, wait_for(lambda: v.tab(token))
        finally:
            c.close()
            v.stop()


@pytest.mark.parametrize("suffix, software", [("", False), ("/software", True)])
def test_a_tab_that_renders_in_software_gets_no_shadow_maps(lib_path, monkeypatch, suffix, software):  # noqa: F811
    """The page appends /software to its tab's path when its WebGL has no GPU: that player draws without
    shadow maps and without image-based lighting; the token is the same either way."""
    from viser._scene_api import SceneApi

    calls = []
    for name in ("configure_default_lights", "configure_environment_map", "add_light_hemisphere"):
        real = getattr(SceneApi, name)
        monkeypatch.setattr(SceneApi, name, lambda self, *a, _n=name, _r=real, **k: (calls.append((_n, a, k)),
                                                                                   _r(self, *a, **k))[1])
    with _one_tab(lib_path, "tabSOFT001", suffix) as (v, s):
        assert s.token == "tabSOFT001" and s.software is software
        # no shadow map and no environment map (its prefiltering froze the player 4-5 s), a sky light instead
        assert [c[:2] for c in calls] == ([("configure_default_lights", ()), ("configure_environment_map", (None,)),
                                          ("add_light_hemisphere", ("/software_light",))] if software else [])
        assert not software or calls[0][2] == {"enabled": True, "cast_shadow": False}
        assert v.tab_request("tabSOFT001", {"action": "step", "frames": 1})["connected"]


def test_a_tab_path_with_anything_else_after_the_token_is_no_tab(lib_path):  # noqa: F811
    with Library(lib_path) as lib:
        v = Viewer(lambda: lib, port=free_port())
        v.start()
        c = _Browser(v.port, "/tab/tabWRONG01/gpu")
        try:
            wait_for(lambda: v._sessions)
            assert v.tab("tabWRONG01") is None and [s.token for s in v._sessions.values()] == [None]
        finally:
            c.close()
            v.stop()


def test_the_picker_never_clamps_it_refuses_naming_the_valid_range(lib_path):  # noqa: F811
    """A point typed outside the grid is refused with the valid range, and what played before keeps playing
    (a clamping slider played speed 0.55 for a typed 0.7, issue 21)."""
    with _one_tab(lib_path, "tabPICK001") as (v, s):
        s.family_dd.value = "flat"
        box = s._axis_inputs["speed"]
        assert box.min is None and box.max is None and "valid range [0.4, 0.5] m/s" in box.hint
        box.value = 0.45
        assert s.play_interpolated(s.interp_point()) and s.clip.label == "flat [speed=0.45]"
        box.value = 0.7  # as typed: the box holds 0.7, nothing clamps it
        assert s.interp_point() == ("flat", {"speed": 0.7})
        assert not s.play_interpolated(s.interp_point())
        msg = s.interp_msg.content
        assert "speed = 0.7" in msg and "valid range [0.4, 0.5]" in msg and "m/s" in msg
        assert "Still playing `flat [speed=0.45]`" in msg and s.clip.label == "flat [speed=0.45]"
        assert box.value == 0.7  # the box still says what was asked, and the status says it was not played
        doc = v.tab_request("tabPICK001", {"family": "flat", "point": {"speed": 0.7}})
        assert doc["ok"] is False and "valid range" in doc["error"] and doc["label"] == "flat [speed=0.45]"


def test_a_ghost_gait_plays_on_the_same_clock_and_goes_away(lib_path):  # noqa: F811
    """A second gait drawn as a see-through robot, posed from its own clip at the tab's play time."""
    from gaitlib.server.viewer.ghost import ghost_q
    from gaitlib.server.viewer.playback import frame_at

    with _one_tab(lib_path, "tabGHOST01") as (v, s):
        assert s.ghost.urdf is None  # built only when asked for
        doc = v.tab_request("tabGHOST01", {"gait_id": "flat-v0.40", "ghost": {"gait_id": "flat-v0.50"},
                                           "action": "pause"})
        assert doc["ok"] and doc["label"] == "flat-v0.40" and doc["ghost"] == "flat-v0.50"
        assert s.ghost_dd.value == "flat-v0.50" and "flat-v0.50" in s.ghost_msg.content
        s.seek(1.5)  # past the ghost's first stride (0.8 s): it keeps walking on its own strides
        ghost = s.ghost.clip
        want = ghost_q(ghost, 1.5)
        k = int(1.5 // ghost.duration)
        q, *_ = frame_at(ghost, 1.5 - k * ghost.duration, 1)
        names = list(ghost.trajectory.q_names)
        assert want[names.index("base_x")] == pytest.approx(q[names.index("base_x")] + k * ghost.stride[0])
        cfg = s.ghost.urdf._urdf.cfg  # what the ghost's URDF was posed with
        assert np.allclose(cfg, want[s.ghost._index])
        doc = v.tab_request("tabGHOST01", {"ghost": {"family": "flat", "point": {"speed": 0.45}}})
        assert doc["ok"] and doc["ghost"] == "flat [speed=0.45]" and "uncertified" in doc["ghost_warning"]
        bad = v.tab_request("tabGHOST01", {"ghost": {"family": "flat", "point": {"speed": 0.9}}})
        assert bad["ok"] is False and "valid range" in bad["error"] and bad["ghost"] == "flat [speed=0.45]"
        doc = v.tab_request("tabGHOST01", {"ghost": None})
        assert doc["ok"] and doc["ghost"] is None and not s.ghost._root.visible and s.ghost_dd.value == "(none)"


def test_the_shown_gait_downloads_as_the_rest_exports_and_records_as_one_html(lib_path):  # noqa: F811
    import base64
    import json

    from gaitlib.library import export as X

    with _one_tab(lib_path, "tabDOWN0001") as (v, s):
        lib = v.library()
        assert s.play_stored("flat-v0.40")
        traj, meta = X.select(lib, gait="flat-v0.40", rate_hz=100.0)
        assert s.download("csv") == X.export(traj, "csv", meta)  # the REST export, byte for byte
        assert "flat-v0.40-100hz.csv" in s.download_msg.content
        assert json.loads(s.download("joint_trajectory"))["joint_trajectory"]["joint_names"]
        assert s.play_interpolated(("flat", {"speed": 0.45}))
        traj, meta = X.select(lib, family="flat", params={}, speed=0.45, rate_hz=100.0, allow_uncertified=True)
        assert s.download("csv") == X.export(traj, "csv", meta)
        assert "flat-speed0.45-100hz.csv" in s.download_msg.content
        s.strides_slider.value = 1
        s.set_ghost({"gait_id": "flat-v0.50"})
        html = s.save_recording()
        assert html.startswith("<!doctype html>") and "window.__VISER_EMBED_DATA__=" in html
        assert "flat-speed0.45-recording.html" in s.download_msg.content
        data = base64.b64decode(html.split('window.__VISER_EMBED_DATA__="', 1)[1].split('"', 1)[0])
        assert len(data) > 1000  # the zstd-packed scene and its frames


def test_arrows_hang_on_the_foot_links_so_their_base_is_the_marker(lib_path):  # noqa: F811
    """Every force arrow's frame is a child of its contact link's frame, at the marker: whatever frame viser's
    client renders, base and marker move together; its world base is the contact point and it points along
    the force."""
    pytest.importorskip("yourdfpy", reason="viser.extras.ViserUrdf needs yourdfpy (viser[urdf])")
    from gaitlib.server.viewer.playback import frame_at

    with _one_tab(lib_path, "tabARROW01") as (v, s):
        s.play_stored("flat-v0.40")
        s.set_playing(False)
        for t in (0.1, 0.3, 0.6):
            s.seek(t)
            cs = s.contacts
            q, _, forces, _ = frame_at(s.clip, t, int(s.strides_slider.value))
            assert len(s.drawn) == 2  # one foot loaded (the synthetic gait)
            for i, (marker, frame) in enumerate(zip(cs.markers, cs.frames)):
                link = cs.links[cs.names[i]]
                assert marker.name.startswith(link + "/") and frame.name.startswith(link + "/")
                T = np.asarray(s.urdf._urdf.get_transform(cs.names[i]), float)
                world = T[:3, :3] @ np.asarray(frame.position, float) + T[:3, 3]
                assert np.allclose(world, T[:3, :3] @ np.asarray(marker.position, float) + T[:3, 3])
                if cs._visible[i]:
                    base, tip = next((b, tp) for b, tp in s.drawn if np.allclose(b[[0, 2]], world[[0, 2]], atol=1e-6))
                    f3 = np.array([forces[i][0], 0.0, forces[i][1]])
                    along = T[:3, :3] @ _rotate(np.asarray(frame.wxyz, float), np.array([0.0, 0.0, 1.0]))
                    assert np.allclose(along, f3 / np.linalg.norm(f3), atol=1e-6)
                    assert np.allclose(tip - base, f3 * s.force_scale.value * 1e-3)


def test_the_robot_is_drawn_matte_in_its_urdf_colours():
    """Colour-only meshes export without a material, which glTF reads as fully metallic: black wherever the
    player has no environment map.  The viewer gives each link its URDF colour as a non-metallic material."""
    pytest.importorskip("yourdfpy", reason="viser.extras.ViserUrdf needs yourdfpy (viser[urdf])")
    import yourdfpy
    from gaitlib.server.viewer.kinematics import urdf_path
    from gaitlib.server.viewer.scene import robot_urdf

    plain = yourdfpy.URDF.load(urdf_path(), build_scene_graph=True).scene.geometry
    drawn = robot_urdf().scene.geometry
    assert drawn.keys() == plain.keys() and len(drawn) >= 7
    for name, mesh in drawn.items():
        m = mesh.visual.material
        assert m.metallicFactor == 0.0 and 0.0 < m.roughnessFactor <= 1.0
        assert np.allclose(np.asarray(m.baseColorFactor, float), np.asarray(plain[name].visual.main_color, float),
                           atol=1.0), name  # 0-255 either way in trimesh


def test_the_ground_grid_has_a_label_at_every_metre_under_the_strides_played(lib_path):  # noqa: F811
    with _one_tab(lib_path, "tabGRID001") as (v, s):
        handles = s._terrain_handles
        grid = [h for h in handles if h.name == "/grid"]
        labels = {float(h.text.removesuffix(" m")): h for h in handles if h.name.startswith("/scale/m")}
        assert len(grid) == 1 and grid[0].cell_size == pytest.approx(0.1) and grid[0].section_size == pytest.approx(1.0)
        assert sorted(labels) == list(np.arange(min(labels), max(labels) + 0.5)) and len(labels) >= 3
        x = s.clip.trajectory.q[:, s.clip.trajectory.q_names.index("base_x")]
        assert min(labels) <= x.min() and max(labels) >= x.max()  # the labels span where the robot walks
        assert all(labels[k].position[0] == pytest.approx(k) for k in labels)


ROUTE = "flat:speed=0.5:strides=2;flat:speed=0.55:strides=2"


def test_a_route_plays_once_over_its_whole_terrain_and_a_bad_one_is_refused_naming_its_leg(route_library):
    pytest.importorskip("yourdfpy", reason="viser.extras.ViserUrdf needs yourdfpy (viser[urdf])")
    from gaitlib.library.route import plan_route

    with _one_tab(route_library, "tabROUTE01") as (v, s):
        before = s.clip.label
        doc = v.tab_request("tabROUTE01", {"route": "flat:speed=0.5:strides=2;flat:speed=9:strides=2"})
        assert doc["ok"] is False and "leg 1" in doc["error"] and "speed" in doc["error"]
        assert s.clip.label == before and "Not played" in s.route_msg.content
        doc = v.tab_request("tabROUTE01", {"route": ROUTE})
        assert doc["ok"] and doc["source"] == {"route": ROUTE} and doc["strides"] == 1
        with Library(route_library) as lib:
            planned = plan_route(lib, ROUTE, allow_uncertified=True)
        assert doc["duration"] == pytest.approx(planned.duration) and s.total_time() == pytest.approx(planned.duration)
        assert "did not walk" in doc["warning"] or "uncertified" in doc["warning"]  # the stand-in transitions
        s.strides_slider.value = 5  # a route is never repeated by its stride
        assert s.strides == 1 and s.total_time() == pytest.approx(planned.duration)
        x = planned.q[:, planned.q_names.index("base_x")]
        boxes = [h for h in s._terrain_handles if h.name.startswith("/terrain/box_")]
        lo = min(h.position[0] - h.dimensions[0] / 2 for h in boxes)
        hi = max(h.position[0] + h.dimensions[0] / 2 for h in boxes)
        assert lo <= x.min() and hi >= x.max()  # the terrain under the whole route
        s.seek(planned.duration)  # its end: the robot where the route ends, not shifted by a stride
        q, *_ = frame_at(s.clip, s.t_play, s.strides)
        assert q[planned.q_names.index("base_x")] == pytest.approx(x[-1], abs=1e-9)
