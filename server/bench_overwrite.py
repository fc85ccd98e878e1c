"""The served library overwritten in place under load: /api/health latency and wrong answers.

    python -m gaitlib.server.bench_overwrite LIB.h5 [--clients 50] [--rate 500] [--dd-chunk 4096] [--dd-pause 0.02]

Serves a copy of LIB (``gaitlib serve``, its own process, as in ``server/bench.py``) and
makes OTHER, LIB with its flat gaits' positions shifted (re-sealed as the writer would).
Then ``--clients`` keep-alive clients run closed loop over a fixed set of requests
(exact and blended queries, whole gaits, the table, the summary) and ``/api/health``
at ``--rate`` requests/s in total (open loop: 50 controllers polling at 10 Hz by default;
``--rate 0``: closed loop, each client sending as soon as it has its answer),
while a writer process overwrites the served file in place: first ``cp OTHER lib.h5`` (the
real ``cp``: the same inode, truncated and rewritten), then, once adopted, a slow chunked
``dd`` of LIB over it (``dd bs=CHUNK count=1 seek=i skip=i conv=notrunc`` per chunk with a
pause, then ``truncate``).  Every 200 is compared with the answers of LIB and OTHER (read
from the server before the run and after each adoption); prints health p50/p99/max per
phase, the counts per status, wrong answers, and the 503 reasons; ``--json`` for JSON, ``--trace``
for every request's time and latency.  The load starts once the server's own processes
(its checker) have finished starting and the writer has imported what it needs, and no
blocking call runs on the clients' event loop, so what is measured is the server.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections import Counter
from pathlib import Path
from typing import Any
from urllib.parse import urlencode

import h5py
from gaitlib.generator.families import FLAT, SPEED
from gaitlib.library.integrity import seal
from gaitlib.library.reader import Library
from gaitlib.server.bench import http_get, start_server
from gaitlib.server.ports import free_port


def shifted_copy(src: Path, dst: Path, by: float = 0.01) -> Path:
    """``src`` with its flat gaits' positions shifted by ``by`` (re-sealed)."""
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        for g in f["gaits"].values():
            if g.attrs["family"] == FLAT.name:
                for name in ("samples/q", "knots/q"):
                    if name in g:
                        g[name][...] = g[name][()] + by
        seal(f)
    return dst


def request_set(lib_path: Path) -> list[str]:
    """Exact and blended flat queries, every gait, the table and the summary."""
    with Library(lib_path) as lib:
        speeds = [a for a in lib.axes(FLAT.name) if a.name == SPEED.name][0].values
        ids = [i.gait_id for i in lib.list()]
    lo, hi = speeds[0], speeds[-1]
    blends = [round(lo + (hi - lo) * k / 7, 6) for k in range(1, 7)]
    q = lambda s: "/api/query?" + urlencode({"family": FLAT.name, SPEED.name: s, "allow_uncertified": "true"})
    return [q(s) for s in (*speeds, *blends)] + [f"/api/gaits/{g}" for g in ids] + ["/api/gaits", "/api/library"]


def _get(url: str) -> tuple[int, bytes]:
    with urllib.request.urlopen(url, timeout=30) as r:
        return r.status, r.read()


def _health(base: str) -> dict:
    return json.loads(_get(f"{base}/api/health")[1])


def _wait_generation(base: str, gen: int, timeout: float = 60.0) -> float:
    t0 = time.monotonic()
    while _health(base)["generation"] < gen:
        if time.monotonic() - t0 > timeout:
            raise SystemExit(f"generation {gen} not reached in {timeout:g} s: {_health(base)}")
        time.sleep(0.05)
    return time.monotonic()


async def _client(host: str, port: int, paths: list[str], k: int, stop: asyncio.Event, out: list,
                  interval: float | None) -> None:
    """Over ``paths``, every other request /api/health; appends (t, path, status, ms, body, head).
    ``interval`` None: closed loop; else one request per ``interval`` s, latency counted from its
    scheduled time (so a stall is not hidden)."""
    reader, writer = await asyncio.open_connection(host, port)
    i = k
    due = time.perf_counter() + (interval or 0.0) * (k % 100) / 100
    try:
        while not stop.is_set():
            i += 1
            path = "/api/health" if i % 2 else paths[(i // 2) % len(paths)]
            if interval is not None:
                await asyncio.sleep(max(0.0, due - time.perf_counter()))
                t0, due = due, due + interval
            else:
                t0 = time.perf_counter()
            status, head, body = await http_get(reader, writer, host, path)
            out.append((time.monotonic(), path, status, (time.perf_counter() - t0) * 1e3, body, head))
    finally:
        writer.close()


def _overwrite(base: str, served: Path, lib: Path, other: Path, chunk: int, pause: float, conn: Any) -> None:
    """The writer, a process of its own (so its polling and its 75 ``dd`` runs do not hold the
    clients' GIL): steady load, ``cp other``, adoption, slow ``dd`` of lib, adoption; sends its
    marks (``time.monotonic()``, one clock for every process) on ``conn``, once told to start."""
    os.setsid()  # a session of its own, as a `dd` typed in another shell: not the clients' scheduling group
    conn.send("imported")
    conn.recv()  # the clients run: the steady phase starts
    marks: dict = {"ready": time.monotonic()}
    time.sleep(2.0)
    marks["cp"] = time.monotonic()
    subprocess.run(["cp", str(other), str(served)], check=True)
    marks["cp_end"] = time.monotonic()
    marks["cp_adopted"] = _wait_generation(base, 2)
    time.sleep(1.0)
    marks["dd"] = time.monotonic()
    size = lib.stat().st_size
    for i in range((size + chunk - 1) // chunk):
        subprocess.run(["dd", f"if={lib}", f"of={served}", f"bs={chunk}", "count=1", f"seek={i}", f"skip={i}",
                        "conv=notrunc", "status=none"], check=True)
        time.sleep(pause)
    subprocess.run(["truncate", "-s", str(size), str(served)], check=True)
    marks["dd_end"] = time.monotonic()
    marks["dd_adopted"] = _wait_generation(base, 3)
    time.sleep(1.0)
    conn.send(marks)


def _cpu_s(root: int) -> float:
    """CPU seconds used so far by the processes below ``root`` (Linux /proc; 0 elsewhere)."""
    total, frontier = 0.0, {root}
    procs = {}
    for d in Path("/proc").glob("[0-9]*"):
        try:
            f = (d / "stat").read_text()
        except OSError:
            continue
        fields = f[f.rindex(")") + 2:].split()
        procs[int(d.name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK"))
    while frontier:
        frontier = {p for p, (pp, _) in procs.items() if pp in frontier}
        total += sum(procs[p][1] for p in frontier)
    return total


def settled(pid: int, quiet_s: float = 1.0, timeout_s: float = 120.0) -> None:
    """Wait until the server's child processes (its checker) have finished starting: their CPU time
    unchanged for ``quiet_s`` (a server runs long; the benchmark measures it started, not starting)."""
    deadline, last = time.monotonic() + timeout_s, -1.0
    while time.monotonic() < deadline:
        now = _cpu_s(pid)
        if now == last:
            return
        last = now
        time.sleep(quiet_s)


def _pct(xs: list[float], p: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p * len(xs)))] if xs else float("nan")


def _report(rows: list, refs: dict, marks: dict) -> dict:
    """Health latency per phase, statuses, wrong answers and 503 reasons of one run."""
    phases = {"steady": (marks["ready"], marks["cp"]), "cp": (marks["cp"], marks["cp_adopted"]),
              "after_cp": (marks["cp_adopted"], marks["dd"]), "dd": (marks["dd"], marks["dd_adopted"]),
              "after_dd": (marks["dd_adopted"], float("inf")), "all": (marks["ready"], float("inf"))}
    out: dict = {"phases_s": {"cp_write": marks["cp_end"] - marks["cp"], "cp_to_adopted": marks["cp_adopted"] - marks["cp"],
                              "dd_write": marks["dd_end"] - marks["dd"],
                              "dd_end_to_adopted": marks["dd_adopted"] - marks["dd_end"]}}
    for name, (a, b) in phases.items():
        lat = [ms for t, path, st, ms, _, _ in rows if path == "/api/health" and a <= t <= b]
        out[f"health_{name}"] = {"n": len(lat), "p50_ms": _pct(lat, 0.5), "p99_ms": _pct(lat, 0.99),
                                 "max_ms": max(lat, default=float("nan"))}
    rows = [r for r in rows if r[0] >= marks["ready"]]  # not while the writer process imports
    other = [r for r in rows if r[1] != "/api/health"]
    out["requests"] = len(other)
    out["status"] = dict(Counter(st for _, _, st, _, _, _ in other))
    out["health_not_200"] = sum(st != 200 for _, path, st, _, _, _ in rows if path == "/api/health")
    out["wrong"] = sum(st == 200 and body not in refs[path] for _, path, st, _, body, _ in other)
    reasons = Counter()
    for _, _, st, _, body, head in other:
        if st != 200:
            has_retry = b"retry-after:" in head.lower()
            reasons[f"{st} retry-after={has_retry}: {json.loads(body)['detail'][:60]}"] += 1
    out["refusals"] = dict(reasons.most_common(5))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gaitlib.server.bench_overwrite", description=__doc__.splitlines()[0])
    ap.add_argument("library", metavar="LIB.h5")
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--dd-chunk", type=int, default=4096)
    ap.add_argument("--dd-pause", type=float, default=0.02)
    ap.add_argument("--rate", type=float, default=500.0,
                    help="offered load in requests/s over all clients (open loop); 0: closed loop")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--own-session", action="store_true",
                    help="the server in a session of its own (as a daemon runs), not in the clients' scheduling group")
    ap.add_argument("--server-python", default=sys.executable, metavar="PYTHON",
                    help="the interpreter whose gaitlib serves (e.g. another checkout's .venv/bin/python)")
    ap.add_argument("--trace", metavar="FILE", help="also write every request (t, path, status, ms) and the marks")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="gaitlib-overwrite-") as d:
        lib, served = Path(d) / "lib.h5", Path(d) / "served" / "lib.h5"
        shutil.copy(args.library, lib)
        other = shifted_copy(lib, Path(d) / "other.h5")
        served.parent.mkdir()
        shutil.copy(lib, served)
        paths = request_set(lib)
        host, port = "127.0.0.1", free_port()
        base = f"http://{host}:{port}"
        proc = start_server(served, host, port, own_session=args.own_session, python=args.server_python)
        try:
            settled(proc.pid)
            refs = {p: {_get(base + p)[1]} for p in paths}  # LIB's answers
            rows: list = []
            marks: dict = {}

            async def run() -> None:
                stop = asyncio.Event()
                ours, theirs = mp.get_context("spawn").Pipe()
                writer = mp.get_context("spawn").Process(target=_overwrite, args=(
                    base, served, lib, other, args.dd_chunk, args.dd_pause, theirs))
                writer.start()
                ours.recv()  # its imports done before the clients start
                interval = args.clients / args.rate if args.rate > 0 else None
                tasks = [asyncio.create_task(_client(host, port, paths, k, stop, rows, interval))
                         for k in range(args.clients)]
                await asyncio.sleep(0.5)
                ours.send("go")
                while not ours.poll():
                    if not writer.is_alive():
                        raise SystemExit(f"the writer process failed (exit code {writer.exitcode})")
                    await asyncio.sleep(0.1)
                marks.update(ours.recv())
                stop.set()
                await asyncio.gather(*tasks)
                writer.join()  # blocks: once the clients have stopped

            t0 = time.monotonic()
            asyncio.run(run())
            # OTHER's answers: the same server, OTHER copied in place once more, read once adopted
            subprocess.run(["cp", str(other), str(served)], check=True)
            _wait_generation(base, 4)
            for p in paths:
                refs[p].add(_get(base + p)[1])
            if args.trace:
                Path(args.trace).write_text(json.dumps({"marks": marks, "rows": [r[:4] for r in rows]}))
            res = {"library": args.library, "clients": args.clients, "rate": args.rate or "closed loop",
                   "wall_s": time.monotonic() - t0,
                   **_report(rows, refs, marks)}
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    print(json.dumps(res, indent=None if args.json else 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
