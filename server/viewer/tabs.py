"""Per-tab targeting: which page tab a viser client sits in.

The page gives its iframe a random token in the websocket address viser's client connects to
(``?websocket=ws://HOST:PORT/tab/TOKEN``; viser accepts a websocket on any path), so the
server can tell the clients of two tabs apart and drive the one a page asks for.  A page whose
WebGL renders in software (no GPU) appends ``/software``: its player then draws without a shadow
map (a second render pass per frame) and without an environment map (prefiltered in software, it
froze the player for seconds), all of it CPU work there.  No viser import here: the REST
routes check tokens without loading the viewer.
"""

from __future__ import annotations

import re
from typing import Any

__all__ = ["CAMERA_PRESETS", "SOFTWARE", "TAB_PATH", "TOKEN_RE", "tab_software", "tab_token"]

TAB_PATH = "/tab/"  # the websocket path prefix that carries a page tab's token
TOKEN_RE = re.compile(r"^[A-Za-z0-9_-]{8,64}$")
SOFTWARE = "software"  # the path segment after the token: this tab renders WebGL in software
# side: a fixed side view; follow: moves with the robot; feet: a close side view of the feet, following
# them; free: the camera stays where the user puts it
CAMERA_PRESETS = ("side", "follow", "feet", "free")


def _tab_segments(client: Any) -> list[str]:
    """The segments after ``/tab/`` of the websocket path this viser client connected on ([]: none)."""
    try:  # viser keeps the connection (and its handshake request) per client id
        conn = client._viser_server._websock_server._live_connections[client.client_id]
        path = str(conn.request.path).partition("?")[0]
    except (AttributeError, KeyError):  # another viser version: no per-tab targeting
        return []
    if not path.startswith(TAB_PATH):
        return []
    return [p for p in path[len(TAB_PATH):].split("/") if p]


def _tab(client: Any) -> tuple[str | None, bool]:
    """(the page-tab token of this client's websocket path or None, whether it ends in ``/software``)."""
    parts = _tab_segments(client)
    if not parts or not TOKEN_RE.match(parts[0]) or parts[1:] not in ([], [SOFTWARE]):
        return None, False
    return parts[0], parts[1:] == [SOFTWARE]


def tab_token(client: Any) -> str | None:
    """The page-tab token in the websocket path this viser client connected on (None: none)."""
    return _tab(client)[0]


def tab_software(client: Any) -> bool:
    """True when this client's page said its WebGL renders in software (``/tab/TOKEN/software``)."""
    return _tab(client)[1]
