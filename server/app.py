"""The FastAPI app: REST lookups of one gait library, the browser page, the viser viewer.

``create_app(path, viewer_port=8080)`` builds the app for the library file at ``path``
(``LibraryError`` at once if it is not a valid library).  The routes are documented in
``server/API.md`` and at ``/docs``; they live in ``server/routes/`` (one router per part),
read an :class:`~gaitlib.server.state.AppState` held on ``app.state.gaitlib`` and build
their bodies with ``server/documents.py``.  Design points:

* Hot reload: every request leases the current version from ``LibraryHolder``, which
  re-opens the file when it was replaced on disk (see ``server/holder.py``).
* Isolation: every library read (HDF5, and the blends and encoding built on it) runs in
  a bounded thread pool with a deadline per request (``server/reads.py``), never on the
  event loop: a slow or damaged file costs its requests a 503 with Retry-After, and
  ``/api/health`` (which reads nothing) keeps answering.
* Speed: the routes are ``async`` and encode with orjson straight from numpy; encoded
  answers are cached per library version, so a repeated lookup costs a dict hit on the
  event loop (no thread hop).  The pydantic models in ``server/models.py`` document the
  shapes.  The optional dense check and the polish (``server/polish.py``) run in
  threads of their own, bounded.
* Errors (``server/errors.py``): every 4xx is ``{"detail", "field"}`` and names the
  parameter and what is valid; unknown and repeated parameters are refused rather than
  guessed at.  HEAD is answered wherever GET is, and a ``Host`` off the allow-list is a
  400 (``server/guards.py``).  The OpenAPI schema is as strict as the server: required
  parameters required, enums and ranges (:func:`strict_openapi`).  A
  corrupt gait in the file is a 503 naming it, never a 500.
* The viewer (``server/viewer/``) runs in the lifespan, on its own port, reading the
  same holder; ``viewer_port=None`` leaves it out.
"""

from __future__ import annotations

import os
from collections.abc import AsyncIterator, Callable, Iterable
from contextlib import AbstractAsyncContextManager, asynccontextmanager
from pathlib import Path

import gaitlib.web
from fastapi import FastAPI
from gaitlib.server.documents import preload
from gaitlib.server.errors import install_error_handlers
from gaitlib.server.guards import HeadAsGet, HostGuard, allowed_hosts
from gaitlib.server.holder import LibraryHolder
from gaitlib.server.reads import Reads
from gaitlib.server.routes import gaits, health, library, plan, query, viewer
from gaitlib.server.routes.page import mount_page
from gaitlib.server.state import AppState

__all__ = ["create_app"]

WEB_DIR = Path(gaitlib.web.__file__).resolve().parent


def _lifespan(state: AppState, viewer_port: int | None,
              warm_solvers: bool = True) -> Callable[[FastAPI], AbstractAsyncContextManager[None]]:
    """Start the viewer (if ``viewer_port``) with the app; stop it and close the library after."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        state.solvers.load()  # before the viewer: one thread imports Drake at a time
        if warm_solvers:
            state.solvers.warm_up(state.holder.current)
        if viewer_port is not None:
            from gaitlib.server.viewer.viser_app import Viewer

            state.viewer = Viewer(state.holder.current, host=state.host, port=viewer_port)
            state.viewer.start()
        try:
            yield
        finally:
            if state.viewer is not None:
                state.viewer.stop()
                state.viewer = None
            state.solvers.close()
            state.reads.close()
            state.holder.close()

    return lifespan


def strict_openapi(app: FastAPI) -> None:
    """Mark in the OpenAPI schema what the routes check themselves (to name the field and the valid
    values in their 422s): ``family`` and ``speed`` are required by the interpolated lookups, ``route``
    by /api/plan."""
    default = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = default()
            for path, names in (("/api/query", ("family", "speed")), ("/api/query.csv", ("family", "speed")),
                                ("/api/plan", ("route",))):
                for prm in schema["paths"][path]["get"]["parameters"]:
                    if prm["name"] in names:
                        prm["required"] = True
                        prm["schema"].pop("anyOf", None)
                        prm["schema"].update({"type": "number" if prm["name"] == "speed" else "string"})
                        prm["schema"].pop("default", None)
        return app.openapi_schema

    app.openapi = openapi


def create_app(path: str | os.PathLike, viewer_port: int | None = 8080, host: str = "127.0.0.1",
               web_dir: str | os.PathLike = WEB_DIR, read_deadline_s: float = 5.0,
               settle_s: float | None = None, allowed_host: Iterable[str] = (), warm_solvers: bool = True) -> FastAPI:
    """The app serving the library at ``path`` (see the module docstring); ``read_deadline_s`` bounds
    a request's library reads, ``settle_s`` how long a changed file must stay unchanged before it is
    validated (``LibraryHolder.SETTLE_S`` by default), ``allowed_host`` adds names to the Host
    allow-list (loopback names and ``host`` by default; ``"*"``: any), ``warm_solvers`` whether the
    polish solvers are built at start (``server/polish.py``)."""
    holder = LibraryHolder(path, on_load=preload, settle_s=settle_s)
    state = AppState(holder, Reads(holder, deadline_s=read_deadline_s), host=host)
    app = FastAPI(
        title="gaitlib", version="0.1.0", lifespan=_lifespan(state, viewer_port, warm_solvers),
        description="Gait library lookups: coverage, gaits with their figures, interpolated gaits and CSV "
                    "trajectories for controllers. Errors are `{detail, field}` with a 4xx status.",
    )
    app.state.gaitlib = state
    install_error_handlers(app)
    for part in (health, library, gaits, query, plan, viewer):
        app.include_router(part.router)
    mount_page(app, Path(web_dir))
    app.add_middleware(HeadAsGet)
    app.add_middleware(HostGuard, allowed=allowed_hosts(host, allowed_host))  # outermost: checked first
    strict_openapi(app)
    return app
