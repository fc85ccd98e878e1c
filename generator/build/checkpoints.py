"""A build's checkpoints: ``<out>.parts/``, one file per finished gait, and where a run goes.

Each finished gait (solved or not) is written at once to ``<out>.parts/<gait_id>.h5``
(atomic tmp + rename) beside ``sweep.json`` (the sweep's hash), so a build killed at any
moment resumes without re-solving; ``.running/<gait_id>.pid`` names the worker process
solving a gait.  ``reusable`` says whether a finished library can stand for a sweep.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from gaitlib.generator.build.definition import GridPoint, Sweep, SweepError


def parts_dir(out: str | os.PathLike) -> Path:
    out = Path(out)
    return out.parent / f"{out.name}.parts"


def partial_path(out: str | os.PathLike) -> Path:
    """Where an interrupted build writes the library of the gaits it finished: ``LIB.partial.h5``."""
    out = Path(out)
    return out.with_name(f"{out.stem}.partial{out.suffix or '.h5'}")


def open_parts(sweep: Sweep, n_points: int, out: Path, resume: bool, log) -> Path:
    """The checkpoint folder of ``out`` for ``sweep`` (of ``n_points`` points), made if new; a
    ``SweepError`` if it holds another sweep's checkpoints."""
    pdir = parts_dir(out)
    manifest = pdir / "sweep.json"
    if pdir.exists() and manifest.exists():
        old = json.loads(manifest.read_text()).get("hash")
        if old != sweep.hash:
            raise SweepError(f"{pdir} holds checkpoints of another sweep (hash {old}, this one {sweep.hash}); "
                             "delete it or choose another --out")
        log(f"resuming from {pdir}")
    elif resume:
        log(f"--resume: no checkpoints in {pdir}, starting afresh")
    pdir.mkdir(parents=True, exist_ok=True)
    if not manifest.exists():
        tmp = pdir / ".sweep.json.tmp"
        tmp.write_text(json.dumps({"hash": sweep.hash, "name": sweep.name, "n": n_points}))
        os.replace(tmp, manifest)
    (pdir / ".running").mkdir(exist_ok=True)
    return pdir


def load_parts(pdir: Path, points: dict[str, GridPoint]) -> dict[str, Any]:
    """Gaits already finished in ``pdir`` (library Gait objects), by id; stale temporaries removed."""
    from gaitlib.library.reader import Library, LibraryError

    out = {}
    for f in sorted(pdir.glob(".*.tmp.*")):
        f.unlink(missing_ok=True)
    for f in sorted(pdir.glob("*.h5")):
        gid = f.stem
        if gid not in points:
            continue
        try:
            with Library(f) as lib:
                out[gid] = lib.get(gid)
        except (LibraryError, OSError, KeyError):
            f.unlink(missing_ok=True)  # unreadable: solve it again
    return out


def worker_pid(piddir: Path, gid: str) -> int | None:
    """The pid of the worker solving ``gid`` (written by ``solve_task``), if it has started."""
    try:
        return int((piddir / f"{gid}.pid").read_text())
    except (OSError, ValueError):  # not started yet, or the file is being written
        return None


def reusable(sweep: Sweep, out: str | os.PathLike) -> str | None:
    """None if ``out`` is a valid library built from this very sweep for this robot, with a gait
    stored at every grid point; else why it cannot be reused (for ``gaitlib build --reuse``)."""
    from gaitlib.library.reader import Library, LibraryError
    from gaitlib.models import robot_config

    out = Path(out)
    if not out.is_file():
        return f"{out} does not exist"
    try:
        with Library(out) as lib:
            if lib.provenance.get("sweep") != sweep.text:
                return f"{out} was built from another sweep definition"
            if lib.provenance.get("robot_urdf_sha256") != robot_config()["urdf_sha256"]:
                return f"{out} was built for another robot model (URDF hash differs)"
            points = sweep.points()
            missing = [p.gait_id for p in points if p.gait_id not in lib]
            if missing:
                return f"{out} lacks {len(missing)} of the sweep's gaits (e.g. {missing[0]})"
            for p in points:  # as this version states them (new limits, changed defaults)
                if lib.get(p.gait_id, arrays=False).spec not in [json.loads(s.to_json()) for s in sweep.stored_specs(p)]:
                    return f"{out} holds {p.gait_id} solved under another spec (an older gaitlib's defaults?)"
    except LibraryError as e:
        return str(e)
    return None
