"""Every CLI path of issue 22 item 4 ends in a named error, not a traceback: a flipped byte in a
gait's samples (info, query), a sweep that is not UTF-8, an output folder that cannot be made or
written, a Dask scheduler where nothing listens (fast, nothing left behind), a checkpoint the
disk refuses; and the build's manifest is fsynced, its dead temporaries removed."""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path

import pytest
from gaitlib.generator.build import checkpoints
from gaitlib.generator.build.checkpoints import CheckpointError, remove_stale_temporaries, write_checkpoint
from gaitlib.server.run import free_port

from gaitlib.cli import main
from tests.test_integrity import build, copy, fid, flip_dataset
from tests.test_library import make

SWEEP = "knots = [5, 9, 5]\ntime_limit_s = 60\n[families.flat]\nspeed = [0.5]\n"


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    return build(tmp_path_factory.mktemp("clierr") / "lib.h5")


def _err(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("command", [["info"], ["query", "--family", "flat", "--speed", "0.5"]])
def test_a_flipped_byte_in_samples_is_a_named_error(good, tmp_path, capsys, command):
    bad = copy(good, tmp_path / "bad.h5")
    flip_dataset(bad, fid(0.5), "samples/q")
    argv = [command[0], str(bad), *command[1:]]
    assert main(argv) == 1
    err = _err(capsys)
    assert "IntegrityError" in err and fid(0.5) in err, err


def test_a_sweep_that_is_not_utf8_is_a_usage_error(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_bytes(b"knots = [5, 9, 5]\n# \xff\xfe caf\xe9\n[families.flat]\nspeed = [0.5]\n")
    assert main(["build", str(sweep), "--out", str(tmp_path / "lib.h5")]) == 2
    err = _err(capsys)
    assert "not UTF-8" in err and "0xff" in err, err
    assert not list(tmp_path.glob("lib.h5*"))


@pytest.mark.parametrize("where, words", [
    ("file/sub/lib.h5", ["cannot make the folder"]),  # a path through a regular file
    ("/proc/gaitlib-test/lib.h5", ["cannot make the folder"]),
    ("/proc/lib.h5", ["not writable"]),  # a folder no one can create files in, root included
])
def test_build_out_where_nothing_can_be_written(tmp_path, capsys, where, words):
    (tmp_path / "file").write_text("a file, not a folder")
    (tmp_path / "s.toml").write_text(SWEEP)
    out = where if where.startswith("/") else str(tmp_path / where)
    t0 = time.monotonic()
    assert main(["build", str(tmp_path / "s.toml"), "--out", out]) == 2
    err = _err(capsys)
    assert "--out" in err and all(w in err for w in words), err
    assert time.monotonic() - t0 < 5  # refused before any work


def test_query_csv_in_a_new_folder_and_where_nothing_can_be_written(good, tmp_path, capsys):
    assert main(["query", str(good), "--family", "flat", "--speed", "0.5", "--csv", str(tmp_path / "new" / "q.csv"),
                 "--json"]) == 0
    assert (tmp_path / "new" / "q.csv").read_text().startswith("t,")
    capsys.readouterr()
    (tmp_path / "file").write_text("x")
    for where, words in ((str(tmp_path / "file" / "q.csv"), "cannot make the folder"), ("/proc/q.csv", "not writable")):
        assert main(["query", str(good), "--family", "flat", "--speed", "0.5", "--csv", where]) == 2
        err = _err(capsys)
        assert "--csv" in err and words in err, err


def test_a_scheduler_where_nothing_listens_fails_fast_and_leaves_nothing(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SWEEP)
    out = tmp_path / "lib.h5"
    stale = tmp_path / ".lib.h5.tmp.999999999.0123abcd"  # left by an assembly killed earlier (no such pid)
    stale.write_bytes(b"half a library")
    t0 = time.monotonic()
    rc = main(["build", str(tmp_path / "s.toml"), "--out", str(out), "--scheduler", f"tcp://127.0.0.1:{free_port()}",
               "--no-progress"])
    wall = time.monotonic() - t0
    err = _err(capsys)
    assert rc == 2 and "nothing answers at 127.0.0.1" in err and "Dask scheduler" in err, err
    assert wall < 20, wall  # pydrake's import included; the connection itself is refused at once
    assert not (tmp_path / "lib.h5.parts").exists() and not out.exists()
    assert not stale.exists() and "removed .lib.h5.tmp.999999999" in err


def test_stale_temporaries_of_live_processes_are_kept(tmp_path):
    out = tmp_path / "lib.h5"
    dead, live = tmp_path / ".lib.h5.tmp.999999999.aa", tmp_path / f".lib.h5.tmp.{os.getpid()}.bb"
    other = tmp_path / ".other.h5.tmp.999999999.cc"
    for f in (dead, live, other):
        f.write_bytes(b"x")
    assert remove_stale_temporaries(out) == [dead]
    assert live.exists() and other.exists()


def test_a_checkpoint_the_disk_refuses_is_a_named_error():
    rec, smp = make(0.0, 0.5)
    with pytest.raises(CheckpointError, match="cannot write the checkpoint /proc/flat-speed0.500.h5.*resumes"):
        write_checkpoint(Path("/proc/flat-speed0.500.h5"), rec, smp, {}, gait_id=fid(0.5), family="flat",
                         grid={"speed": 0.5})  # a folder where no file can be created, root included


def test_the_cli_names_a_checkpoint_failure(tmp_path, capsys, monkeypatch):
    import gaitlib.generator.build as B

    def full_disk(*a, **k):
        raise CheckpointError(f"cannot write the checkpoint {tmp_path}/x.h5: {os.strerror(errno.ENOSPC)}")

    monkeypatch.setattr(B, "build", full_disk)
    (tmp_path / "s.toml").write_text(SWEEP)
    assert main(["build", str(tmp_path / "s.toml"), "--out", str(tmp_path / "lib.h5")]) == 1
    err = _err(capsys)
    assert "cannot write the checkpoint" in err and "No space left on device" in err, err


def test_the_sweep_manifest_is_fsynced_and_its_write_errors_named(tmp_path, monkeypatch):
    from gaitlib.generator.build import parse_sweep

    synced = []
    real = os.fsync
    monkeypatch.setattr(checkpoints.os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    sweep = parse_sweep(SWEEP)
    pdir = checkpoints.open_parts(sweep, 1, tmp_path / "lib.h5", False, lambda m: None)
    assert (pdir / "sweep.json").is_file() and len(synced) == 2  # the file, then its folder
    assert not list(pdir.glob(".sweep.json.tmp"))
    (pdir / "sweep.json").write_text("{not json")
    with pytest.raises(checkpoints.SweepError, match="sweep.json is unreadable"):
        checkpoints.open_parts(sweep, 1, tmp_path / "lib.h5", False, lambda m: None)
