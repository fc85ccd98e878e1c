"""The flip fuzz: does a damaged library ever serve a wrong answer?

``python -m gaitlib.library.fuzz_bench LIB.h5 --flips N --seed S`` asks the unflipped file
a set of questions (the index; every family's cell certificates; every stored gait by id;
an exact query at every grid point, its certificate included; a few blends), then, for each of N seeded random single-byte flips at any offset
of a copy, opens the copy with the reader and asks the same questions.  Each flip is

- **harmless**: every answer identical to the unflipped file's;
- **caught**: a named ``LibraryError`` (open or a question), the other answers identical;
- **refused**: a named query error (``QueryError``) where the original answered, the
  others identical (the server answers such a query with a 4xx that says why);
- **unnamed**: some other exception (a traceback in the CLI, a 500 in the server);
- **WRONG**: an answer that differs from the original's, served without an error;
- **hang**: the flip's questions did not finish within the per-flip timeout (``--timeout``);
  the worker is killed and replaced, the run goes on (a hang would freeze a CLI or a server).

The target (issue 22): 0 WRONG, 0 unnamed, 0 hang.  Imports numpy, h5py and the library only.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gaitlib.library.interpolate import QueryError, query
from gaitlib.library.reader import Library, LibraryError

Question = tuple[Any, ...]
OUTCOMES = ("harmless", "caught", "refused", "unnamed", "hang", "WRONG")
FLIP_TIMEOUT_S = 60.0  # a flip costs ~0.2 CPU-s; a worker still busy after this is hung


def _h(*parts: Any) -> str:
    """A digest of answers: arrays by dtype, shape and bytes, everything else as sorted JSON."""
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            h.update(f"{p.dtype.str}{p.shape}".encode())
            h.update(np.ascontiguousarray(p).tobytes())
        else:
            h.update(json.dumps(p, sort_keys=True, default=str).encode())
        h.update(b"\0")
    return h.hexdigest()


def _arrays(obj: Any) -> list[Any]:
    return [(k, v) if not isinstance(v, np.ndarray) else v for k, v in sorted(vars(obj).items())
            if isinstance(v, (np.ndarray, list, str, float, int, dict, tuple)) or v is None]


def ask(lib: Library, q: Question) -> str:
    """The answer to one question, as a digest (exceptions propagate)."""
    kind = q[0]
    if kind == "index":
        return _h([i.to_dict() for i in lib.list()], {f: [a.to_dict() for a in lib.axes(f)] for f in lib.families()})
    if kind == "certificates":  # a family's cell certificates and how they were made (part of every answer)
        certs = lib.certificates(q[1])
        cells = None if certs is None else {str(c): certs[c].to_dict() for c in sorted(certs)}
        return _h(cells, lib.certified(q[1]))
    if kind == "gait":
        g = lib.get_shared(q[1])  # as the server reads it; the queries then reuse the gait read here
        parts = _arrays(g)
        return _h(*parts, *(_arrays(g.samples) if g.samples is not None else []))
    _, family, params, speed = q
    b = query(lib, family, dict(params), speed, 100.0, allow_uncertified=True)  # integrity, not certification
    cert = None if b.certificate is None else json.dumps(b.certificate.to_dict(), sort_keys=True)
    return _h(b.t, b.q, b.v, b.vdot, b.u, b.forces, b.stride, b.touchdowns, b.stance, b.sources, b.exact, b.point,
              cert)


def questions(lib: Library, blends: int, rng: np.random.Generator) -> list[Question]:
    """The index, every family's certificates, every gait, an exact query at every solved grid point,
    ``blends`` random points."""
    qs: list[Question] = [("index",)] + [("certificates", f) for f in lib.families()]
    qs += [("gait", i.gait_id) for i in lib.list()]
    for fam in lib.families():
        axes = lib.axes(fam)
        for idx in np.ndindex(*(len(a.values) for a in axes)):
            info = lib.at(fam, idx)
            if info is not None and info.status == "solved":
                point = {a.name: a.values[i] for a, i in zip(axes, idx)}
                qs.append(("query", fam, tuple((k, v) for k, v in point.items() if k != "speed"),
                           point.get("speed")))
    fams = [f for f in lib.families() if lib.list(family=f, status="solved")]
    for _ in range(blends if fams else 0):
        fam = fams[int(rng.integers(len(fams)))]
        point = {a.name: float(rng.uniform(*a.range)) for a in lib.axes(fam)}
        qs.append(("query", fam, tuple((k, v) for k, v in point.items() if k != "speed"), point.get("speed")))
    return qs


def answers(path: Path, qs: list[Question]) -> tuple[str | None, list[tuple[str, str]]]:
    """(error at open or None, [(outcome kind, digest or error class)] per question)."""
    try:
        lib = Library(path)
    except LibraryError as e:
        return type(e).__name__, []
    except Exception as e:  # noqa: BLE001 - an unnamed error is a finding
        return f"unnamed:{type(e).__name__}: {e}", []
    out = []
    with lib:
        for q in qs:
            try:
                out.append(("ok", ask(lib, q)))
            except LibraryError as e:
                out.append(("caught", type(e).__name__))
            except QueryError as e:
                out.append(("refused", type(e).__name__))
            except Exception as e:  # noqa: BLE001
                out.append(("unnamed", f"{type(e).__name__}: {e}"))
    return None, out


def judge(ref: list[str], opened: str | None, got: list[tuple[str, str]]) -> str:
    """One flip's outcome (see the module docstring)."""
    if opened is not None:
        return "unnamed" if opened.startswith("unnamed:") else "caught"
    kinds = set()
    for want, (kind, value) in zip(ref, got):
        if kind == "ok" and value != want:
            return "WRONG"
        kinds.add(kind)
    for k in ("unnamed", "caught", "refused"):
        if k in kinds:
            return k
    return "harmless"


_JOB: dict[str, Any] = {}  # per worker process: the file's bytes, the questions, the reference answers


def _init(data: bytes, qs: list[Question], ref: list[str]) -> None:
    _JOB.update(data=data, qs=qs, ref=ref, dir=tempfile.mkdtemp(prefix="gaitlib-fuzz-"))


def _flip(job: tuple[int, int]) -> tuple[int, int, str, str | None, list[tuple[str, str]]]:
    """Flip one byte of a copy (offset, xor), ask every question, judge."""
    off, x = job
    buf = bytearray(_JOB["data"])
    buf[off] ^= x
    tmp = Path(_JOB["dir"]) / "flipped.h5"
    tmp.write_bytes(buf)
    opened, got = answers(tmp, _JOB["qs"])
    return off, x, judge(_JOB["ref"], opened, got), opened, [g for g in got if g[0] != "ok"][:3]


def _serve(conn, data: bytes, qs: list[Question], ref: list[str]) -> None:
    """A worker process: judge each (offset, xor) it receives until it receives None."""
    _init(data, qs, ref)
    try:
        while (job := conn.recv()) is not None:
            conn.send(_flip(job))
    finally:
        shutil.rmtree(_JOB["dir"], ignore_errors=True)


class _Workers:
    """Worker processes fed one flip at a time, so a flip that hangs (inside HDF5, holding
    the GIL, where no signal handler runs) is seen by its deadline, its worker killed and
    replaced, and the run goes on."""

    def __init__(self, n: int, data: bytes, qs: list[Question], ref: list[str], timeout: float):
        import multiprocessing as mp

        self._ctx, self._args, self._timeout = mp.get_context("spawn"), (data, qs, ref), timeout
        self._idle = [self._start() for _ in range(n)]
        self._busy: dict[Any, tuple[Any, tuple[int, int], float]] = {}  # conn -> (process, job, deadline)

    def _start(self) -> tuple[Any, Any]:
        here, there = self._ctx.Pipe()
        proc = self._ctx.Process(target=_serve, args=(there, *self._args), daemon=True)
        proc.start()
        there.close()
        return proc, here

    def run(self, jobs: list[tuple[int, int]]):
        """Yield each job's result, in completion order; a hung job yields (off, x, "hang", ...)."""
        from multiprocessing.connection import wait

        todo = list(reversed(jobs))
        while todo or self._busy:
            while todo and self._idle:
                proc, conn = self._idle.pop()
                job = todo.pop()
                conn.send(job)
                self._busy[conn] = (proc, job, time.monotonic() + self._timeout)
            first = min(d for _, _, d in self._busy.values())
            for conn in wait(list(self._busy), timeout=max(0.0, first - time.monotonic())):
                proc, job, _ = self._busy.pop(conn)
                try:
                    yield conn.recv()
                except EOFError:  # the worker died (a crash inside HDF5): a finding, like a hang
                    yield (*job, "unnamed", f"unnamed: the worker died (exit {proc.exitcode})", [])
                    proc, conn = self._start()
                self._idle.append((proc, conn))
            now = time.monotonic()
            for conn, (proc, job, deadline) in list(self._busy.items()):
                if now >= deadline:
                    del self._busy[conn]
                    proc.kill()
                    proc.join()
                    yield (*job, "hang", f"no answer within {self._timeout:g} s", [])
                    self._idle.append(self._start())

    def close(self) -> None:
        for _proc, conn in self._idle:
            try:
                conn.send(None)
            except OSError:
                pass
        for proc, _ in self._idle + [(p, c) for c, (p, _, _) in self._busy.items()]:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()


def fuzz(path: Path, flips: int, seed: int, blends: int = 4, workers: int = 1,
         progress: Callable[[int, Counter], None] | None = None,
         timeout: float = FLIP_TIMEOUT_S) -> dict[str, Any]:
    """Run the fuzz; returns counts, examples of every non-harmless outcome and timings.

    The flips (offset, xor) are drawn from ``seed`` first, so the outcome does not depend on
    ``workers`` (processes sharing the flips, each flip with its own ``timeout``)."""
    rng = np.random.default_rng(seed)
    data = path.read_bytes()
    with Library(path) as lib:
        qs = questions(lib, blends, rng)
    opened, got = answers(path, qs)
    if opened is not None or any(k != "ok" for k, _ in got):
        raise SystemExit(f"{path}: the unflipped file does not answer every question: {opened or got}")
    ref = [v for _, v in got]
    jobs = list(zip(rng.integers(len(data), size=flips).tolist(), rng.integers(1, 256, size=flips).tolist()))
    counts: Counter = Counter()
    examples: dict[str, list[dict[str, Any]]] = {k: [] for k in OUTCOMES if k != "harmless"}
    t0 = time.perf_counter()
    pool = _Workers(max(1, workers), data, qs, ref, timeout)
    try:
        for n, (off, x, outcome, opened, bad) in enumerate(pool.run(jobs)):
            counts[outcome] += 1
            if outcome != "harmless" and len(examples[outcome]) < 5:
                examples[outcome].append({"offset": off, "xor": x, "open": opened, "answers": bad})
            if progress is not None and (n + 1) % 500 == 0:
                progress(n + 1, counts)
    finally:
        pool.close()
    wall = time.perf_counter() - t0
    return {"library": str(path), "bytes": len(data), "flips": flips, "seed": seed, "questions": len(qs),
            "workers": workers, "timeout_s": timeout,
            "counts": {k: counts.get(k, 0) for k in OUTCOMES}, "examples": examples,
            "wall_s": round(wall, 1), "ms_per_flip": round(1000 * wall / max(1, flips), 2)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gaitlib.library.fuzz_bench", description=__doc__.splitlines()[0])
    p.add_argument("library", metavar="LIB.h5")
    p.add_argument("--flips", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--blends", type=int, default=4, help="random blend queries besides the grid points")
    p.add_argument("--workers", type=int, default=1, help="processes sharing the flips")
    p.add_argument("--timeout", type=float, default=FLIP_TIMEOUT_S,
                   help=f"seconds one flip may take before its worker is killed and the flip counted a hang "
                        f"(default {FLIP_TIMEOUT_S:g})")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    for name, value, lo in (("--flips", a.flips, 1), ("--workers", a.workers, 1)):
        if value < lo:
            print(f"fuzz_bench: {name} must be an integer >= {lo}, got {value}", file=sys.stderr)
            return 2
    if not a.timeout > 0:
        print(f"fuzz_bench: --timeout must be a number of seconds > 0, got {a.timeout}", file=sys.stderr)
        return 2
    path = Path(a.library)
    if not path.is_file():
        print(f"fuzz_bench: {a.library!r} does not exist or is not a file", file=sys.stderr)
        return 2

    def progress(n: int, c: Counter) -> None:
        print(f"  {n} flips: {dict(c)}", file=sys.stderr, flush=True)

    rep = fuzz(path, a.flips, a.seed, a.blends, a.workers, progress=None if a.json else progress, timeout=a.timeout)
    if a.json:
        print(json.dumps(rep))
    else:
        print(f"{rep['library']} ({rep['bytes']} bytes, {rep['questions']} questions), {rep['flips']} flips, "
              f"seed {rep['seed']}: " + ", ".join(f"{k} {v}" for k, v in rep["counts"].items())
              + f"; {rep['wall_s']} s ({rep['ms_per_flip']} ms/flip)")
        for k, ex in rep["examples"].items():
            for e in ex[:2]:
                print(f"  {k}: offset {e['offset']} xor {e['xor']:#04x}: {e['open'] or e['answers']}")
    return 1 if rep["counts"]["WRONG"] or rep["counts"]["unnamed"] or rep["counts"]["hang"] else 0


if __name__ == "__main__":
    os.environ.setdefault("HDF5_USE_FILE_LOCKING", "FALSE")
    sys.exit(main())
