"""Schema v2 integrity: digests written and checked, consistency on open, named errors in
the CLI, ``gaitlib verify``, hot reload refusing a damaged replacement, the flip fuzz."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from gaitlib.library import LibraryWriter
from gaitlib.library import schema as S
from gaitlib.library.fuzz_bench import fuzz
from gaitlib.library.integrity import gait_digest, seal
from gaitlib.library.reader import ConsistencyError, IntegrityError, Library, LibraryError
from gaitlib.library.writer import write_family, write_gait, write_root_attrs

from gaitlib.cli import main
from tests.test_library import PROV, make

SPEEDS = [0.45, 0.5, 0.55]


def fid(speed: float) -> str:
    return f"flat-speed{speed:.3f}"  # the family registry's form


def build(path: Path) -> Path:
    with LibraryWriter(path, PROV) as w:
        w.add_family("flat", {"speed": SPEEDS})
        w.add_family("stairs", {"rise": [0.0, 0.03], "speed": [0.5]})
        for s in SPEEDS:
            rec, smp = make(0.0, s)
            w.add_gait(fid(s), rec, smp, "flat", {"speed": s})
        for r in (0.0, 0.03):
            rec, smp = make(r, 0.5)
            w.add_gait(f"stairs-rise{r:+.3f}-speed0.500", rec, smp, "stairs", {"rise": r, "speed": 0.5})
    return path


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    return build(tmp_path_factory.mktemp("integrity") / "lib.h5")


def copy(src: Path, dst: Path) -> Path:
    shutil.copy(src, dst)
    return dst


def flip_dataset(path: Path, gait_id: str, dataset: str = "samples/q") -> None:
    """Overwrite bytes inside one chunk of a dataset (the index stays intact)."""
    with h5py.File(path, "r") as f:
        off = f[f"gaits/{gait_id}/{dataset}"].id.get_chunk_info(0).byte_offset
    with open(path, "r+b") as fh:
        fh.seek(off + 16)
        b = fh.read(1)
        fh.seek(off + 16)
        fh.write(bytes([b[0] ^ 0x5A]))


def test_v2_digests_written_and_verified(good):
    with h5py.File(good, "r") as f:
        assert f.attrs["schema_version"] == 2 == S.SCHEMA_VERSION
        assert f.attrs[S.INDEX_DIGEST_ATTR].startswith("sha256:") and len(f.attrs[S.INDEX_DIGEST_ATTR]) == 71
        for g in f["gaits"].values():
            assert g.attrs[S.DIGEST_ATTR] == gait_digest(g)  # the digest covers all but itself
    with Library(good) as L:
        assert L.verifiable and L.verify() == {"path": str(good), "schema_version": 2, "verifiable": True,
                                               "gaits": 5, "damaged": [], "intact": True}


def test_flipped_grid_digit_in_the_global_heap_is_caught(good, tmp_path):
    """Issue 22 item 1: {"speed": 0.45} -> 0.55 served the 0.45 gait; now a named error on open."""
    data = bytearray(good.read_bytes())
    at = data.find(b'{"speed": 0.45}')
    assert at > 0
    data[at + 12] = ord("5")  # 0.45 -> 0.55
    bad = tmp_path / "bad.h5"
    bad.write_bytes(bytes(data))
    with pytest.raises(IntegrityError, match="is damaged: its index .* does not match its index digest"):
        Library(bad)
    # the same lie with valid digests (re-sealed) is still refused: the id and the spec say 0.45
    with h5py.File(bad, "a") as f:
        seal(f)
    with pytest.raises(ConsistencyError, match=r"gait 'flat-speed0.450': grid speed = 0.55 but its spec says 0.45"):
        Library(bad)


def test_a_global_heap_that_would_hang_hdf5_is_a_named_error(good, tmp_path):
    """Flip fuzz, session 12 (seed 25, offset 188925): a heap object's size zeroed made HDF5's walk of
    the collection loop for ever (a free-space object of size 0 does not advance it); now refused on open."""
    from gaitlib.library.integrity import global_heap_damage

    data = bytearray(good.read_bytes())
    at = data.find(b"GCOL")
    p, end = at + 16, at + int.from_bytes(data[at + 8:at + 16], "little")
    while int.from_bytes(data[p:p + 2], "little"):  # to the collection's free-space object (index 0)
        p += 16 + (int.from_bytes(data[p + 8:p + 16], "little") + 7) // 8 * 8
    assert p + 16 <= end and global_heap_damage(good) is None
    data[p + 8:p + 16] = bytes(8)
    bad = tmp_path / "bad.h5"
    bad.write_bytes(bytes(data))
    assert global_heap_damage(bad) == f"global heap collection at byte {at}: object at byte {p} has size 0"
    with pytest.raises(IntegrityError, match="is damaged: global heap collection at byte"):
        Library(bad)


def test_gait_digest_checked_on_first_read(good, tmp_path):
    bad = copy(good, tmp_path / "bad.h5")
    with h5py.File(bad, "a") as f:  # an attribute outside the index: the open checks pass
        f[f"gaits/{fid(0.5)}"].attrs["solver"] = json.dumps({"time_s": 99.0})
    with Library(bad) as L:
        assert L.get(fid(0.45)).samples is not None
        with pytest.raises(IntegrityError, match=r"gait 'flat-speed0.500' .* is damaged: its contents do not match"):
            L.get(fid(0.5))
        with pytest.raises(IntegrityError):
            L.get_shared(fid(0.5))
        rep = L.verify()
    assert not rep["intact"] and [d["object"] for d in rep["damaged"]] == [f"/gaits/{fid(0.5)}"]


def test_inconsistent_id_spec_and_duplicate_points_refused(tmp_path):
    def one(path: Path, entries: list[tuple[str, float, float]]) -> Path:
        with h5py.File(path, "w", libver=S.LIBVER) as f:
            write_root_attrs(f, PROV)
            write_family(f, "flat", {"speed": SPEEDS})
            for gid, grid_speed, spec_speed in entries:
                rec, smp = make(0.0, spec_speed)
                write_gait(f, gid, rec, smp, "flat", {"speed": grid_speed})
            seal(f)
        return path

    with pytest.raises(ConsistencyError, match=r"'flat-speed0.450': grid speed = 0.5 but its id says 0.450"):
        Library(one(tmp_path / "a.h5", [("flat-speed0.450", 0.5, 0.5)]))
    with pytest.raises(ConsistencyError, match=r"'g1': grid speed = 0.5 but its spec says 0.45"):
        Library(one(tmp_path / "b.h5", [("g1", 0.5, 0.45)]))
    with pytest.raises(ConsistencyError, match=r"gaits \['g1', 'g2'\] of family 'flat' claim one grid point"):
        Library(one(tmp_path / "c.h5", [("g1", 0.5, 0.5), ("g2", 0.5, 0.5)]))
    with Library(one(tmp_path / "d.h5", [("g1", 0.5, 0.5), ("flat-speed0.550", 0.55, 0.55)])) as L:
        assert len(L) == 2  # other id forms are not judged; registry ids at their precision are


def to_v1(src: Path, dst: Path) -> Path:
    copy(src, dst)
    with h5py.File(dst, "a") as f:
        f.attrs["schema_version"] = np.int64(1)
        del f.attrs[S.INDEX_DIGEST_ATTR]
        for g in f["gaits"].values():
            del g.attrs[S.DIGEST_ATTR]
    return dst


def test_v1_files_still_read_and_say_not_verifiable(good, tmp_path, capsys):
    v1 = to_v1(good, tmp_path / "v1.h5")
    with Library(v1) as L:
        assert L.schema_version == 1 and not L.verifiable
        assert L.get(fid(0.5)).samples is not None
        assert L.verify()["intact"]
    assert main(["verify", str(v1)]) == 0
    assert "schema v1: not verifiable" in capsys.readouterr().out
    assert main(["info", str(v1)]) == 0
    assert "schema v1: not verifiable" in capsys.readouterr().out


def test_v2_without_digests_refused(good, tmp_path):
    bad = copy(good, tmp_path / "nodigest.h5")
    with h5py.File(bad, "a") as f:
        del f.attrs[S.INDEX_DIGEST_ATTR]
    with pytest.raises(IntegrityError, match="schema v2 file without its 'index_digest': refused"):
        Library(bad)
    bad = copy(good, tmp_path / "nogaitdigest.h5")
    with h5py.File(bad, "a") as f:
        del f[f"gaits/{fid(0.5)}"].attrs[S.DIGEST_ATTR]
        from gaitlib.library.integrity import index_digest

        f.attrs[S.INDEX_DIGEST_ATTR] = index_digest(f)  # a consistent index, but a gait without its digest
    with pytest.raises(IntegrityError, match=r"gait\(s\) \['flat-speed0.500'\] lack their 'digest': refused"):
        Library(bad)


def test_flipped_samples_byte_is_a_named_error_in_the_cli(good, tmp_path, capsys):
    bad = copy(good, tmp_path / "bad.h5")
    flip_dataset(bad, fid(0.5))
    assert main(["info", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "IntegrityError" in err and "'flat-speed0.500'" in err and "'samples/q'" in err and "damaged" in err
    assert main(["query", str(bad), "--family", "flat", "--speed", "0.5"]) == 1
    err = capsys.readouterr().err
    assert "IntegrityError" in err and "'samples/q'" in err and "Traceback" not in err


def test_verify_exit_codes(good, tmp_path, capsys):
    assert main(["verify", str(good)]) == 0
    assert "intact: 5 gaits, every digest matches" in capsys.readouterr().out
    bad = copy(good, tmp_path / "bad.h5")
    flip_dataset(bad, fid(0.55), "knots/u")
    assert main(["verify", str(bad), "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    assert not rep["intact"] and rep["damaged"][0]["object"] == f"/gaits/{fid(0.55)}"
    assert "'knots/u'" in rep["damaged"][0]["error"]
    assert main(["verify", str(tmp_path / "missing.h5")]) == 2
    (tmp_path / "junk.h5").write_bytes(b"junk" * 100)
    assert main(["verify", str(tmp_path / "junk.h5")]) == 1
    assert "not an HDF5 file" in capsys.readouterr().out


def test_holder_refuses_a_damaged_replacement_and_keeps_serving(good, tmp_path):
    from gaitlib.server.holder import LibraryHolder

    path = copy(good, tmp_path / "served.h5")
    holder = LibraryHolder(path)
    try:
        bad = copy(good, tmp_path / ".bad.h5")
        flip_dataset(bad, fid(0.5))  # the index is intact: only a full check finds it
        os.replace(bad, path)
        with holder.lease() as v:
            assert v.generation == 1
        holder.wait_reload()
        assert "'flat-speed0.500'" in holder.reload_error and "damaged" in holder.reload_error
        with holder.lease() as v:
            assert v.generation == 1 and v.library.get(fid(0.5)).samples is not None
        os.replace(copy(good, tmp_path / ".good.h5"), path)
        with holder.lease():
            pass
        holder.wait_reload()
        with holder.lease() as v:
            assert v.generation == 2 and holder.reload_error is None
    finally:
        holder.close()


def test_flip_fuzz_fast(good):
    rep = fuzz(good, flips=50, seed=22, blends=2)
    assert rep["counts"]["WRONG"] == 0 and rep["counts"]["unnamed"] == 0, rep["examples"]
    assert rep["counts"]["hang"] == 0, rep["examples"]
    assert sum(rep["counts"].values()) == 50 and rep["counts"]["caught"] > 0


def test_flip_fuzz_counts_a_hung_flip_and_goes_on(good):
    """A flip whose questions outlive the per-flip timeout is a hang: its worker is killed and
    replaced and the run finishes.  A timeout of 1 us makes every flip hang: a flip writes a copy
    and opens it with HDF5, which takes milliseconds."""
    rep = fuzz(good, flips=3, seed=22, blends=0, workers=2, timeout=1e-6)
    assert rep["counts"]["hang"] == 3 and sum(rep["counts"].values()) == 3, (rep["counts"], rep["examples"])
    assert rep["examples"]["hang"][0]["open"] == "no answer within 1e-06 s"


@pytest.mark.slow
def test_flip_fuzz_slow(good):
    rep = fuzz(good, flips=1000, seed=7, blends=4, workers=2)
    assert rep["counts"]["WRONG"] == 0 and rep["counts"]["unnamed"] == 0, rep["examples"]
    assert rep["counts"]["hang"] == 0, rep["examples"]


def test_library_error_names(good):
    assert issubclass(IntegrityError, LibraryError) and issubclass(ConsistencyError, LibraryError)
