"""The viser wiring: one ``viser.ViserServer`` and a :class:`~.sessions.Session` per browser tab.

:class:`Viewer` owns the server (``start``/``stop``, idempotent) and nothing on its
server-wide scene or GUI: a session is built in the ``on_client_connect`` callback and
closed in ``on_client_disconnect`` (and by ``stop``), so every tab has its own robot,
terrain, timeline, plots and picker.  The library is never kept: ``get_library()`` is
handed to each session, which calls it for every lookup (hot reload).

Per-tab targeting (``tabs.py``): the token in a client's websocket path names the page tab
it sits in, so ``tab_request(token, ...)`` reaches the one client in that page's iframe.  A
tab's last play request is kept (bounded), so a client that connects after it (a deep link
in a fresh tab) or reconnects plays it.
"""

from __future__ import annotations

import logging
import threading
import warnings
import weakref
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from gaitlib.library.reader import Library
from gaitlib.server.viewer.sessions import Session
from gaitlib.server.viewer.tabs import TOKEN_RE, tab_software, tab_token

__all__ = ["Viewer"]

MAX_TABS = 256  # tabs whose last request is kept

log = logging.getLogger(__name__)

# A playback thread can draw one last frame between its tab closing and viser's
# disconnect callback stopping it; viser then warns (once per client) that the message
# will never be delivered.  That is expected for an animation loop: silence only it.
warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection", category=UserWarning,
                        module=r"viser(\.|$)")


def _warm_up() -> None:
    """Import what the first tab's session needs (viser.extras pulls trimesh and scipy: seconds on a
    loaded machine) and build the robot model, before a browser connects rather than after."""
    try:
        import viser.extras  # noqa: F401 - the import is the point
        from gaitlib.generator.robot import default_robot

        default_robot()
    except Exception:  # the session reports what is missing when a tab connects
        log.debug("viewer warm-up failed", exc_info=True)


class Viewer:
    """The viser 3D viewer of the library returned by ``get_library()``; see the package docstring."""

    def __init__(self, get_library: Callable[[], Library], host: str = "127.0.0.1", port: int = 8080) -> None:
        self._get_library = get_library
        self.host = host
        self._requested_port = int(port)
        self._server: Any = None
        self._sessions: dict[int, Session] = {}
        self._created: weakref.WeakSet[Session] = weakref.WeakSet()  # also those a disconnect is closing
        self._lock = threading.Lock()
        self._stopping = False
        self._wanted: OrderedDict[str, dict[str, Any]] = OrderedDict()  # token -> the tab's last play request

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
        threading.Thread(target=_warm_up, name="viewer-warm-up", daemon=True).start()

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

    def sessions(self) -> list[Session]:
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
        token = tab_token(client)
        with self._lock:
            initial = self._wanted.get(token) if token else None
        try:
            session = Session(self.library, client, token=token, initial=initial,
                              software=tab_software(client))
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
            latest = self._wanted.get(token) if token else None
        if stale:  # stop() ran meanwhile
            session.close()
        elif latest is not None and latest is not initial:  # the page asked while the session was being built
            session.play_request(latest)

    def tab(self, token: str) -> Session | None:
        """The live session of the page tab ``token`` (the newest, if it reconnected)."""
        with self._lock:
            found = [s for s in self._sessions.values() if s.token == token]
        return found[-1] if found else None

    def tab_request(self, token: str, what: dict[str, Any]) -> dict[str, Any]:
        """Send the page tab ``token`` a request (:meth:`Session.play_request`); a play request is kept
        for a client that connects later.  Returns ``{"connected", ...Session.describe()}``."""
        if not TOKEN_RE.match(token):
            raise ValueError(f"tab token {token!r} must be 8-64 letters, digits, '-' or '_'")
        if "gait_id" in what or "family" in what or "route" in what:
            with self._lock:
                self._wanted[token] = {k: v for k, v in what.items() if k in ("gait_id", "family", "point", "route")}
                self._wanted.move_to_end(token)
                while len(self._wanted) > MAX_TABS:
                    self._wanted.popitem(last=False)
        session = self.tab(token)
        if session is None:
            return {"connected": False, "label": None, "ok": None}
        return {"connected": True, **session.play_request(what)}

    def _on_disconnect(self, client: Any) -> None:
        with self._lock:
            session = self._sessions.pop(client.client_id, None)
        if session is not None:
            session.close()


