"""Load benchmark of the REST server: many concurrent keep-alive clients on loopback.

    python -m gaitlib.server.bench LIB.h5 [--clients 50] [--seconds 10] [--repeats 3]

Starts ``gaitlib serve LIB --no-viewer`` in its own process (as deployed), then drives
it from this process with a lean asyncio HTTP/1.1 client (one keep-alive connection
per client, each sending its next request when the last answer is read), so the
client's own cost stays small beside the server's.  Scenarios:

* ``fetch``: GET /api/gaits/{id} of a solved gait (the whole stored gait).
* ``query``: GET /api/query of a 1 s gait at 100 Hz at one interpolated point
  (the server's per-version answer cache hit, as a controller polling one point).
* ``query-uncached``: a fresh interpolated point on every request (blend + encode).

Each scenario runs twice: closed loop (every client sends its next request as soon as
it has the answer: the saturated throughput; latency is then mostly queueing, about
clients / rate by Little's law), and open loop at ``--rate`` requests/s in total (50
controllers polling at 10 Hz each by default), latency counted from each request's
scheduled send time so a stalled server is not hidden.

Prints p50/p99 latency and requests/s per scenario and repeat, then the median over the
repeats; ``--json`` for one JSON object.  Both processes share this machine's cores.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from urllib.parse import urlencode

from gaitlib.generator.families import FLAT
from gaitlib.library.reader import Library
from gaitlib.server.ports import free_port


async def http_get(reader, writer, host: str, path: str) -> tuple[int, bytes, bytes]:
    """One GET on a kept-alive connection: (status, head, body)."""
    writer.write(f"GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
    head = await reader.readuntil(b"\r\n\r\n")
    status = int(head.split(b" ", 2)[1])
    length = next(int(line.split(b":", 1)[1]) for line in head.split(b"\r\n")
                  if line.lower().startswith(b"content-length:"))
    return status, head, await reader.readexactly(length)


async def _client(host: str, port: int, paths, t_end: float, lat: list[float], errors: list[str],
                  interval: float | None = None, phase: float = 0.0) -> None:
    reader, writer = await asyncio.open_connection(host, port)
    due = time.perf_counter() + phase
    try:
        while time.perf_counter() < t_end:
            path = next(paths)
            if interval is not None:  # open loop: send on schedule; latency counts from the scheduled time
                await asyncio.sleep(max(0.0, due - time.perf_counter()))
                t0 = due
                due += interval
            else:
                t0 = time.perf_counter()
            status, _, _ = await http_get(reader, writer, host, path)
            lat.append(time.perf_counter() - t0)
            if status != 200:
                errors.append(f"{status} {path}")
    finally:
        writer.close()


async def _load(host: str, port: int, make_paths, clients: int, seconds: float, rate: float | None = None) -> dict:
    """``rate`` None: closed loop (each client sends as soon as it has its answer); else open
    loop at ``rate`` requests/s in total, spread evenly over the clients."""
    lat: list[float] = []
    errors: list[str] = []
    t0 = time.perf_counter()
    t_end = t0 + seconds
    interval = clients / rate if rate else None
    await asyncio.gather(*(_client(host, port, make_paths(i), t_end, lat, errors, interval,
                                   (interval or 0.0) * i / clients) for i in range(clients)))
    wall = time.perf_counter() - t0
    lat.sort()
    q = lambda p: lat[min(len(lat) - 1, int(p * len(lat)))] * 1e3
    return {"requests": len(lat), "errors": len(errors), "rate_per_s": len(lat) / wall,
            "p50_ms": q(0.50), "p99_ms": q(0.99), "max_ms": lat[-1] * 1e3}


def _scenarios(lib_path: Path) -> dict:
    with Library(lib_path) as lib:
        solved = [i for i in lib.list(status="solved")]
        if not solved:
            raise SystemExit(f"{lib_path} has no solved gait to benchmark")
        fam = next((f for f in lib.families() if f == FLAT.name), solved[0].family)
        axes = lib.axes(fam)
        fixed = {a.name: a.values[0] for a in axes if a.name != "speed"}
        speed = next(a for a in axes if a.name == "speed")
        lo, hi = speed.values[0], speed.values[min(1, len(speed.values) - 1)]
        gid = solved[0].gait_id

    def forever(make):
        def paths(i):
            k = 0
            while True:
                k += 1
                yield make(i, k)
        return paths

    mid = round(0.5 * (lo + hi), 6)
    # the blend's cost is what is measured: asked with allow_uncertified, so a library whose cell
    # failed its certificate (or holds none) answers it rather than a 409
    q = lambda s: "/api/query?" + urlencode({"family": fam, **fixed, "speed": s, "rate_hz": 100,
                                             "allow_uncertified": "true"})
    rng = random.Random(0)
    return {
        "fetch": forever(lambda i, k: f"/api/gaits/{gid}"),
        "query": forever(lambda i, k: q(mid)),
        "query-uncached": forever(lambda i, k: q(round(lo + (hi - lo) * rng.random(), 9))),
    }, {"family": fam, "gait": gid, "speed_range": [lo, hi], **fixed}


def start_server(lib_path: Path, host: str, port: int, own_session: bool = False,
                 python: str = sys.executable) -> subprocess.Popen:
    """``gaitlib serve LIB --no-viewer`` in its own process, returned once /api/health answers;
    ``own_session``: in a session of its own, as a daemon runs (Linux schedules each session as a
    group, so the server does not share one with its clients); ``python``: the interpreter whose
    gaitlib serves (another checkout's venv, to compare)."""
    cmd = [python, "-m", "gaitlib", "serve", str(lib_path), "--host", host, "--port", str(port), "--no-viewer",
           "--cold-solvers"]  # no solver builds competing with the measurement
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=dict(os.environ),
                            start_new_session=own_session)
    deadline = time.monotonic() + 180  # imports alone take half a minute on a loaded machine
    while time.monotonic() < deadline:
        try:
            urllib.request.urlopen(f"http://{host}:{port}/api/health", timeout=1).read()
            return proc
        except OSError:
            if proc.poll() is not None:
                raise SystemExit(f"the server exited: {proc.stderr.read().decode()}") from None
            time.sleep(0.1)
    proc.terminate()
    raise SystemExit(f"the server did not answer on {host}:{port}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gaitlib.server.bench", description=__doc__.splitlines()[0])
    ap.add_argument("library", metavar="LIB.h5")
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rate", type=float, default=500.0, help="offered load of the open-loop runs, requests/s")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    lib_path = Path(args.library)
    scenarios, what = _scenarios(lib_path)
    host, port = "127.0.0.1", free_port()
    proc = start_server(lib_path, host, port)
    try:
        results: dict[str, list[dict]] = {}
        for r in range(args.repeats):
            for name, paths in scenarios.items():
                asyncio.run(_load(host, port, paths, args.clients, 1.0))  # warm-up
                for mode, rate in (("closed", None), (f"open@{args.rate:g}/s", args.rate)):
                    res = asyncio.run(_load(host, port, paths, args.clients, args.seconds, rate))
                    key = f"{name} {mode}"
                    results.setdefault(key, []).append(res)
                    if not args.json:
                        print(f"run {r + 1} {key:<28} {res['rate_per_s']:7.0f} req/s  p50 {res['p50_ms']:6.2f} ms  "
                              f"p99 {res['p99_ms']:6.2f} ms  errors {res['errors']}", flush=True)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    med = {name: {k: statistics.median(x[k] for x in rs) for k in rs[0]} for name, rs in results.items()}
    out = {"library": str(lib_path), "clients": args.clients, "seconds": args.seconds, "repeats": args.repeats,
           "cpus": os.cpu_count(), **what, "median": med, "runs": results}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"median of {args.repeats} runs, {args.clients} clients, {args.seconds:g} s each:")
        for name, m in med.items():
            print(f"  {name:<28} {m['rate_per_s']:7.0f} req/s  p50 {m['p50_ms']:6.2f} ms  p99 {m['p99_ms']:6.2f} ms"
                  f"  errors {m['errors']:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
