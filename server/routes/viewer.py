"""GET /api/viewer (where the viser 3D viewer listens) and /api/viewer/tabs/{token} (drive one page
tab's embedded viewer: what it plays, play/pause, frame steps, camera)."""

from __future__ import annotations

import math
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import Response
from gaitlib.server import models as M
from gaitlib.server.documents import json_response
from gaitlib.server.errors import ERRORS, ApiError, only
from gaitlib.server.state import app_state
from gaitlib.server.viewer.tabs import CAMERA_PRESETS, TOKEN_RE
from starlette.concurrency import run_in_threadpool

router = APIRouter()

ACTIONS = ("toggle", "play", "pause", "step")
REQUEST_KEYS = ("gait_id", "family", "point", "route", "action", "frames", "camera", "ghost")


@router.get("/api/viewer", response_model=M.ViewerOut, tags=["viewer"])
async def viewer_info(request: Request) -> Response:
    """Where the viser 3D viewer listens (null when the server runs without it)."""
    only(request, ())
    return json_response({"url": app_state(request).viewer_url(request)})


def _viewer(request: Request, token: str) -> Any:
    viewer = app_state(request).viewer
    if viewer is None:
        raise ApiError(404, "the 3D viewer is not running on this server (started with --no-viewer)")
    if not TOKEN_RE.match(token):
        raise ApiError(422, "the tab token must be 8-64 letters, digits, '-' or '_'", "token")
    return viewer


def _check_request(body: Any) -> dict[str, Any]:
    """The tab request, checked: 422 naming the field that is wrong, and what is valid."""
    if not isinstance(body, dict):
        raise ApiError(422, "the body must be a JSON object, e.g. {\"gait_id\": \"flat-speed0.500\"}")
    extra = sorted(set(body) - set(REQUEST_KEYS))
    if extra:
        raise ApiError(422, f"unknown field(s) {extra}; valid: {list(REQUEST_KEYS)}", extra[0])
    if "gait_id" in body and not isinstance(body["gait_id"], str):
        raise ApiError(422, "gait_id must be a string", "gait_id")
    if "route" in body and not isinstance(body["route"], str):
        raise ApiError(422, "route must be a string of legs, e.g. \"flat:speed=0.5:strides=2;flat:speed=0.55:strides=2\"",
                       "route")
    if sum(k in body for k in ("gait_id", "family", "route")) > 1:
        raise ApiError(422, "ask for one of gait_id, family (with point) and route", "route" if "route" in body else "family")
    if "family" in body:
        _check_point(body, "")
    ghost = body.get("ghost")
    if ghost is not None:
        if not isinstance(ghost, dict) or ("gait_id" in ghost) == ("family" in ghost) or set(ghost) - {
                "gait_id", "family", "point"}:
            raise ApiError(422, "ghost must be null, {\"gait_id\": ID} or {\"family\": F, \"point\": {...}}", "ghost")
        if "gait_id" in ghost and not isinstance(ghost["gait_id"], str):
            raise ApiError(422, "ghost.gait_id must be a string", "ghost")
        if "family" in ghost:
            _check_point(ghost, "ghost.")
    if "action" in body and body["action"] not in ACTIONS:
        raise ApiError(422, f"action {body['action']!r} is unknown; valid: {list(ACTIONS)}", "action")
    if "frames" in body and (not isinstance(body["frames"], int) or isinstance(body["frames"], bool)):
        raise ApiError(422, "frames must be an integer", "frames")
    if "camera" in body and body["camera"] not in CAMERA_PRESETS:
        raise ApiError(422, f"camera {body['camera']!r} is unknown; valid: {list(CAMERA_PRESETS)}", "camera")
    return body


def _check_point(body: dict[str, Any], prefix: str) -> None:
    """``family`` a string and ``point`` an object of finite numbers (422 naming the field otherwise)."""
    point = body.get("point")
    if not isinstance(body["family"], str):
        raise ApiError(422, f"{prefix}family must be a string", "ghost" if prefix else "family")
    if not isinstance(point, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in point.values()):
        raise ApiError(422, f"{prefix}point must be an object of finite numbers, e.g. {{\"speed\": 0.52}}",
                       "ghost" if prefix else "point")


@router.get("/api/viewer/tabs/{token}", responses=ERRORS, tags=["viewer"])
async def viewer_tab(request: Request, token: str) -> Response:
    """What the viewer in page tab ``token`` shows (``connected`` false until its iframe connects)."""
    only(request, ())
    session = _viewer(request, token).tab(token)
    return json_response({"connected": False, "label": None} if session is None
                         else {"connected": True, **session.describe()})


@router.post("/api/viewer/tabs/{token}", responses=ERRORS, tags=["viewer"])
async def drive_viewer_tab(request: Request, token: str) -> Response:
    """Drive the viewer in page tab ``token``: ``{"gait_id"}`` plays a stored gait, ``{"family",
    "point"}`` an interpolated one (uncertified blends allowed, with a warning), ``{"route"}`` a route once over
    its terrain (``GET /api/plan``'s; uncertified pieces allowed, with a warning), ``{"action",
    "frames"}`` plays, pauses or steps, ``{"camera"}`` sets the camera preset, ``{"ghost": {"gait_id"} |
    {"family", "point"} | null}`` draws a second gait as a see-through robot on the same clock.  A play request
    is kept for the tab's viewer if it has not connected yet."""
    only(request, ())
    viewer = _viewer(request, token)
    try:
        body = await request.json()
    except ValueError:
        raise ApiError(422, "the body is not JSON") from None
    what = _check_request(body)
    return json_response(await run_in_threadpool(viewer.tab_request, token, what))
