"""Latency of GET /api/plan: one client, one request at a time, a route of N legs from stored transitions.

    python -m gaitlib.server.plan_bench LIB.h5 [--legs 10] [--strides 2] [--requests 200] [--no-settle]
                                              [--against PYTHON] [--json]

Starts ``gaitlib serve LIB --no-viewer`` in its own process (``server.bench.start_server``) and asks it
for a route of ``--legs`` legs whose every junction is a solved transition stored in LIB: a walk
through the library's transitions (the usable ones first), each leg ``--strides`` strides of a grid
gait.  ``uncached``: every request at another ``rate_hz`` (100 Hz plus a millionth per request, so the
answer cache never hits: the route is assembled, stitched and encoded each time); ``cached``: the same
request again (the per-version answer cache).  Prints p50 / p90 / max latency (ms), the answer's
size and its samples; ``--json`` for one JSON object.

The requests start once the server has settled: a freshly started server spends its first seconds
building the gait table (``documents.preload``, every gait's digest checked: 4.3 s of one core on
the 114 gaits of the transitions preset), and requests meanwhile share the interpreter with it
(``--no-settle`` measures from the first answer of /api/health, as before).  ``--against PYTHON``
serves LIB a second time with another checkout's interpreter (its venv's python) and asks both in
turn, ``--block`` requests at a time, so both see the same load; the ratio is this checkout's p50
over the other's.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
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


def settle(pid: int, quiet: float = 0.05, window_s: float = 0.5, timeout_s: float = 120.0) -> float:
    """Wait until process ``pid`` has used under ``quiet`` of a core for ``window_s`` (its start-up work
    done); the seconds waited (Linux: /proc; elsewhere a fixed 10 s)."""
    t0 = time.monotonic()
    if not os.path.isdir(f"/proc/{pid}/task"):
        time.sleep(10.0)
        return time.monotonic() - t0

    def ticks() -> int:
        total = 0
        for task in os.listdir(f"/proc/{pid}/task"):
            try:
                with open(f"/proc/{pid}/task/{task}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:  # a thread that ended
                continue
            total += int(fields[11]) + int(fields[12])  # utime, stime
        return total

    hz = os.sysconf("SC_CLK_TCK")
    last = ticks()
    while time.monotonic() - t0 < timeout_s:
        time.sleep(window_s)
        now = ticks()
        if 0 <= now - last <= quiet * window_s * hz:  # (a thread's ticks leave with it: negative is busy)
            break
        last = now
    return time.monotonic() - t0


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


def _run(servers: list[tuple[str, int]], path, requests: int, block: int) -> list[dict]:
    """Each server's uncached and cached latencies, asked in turn ``block`` requests at a time."""
    for host, port in servers:
        asyncio.run(_latencies(host, port, [path(100.0 + 1e-6 * k) for k in range(1, 11)]))  # warm-up
    fresh: list[list[float]] = [[] for _ in servers]
    hit: list[list[float]] = [[] for _ in servers]
    size = 0
    for k0 in range(11, 11 + requests, block):
        ks = range(k0, min(k0 + block, 11 + requests))
        for i, (host, port) in enumerate(servers):  # the same rates for each: the same answers
            lat, size = asyncio.run(_latencies(host, port, [path(100.0 + 1e-6 * k) for k in ks]))
            fresh[i] += lat
    for k0 in range(0, requests + 1, block):
        n = min(block, requests + 1 - k0)
        for i, (host, port) in enumerate(servers):
            lat, _ = asyncio.run(_latencies(host, port, [path(100.0)] * n))
            hit[i] += lat
    return [{"answer_bytes": size, "uncached": _figures(f), "cached": _figures(h[1:])} for f, h in zip(fresh, hit)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gaitlib.server.plan_bench", description=__doc__.splitlines()[0])
    ap.add_argument("library", metavar="LIB.h5")
    ap.add_argument("--legs", type=int, default=10)
    ap.add_argument("--strides", type=int, default=2)
    ap.add_argument("--requests", type=int, default=200)
    ap.add_argument("--no-settle", action="store_true", help="time from the server's first answer (its start-up "
                                                                "work still running)")
    ap.add_argument("--against", metavar="PYTHON", help="also serve with this interpreter, asked in turn")
    ap.add_argument("--block", type=int, default=20, help="requests to one server before the other's (--against)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    for opt, val in (("--legs", args.legs), ("--strides", args.strides), ("--requests", args.requests),
                     ("--block", args.block)):
        if val < 1:
            ap.error(f"{opt} {val} must be an integer >= 1")
    if args.against and not (os.path.isfile(args.against) and os.access(args.against, os.X_OK)):
        ap.error(f"--against {args.against!r} is not an executable file (another checkout's .venv/bin/python)")
    with Library(args.library) as lib:
        route, usable = route_through_transitions(lib, args.legs, args.strides)

    def path(rate: float) -> str:
        return "/api/plan?" + urlencode({"route": route, "rate_hz": rate, "allow_uncertified": str(not usable)})

    pythons = [sys.executable] + ([args.against] if args.against else [])
    host, procs, servers, waited = "127.0.0.1", [], [], []
    try:
        for py in pythons:
            port = free_port()
            procs.append(start_server(Path(args.library), host, port, python=py))
            servers.append((host, port))
        for proc in procs:
            waited.append(0.0 if args.no_settle else settle(proc.pid))
        runs = _run(servers, path, args.requests, args.block)
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait(timeout=30)
    out = {"library": str(args.library), "route": route, "legs": args.legs, "transitions_usable": usable,
           "settled_s": waited[0], **runs[0]}
    if args.against:
        out["against"] = {"python": args.against, "settled_s": waited[1], **runs[1],
                          "ratio_p50": {k: runs[0][k]["p50_ms"] / runs[1][k]["p50_ms"] for k in ("uncached", "cached")}}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"route of {args.legs} legs ({out['answer_bytes'] / 1e6:.2f} MB answer): {route}")
        for who, r, w in [(sys.executable, runs[0], waited[0])] + ([(args.against, runs[1], waited[1])]
                                                                     if args.against else []):
            print(f"{who} (settled {w:.1f} s after its first answer)" if args.against or not args.no_settle else who)
            for k in ("uncached", "cached"):
                f = r[k]
                print(f"  {k:<9} p50 {f['p50_ms']:7.2f} ms  p90 {f['p90_ms']:7.2f} ms  max {f['max_ms']:7.2f} ms  "
                      f"({f['requests']} requests)")
        if args.against:
            print("  p50 ratio (this / the other): " + ", ".join(f"{k} {v:.2f}" for k, v in out["against"]["ratio_p50"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
