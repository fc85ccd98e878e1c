"""Isolation of the server from its file (issue 22, item 2): reads off the event loop with a
deadline, and a library overwritten in place (``cp``, a slow chunked ``dd``) while clients
query over real HTTP: every 200 is the answer of the old or the new file, /api/health keeps
answering, refusals are 503s that say why (with Retry-After)."""

from __future__ import annotations

import os
import shutil
import threading
import time
from pathlib import Path

import h5py
import httpx
import pytest
from gaitlib.library.integrity import seal
from gaitlib.server.run import BackgroundServer

from tests.test_integrity import build, fid

REQUESTS = ([f"/api/query?family=flat&speed={s}&allow_uncertified=true" for s in (0.45, 0.47, 0.5, 0.52, 0.55)]
            + [f"/api/query?family=flat&speed={s}&rate_hz=50&allow_uncertified=true" for s in (0.46, 0.53)]
            + [f"/api/gaits/{fid(0.5)}", f"/api/gaits/{fid(0.55)}", "/api/gaits", "/api/library"])


def shifted(src: Path, dst: Path, by: float) -> Path:
    """A copy of ``src`` whose flat gaits' positions are shifted by ``by`` (re-sealed, as the writer would)."""
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        for g in f["gaits"].values():
            if g.attrs["family"] == "flat":
                for name in ("samples/q", "knots/q"):
                    g[name][...] = g[name][()] + by
        seal(f)
    return dst


def answers(path: Path) -> dict[str, bytes]:
    """The body of every request of ``REQUESTS`` from a server of its own on ``path``."""
    with BackgroundServer(path) as s, httpx.Client(base_url=s.url, timeout=30) as c:
        out = {}
        for r in REQUESTS:
            resp = c.get(r)
            assert resp.status_code == 200, (r, resp.text)
            out[r] = resp.content
        return out


def slow_dd(src: Path, dst: Path, chunk: int = 4096, pause: float = 0.01) -> None:
    """``dd if=src of=dst bs=chunk conv=notrunc`` a chunk at a time with a pause, then cut to size."""
    data = src.read_bytes()
    with open(dst, "r+b") as f:
        for at in range(0, len(data), chunk):
            f.write(data[at:at + chunk])
            f.flush()
            time.sleep(pause)
        f.truncate(len(data))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Two libraries named lib.h5 in their own folders (same file name, so /api/library agrees): A and
    A with shifted flat gaits, and the answers to ``REQUESTS`` of each."""
    d = tmp_path_factory.mktemp("iso")
    (d / "a").mkdir()
    (d / "b").mkdir()
    a = build(d / "a" / "lib.h5")
    b = shifted(a, d / "b" / "lib.h5", 0.01)
    ref = {"a": answers(a), "b": answers(b)}
    assert all(ref["a"][r] != ref["b"][r] for r in REQUESTS if "gaits/flat" in r or "query" in r)
    return a, b, ref


def _health(url: str, gen: int, timeout: float = 20.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        h = httpx.get(f"{url}/api/health", timeout=10).json()
        if h["generation"] >= gen:
            return h
        time.sleep(0.05)
    raise AssertionError(f"generation {gen} not reached: {h}")


def test_in_place_overwrite_under_clients_serves_no_wrong_answer(files, tmp_path):
    a, b, ref = files
    (tmp_path / "srv").mkdir()
    served = tmp_path / "srv" / "lib.h5"
    shutil.copy(a, served)
    stop = threading.Event()
    wrong, refused, ok, health_lat, health_bad = [], [], [0], [], []
    with BackgroundServer(served, settle_s=0.3) as s:
        def client(k: int) -> None:
            with httpx.Client(base_url=s.url, timeout=30) as c:
                i = k
                while not stop.is_set():
                    i += 1
                    r = REQUESTS[i % len(REQUESTS)]
                    resp = c.get(r)
                    if resp.status_code == 200:
                        ok[0] += 1
                        if resp.content not in (ref["a"][r], ref["b"][r]):
                            wrong.append((r, resp.content[:200]))
                    else:
                        refused.append((resp.status_code, resp.headers.get("retry-after"), resp.json()["detail"]))

        def health() -> None:
            with httpx.Client(base_url=s.url, timeout=30) as c:
                while not stop.is_set():
                    t0 = time.perf_counter()
                    resp = c.get("/api/health")
                    health_lat.append(time.perf_counter() - t0)
                    if resp.status_code != 200:
                        health_bad.append(resp.text)
                    time.sleep(0.01)

        threads = [threading.Thread(target=client, args=(k,)) for k in range(6)] + [threading.Thread(target=health)]
        for t in threads:
            t.start()
        try:
            time.sleep(0.5)
            shutil.copyfile(b, served)  # `cp b lib.h5`: the same inode, truncated and rewritten
            h = _health(s.url, 2)
            assert h["reload_error"] is None and h["n_gaits"] == 5
            slow_dd(a, served)  # a slow chunked dd of A over it, in place
            h = _health(s.url, 3)
            time.sleep(0.3)
        finally:
            stop.set()
            for t in threads:
                t.join()
    assert not wrong, wrong[:3]
    assert ok[0] > 50 and not health_bad, (ok, health_bad[:3])
    assert h["generation"] == 3, h  # one reload per overwrite: no generation for a half-written file
    for status, retry, detail in refused:
        assert status == 503 and retry is not None and detail, (status, retry, detail)
        assert str(tmp_path) not in detail
    assert max(health_lat) < 2.0, max(health_lat)


def test_in_place_garbage_is_refused_then_a_good_file_is_served(files, tmp_path):
    a, b, ref = files
    served = tmp_path / "lib.h5"
    shutil.copy(a, served)
    with BackgroundServer(served, settle_s=0.2) as s, httpx.Client(base_url=s.url, timeout=30) as c:
        cached = c.get(REQUESTS[0])
        assert cached.content == ref["a"][REQUESTS[0]]
        with open(served, "r+b") as f:  # damage it in place: the flat gaits' data become zeros
            f.seek(4096)
            f.write(b"\0" * (served.stat().st_size - 8192))
        s.app.state.gaitlib.holder.wait_reload()
        h = c.get("/api/health").json()
        assert h["generation"] == 1 and "overwritten in place" in h["reload_error"], h
        assert str(tmp_path) not in h["reload_error"]
        assert c.get(REQUESTS[0]).content == cached.content  # computed from the old file before it changed
        r = c.get(f"/api/gaits/{fid(0.45)}")
        assert r.status_code == 503 and r.headers["retry-after"] == "1" and "changed in place" in r.json()["detail"]
        shutil.copyfile(b, served)
        s.app.state.gaitlib.holder.wait_reload()
        h = c.get("/api/health").json()
        assert h["generation"] == 2 and h["reload_error"] is None, h
        for r in REQUESTS:
            assert c.get(r).content == ref["b"][r], r  # nothing cached from the old inode survives


def test_a_stuck_read_costs_its_request_a_503_not_the_health_route(files, monkeypatch):
    from gaitlib.server.routes import gaits

    a, _, _ = files

    def stuck(g):  # an HDF5 call that does not return: it holds h5py's lock
        with h5py._objects.phil:
            time.sleep(3.0)
        raise AssertionError("not reached in time")

    monkeypatch.setattr(gaits, "gait_doc", stuck)
    with BackgroundServer(a, read_deadline_s=0.5) as s, httpx.Client(base_url=s.url, timeout=30) as c:
        out = {}

        def fetch() -> None:
            t0 = time.perf_counter()
            out["r"] = c.get(f"/api/gaits/{fid(0.5)}")
            out["t"] = time.perf_counter() - t0

        t = threading.Thread(target=fetch)
        t.start()
        time.sleep(0.1)
        t0 = time.perf_counter()
        with httpx.Client(base_url=s.url, timeout=30) as c2:
            for _ in range(5):
                assert c2.get("/api/health").status_code == 200
        health_s = (time.perf_counter() - t0) / 5
        t.join()
    r = out["r"]
    assert r.status_code == 503 and r.headers["retry-after"] == "5", r.text
    assert "did not answer within 0.5 s" in r.json()["detail"] and out["t"] < 2.0
    assert health_s < 0.5, health_s


def test_a_replacement_is_validated_and_warmed_by_the_checker_before_the_swap(files, tmp_path):
    """The new version starts with the answers the old one had cached, computed from the new file
    by the checker (a process of its own), and the table rows and summary made."""
    a, b, ref = files
    served = tmp_path / "lib.h5"
    shutil.copy(a, served)
    with BackgroundServer(served, settle_s=0.2) as s, httpx.Client(base_url=s.url, timeout=30) as c:
        for r in REQUESTS:
            assert c.get(r).content == ref["a"][r], r
        holder = s.app.state.gaitlib.holder
        old = holder._current
        shutil.copyfile(b, served)
        holder.wait_reload()
        new = holder._current
        assert new.generation == 2 and holder.reload_error is None
        assert holder.checker._proc.pid != os.getpid() and holder.checker._proc.is_alive()
        assert {"rows", "library"} <= set(new.memo)
        assert [k for k, _ in new.cache.items()] == [k for k, _ in old.cache.items()]  # every answer, in LRU order
        bodies = dict(new.cache.items())
        assert len(bodies) >= len(REQUESTS) - 1  # /api/library is the memo
        for r in REQUESTS:
            got = c.get(r).content
            assert got == ref["b"][r], r  # the warmed answers are the new file's
        assert all(body in ref["b"].values() for body in bodies.values())


def test_the_checker_kills_a_check_past_its_timeout_and_starts_afresh():
    from gaitlib.server.checker import Checker, CheckFailed

    checker = Checker()
    try:
        assert checker.run(divmod, 7, 2) == (3, 1)
        pid = checker._proc.pid
        t0 = time.monotonic()
        with pytest.raises(CheckFailed, match="did not finish within 0.5 s"):
            checker.run(time.sleep, 30, timeout_s=0.5)
        assert time.monotonic() - t0 < 5 and checker._proc is None
        assert checker.run(divmod, 9, 4) == (2, 1) and checker._proc.pid != pid
        with pytest.raises(CheckFailed, match="ZeroDivisionError"):
            checker.run(divmod, 1, 0)
    finally:
        checker.close()
