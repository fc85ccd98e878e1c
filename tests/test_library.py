"""The gait library: round trip, failed gaits, atomic replace, refusal of bad files, lookups.

Synthetic records (numpy only): K=12 knots, nq=9, nu=6, samples at 100 Hz.  Each test
gait is a smooth function of phase whose shape depends on its grid point, so blends
can be checked against simple expectations.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from gaitlib.library import (
    SCHEMA_VERSION,
    GaitNotFound,
    GaitRecord,
    Library,
    LibraryError,
    LibraryWriter,
    PlainRecord,
    QueryError,
    Trajectory,
    provenance,
    query,
    write_single_gait_file,
)
from gaitlib.library.export import to_csv
from gaitlib.library.interpolate import Blend, CellNotSolved, cell_weights
from gaitlib.library.record import as_record, plain
from gaitlib.library.trajectory import modes_at

K, NQ, NU, RATE = 12, 9, 6, 100.0
Q_NAMES = ["base_x", "base_z", "base_pitch", "left_hip", "left_knee", "left_ankle",
           "right_hip", "right_knee", "right_ankle"]
U_NAMES = Q_NAMES[3:]
CONTACTS = ["left_toe", "left_heel", "right_toe", "right_heel"]
STRIDE = 0.44
PROV = {"generator_version": "0.1.0-test", "git_commit": "unknown", "git_dirty": "unknown",
        "library_versions": {"numpy": np.__version__}, "robot_urdf": "<robot name='biped'/>",
        "sweep": "[stairs]\nrise = [0.0, 0.03]\n"}


class Spec:
    """Stands in for GaitSpec (only .to_json() and .key() are used)."""

    def __init__(self, **d):
        self.d = d

    def to_json(self):
        return json.dumps(self.d, sort_keys=True)

    def key(self):
        return "k" + str(abs(hash(self.to_json())) % 10**8)


class Record:
    """Duck-typed like generator.result.GaitResult."""

    def __init__(self, **kw):
        self.__dict__.update(kw)


def shape_fn(phi: np.ndarray, a: float, b: float) -> np.ndarray:
    """(len(phi), NQ): a smooth periodic-looking trajectory depending on (a, b)."""
    j = np.arange(NQ)
    return np.sin(2 * np.pi * phi[:, None] + 0.3 * j) * (1 + a) + b * (j + 1) * phi[:, None]


def make(rise: float = 0.0, speed: float = 0.5, status: str = "solved", reason: str = "",
         arrays: bool = True) -> tuple[Record, dict | None]:
    T = STRIDE / speed
    spec = Spec(terrain={"kind": "stairs", "rise": rise, "run": 0.22}, speed=speed)
    common = dict(spec=spec, status=status, reason=reason, q_names=Q_NAMES, u_names=U_NAMES,
                  contact_names=tuple(CONTACTS), solver={"time_s": 1.5, "iterations": 42, "cost": 3.25,
                                                         "exit": "optimal"},
                  check={"max_dynamics_residual": 1e-7, "passed": status == "solved", "bad": float("nan")},
                  simulation=None if status != "solved" else {"success": True, "failure_reason": "",
                                                                 "max_tracking_error": 0.01},
                  slacks={"s0": 0.1}, warm_start="neighbour:x")
    if not arrays:
        return Record(**common, stance=[], t=np.zeros(0)), None
    t = np.linspace(0.0, T, K)
    phi = t / T
    q = shape_fn(phi, rise, speed)
    rng = np.random.default_rng(int(rise * 1000 + speed * 100))
    rec = Record(
        **common, stance=["left", "right", "left"], t=t, mode=np.repeat([0, 1, 2], 4),
        virtual=np.isin(np.arange(K), [4, 8]), q=q, v=np.cos(q), vdot=np.sin(q), u=q[:, 3:] * 10,
        forces=rng.normal(size=(K, 4, 2)), interval_knot=np.array([0, 1, 2, 4, 5, 6, 8, 9, 10]),
        forces_c=rng.normal(size=(9, 4, 2)), gamma_c=rng.normal(size=(9, 3)), impact_knot=np.array([3, 7]),
        impulses=rng.normal(size=(2, 4, 2)), footholds=np.array([[0.0, 0.0], [0.22, rise], [0.44, 2 * rise]]),
        stride=(STRIDE, 2 * rise),
    )
    n = math.floor(T * RATE + 1e-9)
    ts = np.minimum(np.arange(n + 1) / RATE, T)
    if T - ts[-1] > 1e-9:
        ts = np.append(ts, T)
    ts[-1] = T
    ph = ts / T
    qs = shape_fn(ph, rise, speed)
    # v and vdot consistent with q(t) = f(t / T): v = f'(phi) / T, vdot = f''(phi) / T^2
    j = np.arange(NQ)
    dq = (2 * np.pi * np.cos(2 * np.pi * ph[:, None] + 0.3 * j) * (1 + rise) + speed * (j + 1)) / T
    ddq = -(2 * np.pi) ** 2 * np.sin(2 * np.pi * ph[:, None] + 0.3 * j) * (1 + rise) / T**2
    samples = {"t": ts, "q": qs, "v": dq, "vdot": ddq, "u": qs[:, 3:] * 10,
               "forces": np.broadcast_to(qs[:, :4, None], (len(ts), 4, 2)) * [1.0, 2.0], "rate_hz": RATE}
    return rec, samples


RISES = [0.0, 0.03, 0.06]
SPEEDS = [0.3, 0.5, 0.7]


def gid(rise: float, speed: float) -> str:
    return f"stairs-r{rise:.3f}-v{speed:.2f}"


def certify_all(w: LibraryWriter, family: str, sizes: list[int], failing: set[tuple[int, ...]] = frozenset()) -> None:
    """Certificates for the synthetic gaits' cells (their figures are made up like the gaits): every
    cell passes but those in ``failing``.  The real certification is generator.certify (test_certify)."""
    from gaitlib.library.certificates import Certificate, cells, to_json

    certs = [Certificate(kind="cell", passed=c not in failing, cell=c,
                         failures=("centre: residual 0.02 beyond 0.005",) if c in failing else ())
             for c in cells(sizes)]
    w.set_certificates(family, to_json(certs), '{"synthetic": true}')


def build(path: Path, failed: set[tuple[float, float]] = frozenset(), prov: dict = PROV,
          certified: bool = True) -> Path:
    with LibraryWriter(path, prov) as w:
        w.add_family("stairs", {"rise": RISES, "speed": SPEEDS})
        w.add_family("flat", [{"name": "speed", "values": SPEEDS}])
        if certified:
            certify_all(w, "stairs", [len(RISES), len(SPEEDS)])
            certify_all(w, "flat", [len(SPEEDS)])
        for r in RISES:
            for s in SPEEDS:
                if (r, s) in failed:
                    rec, smp = make(r, s, status="infeasible", reason="friction cone violated at knot 5",
                                    arrays=False)
                else:
                    rec, smp = make(r, s)
                w.add_gait(gid(r, s), rec, smp, "stairs", {"rise": r, "speed": s})
        for s in SPEEDS:
            rec, smp = make(0.0, s)
            w.add_gait(f"flat-v{s:.2f}", rec, smp, "flat", {"speed": s})
    return path


@pytest.fixture(scope="module")
def lib_path(tmp_path_factory) -> Path:
    return build(tmp_path_factory.mktemp("lib") / "lib.h5", failed={(0.06, 0.7)})


@pytest.fixture(scope="module")
def lib(lib_path):
    with Library(lib_path) as L:
        yield L


# ------------------------------------------------------------------ round trip
def test_round_trip_every_field(lib):
    rec, smp = make(0.03, 0.5)
    g = lib.get(gid(0.03, 0.5))
    assert g.family == "stairs" and g.grid == {"rise": 0.03, "speed": 0.5}
    assert g.status == "solved" and g.reason == "" and g.warm_start == "neighbour:x"
    assert g.spec == json.loads(rec.spec.to_json())
    assert g.solver == rec.solver and g.slacks == rec.slacks and g.simulation == rec.simulation
    assert g.check["max_dynamics_residual"] == 1e-7 and g.check["bad"] is None  # NaN -> null (valid JSON)
    assert g.q_names == Q_NAMES and g.u_names == U_NAMES and g.contact_names == CONTACTS
    assert g.force_components == ["x", "z"] and g.stance == rec.stance
    for attr in ("t", "mode", "virtual", "q", "v", "vdot", "u", "forces", "interval_knot", "forces_c",
                 "gamma_c", "impact_knot", "impulses", "footholds", "stride"):
        np.testing.assert_array_equal(getattr(g, attr), np.asarray(getattr(rec, attr)), err_msg=attr)
    assert g.virtual.dtype == bool and g.mode.dtype == np.int32 and g.forces.shape == (K, 4, 2)
    assert g.samples.rate_hz == RATE
    for k in ("t", "q", "v", "vdot", "u", "forces"):
        np.testing.assert_array_equal(getattr(g.samples, k), smp[k], err_msg=k)
    assert g.duration == pytest.approx(STRIDE / 0.5) and g.speed == pytest.approx(0.5)


def test_samples_are_a_trajectory_with_the_hybrid_structure_of_the_knots(lib):
    rec, smp = make(0.03, 0.5)
    s = lib.get(gid(0.03, 0.5)).samples
    assert isinstance(s, Trajectory) and s.n == len(smp["t"]) and s.duration == pytest.approx(STRIDE / 0.5)
    assert s.q_names == Q_NAMES and s.u_names == U_NAMES and s.contact_names == CONTACTS
    assert s.stance == ["left", "right", "left"] and s.n_modes == 3
    np.testing.assert_array_equal(s.touchdowns, rec.t[[4, 8]])  # the first knot of modes 1 and 2
    np.testing.assert_array_equal(s.mode_starts, [0.0, rec.t[4], rec.t[8]])
    np.testing.assert_array_equal(s.mode, (s.t >= rec.t[4]).astype(int) + (s.t >= rec.t[8]))
    assert list(s.stance_of_sample[[0, -1]]) == ["left", "left"] and set(s.stance_of_sample) == {"left", "right"}
    assert s.as_dict().keys() == smp.keys()


def test_trajectory_validates_and_takes_post_impact_mode_at_a_touchdown():
    n, t = 5, np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    z = np.zeros((n, NQ))
    kw = dict(t=t, q=z, v=z, vdot=z, u=np.zeros((n, NU)), forces=np.zeros((n, 4, 2)), q_names=Q_NAMES,
              u_names=U_NAMES, contact_names=CONTACTS, stance=["left", "right"], touchdowns=[0.2])
    tr = Trajectory(**kw)
    assert tr.mode.tolist() == [0, 0, 1, 1, 1] and tr.rate_hz is None  # t = 0.2 is post-impact
    assert modes_at([0.2], [0.1999, 0.2, 0.3]).tolist() == [0, 1, 1]
    for change, msg in [
        ({"q": z[:, :5]}, r"Trajectory.q has shape \(5, 5\), expected \(5, 9\)"),
        ({"forces": np.zeros((n, 4, 3))}, r"Trajectory.forces has shape"),
        ({"u_names": U_NAMES[:5]}, r"Trajectory.u has shape \(5, 6\), expected \(5, 5\)"),
        ({"t": t[::-1]}, "non-decreasing"),
        ({"stance": ["left", "up"]}, r"stance has \['up'\]"),
        ({"touchdowns": [0.1, 0.2]}, r"Trajectory.touchdowns has shape \(2,\), expected \(1,\)"),
        ({"mode": np.array([0, 1, 1, 1, 1])}, r"mode\[1\] = 1 but t\[1\] = 0.1 s lies in mode 0"),
        ({"rate_hz": -1.0}, "rate_hz"),
    ]:
        with pytest.raises(ValueError, match=msg):
            Trajectory(**{**kw, **change})
    unknown = Trajectory(**{**kw, "stance": [], "touchdowns": []})
    assert unknown.mode.tolist() == [0] * n and unknown.n_modes == 0
    with pytest.raises(ValueError, match="no hybrid structure"):
        _ = unknown.stance_of_sample


def test_records_and_plain():
    rec, _ = make(0.0, 0.5)
    d = dict(rec.__dict__, extra="ignored")
    r = as_record(d)
    assert isinstance(r, PlainRecord) and isinstance(r, GaitRecord) and r.q is rec.q and r.status == "solved"
    failure = PlainRecord(spec={"speed": 0.5}, status="timeout", reason="too slow")
    assert isinstance(failure, GaitRecord) and failure.t is None and as_record(failure) is failure
    assert plain({"a": (np.float64(1.5), np.int32(2)), 3: np.array([np.nan, 1.0]), "b": np.bool_(True)}) == \
        {"a": [1.5, 2], "3": [None, 1.0], "b": True}


def test_stored_gait_is_a_record_and_writes_back(lib, tmp_path):
    g = lib.get(gid(0.03, 0.5))
    assert isinstance(g, GaitRecord)
    p = write_single_gait_file(tmp_path / "again.h5", g, g.samples, PROV, gait_id="again", family="stairs",
                               grid=g.grid)
    with Library(p) as L:
        again = L.get("again")
        for k in ("t", "q", "forces", "footholds"):
            np.testing.assert_array_equal(getattr(again, k), getattr(g, k))
        np.testing.assert_array_equal(again.samples.mode, g.samples.mode)
        assert to_csv(again.samples) == to_csv(g.samples)
        assert to_csv(g.samples).splitlines()[0].split(",")[:2] == ["t", f"q_{Q_NAMES[0]}"]


def test_root_attributes_and_plain_h5py_layout(lib_path):
    with h5py.File(lib_path, "r") as f:
        assert f.attrs["schema_version"] == SCHEMA_VERSION
        assert f.attrs["robot_urdf"] == PROV["robot_urdf"]
        import hashlib

        assert f.attrs["robot_urdf_sha256"] == hashlib.sha256(PROV["robot_urdf"].encode()).hexdigest()
        assert f.attrs["created"].endswith("Z")
        assert json.loads(f.attrs["library_versions"]) == PROV["library_versions"]
        assert json.loads(f["families/stairs"].attrs["axes"]) == [{"name": "rise", "values": RISES},
                                                                   {"name": "speed", "values": SPEEDS}]
        g = f["gaits"][gid(0.0, 0.3)]
        assert g["knots/q"].shape == (K, NQ) and g["knots/forces"].shape == (K, 4, 2)
        assert list(g["names/q"].asstr()[()]) == Q_NAMES
        assert g["samples"].attrs["rate_hz"] == RATE
        assert g["knots/virtual"].dtype == np.uint8


def test_accepts_plain_dict_record(tmp_path):
    rec, smp = make(0.0, 0.5)
    d = dict(rec.__dict__, spec=json.loads(rec.spec.to_json()))
    p = write_single_gait_file(tmp_path / "one.h5", d, smp, PROV, gait_id="one")
    with Library(p) as L:
        g = L.get("one")
        assert g.family == "stairs" and g.grid == {"speed": 0.5}  # defaults: terrain kind, spec speed
        np.testing.assert_array_equal(g.q, rec.q)
        assert [a.name for a in L.axes("stairs")] == ["speed"]
    assert os.listdir(tmp_path) == ["one.h5"]


def test_summary_list_and_families(lib):
    assert lib.families() == ["flat", "stairs"]
    assert [(a.name, a.values) for a in lib.axes("stairs")] == [("rise", tuple(RISES)), ("speed", tuple(SPEEDS))]
    s = lib.summary()
    assert s["n_gaits"] == 12 and s["schema_version"] == SCHEMA_VERSION
    st = s["families"]["stairs"]
    assert st["counts"] == {"solved": 8, "failed": 0, "infeasible": 1, "timeout": 0}
    assert st["coverage"]["shape"] == [3, 3]
    assert st["coverage"]["status"][2][2] == "infeasible" and st["coverage"]["gait_id"][0][0] == gid(0.0, 0.3)
    json.dumps(s)  # JSON-ready
    assert len(lib.list(family="flat")) == 3 and len(lib.list(status="solved")) == 11
    with pytest.raises(ValueError, match="valid"):
        lib.list(family="moon")
    with pytest.raises(ValueError, match="valid"):
        lib.list(status="great")
    with pytest.raises(GaitNotFound, match="no gait"):
        lib.get("nope")


def test_failed_gait_stored_and_listed_with_reason(lib):
    (info,) = lib.list(status="infeasible")
    assert info.gait_id == gid(0.06, 0.7) and info.reason == "friction cone violated at knot 5"
    g = lib.get(info.gait_id)
    assert not g.has_arrays and g.samples is None and g.status == "infeasible"
    assert g.solver["iterations"] == 42 and g.spec["speed"] == 0.7


def test_writer_validates_before_writing(tmp_path):
    rec, smp = make()
    with pytest.raises(ValueError, match="not declared"), LibraryWriter(tmp_path / "a.h5", PROV) as w:
        w.add_gait("x", rec, smp, "stairs", {"rise": 0.0, "speed": 0.5})
    with pytest.raises(ValueError, match=r"grid\['rise'\] = 0.01 is not a value"):
        with LibraryWriter(tmp_path / "a.h5", PROV) as w:
            w.add_family("stairs", {"rise": RISES, "speed": SPEEDS})
            w.add_gait("x", rec, smp, "stairs", {"rise": 0.01, "speed": 0.5})
    with pytest.raises(ValueError, match="already holds gait 'x'"), LibraryWriter(tmp_path / "a.h5", PROV) as w:
        w.add_family("flat", {"speed": SPEEDS})
        w.add_gait("x", rec, smp, "flat", {"speed": 0.5})
        w.add_gait("y", rec, smp, "flat", {"speed": 0.5})
    bad = dict(smp, q=smp["q"][:, :5])
    with pytest.raises(ValueError, match=r"samples\['q'\] has shape"):
        write_single_gait_file(tmp_path / "a.h5", rec, bad, PROV)
    short = {k: (v[:-3] if isinstance(v, np.ndarray) else v) for k, v in smp.items()}
    with pytest.raises(ValueError, match="must include both ends"):
        write_single_gait_file(tmp_path / "a.h5", rec, short, PROV)
    with pytest.raises(ValueError, match="solved but has no samples"):
        write_single_gait_file(tmp_path / "a.h5", rec, None, PROV)
    with pytest.raises(ValueError, match="gait id"):
        write_single_gait_file(tmp_path / "a.h5", rec, smp, PROV, gait_id="../etc")
    no_knots, _ = make(status="failed", arrays=False)
    with pytest.raises(ValueError, match="has samples but no knot arrays"):
        write_single_gait_file(tmp_path / "a.h5", no_knots, smp, PROV, gait_id="x")
    assert os.listdir(tmp_path) == []  # nothing left behind


# ------------------------------------------------------------------ atomic replace
def test_atomic_replace_keeps_old_file_readable(tmp_path):
    path = build(tmp_path / "lib.h5")
    old = Library(path)
    w = LibraryWriter(path, dict(PROV, generator_version="0.2.0"))
    w.add_family("flat", {"speed": [0.5]})
    rec, smp = make(0.0, 0.5)
    w.add_gait("only", rec, smp, "flat", {"speed": 0.5})
    assert w.tmp_path.parent == path.parent and w.tmp_path.exists()
    with Library(path) as during:  # the served file is the old, complete one while assembling
        assert len(during) == 12 and during.provenance["generator_version"] == "0.1.0-test"
    w.commit()
    assert not w.tmp_path.exists()
    with Library(path) as new:
        assert len(new) == 1 and new.provenance["generator_version"] == "0.2.0"
    assert len(old) == 12 and old.get(gid(0.0, 0.3)).q.shape == (K, NQ)  # an open reader keeps the old data
    old.close()
    assert sorted(os.listdir(tmp_path)) == ["lib.h5"]


def test_exception_removes_tmp_and_keeps_target(tmp_path):
    path = build(tmp_path / "lib.h5")
    before = path.read_bytes()
    with pytest.raises(RuntimeError), LibraryWriter(path, PROV) as w:
        w.add_family("flat", {"speed": [0.5]})
        raise RuntimeError("killed")
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["lib.h5"]
    rec, smp = make(0.0, 0.5)
    bad = dict(smp, u=np.full_like(smp["u"], np.nan))
    with pytest.raises(ValueError, match="NaN"):
        write_single_gait_file(path, rec, bad, PROV)
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["lib.h5"]


def test_merge_checkpoint_files(tmp_path):
    parts = []
    for s in SPEEDS:
        rec, smp = make(0.0, s)
        parts.append(write_single_gait_file(tmp_path / f"part{s}.h5", rec, smp, PROV, gait_id=f"flat-{s}",
                                            family="flat", grid={"speed": s}))
    with LibraryWriter(tmp_path / "lib.h5", PROV) as w:
        w.add_family("flat", {"speed": SPEEDS})
        for p in parts:
            w.add_from_file(p)
    with Library(tmp_path / "lib.h5") as L:
        assert [i.gait_id for i in L.list()] == ["flat-0.3", "flat-0.5", "flat-0.7"]
        assert L.get("flat-0.5").samples.q.shape[1] == NQ


def test_provenance_without_git():
    p = provenance("<robot/>", "", repo=None, packages=("numpy", "no-such-package-xyz"))
    assert p["git_commit"] == "unknown" and p["git_dirty"] == "unknown"
    assert p["library_versions"]["numpy"] == np.__version__ and "no-such-package-xyz" not in p["library_versions"]
    assert len(p["robot_urdf_sha256"]) == 64 and p["created"].endswith("Z")


# ------------------------------------------------------------------ refusing bad files
def test_refuses_missing_empty_garbage_truncated(tmp_path, lib_path):
    with pytest.raises(LibraryError, match="no such file"):
        Library(tmp_path / "missing.h5")
    (tmp_path / "empty.h5").write_bytes(b"")
    with pytest.raises(LibraryError, match="empty"):
        Library(tmp_path / "empty.h5")
    (tmp_path / "garbage.h5").write_bytes(os.urandom(5000))
    with pytest.raises(LibraryError, match="not an HDF5 file"):
        Library(tmp_path / "garbage.h5")
    data = lib_path.read_bytes()
    (tmp_path / "trunc.h5").write_bytes(data[: len(data) // 2])
    with pytest.raises(LibraryError, match="corrupt or truncated"):
        Library(tmp_path / "trunc.h5")


def test_corrupt_data_detected_on_read(tmp_path, lib_path):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(lib_path.read_bytes())
    with h5py.File(bad, "r") as f:
        off = f["gaits"][gid(0.03, 0.5)]["samples/q"].id.get_chunk_info(0).byte_offset
    with open(bad, "r+b") as fh:  # flip bytes inside one gait's data: the checksum catches it
        fh.seek(off + 16)
        fh.write(b"\xff" * 64)
    with Library(bad) as L:
        with pytest.raises(LibraryError, match=r"gait 'stairs-r0.030-v0.50' .* is unreadable"):
            L.get(gid(0.03, 0.5))
        assert L.get(gid(0.0, 0.5)).samples is not None  # the rest still reads


def test_shared_gaits_are_read_only(lib):
    g = lib.get_shared(gid(0.0, 0.5))
    assert lib.get_shared(gid(0.0, 0.5)) is g
    with pytest.raises(ValueError):
        g.samples.q[0, 0] = 1.0
    lib.get(gid(0.0, 0.5)).q[0, 0] = 1.0  # get() returns a private copy


def test_the_shared_cache_is_bounded_by_bytes_least_recently_used_first(lib_path):
    from gaitlib.library.gait import array_bytes

    ids = [gid(r, 0.5) for r in RISES]
    with Library(lib_path) as full:
        sizes = [array_bytes(full.get(i)) for i in ids]
        assert full.cache_bytes == Library.CACHE_BYTES
    assert min(sizes) > 0
    bound = sizes[0] + sizes[1] + sizes[2] // 2  # room for two of the first three, not three
    with Library(lib_path, cache_bytes=bound) as L:
        a, b = L.get_shared(ids[0]), L.get_shared(ids[1])
        assert L.cache_usage() == (2, sizes[0] + sizes[1])
        assert L.get_shared(ids[0]) is a  # a hit makes ids[0] the most recently used
        c = L.get_shared(ids[2])  # so ids[1] goes
        assert L.cache_usage() == (2, sizes[0] + sizes[2])
        assert L.get_shared(ids[0]) is a and L.get_shared(ids[2]) is c
        assert L.get_shared(ids[1]) is not b  # read again
        assert L.cache_usage()[1] <= bound
    with Library(lib_path, cache_bytes=0) as L:  # keeps nothing, still shares read-only gaits
        g = L.get_shared(ids[0])
        assert L.cache_usage() == (0, 0) and not g.samples.q.flags.writeable
        assert L.get_shared(ids[0]) is not g
    for bad in (-1, 1.5, True, "256M"):
        with pytest.raises(ValueError, match="cache_bytes must be an integer >= 0"):
            Library(lib_path, cache_bytes=bad)


def test_the_shared_cache_stays_consistent_under_threads(lib_path):
    from concurrent.futures import ThreadPoolExecutor

    from gaitlib.library.gait import array_bytes

    ids = [gid(r, s) for r in RISES for s in SPEEDS if (r, s) != (0.06, 0.7)]
    with Library(lib_path) as full:
        one = max(array_bytes(full.get(i)) for i in ids)
    with Library(lib_path, cache_bytes=3 * one) as L:
        order = [ids[(7 * k) % len(ids)] for k in range(400)]
        with ThreadPoolExecutor(4) as pool:
            got = list(pool.map(L.get_shared, order))
        assert all(g.gait_id == i for g, i in zip(got, order))
        n, used = L.cache_usage()
        kept = L._cache.values()
        assert n == len(kept) >= 1 and used == sum(array_bytes(g) for g in kept) <= 3 * one
        assert all(L.get_shared(g.gait_id) is g for g in kept[-1:])


def test_refuses_wrong_schema_and_foreign_hdf5(tmp_path, lib_path):
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["x"] = np.arange(3)
    with pytest.raises(LibraryError, match="'schema_version' is missing"):
        Library(tmp_path / "foreign.h5")
    wrong = tmp_path / "wrong.h5"
    wrong.write_bytes(lib_path.read_bytes())
    with h5py.File(wrong, "a") as f:
        f.attrs["schema_version"] = 99
    with pytest.raises(LibraryError, match="schema_version 99; this reader reads schema_version 1"):
        Library(wrong)
    with h5py.File(wrong, "a") as f:
        f.attrs["schema_version"] = SCHEMA_VERSION
        del f.attrs["robot_urdf"]
    with pytest.raises(LibraryError, match=r"lacks required root attribute\(s\) \['robot_urdf'\]"):
        Library(wrong)


# ------------------------------------------------------------------ interpolation
def test_exact_at_grid_points(lib):
    for r in RISES:
        for s in SPEEDS:
            if (r, s) == (0.06, 0.7):
                continue
            b = query(lib, "stairs", {"rise": r}, s, RATE)
            g = lib.get(gid(r, s))
            assert b.exact and b.sources == [(gid(r, s), 1.0)]
            for k in ("t", "q", "v", "vdot", "u", "forces"):
                np.testing.assert_array_equal(getattr(b, k), getattr(g.samples, k))
            assert b.duration == pytest.approx(g.duration) and b.q_names == Q_NAMES
            assert isinstance(b, Blend) and isinstance(b, Trajectory) and b.rate_hz == RATE
            assert b.stance == g.samples.stance and np.array_equal(b.touchdowns, g.samples.touchdowns)
            np.testing.assert_array_equal(b.mode, g.samples.mode)
    # at another rate: the same gait, resampled
    b = query(lib, "stairs", {"rise": 0.03, "speed": 0.5}, rate_hz=250.0)
    g = lib.get(gid(0.03, 0.5))
    assert b.exact and b.t[-1] == pytest.approx(g.duration) and np.allclose(np.diff(b.t)[:-1], 1 / 250)
    for k in ("q", "u", "forces"):
        ref = np.stack([np.interp(b.t, g.samples.t, c) for c in getattr(g.samples, k).reshape(len(g.samples.t), -1).T],
                       axis=1)
        np.testing.assert_allclose(getattr(b, k).reshape(len(b.t), -1), ref, atol=1e-12)


def test_weights_sum_to_one_and_blend_is_multilinear(lib):
    b = query(lib, "stairs", {"rise": 0.01}, 0.45, RATE)
    w = dict(b.sources)
    assert len(w) == 4 and sum(w.values()) == pytest.approx(1.0) and not b.exact
    fr, fs = 1 / 3, 0.75
    assert w[gid(0.0, 0.3)] == pytest.approx((1 - fr) * (1 - fs))
    assert w[gid(0.03, 0.5)] == pytest.approx(fr * fs)
    T = {k: STRIDE / s for k, s in ((gid(r, s), s) for r in (0.0, 0.03) for s in (0.3, 0.5))}
    assert b.duration == pytest.approx(sum(w[k] * T[k] for k in w))
    assert b.t[0] == 0.0 and b.t[-1] == pytest.approx(b.duration)
    # q blends in phase: at every output phase it is the weighted sum of the corners' shapes
    phi = (b.t - b.t[0]) / b.duration
    expect = sum(wk * shape_fn(phi, r, s) for (r, s), wk in
                 (((r, s), w[gid(r, s)]) for r in (0.0, 0.03) for s in (0.3, 0.5)))
    np.testing.assert_allclose(b.q, expect, atol=5e-3)  # 100 Hz linear resampling error only
    # every corner touches down at phases 4/11 and 8/11 (knots 4 and 8): so does the blend
    np.testing.assert_allclose(b.touchdowns, np.array([4, 8]) / 11 * b.duration, rtol=1e-12)
    np.testing.assert_array_equal(b.mode, modes_at(b.touchdowns, b.t))
    # v is the time derivative of the blended q
    np.testing.assert_allclose(np.gradient(b.q, b.t, axis=0)[5:-5], b.v[5:-5], atol=0.05)
    axes = lib.axes("stairs")
    for rise, speed in np.random.default_rng(0).uniform([0, 0.3], [0.06, 0.7], size=(50, 2)):
        ws = cell_weights(axes, {"rise": rise, "speed": speed})
        assert sum(x for _, x in ws) == pytest.approx(1.0) and all(x > 0 for _, x in ws)

@pytest.mark.parametrize("axis", ["rise", "speed"])
def test_continuous_across_cell_boundary(lib, axis):
    eps = 1e-7
    base = {"rise": 0.03, "speed": 0.4} if axis == "rise" else {"rise": 0.015, "speed": 0.5}
    left = query(lib, "stairs", {**base, axis: base[axis] - eps}, rate_hz=RATE)
    on = query(lib, "stairs", base, rate_hz=RATE)
    right = query(lib, "stairs", {**base, axis: base[axis] + eps}, rate_hz=RATE)
    assert {s for s, _ in left.sources} != {s for s, _ in right.sources}  # different cells
    for b in (left, right):
        assert abs(b.duration - on.duration) < 1e-5
        n = min(len(b.t), len(on.t))
        for k in ("q", "v", "u", "forces"):
            assert np.max(np.abs(getattr(b, k)[:n] - getattr(on, k)[:n])) < 1e-4, k


def test_corners_with_other_stance_sequences_do_not_blend(tmp_path):
    with LibraryWriter(tmp_path / "mixed.h5", PROV) as w:
        w.add_family("flat", {"speed": [0.3, 0.5]})
        for s, stance in ((0.3, ["left", "right", "left"]), (0.5, ["right", "left", "right"])):
            rec, smp = make(0.0, s)
            rec.stance = stance
            w.add_gait(f"flat-v{s:.2f}", rec, smp, "flat", {"speed": s})
    with Library(tmp_path / "mixed.h5") as L:
        assert query(L, "flat", {}, 0.5).stance == ["right", "left", "right"]  # a grid point: its own
        with pytest.raises(CellNotSolved, match="different stance sequences"):
            query(L, "flat", {}, 0.4)


def test_out_of_grid_names_axis_and_range(lib):
    with pytest.raises(QueryError, match=r"rise = 0.1 is outside the grid: valid range \[0, 0.06\]"):
        query(lib, "stairs", {"rise": 0.1}, 0.5)
    with pytest.raises(QueryError, match=r"speed = 0.1 is outside the grid: valid range \[0.3, 0.7\]"):
        query(lib, "stairs", {"rise": 0.0}, 0.1)


def test_failed_corner_is_reported(lib):
    with pytest.raises(QueryError, match=r"stairs-r0.060-v0.70.*infeasible: friction cone violated at knot 5"):
        query(lib, "stairs", {"rise": 0.05}, 0.65)
    # the same cell's other edges are fine where the failed corner has zero weight
    assert query(lib, "stairs", {"rise": 0.05}, 0.5).sources


def _walk_library(path: Path) -> Path:
    """flat at 0.3 (walked), 0.5 (fell), 0.7 (never simulated): one corner "falls" by its stored figures."""
    with LibraryWriter(path, PROV) as w:
        w.add_family("flat", {"speed": SPEEDS})
        for s, sim in ((0.3, {"success": True, "failure_reason": ""}),
                       (0.5, {"success": False, "failure_reason": "left toe struck a riser at t=0.31 s"}),
                       (0.7, None)):
            rec, smp = make(0.0, s)
            rec.simulation = sim
            w.add_gait(f"flat-v{s:.2f}", rec, smp, "flat", {"speed": s})
    return path


def test_walked_and_usable_are_derived_and_a_fall_never_counts_as_walking(tmp_path):
    from gaitlib.library.gait import unusable_reason, walk_of

    assert walk_of(None) == (None, "") and walk_of({"success": True}) == (True, "")
    assert walk_of({"success": False}) == (False, "no reason given")
    assert walk_of({"success": "yes"})[0] is False  # only a true success walks
    assert unusable_reason("failed", "IPOPT", True, "") == "failed: IPOPT"
    with Library(_walk_library(tmp_path / "w.h5")) as L:
        by_id = {i.gait_id: i for i in L.list()}
        a, b, c = (by_id[f"flat-v{s:.2f}"] for s in SPEEDS)
        assert (a.walked, a.usable, a.why_unusable) == (True, True, "")
        assert (b.walked, b.usable) == (False, False) and b.why_unusable == "fell: left toe struck a riser at t=0.31 s"
        assert (c.walked, c.usable, c.why_unusable) == (None, False, "not simulated")
        assert b.to_dict()["walked"] is False and b.to_dict()["usable"] is False
        g = L.get(b.gait_id)
        assert g.solved and g.walked is False and not g.usable and g.info() == b
        assert [i.gait_id for i in L.list(walks=True)] == [a.gait_id]
        assert [i.gait_id for i in L.list(walks=False)] == [b.gait_id, c.gait_id]
        s = L.summary()
        assert s["families"]["flat"]["walks"] == {"walked": 1, "fell": 1, "not_simulated": 1, "usable": 1}
        assert s["walks"] == s["families"]["flat"]["walks"]
        assert s["families"]["flat"]["coverage"]["walked"] == [True, False, None]


def test_an_uncertified_corner_is_refused_unless_allowed(tmp_path):
    from gaitlib.library.interpolate import CornerNotCertified

    with Library(_walk_library(tmp_path / "w.h5")) as L:
        for speed, gaits, why in ((0.4, ["flat-v0.50"], "fell: left toe struck a riser"),
                                  (0.5, ["flat-v0.50"], "fell"), (0.7, ["flat-v0.70"], "not simulated"),
                                  (0.6, ["flat-v0.50", "flat-v0.70"], "fell.*not simulated")):
            with pytest.raises(CornerNotCertified, match=why) as e:
                query(L, "flat", {}, speed)
            assert isinstance(e.value, QueryError) and e.value.field == "allow_uncertified"
            assert all(g in str(e.value) for g in gaits) and [g for g, _ in e.value.corners] == gaits
        b = query(L, "flat", {}, 0.6, allow_uncertified=True)
        assert sorted(g for g, _ in b.sources) == ["flat-v0.50", "flat-v0.70"]
        assert b.uncertified == [("flat-v0.50", "fell: left toe struck a riser at t=0.31 s"),
                                 ("flat-v0.70", "not simulated")]
        ok = query(L, "flat", {}, 0.3)
        assert ok.exact and ok.uncertified == []
        assert query(L, "flat", {}, 0.5, allow_uncertified=True).uncertified[0][0] == "flat-v0.50"


def test_a_cell_without_a_passing_certificate_is_refused_unless_allowed(tmp_path):
    """Issue 16: every answer carries its certificate; a failed cell, a face it bounds, or an uncertified
    library answers CellNotCertified (the 409) unless allow_uncertified; a grid point is its gait's."""
    from gaitlib.library.interpolate import CellNotCertified, CornerNotCertified

    path = tmp_path / "c.h5"
    with LibraryWriter(path, PROV) as w:
        w.add_family("flat", {"speed": SPEEDS})
        for s in SPEEDS:
            w.add_gait(f"flat-v{s:.2f}", *make(0.0, s), "flat", {"speed": s})
        certify_all(w, "flat", [len(SPEEDS)], failing={(1,)})
    with Library(path) as L:
        ok = query(L, "flat", {}, 0.4)
        assert ok.certificate.passed and ok.certificate.cells == ((0,),)
        for speed in (0.6, 0.69):
            with pytest.raises(CellNotCertified, match=r"cell \[1\]: centre: residual 0.02") as e:
                query(L, "flat", {}, speed)
            assert isinstance(e.value, CornerNotCertified) and e.value.field == "allow_uncertified"
            assert not e.value.certificate.passed
        anyway = query(L, "flat", {}, 0.6, allow_uncertified=True)
        assert not anyway.certificate.passed and anyway.certificate.failures
        on_grid = query(L, "flat", {}, 0.5)  # a grid point bounding the failed cell: judged by its own gait
        assert on_grid.exact and on_grid.certificate.kind == "gait" and on_grid.certificate.passed
    bare = build(tmp_path / "bare.h5", certified=False)
    with Library(bare) as L:
        with pytest.raises(CellNotCertified, match="the library is not certified"):
            query(L, "stairs", {"rise": 0.01}, 0.45)
        assert query(L, "stairs", {"rise": 0.03}, 0.5).certificate.kind == "gait"


def test_bad_inputs(lib):
    cases = [
        (("moon", {}, 0.5, RATE), r"family 'moon' is unknown; valid: \['flat', 'stairs'\]"),
        (("stairs", {"rise": float("nan")}, 0.5, RATE), r"rise must be a finite number.*valid range \[0, 0.06\]"),
        (("stairs", {"rise": 0.0, "height": 1}, 0.5, RATE), r"unknown parameter 'height'.*\['rise', 'speed'\]"),
        (("stairs", {}, 0.5, RATE), r"rise is required.*\[0, 0.06\]"),
        (("stairs", {"rise": 0.0}, None, RATE), r"speed is required.*\[0.3, 0.7\]"),
        (("stairs", {"rise": 0.0}, 0.5, 0.5), r"rate_hz = 0.5 is outside the valid range \[1, 2000\] Hz"),
        (("stairs", {"rise": 0.0}, 0.5, 5000), r"rate_hz = 5000.0 is outside the valid range \[1, 2000\] Hz"),
        (("stairs", {"rise": 0.0}, 0.5, float("nan")), r"rate_hz must be a finite number"),
        (("stairs", {"rise": "low"}, 0.5, RATE), r"rise must be a finite number"),
        (("stairs", {"rise": 0.0, "speed": 0.3}, 0.5, RATE), r"speed is given twice"),
    ]
    for args, msg in cases:
        with pytest.raises(QueryError, match=msg):
            query(lib, *args)
    assert issubclass(QueryError, ValueError)


def test_flat_one_axis_and_library_imports_no_generator(lib):
    b = query(lib, "flat", {}, 0.4, 50.0)
    assert [w for _, w in b.sources] == pytest.approx([0.5, 0.5]) and b.speed == pytest.approx(STRIDE / b.duration)
    assert np.allclose(np.diff(b.t)[:-1], 0.02)
    import subprocess

    code = ("import sys, gaitlib.library, gaitlib.library.interpolate; "
            "bad=[m for m in sys.modules if m.startswith('gaitlib.generator') or m.split('.')[0] in "
            "('pydrake','casadi','fastapi','viser','uvicorn')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1])


def test_interpolation_quality_benchmark(real_library, tmp_path, capsys):
    """gaitlib.generator.interp_bench: blend at the flat cell centre against a direct warm solve there."""
    from gaitlib.generator.interp_bench import main

    out = tmp_path / "q.json"
    assert main([str(real_library), "--family", "flat", "--cells", "1", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert len(rows) == 1 and rows[0]["point"] == {"speed": pytest.approx(0.525)}
    r = rows[0]
    assert r["status"] == "solved" and r["direct_speed_mps"] == pytest.approx(0.525, abs=1e-6)
    assert 0 <= r["joint_rms_rad"] < 0.2 and r["joint_max_rad"] >= r["joint_rms_rad"]
    assert 0 < r["blend_residual_median"] <= r["blend_residual_max"] < 0.1
    assert "| flat | speed 0.525 |" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main([str(real_library), "--family", "ramp"])


def test_warm_start_benchmark(real_library, tmp_path, capsys):
    """gaitlib.generator.warm_bench: re-solve a stored gait from its stored neighbour, with each guess."""
    from gaitlib.generator.warm_bench import auto_steps, main

    with Library(real_library) as lib:
        assert auto_steps(lib, "flat", 3) == [("flat-speed0.550", "flat-speed0.500")]
        assert auto_steps(lib, "stairs", 3) == []  # its one gait failed
    for guess in ("predict", "copy"):
        out = tmp_path / f"{guess}.json"
        assert main([str(real_library), "flat-speed0.550=flat-speed0.500", "--guess", guess, "--json", str(out)]) == 0
        (row,) = json.loads(out.read_text())
        assert row["status"] == "solved" and row["guess"] == guess and row["evaluations"] > 0
    assert "| flat-speed0.500 -> flat-speed0.550 | solved |" in capsys.readouterr().out
    for bad in ("flat-speed0.550", "flat-speed0.550=flat-speed0.900", "flat-speed0.500=stairs-rise+0.030-speed0.500"):
        with pytest.raises(SystemExit):
            main([str(real_library), bad])
