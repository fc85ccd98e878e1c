"""The browser page: ``/`` (web/index.html) and ``/static`` (its scripts, styles and vendored uPlot)."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse, Response
from fastapi.staticfiles import StaticFiles
from gaitlib.server.errors import ApiError


def mount_page(app: FastAPI, web_dir: Path) -> None:
    """Serve ``web_dir/index.html`` at ``/`` and the folder at ``/static`` (if it exists)."""

    @app.get("/", include_in_schema=False)
    async def index() -> Response:
        page = web_dir / "index.html"
        if not page.is_file():
            raise ApiError(404, f"the page is not installed ({page} is missing)")
        return FileResponse(page, media_type="text/html")

    if web_dir.is_dir():
        app.mount("/static", StaticFiles(directory=web_dir), name="static")
