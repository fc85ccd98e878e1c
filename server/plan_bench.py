"""Latency of GET /api/plan: one client, one request at a time, a route of N legs from stored transitions.

    python -m gaitlib.server.plan_bench LIB.h5 [--legs 10] [--strides 2] [--requests 200] [--json]

Starts ``gaitlib serve LIB --no-viewer`` in its own process (``server.bench.start_server``) and asks it
for a route of ``--legs`` legs whose every junction is a solved transition stored in LIB: a walk
through the library's transitions (the usable ones first), each leg ``--strides`` strides of a grid
gait.  ``uncached``: every request at another ``rate_hz`` (100 Hz plus a millionth per request, so the
answer cache never hits: the route is assembled, stitched and encoded each time); ``cached``: the same
request again (the per-version answer cache).  Prints p50 / p90 / max latency (ms), the answer's
size and its samples; ``--json`` for one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import time
from pathlib import Path
from urllib.parse import urlencode

from gaitlib.library.reader import Library
from gaitlib.server.bench import http_get, start_server
from gaitlib.server.ports import free_port


def route_through_transitions(lib: Library, legs: int, strides: int) -> tuple[str, bool]:
    """A route of ``legs`` legs joined by stored solved transitions (usable ones if there are enough),
    and whether every transition it uses is usable; SystemExit when the library has no such walk."""
    infos = {i.gait_id: i for i in lib.list()}
    for usable_only in (True, False):
        edges: dict[str, list[str]] = {}
        for t in lib.transitions():
            if t.info.status == "solved" and (t.info.usable or not usable_only):
                edges.setdefault(t.source, []).append(t.target)
        for start in sorted(edges):
            walk = _walk(edges, start, legs)
            if walk:
                text = ";".join(f"{infos[g].family}:" + ",".join(f"{k}={v:g}" for k, v in infos[g].grid.items())
                                + f":strides={strides}" for g in walk)
                return text, usable_only
    raise SystemExit(f"{lib.path} holds no walk of {legs} legs through solved transitions")


def _walk(edges: dict[str, list[str]], start: str, legs: int) -> list[str] | None:
    """A walk of ``legs`` gaits from ``start`` along ``edges`` (depth first, the fewest-visited next)."""
    path = [start]

    def step() -> bool:
        if len(path) == legs:
            return True
        for nxt in sorted(edges.get(path[-1], []), key=path.count):
            path.append(nxt)
            if step():
                return True
            path.pop()
        return False

    return path if step() else None


async def _latencies(host: str, port: int, paths: list[str]) -> tuple[list[float], int]:
    reader, writer = await asyncio.open_connection(host, port)
    out, size = [], 0
    try:
        for p in paths:
            t0 = time.perf_counter()
            status, _, body = await http_get(reader, writer, host, p)
            out.append(time.perf_counter() - t0)
            if status != 200:
                raise SystemExit(f"GET {p} answered {status}: {body[:400].decode(errors='replace')}")
            size = len(body)
    finally:
        writer.close()
    return out, size


def _figures(lat: list[float]) -> dict[str, float]:
    lat = sorted(lat)
    return {"p50_ms": statistics.median(lat) * 1e3, "p90_ms": lat[int(0.9 * (len(lat) - 1))] * 1e3,
            "max_ms": lat[-1] * 1e3, "requests": len(lat)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gaitlib.server.plan_bench", description=__doc__.splitlines()[0])
    ap.add_argument("library", metavar="LIB.h5")
    ap.add_argument("--legs", type=int, default=10)
    ap.add_argument("--strides", type=int, default=2)
    ap.add_argument("--requests", type=int, default=200)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    with Library(args.library) as lib:
        route, usable = route_through_transitions(lib, args.legs, args.strides)
    host, port = "127.0.0.1", free_port()
    proc = start_server(Path(args.library), host, port)
    try:
        def path(rate: float) -> str:
            return "/api/plan?" + urlencode({"route": route, "rate_hz": rate, "allow_uncertified": str(not usable)})

        asyncio.run(_latencies(host, port, [path(100.0 + 1e-6 * k) for k in range(1, 11)]))  # warm-up
        fresh, size = asyncio.run(_latencies(host, port, [path(100.0 + 1e-6 * k) for k in range(11, 11 + args.requests)]))
        hit, _ = asyncio.run(_latencies(host, port, [path(100.0)] * (args.requests + 1)))
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    out = {"library": str(args.library), "route": route, "legs": args.legs, "transitions_usable": usable,
           "answer_bytes": size, "uncached": _figures(fresh), "cached": _figures(hit[1:])}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"route of {args.legs} legs ({size / 1e6:.2f} MB answer): {route}")
        for k in ("uncached", "cached"):
            f = out[k]
            print(f"  {k:<9} p50 {f['p50_ms']:7.2f} ms  p90 {f['p90_ms']:7.2f} ms  max {f['max_ms']:7.2f} ms  "
                  f"({f['requests']} requests)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
