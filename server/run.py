"""Running the app: ``serve`` (the ``gaitlib serve`` command) and ``BackgroundServer`` (tests, benchmarks).

Both run uvicorn on one event loop with the viser viewer started in the app's lifespan.
Access logs are off by default (they cost more than a cached lookup).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Iterable
from typing import Any

import uvicorn
from gaitlib.server.app import create_app
from gaitlib.server.ports import bind_error, free_port

__all__ = ["BackgroundServer", "serve"]

# The GIL switch interval of a serving process (Python's default is 5 ms): library reads run in
# threads (server/reads.py), and the event loop should not wait 5 ms for the GIL at every step.
SWITCH_INTERVAL_S = 0.001


def serve(path: str | os.PathLike, host: str = "127.0.0.1", port: int = 8000, viser_port: int | None = 8080,
          access_log: bool = False, allowed_host: Iterable[str] = (), warm_solvers: bool = True) -> None:
    """Serve the library at ``path`` until interrupted; prints the URLs once listening.  ``allowed_host``:
    names besides the loopback ones and ``host`` that the Host header may carry; ``warm_solvers``:
    build the polish solvers at start (``server/polish.py``)."""
    why = bind_error(host, port)
    if why is None and viser_port is not None:
        why = bind_error(host, viser_port, "--viser-port")
    if why is not None:
        raise OSError(why)
    app = create_app(path, viewer_port=viser_port, host=host, allowed_host=allowed_host, warm_solvers=warm_solvers)
    sys.setswitchinterval(SWITCH_INTERVAL_S)

    config = uvicorn.Config(app, host=host, port=port, log_level="warning", access_log=access_log)
    server = uvicorn.Server(config)

    def announce() -> None:
        while not server.started and not server.should_exit:
            time.sleep(0.05)
        if server.started:
            viewer = app.state.gaitlib.viewer
            shown = "localhost" if host in ("0.0.0.0", "::") else host
            print(f"gaitlib: serving {path}", file=sys.stderr)
            print(f"  page:      http://{shown}:{port}/", file=sys.stderr)
            print(f"  API docs:  http://{shown}:{port}/docs", file=sys.stderr)
            if viewer is not None:
                print(f"  3D viewer: http://{shown}:{viewer.port}/", file=sys.stderr)
            print("  (Ctrl-C to stop)", file=sys.stderr, flush=True)

    threading.Thread(target=announce, daemon=True).start()
    server.run()


class BackgroundServer:
    """The app on a free port in a background thread: ``with BackgroundServer(path) as s: s.url``.
    Unlike ``serve`` it does not build the polish solvers at start unless ``warm_solvers=True``
    is passed (a test server should not spend a core on them)."""

    def __init__(self, path: str | os.PathLike, viewer: bool = False, host: str = "127.0.0.1",
                 port: int | None = None, viser_port: int | None = None, **app_options: Any) -> None:
        self.host = host
        self.port = port or free_port(host)
        app_options.setdefault("warm_solvers", False)
        self.app = create_app(path, viewer_port=(viser_port or free_port(host)) if viewer else None, host=host,
                              **app_options)
        config = uvicorn.Config(self.app, host=host, port=self.port, log_level="warning", access_log=False)
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    @property
    def viewer_url(self) -> str | None:
        viewer = self.app.state.gaitlib.viewer
        return viewer.url if viewer is not None else None

    def start(self, timeout: float = 30.0) -> BackgroundServer:
        self.thread.start()
        t0 = time.monotonic()
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() - t0 > timeout:
                raise RuntimeError(f"the server did not start on {self.url}")
            time.sleep(0.02)
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=30)

    def __enter__(self) -> BackgroundServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
