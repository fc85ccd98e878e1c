"""The app's typed state: what every route reads, held on ``app.state.gaitlib``.

One :class:`AppState` per app, made by ``create_app``: the library holder (hot
reload), the thread pool every library read runs in (``server/reads.py``), the host name
the viewer URL falls back to, the running viser viewer (set and cleared by the lifespan)
and the solver stack of polish and check (``server/polish.py``).  Routes get it with
:func:`app_state`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from fastapi import Request
from gaitlib.server.holder import LibraryHolder
from gaitlib.server.polish import Solvers
from gaitlib.server.reads import Reads

if TYPE_CHECKING:
    from gaitlib.server.viewer.viser_app import Viewer

__all__ = ["AppState", "app_state"]

@dataclass
class AppState:
    """The state shared by the routes of one app (see the module docstring)."""

    holder: LibraryHolder
    reads: Reads
    host: str = "127.0.0.1"
    viewer: Viewer | None = None
    solvers: Solvers = field(default_factory=Solvers)  # polish and check (server/polish.py)

    def viewer_url(self, request: Request) -> str | None:
        """The viewer's URL as seen by the client of ``request`` (None without a viewer)."""
        viewer = self.viewer
        if viewer is None:
            return None
        host_name = request.url.hostname or self.host
        if ":" in host_name:  # an IPv6 address goes in brackets
            host_name = f"[{host_name}]"
        return f"http://{host_name}:{viewer.port}/"


def app_state(request: Request) -> AppState:
    """The :class:`AppState` of the app serving ``request``."""
    return request.app.state.gaitlib
