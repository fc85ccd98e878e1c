"""Ports: a free one (tests, benchmarks, the viewer's private recording server) and why a
``host:port`` cannot be served (``gaitlib serve``'s named error).  Standard library only."""

from __future__ import annotations

import errno
import socket

__all__ = ["bind_error", "free_port", "port_free"]


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def bind_error(host: str, port: int, option: str = "--port") -> str | None:
    """Why ``host:port`` cannot be served (None if it can): an invalid host, an address that is
    not this machine's, a port in use (TIME_WAIT does not count, as for any server) or refused."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as e:
        return f"--host {host!r} is not a valid host name or address ({getattr(e, 'strerror', None) or e})"
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                return f"port {port} on {host} is in use; choose another with {option}"
            if e.errno == errno.EADDRNOTAVAIL:
                return f"--host {host!r} is not an address of this machine ({e.strerror})"
            if e.errno == errno.EACCES:
                return f"{option} {port} on {host}: permission denied (ports below 1024 need privileges)"
            return f"cannot listen on {host}:{port}: {e.strerror or e}"
    return None


def port_free(host: str, port: int) -> bool:
    """Nobody listens on ``port`` of a valid ``host`` (see :func:`bind_error`)."""
    return bind_error(host, port) is None
