"""ASGI guards in front of the app: HEAD answered as GET, and the Host allow-list.

* :class:`HeadAsGet`: a HEAD request is routed as the GET of its path, its body dropped, so
  every GET route answers HEAD with the same status and headers (RFC 9110 section 9.3.2).
* :class:`HostGuard`: a request whose ``Host`` header names a host not on the allow-list is
  refused with a 400 ``{"detail", "field": "Host"}``.  A page on another site whose name
  was re-pointed at this machine (DNS rebinding) sends its own name as ``Host``, so it
  cannot read the API.  The default list is the loopback names and the bind address
  (:func:`allowed_hosts`); ``gaitlib serve --allowed-host NAME`` adds the names clients use.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from gaitlib.server.documents import encode

__all__ = ["LOOPBACK_HOSTS", "HeadAsGet", "HostGuard", "allowed_hosts", "host_name"]

LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "::1")
WILDCARDS = ("0.0.0.0", "::", "")  # a bind address, not a name clients use


def host_name(value: str) -> str:
    """The host of a ``Host`` header value, lower case, without port, brackets or a final dot."""
    v = value.strip().lower()
    if v.startswith("["):  # [::1]:8000
        v = v[1:v.find("]")] if "]" in v else v[1:]
    elif v.count(":") == 1:  # name:port (a bare IPv6 address has several colons)
        v = v.split(":", 1)[0]
    return v.rstrip(".")


def allowed_hosts(bind_host: str, extra: Iterable[str] = ()) -> list[str]:
    """The loopback names, the bind address (unless a wildcard) and ``extra`` (``*``: any host)."""
    names = [*LOOPBACK_HOSTS, *([] if bind_host in WILDCARDS else [bind_host]), *extra]
    out: list[str] = []
    for n in names:
        h = "*" if n.strip() == "*" else host_name(n)
        if h not in out:
            out.append(h)
    return out


class HeadAsGet:
    """Answer HEAD as GET without the body (see the module docstring)."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope["method"] != "HEAD":
            return await self.app(scope, receive, send)

        async def send_headers_only(message: dict) -> None:
            if message["type"] == "http.response.body":
                message = {**message, "body": b""}
            await send(message)

        await self.app(dict(scope, method="GET"), receive, send_headers_only)


class HostGuard:
    """Refuse a ``Host`` not on the allow-list with a 400 (see the module docstring)."""

    def __init__(self, app: Any, allowed: Iterable[str]) -> None:
        self.app = app
        self.allowed = list(allowed)
        self.any = "*" in self.allowed

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if self.any or scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        raw = dict(scope.get("headers") or []).get(b"host")
        name = host_name(raw.decode("latin-1")) if raw is not None else None
        if name is None or name in self.allowed:  # no Host (HTTP/1.0): no browser sent it
            return await self.app(scope, receive, send)
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008})
            return
        body = encode({"detail": f"Host {name!r} is not allowed: this server answers to {self.allowed} "
                                 f"(add a name with gaitlib serve --allowed-host {name})", "field": "Host"})
        await send({"type": "http.response.start", "status": 400,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})
