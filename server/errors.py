"""The API's error answers: every 4xx/5xx body is ``{"detail", "field"}``.

``detail`` says what was wrong and what is valid, ``field`` names the parameter to
blame (or is null).  Unknown query parameters are refused (:func:`only`), a damaged
library file is a 503, a file being changed in place or too slow a 503 with Retry-After,
an unknown path a 404 pointing at /docs.  No answer names a file-system path.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import Response
from gaitlib.library.reader import LibraryError
from gaitlib.server import models as M
from gaitlib.server.documents import json_response
from gaitlib.server.holder import FileChanged
from starlette.exceptions import HTTPException as StarletteHTTPException

__all__ = ["ERRORS", "ApiError", "error_response", "install_error_handlers", "only"]

ERRORS = {s: {"model": M.ErrorOut} for s in (404, 409, 422, 503)}


class ApiError(Exception):
    """A request that cannot be answered: HTTP ``status``, a message and the field to blame."""

    def __init__(self, status: int, detail: str, field: str | None = None, retry_after: int | None = None) -> None:
        super().__init__(detail)
        self.status, self.detail, self.field, self.retry_after = status, detail, field, retry_after


def error_response(status: int, detail: str, field: str | None = None, retry_after: int | None = None) -> Response:
    r = json_response({"detail": detail, "field": field}, status)
    if retry_after is not None:
        r.headers["Retry-After"] = str(retry_after)
    return r


def _public(request: Request, text: str) -> str:
    """``text`` without the library's file-system path (see ``LibraryHolder.public``)."""
    return request.app.state.gaitlib.holder.public(text)


def only(request: Request, allowed: tuple[str, ...]) -> None:
    """Refuse query parameters other than ``allowed`` (422 naming the first unknown one), and a
    parameter given more than once (which value would count is not for the server to guess)."""
    extra = sorted(set(request.query_params) - set(allowed))
    if extra:
        raise ApiError(422, f"unknown parameter(s) {extra}; valid: {list(allowed)}", extra[0])
    keys = [k for k, _ in request.query_params.multi_items()]
    repeated = sorted({k for k in keys if keys.count(k) > 1})
    if repeated:
        k = repeated[0]
        raise ApiError(422, f"parameter {k!r} is given {keys.count(k)} times; give it once", k)


async def _api_error(request: Request, exc: ApiError) -> Response:
    return error_response(exc.status, _public(request, exc.detail), exc.field, exc.retry_after)


async def _damaged(request: Request, exc: LibraryError) -> Response:
    return error_response(503, _public(request, f"the library file is damaged: {exc}"))


async def _changed(request: Request, exc: FileChanged) -> Response:
    return error_response(503, str(exc), None, retry_after=1)


async def _validation(request: Request, exc: RequestValidationError) -> Response:
    errs = exc.errors()
    e = errs[0] if errs else {}
    loc = [str(x) for x in e.get("loc", ()) if x not in ("query", "path", "body")]
    field = ".".join(loc) or None
    got = e.get("input")
    msg = f"{field}: {e.get('msg', 'invalid value')}" + (f" (got {got!r})" if got is not None else "")
    return error_response(422, msg, field)


async def _http(request: Request, exc: StarletteHTTPException) -> Response:
    detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
    headers = dict(exc.headers or {})  # e.g. Allow on a 405
    if exc.status_code == 404:
        detail = f"no such path {request.url.path!r}; the API is listed at /docs"
    if exc.status_code == 405:
        allow = [m.strip() for m in headers.get("Allow", "").split(",") if m.strip()]
        if "GET" in allow and "HEAD" not in allow:  # HEAD is answered wherever GET is (head_as_get)
            allow.append("HEAD")
        headers["Allow"] = ", ".join(allow)
        detail = f"{request.method} is not allowed on {request.url.path!r}; allowed: {headers['Allow']}"
    r = error_response(exc.status_code, detail)
    r.headers.update(headers)
    return r


def install_error_handlers(app: FastAPI) -> None:
    """Answer every error of ``app`` as ``{"detail", "field"}``."""
    app.add_exception_handler(ApiError, _api_error)
    app.add_exception_handler(LibraryError, _damaged)
    app.add_exception_handler(FileChanged, _changed)
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(StarletteHTTPException, _http)
