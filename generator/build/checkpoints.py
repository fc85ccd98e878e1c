"""A build's checkpoints: ``<out>.parts/``, one file per finished gait, and where a run goes.

Each finished gait (solved or not) is written at once to ``<out>.parts/<gait_id>.h5``
(atomic tmp + fsync + rename, by the library writer) beside ``sweep.json`` (the sweep's
hash, fsynced too), so a build killed at any moment resumes without re-solving; a
checkpoint that cannot be written (disk full, permissions) stops the build with a
:class:`CheckpointError` naming the file.  ``.running/<gait_id>.pid`` names the worker
process solving a gait.  A transition's checkpoint ``<transition_id>.h5`` holds it and copies
of its two ends (a library file of its own, valid like ``gaitlib transition``'s T.h5);
``load_transition_parts`` reads the finished ones back.  ``remove_stale_temporaries`` clears
what a killed assembly left beside ``out``.  ``reusable`` says whether a finished library can stand for a sweep.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from gaitlib.generator.build.definition import GridPoint, Sweep, SweepError, TransitionPair


class CheckpointError(OSError):
    """A checkpoint (or the sweep manifest) could not be written; the message names the file and why."""


def write_synced(path: Path, text: str) -> None:
    """``text`` to ``path`` atomically and durably: a temporary fsynced, renamed, the folder fsynced."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        move_into_place(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise CheckpointError(f"cannot write {path}: {e.strerror or e}") from None


def move_into_place(src: Path, dst: Path) -> None:
    """``src`` (in the checkpoint folder) replaces ``dst`` atomically, the folder fsynced."""
    os.replace(src, dst)
    dfd = os.open(dst.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


def write_checkpoint(path: Path, record: Any, samples: Any, prov: dict, **where: Any) -> None:
    """One finished gait to ``path`` (the writer's atomic, fsynced single-gait file); a
    ``CheckpointError`` naming the file when the disk refuses it (a ``ValueError`` from the writer,
    a record it cannot store, passes through)."""
    from gaitlib.library.writer import write_single_gait_file

    try:
        write_single_gait_file(path, record, samples, prov, **where)
    except OSError as e:
        raise CheckpointError(f"cannot write the checkpoint {path}: {e.strerror or e}; the gaits finished "
                              f"so far are kept in {path.parent} and the same command resumes") from None


def write_transition_checkpoint(path: Path, record: Any, samples: Any, prov: dict, pair: TransitionPair) -> None:
    """One finished transition to ``path`` with copies of its ends from their checkpoints beside it
    (atomic and fsynced, by the library writer); errors as ``write_checkpoint``'s."""
    from gaitlib.library.writer import LibraryWriter

    ends = (pair.source, pair.target)
    try:
        with LibraryWriter(path, prov) as w:
            w.add_families_of((p.family, p.grid) for p in ends)
            for p in ends:
                w.add_from_file(path.parent / f"{p.gait_id}.h5", [p.gait_id])
            w.add_transition(pair.gait_id, record, samples, pair.source.gait_id, pair.target.gait_id)
    except OSError as e:
        raise CheckpointError(f"cannot write the checkpoint {path}: {e.strerror or e}; the gaits finished "
                              f"so far are kept in {path.parent} and the same command resumes") from None


def remove_stale_temporaries(out: Path) -> list[Path]:
    """Remove the writer's temporaries of ``out`` (``.NAME.tmp.PID.HEX``) whose process is gone (a
    killed assembly); returns those removed."""
    pat = re.compile(re.escape(f".{out.name}.tmp.") + r"(\d+)\.[0-9a-f]+")
    removed = []
    for f in out.parent.glob(f".{out.name}.tmp.*"):
        m = pat.fullmatch(f.name)
        if m is None or _alive(int(m.group(1))):
            continue
        try:
            f.unlink()
            removed.append(f)
        except OSError:
            pass
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    return True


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
        try:
            old = json.loads(manifest.read_text(encoding="utf-8")).get("hash")
        except (OSError, ValueError, AttributeError) as e:
            raise SweepError(f"{manifest} is unreadable ({e}); delete {pdir} to start afresh") from None
        if old != sweep.hash:
            raise SweepError(f"{pdir} holds checkpoints of another sweep (hash {old}, this one {sweep.hash}); "
                             "delete it or choose another --out")
        log(f"resuming from {pdir}")
    elif resume:
        log(f"--resume: no checkpoints in {pdir}, starting afresh")
    try:
        pdir.mkdir(parents=True, exist_ok=True)
        (pdir / ".running").mkdir(exist_ok=True)
    except OSError as e:
        raise CheckpointError(f"cannot make the checkpoint folder {pdir}: {e.strerror or e}") from None
    if not manifest.exists():
        write_synced(manifest, json.dumps({"hash": sweep.hash, "name": sweep.name, "n": n_points}))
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


def load_transition_parts(pdir: Path, pairs: dict[str, TransitionPair]) -> dict[str, Any]:
    """Transitions already finished in ``pdir`` (library Gait objects), by id; an unreadable one is
    removed (solved again)."""
    from gaitlib.library.reader import Library, LibraryError

    out = {}
    for tid in pairs:
        f = pdir / f"{tid}.h5"
        if not f.is_file():
            continue
        try:
            with Library(f) as lib:
                out[tid] = lib.get(tid)
        except (LibraryError, OSError, KeyError):
            f.unlink(missing_ok=True)
    return out


def worker_pid(piddir: Path, gid: str) -> int | None:
    """The pid of the worker solving ``gid`` (written by ``solve_task``), if it has started."""
    try:
        return int((piddir / f"{gid}.pid").read_text())
    except (OSError, ValueError):  # not started yet, or the file is being written
        return None


def reusable(sweep: Sweep, out: str | os.PathLike) -> str | None:
    """None if ``out`` is a valid library built from this very sweep for this robot, with a gait
    stored at every grid point and each of its transitions; else why it cannot be reused (for
    ``gaitlib build --reuse``)."""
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
            missing = [t.gait_id for t in sweep.transitions if t.gait_id not in lib]
            if missing:
                return f"{out} lacks {len(missing)} of the sweep's transitions (e.g. {missing[0]})"
            for p in points:  # as this version states them (new limits, changed defaults)
                if lib.get(p.gait_id, arrays=False).spec not in [json.loads(s.to_json()) for s in sweep.stored_specs(p)]:
                    return f"{out} holds {p.gait_id} solved under another spec (an older gaitlib's defaults?)"
    except LibraryError as e:
        return str(e)
    return None
